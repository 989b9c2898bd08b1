//! `lfw compare`: quality metrics between two light fields.
use super::util::outln;
use super::{util, view::load};
use lfw::{metrics, Result};

/// Compare two light fields.
#[derive(clap::Args)]
#[command(after_help = "\
A and B are .npy files, view folders or synth:SCENE[@N1,N2,N3,N4] specs with the
same dims, channels and sample type. A is the reference. PSNR uses the peak of
the sample type (255, 65535, 1.0 for f32); PSNR-YUV = (6 Y + U + V) / 8 of the
per-plane PSNRs (BT.601 full range). One MSE over the whole field. Identical
fields print psnr inf (JSON: the string \"inf\").

Examples:
  lfw compare planes.npy decoded.npy
  lfw compare ../shared/data/hci-antinous decoded/ --per-view --json")]
pub struct Args {
    /// Reference light field.
    a: String,
    /// Light field to compare with the reference.
    b: String,
    /// Also report every view.
    #[arg(long)]
    per_view: bool,
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
}

fn db(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_infinite() => "inf".into(),
        Some(v) => format!("{v:.4}"),
        None => "-".into(),
    }
}

/// Runs `lfw compare`.
pub fn run(a: Args) -> Result<()> {
    let fa = load(&a.a)?;
    let fb = load(&a.b)?;
    let m = metrics::compare_with(&fa, &fb, a.per_view)?;
    if a.json {
        return util::print_json(&m);
    }
    outln!("mse            {:.6}", m.mse)?;
    outln!("psnr_rgb       {} dB", db(Some(m.psnr_rgb)))?;
    outln!("psnr_y         {} dB", db(m.psnr_y))?;
    outln!("psnr_u         {} dB", db(m.psnr_u))?;
    outln!("psnr_v         {} dB", db(m.psnr_v))?;
    outln!("psnr_yuv       {} dB", db(m.psnr_yuv))?;
    outln!("max_abs_error  {}", m.max_abs_error)?;
    if let Some(views) = &m.views {
        outln!("\n x1  x2         mse   psnr_rgb     psnr_y   psnr_yuv    max_err")?;
        for v in views {
            outln!(
                "{:3} {:3} {:11.4} {:>10} {:>10} {:>10} {:10}",
                v.x1,
                v.x2,
                v.mse,
                db(Some(v.psnr_rgb)),
                db(v.psnr_y),
                db(v.psnr_yuv),
                v.max_abs_error
            )?;
        }
    }
    Ok(())
}
