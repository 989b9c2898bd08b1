//! Command line: one file per command, dispatched from here.
mod compare;
mod demo;
mod progressive;
mod render;
mod synth;
mod util;
mod view;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// lfw: progressive 4D wavelet codec and matrix-optics renderer for light fields.
///
/// A light field is given as a .npy file, a folder of views (view_RR_CC.png,
/// Stanford out_RR_CC_*.png or HCI input_CamNNN.png), or synth:SCENE[@N1,N2,N3,N4].
#[derive(Parser)]
#[command(name = "lfw", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render an image through an optical bench (paper eqs. 17-19), e.g.
    /// `lfw render ../shared/data/hci-antinous --bench formats/benches/perspective.toml -o view.png --json`
    Render(render::Args),
    /// Render numbered frames while sweeping one bench parameter (an orbit,
    /// a focus sweep), e.g. `lfw sequence synth:planes --bench
    /// formats/benches/orbit.toml --sweep 2.degrees=-15:15 --frames 31 -o frames/`
    Sequence(render::SequenceArgs),
    /// Start here: encode a light field, render it from the stream and from a
    /// small prefix through the paper's perspective camera, print speed against error.
    ///
    /// Example: lfw demo            (synthetic planes; files in lfw-demo/)
    Demo(demo::Args),
    /// Make a synthetic light field by exact ray casting (or a numerics test case).
    ///
    /// Example: lfw synth planes --dims 9,9,256,256 -o planes.npy
    Synth(synth::Args),
    /// Compare two light fields: MSE, PSNR-RGB, PSNR-Y, PSNR-YUV, max error.
    ///
    /// Example: lfw compare original.npy decoded.npy --json
    Compare(compare::Args),
    /// Export views of a light field as PNG: the whole grid, or one view.
    ///
    /// Example: lfw view planes.npy --centre -o centre.png
    View(view::Args),
    /// Render one view from growing prefixes (1% .. 100%) of a stream, with PSNR and time per frame.
    ///
    /// Example: lfw progressive paper.lfw --bench cam.toml -o frames/ --original synth:paper
    Progressive(progressive::Args),
}

/// Runs the CLI; exit code 2 with a one-line message on bad input.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: lfw::Result<()> = match cli.command {
        Command::Render(a) => render::run(a),
        Command::Sequence(a) => render::run_sequence(a),
        Command::Demo(a) => demo::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Compare(a) => compare::run(a),
        Command::View(a) => view::run(a),
        Command::Progressive(a) => progressive::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lfw: {e}");
            ExitCode::from(2)
        }
    }
}
