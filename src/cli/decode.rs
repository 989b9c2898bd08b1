//! `lfw decode`: a `.lfw` stream (or a prefix of it) back to a light field.
use super::progressive::{Input, PrefixArgs};
use super::util;
use super::util::outln;
use lfw::decode::{DecodeOptions, Decoder, Usage};
use lfw::{field, Result};
use std::path::PathBuf;
use std::time::Instant;

/// Decode a `.lfw` stream.
#[derive(clap::Args)]
#[command(after_help = "\
OUT ending in .npy is written as one NumPy array; anything else is a folder of
view_RR_CC.png (8-bit data only). --bytes N (or --fraction F of a file) decodes
only a prefix: any prefix that holds the header decodes to the coarser
approximation it contains. INPUT `-` reads the stream from standard input.

Examples:
  lfw decode paper.lfw -o paper.npy
  lfw decode antinous.lfw -o views/ --bytes 20000 --json
  lfw decode - -o scene.npy --bytes 200000 < scene.lfw")]
pub struct Args {
    /// The `.lfw` stream (`-`: standard input).
    input: PathBuf,
    /// Output `.npy` file or view folder.
    #[arg(short, long)]
    output: PathBuf,
    /// A prefix of the stream (`--bytes N` or `--fraction F`).
    #[command(flatten)]
    prefix: PrefixArgs,
    /// Decode around damaged chunks instead of failing (their nodes are lost).
    #[arg(long)]
    salvage: bool,
    /// Overwrite the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(serde::Serialize)]
struct Report<'a> {
    input: &'a std::path::Path,
    output: &'a std::path::Path,
    bytes_total: u64,
    bytes_used: u64,
    dims: [usize; 4],
    channels: usize,
    seconds: f64,
    #[serde(flatten)]
    usage: &'a Usage,
}

/// Runs `lfw decode`.
pub fn run(a: Args) -> Result<()> {
    let npy = a.output.extension().is_some_and(|e| e == "npy");
    if npy {
        util::check_output_of(&a.output, a.force, &[&a.input])?;
    }
    let input = Input::open(&a.input, &a.prefix, false)?;
    let bytes = input.bytes().unwrap_or_default();
    let t = Instant::now();
    let pb = util::spinner(format!("decoding {}", a.input.display()), a.json);
    let dec = Decoder::with_options(
        bytes,
        DecodeOptions {
            salvage: a.salvage,
            ..DecodeOptions::default()
        },
    )
    .and_then(|d| d.decode_field().map(|lf| (d, lf)));
    pb.finish_and_clear();
    let (dec, lf) = dec?;
    let seconds = t.elapsed().as_secs_f64();
    if npy {
        field::save_npy(&lf, &a.output, a.force)?;
    } else {
        field::export_views(&lf, &a.output, a.force)?;
    }
    let r = Report {
        input: &a.input,
        output: &a.output,
        bytes_total: input.total(),
        bytes_used: dec.usage().bytes,
        dims: lf.dims(),
        channels: lf.channels(),
        seconds,
        usage: dec.usage(),
    };
    if a.json {
        return util::print_json(&r);
    }
    let u = dec.usage();
    outln!("{} -> {}", r.input.display(), r.output.display())?;
    outln!("bytes used     {} of {}", u.bytes, r.bytes_total)?;
    outln!("chunks, nodes  {}, {}", u.chunks, u.nodes)?;
    outln!(
        "levels         {} of {} complete{}",
        u.levels_complete,
        dec.header().levels,
        if u.complete { " (whole stream)" } else { "" }
    )?;
    if dec.header().layers > 1 {
        outln!(
            "layers         {} of {} complete",
            u.layers_complete,
            dec.header().layers
        )?;
    }
    if !u.lost_chunks.is_empty() || u.lost_unlocated > 0 {
        let more = if u.lost_unlocated > 0 {
            format!("; {} more whose headers were destroyed", u.lost_unlocated)
        } else {
            String::new()
        };
        outln!(
            "lost chunks    {} (at byte offsets {}{more})",
            u.lost_chunks.len() as u64 + u.lost_unlocated,
            util::list(&u.lost_chunks)
        )?;
    }
    if u.trailing_bytes > 0 {
        outln!(
            "ignored        {} bytes after the end of the stream",
            u.trailing_bytes
        )?;
    }
    outln!("seconds        {seconds:.3}")?;
    Ok(())
}
