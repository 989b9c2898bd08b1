//! `lfw encode`: a light field into a `.lfw` stream.
use super::util::outln;
use super::{util, view::load};
use lfw::stream::{encode, Coder, EncodeOptions, EncodeStats, Rate};
use lfw::transform::Wavelet;
use lfw::{Error, Result};
use std::path::PathBuf;
use std::time::Instant;

/// Encode a light field.
#[derive(clap::Args)]
#[command(after_help = "\
INPUT is a .npy file, a view folder or synth:SCENE[@N1,N2,N3,N4]. The rate is
set by at most one of --step (quantiser step in sample units), --quality
(1..100; step = 0.5 * 2^((100 - Q) / 11) for 8-bit data), --bpp (finest step
whose stream fits; bits per 4D sample), --psnr (coarsest step reaching the PSNR
over all channels, estimated from the coefficients), or --lossless (integer
transform, exact). Default: --quality 75. The format is formats/lfw.md.

Examples:
  lfw encode synth:paper@128,128,64,64 -o paper.lfw --quality 60
  lfw encode ../shared/data/hci-antinous -o antinous.lfw --bpp 0.1 --json
  lfw encode planes.npy -o planes.lfw --lossless
  lfw encode ../shared/data/lytro-flowers1 -o flowers.lfw --step 8 --coder range
  lfw encode ../shared/data/hci-antinous -o layered.lfw --step 2 --layers 5")]
pub struct Args {
    /// The light field to encode.
    input: String,
    /// Output `.lfw` file.
    #[arg(short, long)]
    output: PathBuf,
    /// Wavelet: one name for all axes, or `X1X2,D1D2` (haar, cdf53, cdf97).
    /// Default `cdf53,cdf97`; with `--lossless`, `cdf53` on the camera axes
    /// and `cdf53` or `haar` on the pixels, whichever codes the field smaller
    /// (two encodes; 9/7 has no reversible form).
    #[arg(long)]
    wavelet: Option<String>,
    /// Quantiser step (luma channel), in sample units.
    #[arg(long, group = "rate")]
    step: Option<f32>,
    /// Quality 1..=100.
    #[arg(long, group = "rate")]
    quality: Option<u8>,
    /// Target bits per 4D sample (all channels).
    #[arg(long, group = "rate")]
    bpp: Option<f64>,
    /// Target PSNR in dB over all channels.
    #[arg(long, group = "rate")]
    psnr: Option<f64>,
    /// Exact coding (integer transform, reversible colour).
    #[arg(long, group = "rate")]
    lossless: bool,
    /// Coder: `embedded` (the default: a version 2 stream of code-blocks
    /// in bit-planes, layered by rate, lfw §9), or `range` / `zstd` for a
    /// version 1 tree stream (lfw §4.2).
    #[arg(long)]
    coder: Option<String>,
    /// Quality layers (lfw §4.4): the field at step * 2^(K-1), then K-1
    /// bit-plane refinements, so that prefixes are closer in quality to a
    /// full encode of their size; 1 (default) writes a single layer.
    #[arg(long, default_value_t = 1)]
    layers: usize,
    /// View shear in pixels per view step (lfw §3.5): `auto` (estimated
    /// from the views' disparity), `S` for both camera axes, or `S1,S2`.
    #[arg(long, default_value = "auto")]
    shear: String,
    /// Disparity-compensated lifting along the camera axes (lfw §3.6), for
    /// streams with cdf53 or cdf97 camera axes: `auto` (estimated to an
    /// eighth of a pixel, used instead of a whole-pixel shear; only when
    /// `--shear` is `auto`), `off`, `D` for both camera axes or `D1,D2`
    /// (pixels per view step; rounded to eighths, with a note when that
    /// changes the value).
    #[arg(long, default_value = "auto", allow_hyphen_values = true)]
    disparity: String,
    /// Overwrite the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
}

/// Prints a note on stderr for each `--disparity` value that the stream's
/// eighths of a pixel (lfw §3.6) cannot hold exactly.
fn note_disparity_rounding(d: [f64; 2]) {
    let axes: &[(usize, &str)] = if d[0] == d[1] {
        &[(0, "both axes")]
    } else {
        &[(0, "x1"), (1, "x2")]
    };
    for &(k, axis) in axes {
        let r = (d[k] * 8.0).round() / 8.0;
        if r != d[k] {
            eprintln!(
                "lfw: note: --disparity {} ({axis}) is rounded to {r} px per view step (the stream holds eighths of a pixel, lfw §3.6)",
                d[k]
            );
        }
    }
}

