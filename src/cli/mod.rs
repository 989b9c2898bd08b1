//! Command line: one file per command, dispatched from here.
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
enum Command {}

/// Runs the CLI; exit code 2 with a one-line message on bad input.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: lfw::Result<()> = match cli.command {};
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lfw: {e}");
            ExitCode::from(2)
        }
    }
}
