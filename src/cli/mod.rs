//! Command line: one file per command, dispatched from here.
mod render;
mod util;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// lfw: progressive 4D wavelet codec and matrix-optics renderer for light fields.
#[derive(Parser)]
#[command(name = "lfw", version, about, long_about = None)]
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
}

/// Runs the CLI; exit code 2 with a one-line message on bad input.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: lfw::Result<()> = match cli.command {
        Command::Render(a) => render::run(a),
        Command::Sequence(a) => render::run_sequence(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lfw: {e}");
            ExitCode::from(2)
        }
    }
}
