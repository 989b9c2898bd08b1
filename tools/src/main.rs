//! lfw-bench: speed against error (issue 7).
//!
//! ```text
//! cargo run --release -p lfw-tools --bin lfw-bench -- [--quick] [--out DIR] [--force]
//! ```
//!
//! Measures, with warm-up and repetitions (median and min-max): Table 1 of
//! Ahrenberg & Magnor 2006 (512x512 frames of the 128,128,64,64 `paper`
//! scene through the perspective camera, direct and from the stream,
//! without and with bilinear AA) and other frame sizes; encode/decode
//! throughput per wavelet and step on one and all cores; point queries;
//! progressive prefixes; scaling with field size. Every speed carries the
//! error it was bought with, measured in the same run. Writes
//! `results.json`, `RESULTS.md` and SVG plots into `--out` (default `out/`),
//! and refuses, before measuring anything, when one of them is already there
//! unless `--force` is given: the committed report is regenerated only with
//! an explicit `--out docs --force`.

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
    /// Table 1 and other frame sizes (absent when not run).
    pub render: Option<sections::RenderSection>,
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
    /// CPU seconds of the whole run, over all threads.
    pub cpu_s: f64,
}

const USAGE: &str = "usage: lfw-bench [--quick] [--tiny] [--only S] [--out DIR] [--force]
  --quick   about a minute: fewer steps, sizes and repetitions
  --tiny    the smallest sizes (for the test; numbers are not meaningful)
  --only S  run one section: render, codec, queries, progressive or scaling
  --out DIR where results.json, RESULTS.md and the SVG plots go (default: out/;
            the committed report is regenerated with --out docs --force)
  --force   overwrite those files if they exist (otherwise lfw-bench refuses
            before measuring anything)";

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
    let mut out = PathBuf::from("out");
    let mut force = false;
    let mut only: Option<String> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--quick" => quick = true,
            "--tiny" => tiny = true,
            "--force" => force = true,
            "--out" => {
                out = args
                    .next()
                    .map(PathBuf::from)
                    .ok_or_else(|| lfw::Error::param("--out needs a folder"))?
            }
            "--only" => only = args.next(),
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
    if !force {
        // Refuse before spending minutes on the measurements.
        if let Some(p) = report::FILES
            .iter()
            .map(|f| out.join(f))
            .find(|p| p.exists())
        {
            return Err(lfw::Error::Exists(p));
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
    let cpu0 = measure::cpu_seconds();
    let log = |s: &str| eprintln!("[{:6.1} s] {s}", t0.elapsed().as_secs_f64());
    log(&format!(
        "lfw-bench {mode} on {} ({} cores), commit {}",
        machine.cpu, machine.cores, machine.commit
    ));
    std::fs::create_dir_all(&out).map_err(|e| lfw::Error::io(&out, e))?;
    let want = |name: &str| only.as_deref().is_none_or(|o| o == name);
    if let Some(o) = only.as_deref() {
        if !["render", "codec", "queries", "progressive", "scaling"].contains(&o) {
            return Err(lfw::Error::param(format!(
                "--only {o}: no such section\n{USAGE}"
            )));
        }
    }
    let render = if want("render") {
        Some(sections::render(&plan, &log)?)
    } else {
        None
    };
    let codec = if want("codec") {
        sections::codec(&plan, &log)?
    } else {
        vec![]
    };
    let queries = if want("queries") {
        sections::queries(&plan, &log)?
    } else {
        vec![]
    };
    let progressive = if want("progressive") {
        sections::progressive(&plan, &log)?
    } else {
        vec![]
    };
    let scaling = if want("scaling") {
        sections::scaling(&plan, &log)?
    } else {
        vec![]
    };
    let results = Results {
        machine,
        render,
        codec,
        queries,
        progressive,
        scaling,
        total_s: t0.elapsed().as_secs_f64(),
        cpu_s: measure::cpu_seconds() - cpu0,
    };
    let written = report::write(&results, &out)?;
    log(&format!("done in {:.1} s", results.total_s));
    for p in written {
        println!("{}", p.display());
    }
    Ok(())
}
