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
    /// Bytes after the end of the stream (another stream appended, garbage).
    trailing_bytes: u64,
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
        trailing_bytes: index.trailing,
    })
}

/// Runs `lfw info`.
pub fn run(a: Args) -> Result<()> {
    // A regular file is read whole; anything else (a device, a pipe) is
    // read through the header check, so that garbage stops after 8 bytes.
    let file = std::fs::File::open(&a.input).map_err(|e| Error::io(&a.input, e))?;
    let regular = file
        .metadata()
        .map_err(|e| Error::io(&a.input, e))?
        .is_file();
    let bytes = if regular {
        std::fs::read(&a.input).map_err(|e| Error::io(&a.input, e))?
    } else {
        super::progressive::read_stream(file, None).map_err(|e| match e {
            Error::Io { source, .. } => Error::io(&a.input, source),
            e => e,
        })?
    };
    let head = Header::parse(&bytes, &Limits::default())?;
    if head.embedded() {
        lfw::decode::check_block_tables(&head)?;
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
        trailing_bytes: index.trailing,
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
    print_header(h)?;
    if r.trailing_bytes > 0 {
        outln!(
            "trailing  {} bytes after the end of the stream, at byte {} (not part of it; decode refuses them without --salvage)",
            r.trailing_bytes,
            r.bytes - r.trailing_bytes
        )?;
    }
    if let (Some(t), Some(lc)) = (r.table_bytes, r.layers_complete) {
        outln!(
            "blocks    {} code-blocks, {} quality layers by rate-distortion slope ({lc} complete), tables {t} bytes (lfw §9)",
            h.total_nodes,
            h.total_chunks
        )?;
        outln!("\nlevel    units     blocks       bytes")?;
        for l in &r.levels {
            // Level `levels + 1` is the DC block (lfw §9.2).
            let level = if l.level == h.levels + 1 {
                "DC".to_string()
            } else {
                l.level.to_string()
            };
            outln!(
                "{:>5} {:8} {:10} {:11}",
                level,
                l.chunks,
                l.full_nodes,
                l.bytes
            )?;
        }
        return Ok(());
    }
    if h.layers > 1 {
        outln!(
            "layers    {} (lfw §4.4): steps / 1 .. / 2^{}; each layer is a tree, the rows below sum over them",
            h.layers,
            h.layers - 1
        )?;
    }
    let of_full = if h.layers > 1 {
        format!("of {} x full", h.layers)
    } else {
        "of full".to_string()
    };
    outln!("\nlevel   chunks      nodes {of_full:>10}       bytes   coefficients")?;
    for l in &r.levels {
        outln!(
            "{:5} {:8} {:10} {:10} {:11} {:14}",
            l.level,
            l.chunks,
            l.nodes,
            l.full_nodes * h.layers as u64,
            l.bytes,
            l.coefficients
        )?;
    }
    Ok(())
}

/// The header lines of the text output, shared by both versions.
fn print_header(h: &Header) -> Result<()> {
    let mode = match util::name(&h.mode).as_str() {
        "lossy" => "lossy, one step per channel".to_string(),
        "lossyweighted" => "lossy, steps weighted per subband (lfw §3.3)".to_string(),
        "lossless" => "lossless (integer transform)".to_string(),
        o => o.to_string(),
    };
    let colour = match util::name(&h.colour).as_str() {
        "none" => "none".to_string(),
        "ycocg-r" => "reversible YCoCg-R".to_string(),
        "orthonormal" => "orthonormal luma/chroma".to_string(),
        "ycbcr601" => "BT.601 YCbCr".to_string(),
        o => o.to_string(),
    };
    outln!(
        "field     {} x {} views of {} x {} pixels, {} channel{}, {}",
        h.dims[0],
        h.dims[1],
        h.dims[2],
        h.dims[3],
        h.channels,
        if h.channels == 1 { "" } else { "s" },
        util::sample_type(h.sample_type)
    )?;
    outln!("mode      {mode}, colour transform {colour}")?;
    outln!(
        "wavelets  {}, {} coder (lfw §{})",
        util::wavelets(h.wavelets),
        util::name(&h.coder),
        if h.version_major() == 2 { "9" } else { "4.2" }
    )?;
    outln!(
        "levels    {}, quantiser step{} {}{}, reconstruction offset {}",
        h.levels,
        if h.channels == 1 { "" } else { "s per channel" },
        util::list(&h.steps[..h.channels]),
        if h.layers > 1 { " (of layer 0)" } else { "" },
        h.offset
    )?;
    let g = &h.geometry;
    outln!(
        "geometry  x1 {}..{}, x2 {}..{}, d1 {}..{}, d2 {}..{} (first and last sample centres)",
        g.lo[0],
        g.hi[0],
        g.lo[1],
        g.hi[1],
        g.lo[2],
        g.hi[2],
        g.lo[3],
        g.hi[3]
    )?;
    outln!(
        "version   {}.{} (formats/lfw.md), header {} bytes",
        h.version_major(),
        h.version_minor,
        h.len
    )?;
    if h.shear != [0, 0] {
        outln!(
            "shear     x1 {}, x2 {} px per view step (lfw §3.5)",
            h.shear[0],
            h.shear[1]
        )?;
    }
    if let Some(m) = h.disparity() {
        let lc = lfw::transform::levels([h.dims[0], h.dims[1], 1, 1]);
        let order = match (m.camera_levels, h.separable_weights) {
            (0, _) => "4D pyramid order".to_string(),
            (l, true) if l >= lc => "camera axes first, separable weights".to_string(),
            (l, false) if l >= lc => "camera axes first".to_string(),
            (l, _) => format!(
                "hybrid order: {l} of {lc} camera levels on whole views, then the 4D pyramid"
            ),
        };
        let blocks = if m.rows * m.cols == 1 {
            "one for the whole view".to_string()
        } else {
            format!("{}x{} blocks of {} px", m.rows, m.cols, m.block)
        };
        outln!(
            "disparity x1 {}, x2 {} px per view step, {blocks}; compensated lifting (lfw §3.6), {order}",
            util::span(&m.px[0]),
            util::span(&m.px[1])
        )?;
        let one_sided = |v: &[lfw::transform::Side]| {
            v.iter()
                .filter(|&&s| s != lfw::transform::Side::Both)
                .count()
        };
        if m.sides.iter().any(|v| !v.is_empty()) {
            outln!(
                "sides     one-sided blocks x1 {}, x2 {} of {} (occlusions, lfw §3.6)",
                one_sided(&m.sides[0]),
                one_sided(&m.sides[1]),
                m.rows * m.cols
            )?;
        }
    }
    if !h.view_gains.is_empty() {
        outln!(
            "gains     per view {} (vignetting divided out, lfw §3.7)",
            util::span(&h.gains())
        )?;
    }
    Ok(())
}
