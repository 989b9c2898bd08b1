//! `lfw synth`: generate a synthetic light field into a `.npy` file.
use super::util;
use super::util::outln;
use lfw::{field, metrics, synth, Error, Result};
use std::path::PathBuf;
use std::time::Instant;

/// Make a synthetic light field.
#[derive(clap::Args)]
#[command(after_help = "\
Scenes: planes (textured planes with occlusions, default 9,9,256,256),
paper (the paper's 128^2 x 64^2 field over 120 x 120 degrees),
constant, impulse, checker, noise (uses --seed), ramp (default 8,8,16,16).

Examples:
  lfw synth planes --dims 9,9,256,256 -o planes.npy
  lfw synth paper -o paper.npy
  lfw synth noise --dims 4,4,32,32 --seed 7 --type u16 -o noise.npy --json")]
pub struct Args {
    /// Scene name.
    #[arg(value_parser = clap::builder::PossibleValuesParser::new(synth::SCENES))]
    scene: String,
    /// Samples per axis N1,N2,N3,N4 (camera rows, camera columns, view height, view width).
    #[arg(long, value_parser = parse_dims)]
    dims: Option<[usize; 4]>,
    /// Seed of the `noise` scene.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sample type.
    #[arg(long = "type", default_value = "u8", value_parser = ["u8", "u16", "f32"])]
    ty: String,
    /// Output `.npy` file (a non-default geometry goes to NAME.geometry.json beside it).
    #[arg(short, long)]
    output: PathBuf,
    /// Overwrite an existing output.
    #[arg(long)]
    force: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

fn parse_dims(s: &str) -> std::result::Result<[usize; 4], String> {
    field::parse_dims(s).map_err(|e| e.to_string())
}

#[derive(serde::Serialize)]
struct Report {
    scene: String,
    output: PathBuf,
    seconds: f64,
    #[serde(flatten)]
    stats: metrics::Stats,
    geometry: lfw::Geometry,
}

/// Runs `lfw synth`.
pub fn run(a: Args) -> Result<()> {
    if a.output.extension().and_then(|e| e.to_str()) != Some("npy") {
        return Err(Error::param(format!(
            "output {} must end in .npy (use `lfw view` to write PNGs)",
            a.output.display()
        )));
    }
    util::check_output(&a.output, a.force)?;
    let ty = field::parse_sample_type(&a.ty)?;
    let dims = a.dims.or_else(|| synth::default_dims(&a.scene));
    let views = dims.map(|d| (d[0] * d[1]) as u64).unwrap_or(0);
    let pb = util::progress(views, "ray casting");
    let t0 = Instant::now();
    let lf = synth::generate(&a.scene, dims, a.seed, ty, &|n| pb.inc(n))?;
    let seconds = t0.elapsed().as_secs_f64();
    pb.finish_and_clear();
    field::save_npy(&lf, &a.output, a.force)?;
    let report = Report {
        scene: a.scene,
        output: a.output,
        seconds,
        stats: metrics::stats(&lf),
        geometry: lf.geometry,
    };
    if a.json {
        return util::print_json(&report);
    }
    let s = &report.stats;
    outln!(
        "{} -> {}: {}x{}x{}x{} x {} channels {}, {:.1} MB, generated in {:.2} s",
        report.scene,
        report.output.display(),
        s.dims[0],
        s.dims[1],
        s.dims[2],
        s.dims[3],
        s.channels,
        util::name(&s.sample_type),
        s.bytes as f64 / 1e6,
        seconds
    )?;
    print_stats(s)
}

/// Prints per-channel min / mean / max.
pub fn print_stats(s: &metrics::Stats) -> Result<()> {
    for c in 0..s.channels {
        outln!(
            "  channel {c}: min {:.4}  mean {:.4}  max {:.4}",
            s.min[c],
            s.mean[c],
            s.max[c]
        )?;
    }
    Ok(())
}
