//! `lfw info`: header, levels, nodes and bytes per level of a `.lfw` stream.
use super::util;
use super::util::outln;
use lfw::stream::{reader, Header, Limits};
use lfw::{Error, Result};
use rayon::prelude::*;
use std::path::PathBuf;

/// Describe a `.lfw` stream.
#[derive(clap::Args)]
#[command(after_help = "\
Reads the header and every chunk (payloads are decoded to count the
coefficients kept). Works on truncated files: it describes the complete chunks.

Example:
  lfw info paper.lfw --json")]
pub struct Args {
    /// The `.lfw` stream.
    input: PathBuf,
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(serde::Serialize, Default, Clone)]
struct Level {
    level: usize,
    chunks: u64,
    nodes: u64,
    full_nodes: u64,
    bytes: u64,
    coefficients: u64,
}

#[derive(serde::Serialize)]
struct Report {
    bytes: u64,
    bytes_used: u64,
    complete: bool,
    bpp: f64,
    header: Header,
    levels: Vec<Level>,
}

/// Runs `lfw info`.
pub fn run(a: Args) -> Result<()> {
    let bytes = std::fs::read(&a.input).map_err(|e| Error::io(&a.input, e))?;
    let index = reader::scan(&bytes, &Limits::default(), false)?;
    let h = &index.header;
    let layout = h.layout();
    let counts: Vec<u64> = index
        .chunks
        .par_iter()
        .map(|c| reader::decode_chunk(&bytes, h, c).map(|n| n.vals.len() as u64))
        .collect::<Result<_>>()?;
    let mut levels: Vec<Level> = (0..=h.levels)
        .rev()
        .map(|l| Level {
            level: l,
            full_nodes: if h.levels == 0 || l > 0 {
                layout.grid_nodes(l)
            } else {
                0
            },
            ..Level::default()
        })
        .collect();
    for (c, n) in index.chunks.iter().zip(counts) {
        let lv = &mut levels[h.levels - c.header.level];
        lv.chunks += 1;
        lv.nodes += c.header.nodes;
        lv.bytes += c.end() - c.offset;
        lv.coefficients += n;
    }
    levels.retain(|l| l.full_nodes > 0);
    let rays: usize = h.dims.iter().product();
    let r = Report {
        bytes: bytes.len() as u64,
        bytes_used: index.bytes_used,
        complete: index.complete,
        bpp: 8.0 * bytes.len() as f64 / rays as f64,
        header: h.clone(),
        levels,
    };
    if a.json {
        return util::print_json(&r);
    }
    outln!(
        "{}: {} bytes, {:.5} bpp{}",
        a.input.display(),
        r.bytes,
        r.bpp,
        if r.complete { "" } else { " (incomplete)" }
    )?;
    outln!(
        "dims {:?} x {} channels, {:?}, {:?} mode, colour {:?}, wavelets {:?}",
        h.dims,
        h.channels,
        h.sample_type,
        h.mode,
        h.colour,
        h.wavelets
    )?;
    outln!(
        "levels {}, steps {:?}, offset {}",
        h.levels,
        &h.steps[..h.channels],
        h.offset
    )?;
    outln!("geometry lo {:?} hi {:?}", h.geometry.lo, h.geometry.hi)?;
    outln!("version 1.{}, header {} bytes", h.version_minor, h.len)?;
    if h.shear != [0, 0] {
        outln!("view shear {:?} px per view step (lfw §3.5)", h.shear)?;
    }
    if let Some(m) = h.disparity() {
        let order = if m.camera_first {
            "camera axes first"
        } else {
            "4D pyramid order"
        };
        let span = |v: &[f32]| {
            let lo = v.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            format!("{lo}..{hi}")
        };
        outln!(
            "disparity-compensated lifting (lfw §3.6), {order}: {}x{} blocks of {} px, x1 {} px, x2 {} px per view step",
            m.rows,
            m.cols,
            m.block,
            span(&m.px[0]),
            span(&m.px[1])
        )?;
    }
    if h.layers > 1 {
        outln!(
            "quality layers {} (lfw §4.4): steps / 1 .. / 2^{}; the rows below sum over the layers",
            h.layers,
            h.layers - 1
        )?;
    }
    outln!("\nlevel   chunks      nodes  of full       bytes   coefficients")?;
    for l in &r.levels {
        outln!(
            "{:5} {:8} {:10} {:10} {:11} {:14}",
            l.level,
            l.chunks,
            l.nodes,
            l.full_nodes,
            l.bytes,
            l.coefficients
        )?;
    }
    Ok(())
}
