//! lfw-bench: speed against error (issue 7).
//!
//! ```text
//! cargo run --release -p lfw-tools --bin lfw-bench -- [--quick] [--out docs/]
//! ```
//!
//! Measures, with warm-up and repetitions (median and min-max): Table 1 of
//! Ahrenberg & Magnor 2006 (512x512 frames of the 128,128,64,64 `paper`
//! scene through the perspective camera, direct and from the stream,
//! without and with bilinear AA) and other frame sizes; encode/decode
//! throughput per wavelet and step on one and all cores; point queries;
//! progressive prefixes; scaling with field size. Every speed carries the
//! error it was bought with, measured in the same run. Writes
//! `results.json`, `RESULTS.md` and SVG plots into `--out`.

mod cache;
mod measure;
mod report;
mod sections;
mod svg;

use serde::Serialize;
use std::path::PathBuf;

/// Everything one run measured.
#[derive(Serialize)]
pub struct Results {
    /// Machine, commit, command.
    pub machine: measure::Machine,
    /// Table 1 and other frame sizes.
    pub render: sections::RenderSection,
    /// Codec throughput.
    pub codec: Vec<sections::CodecRow>,
    /// Point queries.
    pub queries: Vec<sections::QueryRow>,
    /// Progressive prefixes.
    pub progressive: Vec<sections::ProgressiveRow>,
    /// Scaling with field size.
    pub scaling: Vec<sections::ScalingRow>,
    /// Seconds the whole run took.
    pub total_s: f64,
}

const USAGE: &str = "usage: lfw-bench [--quick] [--tiny] [--out DIR]
  --quick   about a minute: fewer steps, sizes and repetitions
  --tiny    the smallest sizes (for the test; numbers are not meaningful)
  --out DIR where results.json, RESULTS.md and the SVG plots go (default: docs/)";

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lfw-bench: {e}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run() -> lfw::Result<()> {
    let mut quick = false;
    let mut tiny = false;
    let mut out = PathBuf::from("docs");
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--quick" => quick = true,
            "--tiny" => tiny = true,
            "--out" => {
                out = args
                    .next()
                    .map(PathBuf::from)
                    .ok_or_else(|| lfw::Error::param("--out needs a folder"))?
            }
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(());
            }
            _ => {
                return Err(lfw::Error::param(format!(
                    "unknown argument '{a}'\n{USAGE}"
                )))
            }
        }
    }
    let mode = if tiny {
        "tiny"
    } else if quick {
        "quick"
    } else {
        "full"
    };
    let plan = sections::Plan::new(quick, tiny);
    let machine = measure::Machine::detect(mode);
    let t0 = std::time::Instant::now();
    let log = |s: &str| eprintln!("[{:6.1} s] {s}", t0.elapsed().as_secs_f64());
    log(&format!(
        "lfw-bench {mode} on {} ({} cores), commit {}",
        machine.cpu, machine.cores, machine.commit
    ));
    std::fs::create_dir_all(&out).map_err(|e| lfw::Error::io(&out, e))?;
    let render = sections::render(&plan, &log)?;
    let codec = sections::codec(&plan, &log)?;
    let queries = sections::queries(&plan, &log)?;
    let progressive = sections::progressive(&plan, &log)?;
    let scaling = sections::scaling(&plan, &log)?;
    let results = Results {
        machine,
        render,
        codec,
        queries,
        progressive,
        scaling,
        total_s: t0.elapsed().as_secs_f64(),
    };
    let written = report::write(&results, &out)?;
    log(&format!("done in {:.1} s", results.total_s));
    for p in written {
        println!("{}", p.display());
    }
    Ok(())
}
