//! Command line: one file per command, dispatched from here.
mod compare;
mod completions;
mod decode;
mod demo;
mod encode;
mod info;
mod man;
mod progressive;
mod render;
mod synth;
mod util;
mod view;

use clap::{CommandFactory, Parser, Subcommand};
use std::io::Write;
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
    /// Memory budget for what the input's sizes ask for (decoded fields,
    /// imports, synthetic scenes), e.g. 512M or 4G; default: half of the
    /// machine's memory. A request above it is an error, not an abort.
    #[arg(long, global = true, value_name = "BYTES")]
    memory: Option<String>,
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
    /// Encode a light field into a progressive .lfw stream (formats/lfw.md).
    ///
    /// Example: lfw encode synth:paper@128,128,64,64 -o paper.lfw --quality 60
    Encode(encode::Args),
    /// Decode a .lfw stream, or its first N bytes, to a .npy file or a view folder.
    ///
    /// Example: lfw decode paper.lfw -o paper.npy --bytes 100000
    Decode(decode::Args),
    /// Describe a .lfw stream: header, and nodes, bytes and coefficients per level.
    ///
    /// Example: lfw info paper.lfw
    Info(info::Args),
    /// Export views of a light field as PNG: the whole grid, or one view.
    ///
    /// Example: lfw view planes.npy --centre -o centre.png
    View(view::Args),
    /// Render one view from growing prefixes (1% .. 100%) of a stream, with PSNR and time per frame.
    ///
    /// Example: lfw progressive paper.lfw --bench cam.toml -o frames/ --original synth:paper
    Progressive(progressive::Args),
    /// Print a shell completion script on standard output (bash, zsh, fish, elvish, powershell).
    ///
    /// Example: lfw completions bash > ~/.local/share/bash-completion/completions/lfw
    Completions(completions::Args),
    /// Print the man page (roff) on standard output.
    ///
    /// Example: lfw man > ~/.local/share/man/man1/lfw.1
    Man(man::Args),
}

/// The whole command line, for `lfw completions` and `lfw man`.
fn command() -> clap::Command {
    Cli::command()
}

/// On SIGINT, SIGTERM or SIGHUP: removes this process's temporaries
/// ([`lfw::field::output::remove_live_temps`]: the `.NAME.PID.tmp` file or
/// folder an output is being written through), then ends the process as
/// the signal would have (exit status 128 + the signal where that fails).
/// A watcher thread, not a handler: the signal only wakes it. A signal
/// the process was started with ignored (`nohup`, a background job of a
/// script) stays ignored.
fn remove_temporaries_on_signals() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let ignored = ignored_signals();
    let wanted: Vec<i32> = [SIGINT, SIGTERM, SIGHUP]
        .into_iter()
        .filter(|&s| ignored >> (s - 1) & 1 == 0)
        .collect();
    if wanted.is_empty() {
        return;
    }
    let Ok(mut signals) = signal_hook::iterator::Signals::new(wanted) else {
        return;
    };
    std::thread::spawn(move || {
        if let Some(sig) = signals.forever().next() {
            lfw::field::output::remove_live_temps();
            let _ = signal_hook::low_level::emulate_default_handler(sig);
            std::process::exit(128 + sig);
        }
    });
}

/// The mask of signals this process ignores (bit `s - 1` for signal `s`),
/// from `SigIgn` in `/proc/self/status`; none where that cannot be read.
fn ignored_signals() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("SigIgn:"))
                .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        })
        .unwrap_or(0)
}

/// Runs the CLI; exit code 2 with a one-line message on bad input.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    remove_temporaries_on_signals();
    let budget = match cli.memory.as_deref().map(lfw::field::memory::parse_size) {
        Some(Ok(b)) => b,
        Some(Err(e)) => {
            let _ = writeln!(std::io::stderr(), "lfw: --memory: {e}");
            return ExitCode::from(2);
        }
        None => lfw::field::memory::machine_default(),
    };
    lfw::field::memory::set_budget(budget);
    let result: lfw::Result<()> = match cli.command {
        Command::Render(a) => render::run(a),
        Command::Sequence(a) => render::run_sequence(a),
        Command::Demo(a) => demo::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Compare(a) => compare::run(a),
        Command::View(a) => view::run(a),
        Command::Progressive(a) => progressive::run(a),
        Command::Encode(a) => encode::run(a),
        Command::Decode(a) => decode::run(a),
        Command::Info(a) => info::run(a),
        Command::Completions(a) => completions::run(a),
        Command::Man(a) => man::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of our stdout closed it (`| head`): not a failure.
        Err(e) if util::is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            // `let _`: stderr may be a closed pipe too (`2>&1 | head`).
            let _ = writeln!(std::io::stderr(), "lfw: {e}");
            ExitCode::from(2)
        }
    }
}
