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
    /// Version 2 (lfw §9): bytes of the block table and the layer headers
    /// and unit tables, outside the levels' rows.
    #[serde(skip_serializing_if = "Option::is_none")]
    table_bytes: Option<u64>,
    /// Version 2: quality layers whose packets are all present.
    #[serde(skip_serializing_if = "Option::is_none")]
    layers_complete: Option<usize>,
}

/// The levels of a version 2 stream (lfw §9): per block level, the units
/// (`chunks`), the blocks with usable passes (`nodes`), all blocks
/// (`full_nodes`) and their bytes.
fn embedded_report(bytes: &[u8], h: &Header) -> Result<Report> {
    let index = lfw::stream::embedded::scan(bytes, h, &Limits::default(), false)?;
    let mut levels: Vec<Level> = (1..=h.levels + 1)
        .rev()
        .map(|l| Level {
            level: l,
            ..Level::default()
        })
        .collect();
    let mut body = 0u64;
    for (d, r) in index.descs.iter().zip(&index.blocks) {
        let lv = &mut levels[h.levels + 1 - d.level as usize];
        lv.full_nodes += 1;
        lv.nodes += 1;
        lv.chunks += r.parts.len() as u64;
        let b: u64 = r.parts.iter().map(|p| p.1 as u64).sum();
        lv.bytes += b;
        body += b;
    }
    let rays: usize = h.dims.iter().product();
    Ok(Report {
        bytes: bytes.len() as u64,
        bytes_used: index.bytes_used,
        complete: index.complete,
        bpp: 8.0 * bytes.len() as f64 / rays as f64,
        header: h.clone(),
        levels,
        table_bytes: Some(index.bytes_used.saturating_sub(body + h.len as u64)),
        layers_complete: Some(index.layers_complete),
    })
}

/// Runs `lfw info`.
pub fn run(a: Args) -> Result<()> {
    let bytes = std::fs::read(&a.input).map_err(|e| Error::io(&a.input, e))?;
    let head = Header::parse(&bytes, &Limits::default())?;
    if head.embedded() {
        let r = embedded_report(&bytes, &head)?;
        return print(&a, &r);
    }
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
        table_bytes: None,
        layers_complete: None,
    };
    print(&a, &r)
}

/// Prints a report as text or JSON.
fn print(a: &Args, r: &Report) -> Result<()> {
    let h = &r.header;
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
    outln!(
        "version {}.{}, header {} bytes",
        h.version_major(),
        h.version_minor,
        h.len
    )?;
    if let (Some(t), Some(lc)) = (r.table_bytes, r.layers_complete) {
        outln!(
            "code-blocks {}, quality layers {} ({lc} complete), tables {t} bytes (lfw §9)",
            h.total_nodes,
            h.total_chunks
        )?;
        outln!("\nlevel    units     blocks       bytes")?;
        for l in &r.levels {
            outln!(
                "{:5} {:8} {:10} {:11}",
                l.level,
                l.chunks,
                l.full_nodes,
                l.bytes
            )?;
        }
        return Ok(());
    }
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