/// Parses `haar`, `cdf53`, `cdf97`, or a pair `a,b` for `[x1x2, d1d2]`.
pub fn parse_wavelets(s: &str) -> Result<[Wavelet; 2]> {
    let one = |w: &str| match w.trim() {
        "haar" => Ok(Wavelet::Haar),
        "cdf53" | "5/3" => Ok(Wavelet::Cdf53),
        "cdf97" | "9/7" => Ok(Wavelet::Cdf97),
        o => Err(Error::param(format!(
            "unknown wavelet '{o}' (haar, cdf53, cdf97)"
        ))),
    };
    match s.split_once(',') {
        Some((a, b)) => Ok([one(a)?, one(b)?]),
        None => {
            let w = one(s)?;
            Ok([w, w])
        }
    }
}

/// Parses `auto` (`None`), `S` or `S1,S2` for `--shear`.
pub fn parse_shear(s: &str) -> Result<Option<[i8; 2]>> {
    if s == "auto" {
        return Ok(None);
    }
    let one = |v: &str| {
        v.trim()
            .parse::<i8>()
            .map_err(|_| Error::param(format!("bad shear '{v}' (auto, S or S1,S2; |S| <= 127)")))
    };
    Ok(Some(match s.split_once(',') {
        Some((a, b)) => [one(a)?, one(b)?],
        None => [one(s)?; 2],
    }))
}

/// Parses `auto` (`None`), `off` (`[0, 0]`), `D` or `D1,D2` for `--disparity`.
pub fn parse_disparity(s: &str) -> Result<Option<[f64; 2]>> {
    match s {
        "auto" => return Ok(None),
        "off" => return Ok(Some([0.0; 2])),
        _ => {}
    }
    let one = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|d| d.is_finite())
            .ok_or_else(|| Error::param(format!("bad disparity '{v}' (auto, off, D or D1,D2)")))
    };
    Ok(Some(match s.split_once(',') {
        Some((a, b)) => [one(a)?, one(b)?],
        None => [one(s)?; 2],
    }))
}

#[derive(serde::Serialize)]
struct Report<'a> {
    input: &'a str,
    output: &'a std::path::Path,
    dims: [usize; 4],
    channels: usize,
    shear: [i8; 2],
    /// Pixels per view step of the compensated lifting, least and most over
    /// the blocks per camera axis (`[0, 0]` for none).
    disparity: [[f64; 2]; 2],
    /// Blocks of the disparity map (rows, columns), if any.
    disparity_blocks: Option<[usize; 2]>,
    seconds: f64,
    #[serde(flatten)]
    stats: EncodeStats,
}

/// Runs `lfw encode`.
pub fn run(a: Args) -> Result<()> {
    util::check_output_of(&a.output, a.force, &[std::path::Path::new(&a.input)])?;
    let wavelets = match (&a.wavelet, a.lossless) {
        (Some(w), _) => parse_wavelets(w)?,
        (None, true) => [Wavelet::Cdf53; 2],
        (None, false) => EncodeOptions::default().wavelets,
    };
    let rate = if a.lossless {
        Rate::Lossless
    } else if let Some(s) = a.step {
        Rate::Step(s)
    } else if let Some(q) = a.quality {
        Rate::Quality(q)
    } else if let Some(b) = a.bpp {
        Rate::Bpp(b)
    } else if let Some(p) = a.psnr {
        Rate::Psnr(p)
    } else {
        Rate::Quality(75)
    };
    let coder = match a.coder.as_deref() {
        None => EncodeOptions::default().coder,
        Some("zstd") => Coder::Zstd,
        Some("range") => Coder::Range,
        Some("embedded") => Coder::Embedded,
        Some(o) => {
            return Err(Error::param(format!(
                "unknown coder '{o}' (embedded, range, zstd)"
            )))
        }
    };
    let shear = parse_shear(&a.shear)?;
    let disparity = parse_disparity(&a.disparity)?;
    if let Some(d) = disparity {
        note_disparity_rounding(d);
    }
    let field = load(&a.input)?;
    // The transform works on f32 planes of every sample.
    lfw::field::memory::check(
        "bytes of the encoder's coefficient planes (memory budget)",
        (field.samples().len() as u64).checked_mul(4),
    )?;
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_message(format!("encoding {}", a.input));
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    let t = Instant::now();
    let opts = EncodeOptions {
        wavelets,
        rate,
        coder,
        layers: a.layers,
        shear,
        disparity,
        ..EncodeOptions::default()
    };
    // Lossless without --wavelet: the data picks the pixel-axis wavelet.
    let enc = if a.lossless && a.wavelet.is_none() {
        lfw::stream::encode_lossless(&field, &opts)
    } else {
        encode(&field, &opts)
    };
    let seconds = t.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let enc = enc?;
    util::write_atomic(&a.output, a.force, |w| {
        use std::io::Write;
        w.write_all(&enc.bytes).map_err(|e| Error::io(&a.output, e))
    })?;
    let header = lfw::stream::Header::parse(&enc.bytes, &lfw::stream::Limits::default())?;
    let r = Report {
        input: &a.input,
        output: &a.output,
        dims: field.dims(),
        channels: field.channels(),
        shear: header.shear,
        disparity: header.disparity().map_or([[0.0; 2]; 2], |m| {
            m.px.map(|v| {
                let lo = v.iter().copied().fold(f32::INFINITY, f32::min) as f64;
                let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
                [lo, hi]
            })
        }),
        disparity_blocks: header.disparity_map.as_ref().map(|m| [m.rows, m.cols]),
        seconds,
        stats: enc.stats,
    };
    if a.json {
        return util::print_json(&r);
    }
    let s = &r.stats;
    outln!("{} -> {}", r.input, r.output.display())?;
    outln!("bytes          {}", s.bytes)?;
    outln!("bpp            {:.5}", s.bpp)?;
    outln!("wavelets       {}", util::wavelets(header.wavelets))?;
    if s.steps.len() > 1 {
        outln!(
            "step           {} (per channel {})",
            s.step,
            util::list(&s.steps)
        )?;
    } else {
        outln!("step           {}", s.step)?;
    }
    outln!(
        "shear          x1 {}, x2 {} px per view step",
        r.shear[0],
        r.shear[1]
    )?;
    let span = |[lo, hi]: [f64; 2]| {
        if lo == hi {
            format!("{lo}")
        } else {
            format!("{lo}..{hi}")
        }
    };
    match (r.disparity_blocks, &header.disparity_map) {
        (Some([br, bc]), Some(m)) => outln!(
            "disparity      map of {br}x{bc} blocks of {} px, x1 {}, x2 {} px per view step",
            m.block,
            span(r.disparity[0]),
            span(r.disparity[1])
        )?,
        _ => outln!(
            "disparity      x1 {}, x2 {} px per view step",
            r.disparity[0][0],
            r.disparity[1][0]
        )?,
    }
    if let Some(p) = s.psnr_estimate {
        outln!("psnr_estimate  {p:.3} dB (transform domain, before rounding)")?;
    }
    let layers = s.layer_bytes.len().max(1) as u64;
    if header.embedded() {
        // Version 2 (lfw §9): code-blocks in quality layers, no tree.
        outln!(
            "code-blocks    {} in {} quality layers, {} levels",
            s.nodes_full,
            s.chunks,
            s.levels
        )?;
    } else if layers > 1 {
        // Each quality layer is a tree of its own (lfw §4.4): the count is
        // summed over them, against the full tree once per layer.
        outln!(
            "nodes          {} kept over {layers} layers, of {layers} x {} = {} in full trees; {} chunks, {} levels",
            s.nodes_kept,
            s.nodes_full,
            layers * s.nodes_full,
            s.chunks,
            s.levels
        )?;
    } else {
        outln!(
            "nodes          {} of {} kept, {} chunks, {} levels",
            s.nodes_kept,
            s.nodes_full,
            s.chunks,
            s.levels
        )?;
    }
    if !header.embedded() {
        outln!("coefficients   {}", s.coefficients)?;
    }
    if !s.layer_bytes.is_empty() {
        outln!("layers end at  {} bytes", util::list(&s.layer_bytes))?;
    }
    outln!("seconds        {seconds:.3}")?;
    Ok(())
}
