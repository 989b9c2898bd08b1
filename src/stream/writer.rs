//! The encoder: colour transform, 4D wavelet, quantiser, tree, chunks.

use crate::error::{Error, Result};
use crate::field::{LightField, SampleType, Samples};
use crate::quant::{self, Quantiser};
use crate::stream::chunk::{self, ChunkHeader, ChunkNodes, CHUNK_HEADER_LEN};
use crate::stream::colour;
use crate::stream::header::{Colour, Header, Mode};
use crate::transform::{self, Wavelet};
use crate::tree::{self, Layout};
use rayon::prelude::*;

/// How the quantiser step is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rate {
    /// A fixed step (in sample units of the luma channel).
    Step(f32),
    /// Quality 1..=100, mapped by [`quant::quality_to_step`].
    Quality(u8),
    /// The finest step whose stream is at most this many bits per 4D sample.
    Bpp(f64),
    /// The coarsest step whose PSNR over all channels (estimated in the
    /// transform domain) is at least this many dB.
    Psnr(f64),
    /// Integer transform, no quantisation: exact.
    Lossless,
}

/// Encoder settings (plain data; [`Default`] is Haar at quality 75).
#[derive(Clone, Debug, PartialEq)]
pub struct EncodeOptions {
    /// Wavelet on the axis pairs `[x1x2, d1d2]`.
    pub wavelets: [Wavelet; 2],
    /// How the step is chosen.
    pub rate: Rate,
    /// Chroma step = luma step times this (lossy colour mode only).
    pub chroma: f32,
    /// Reconstruction offset of the quantiser.
    pub offset: f32,
    /// Most nodes per chunk.
    pub chunk_nodes: usize,
    /// A chunk is closed once its raw records reach this many bytes.
    pub chunk_bytes: usize,
    /// zstd level of the chunk payloads.
    pub zstd_level: i32,
}

impl Default for EncodeOptions {
    fn default() -> Self {
        EncodeOptions {
            wavelets: [Wavelet::Haar; 2],
            rate: Rate::Quality(75),
            chroma: 1.0,
            offset: quant::DEFAULT_OFFSET,
            chunk_nodes: 4096,
            chunk_bytes: 64 << 10,
            zstd_level: 3,
        }
    }
}

/// What the encoder did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EncodeStats {
    /// Stream bytes.
    pub bytes: u64,
    /// Bits per 4D sample (crate docs).
    pub bpp: f64,
    /// Luma (channel 0) step; 1 in lossless mode.
    pub step: f32,
    /// Step per channel.
    pub steps: Vec<f32>,
    /// PSNR over all channels estimated from the coefficient errors
    /// (orthonormal transforms: Parseval), before clamping and rounding;
    /// `None` in lossless mode.
    pub psnr_estimate: Option<f64>,
    /// Levels of the pyramid.
    pub levels: usize,
    /// Nodes of the full tree.
    pub nodes_full: u64,
    /// Nodes kept after pruning.
    pub nodes_kept: u64,
    /// Nonzero coefficients stored.
    pub coefficients: u64,
    /// Chunks written.
    pub chunks: u64,
    /// Streams built while searching for the step (1 without a search).
    pub trials: usize,
}

/// An encoded stream.
#[derive(Clone, Debug)]
pub struct Encoded {
    /// The `.lfw` bytes.
    pub bytes: Vec<u8>,
    /// What the encoder did.
    pub stats: EncodeStats,
}

/// Encodes a light field into a `.lfw` stream (formats/lfw.md).
pub fn encode(field: &LightField, opts: &EncodeOptions) -> Result<Encoded> {
    let dims = field.dims();
    let c = field.channels();
    let n = field.num_rays();
    let layout = Layout::new(dims);
    let ty = field.sample_type();
    let w = opts.wavelets;
    let axis_w = [w[0], w[0], w[1], w[1]];
    if opts.chunk_nodes == 0 || opts.chunk_nodes > u32::MAX as usize {
        return Err(Error::param("chunk_nodes must be in 1..2^32"));
    }
    if !(0.0..1.0).contains(&opts.offset) || !(opts.chroma.is_finite() && opts.chroma > 0.0) {
        return Err(Error::param("offset must be in [0, 1) and chroma > 0"));
    }
    let lossless = opts.rate == Rate::Lossless;
    let colour = match (c >= 3, lossless) {
        (false, _) => Colour::None,
        (true, true) => Colour::YcocgR,
        (true, false) => Colour::Orthonormal,
    };
    let mut header = Header {
        version_minor: crate::stream::header::VERSION_MINOR,
        dims,
        channels: c,
        sample_type: ty,
        colour,
        mode: if lossless {
            Mode::Lossless
        } else {
            Mode::Lossy
        },
        wavelets: w,
        coder: 0,
        levels: layout.levels(),
        offset: opts.offset,
        steps: [0.0; 4],
        geometry: field.geometry,
        total_nodes: 0,
        total_chunks: 0,
        len: crate::stream::header::HEADER_LEN,
    };
    let centre = header.centre();
    if lossless {
        if ty == SampleType::F32 {
            return Err(Error::param("--lossless needs integer samples (u8 or u16)"));
        }
        if w.contains(&Wavelet::Cdf97) {
            return Err(Error::param(
                "--lossless needs a reversible wavelet (haar or cdf53)",
            ));
        }
        let mut planes = vec![0i32; n * c];
        fill_planes_i32(field, colour, centre as i32, &mut planes);
        planes
            .par_chunks_mut(n)
            .try_for_each(|p| transform::forward_i32(p, dims, axis_w))?;
        header.steps = [1.0; 4];
        let (bytes, mut stats) = serialise(&layout, &planes, &mut header, opts)?;
        stats.step = 1.0;
        stats.steps = vec![1.0; c];
        return Ok(Encoded { bytes, stats });
    }
    let mut planes = vec![0f32; n * c];
    fill_planes_f32(field, colour, centre, &mut planes);
    planes
        .par_chunks_mut(n)
        .try_for_each(|p| transform::forward_f32(p, dims, axis_w))?;
    let peak = ty.peak();
    let unit = (peak / 255.0) as f32;
    let steps_for = |step: f32| -> [f32; 4] {
        let mut s = [step; 4];
        if colour != Colour::None {
            s[1] = step * opts.chroma;
            s[2] = step * opts.chroma;
        }
        s
    };
    let psnr_of = |steps: &[f32; 4]| -> f64 {
        let se: f64 = planes
            .par_chunks(n)
            .enumerate()
            .map(|(ch, p)| {
                let q = Quantiser {
                    step: steps[ch],
                    offset: opts.offset,
                };
                p.par_chunks(1 << 16)
                    .map(|b| b.iter().map(|&x| q.sq_error(x)).sum::<f64>())
                    .sum::<f64>()
            })
            .sum();
        let mse = se / (n * c) as f64;
        if mse <= 0.0 {
            f64::INFINITY
        } else {
            10.0 * (peak * peak / mse).log10()
        }
    };
    let mut q = vec![0i32; n * c];
    let mut trials = 1;
    let step = match opts.rate {
        Rate::Step(s) if s.is_finite() && s > 0.0 => s,
        Rate::Step(s) => return Err(Error::param(format!("step must be > 0, got {s}"))),
        Rate::Quality(qv) if (1..=100).contains(&qv) => quant::quality_to_step(qv, peak),
        Rate::Quality(qv) => {
            return Err(Error::param(format!("quality must be 1..=100, got {qv}")))
        }
        Rate::Psnr(p) if p.is_finite() && p > 0.0 => {
            quant::search_step(unit / 16.0, unit * 4096.0, 24, p, true, |s| {
                Ok(psnr_of(&steps_for(s)))
            })?
            .0
        }
        Rate::Psnr(p) => return Err(Error::param(format!("psnr target must be > 0, got {p}"))),
        Rate::Bpp(b) if b.is_finite() && b > 0.0 => {
            let mut tries = 0;
            let (s, _) = quant::search_step(unit / 16.0, unit * 4096.0, 12, b, false, |s| {
                tries += 1;
                quantise_into(&planes, n, &steps_for(s), opts.offset, &mut q);
                header.steps = steps_for(s);
                let (bytes, _) = serialise(&layout, &q, &mut header, opts)?;
                Ok(8.0 * bytes.len() as f64 / n as f64)
            })?;
            trials = tries + 1;
            s
        }
        Rate::Bpp(b) => return Err(Error::param(format!("bpp target must be > 0, got {b}"))),
        Rate::Lossless => unreachable!("handled above"),
    };
    let steps = steps_for(step);
    quantise_into(&planes, n, &steps, opts.offset, &mut q);
    header.steps = steps;
    let (bytes, mut stats) = serialise(&layout, &q, &mut header, opts)?;
    stats.step = step;
    stats.steps = steps[..c].to_vec();
    stats.psnr_estimate = Some(psnr_of(&steps));
    stats.trials = trials;
    Ok(Encoded { bytes, stats })
}

fn quantise_into(planes: &[f32], n: usize, steps: &[f32; 4], offset: f32, q: &mut [i32]) {
    q.par_chunks_mut(n)
        .zip(planes.par_chunks(n))
        .enumerate()
        .for_each(|(ch, (qo, p))| {
            let qz = Quantiser {
                step: steps[ch],
                offset,
            };
            qo.par_chunks_mut(1 << 16)
                .zip(p.par_chunks(1 << 16))
                .for_each(|(a, b)| {
                    for (x, &y) in a.iter_mut().zip(b) {
                        *x = qz.quantise(y);
                    }
                });
        });
}

/// The sample values of a field as f32, channel by channel through `f`.
trait Sample: Copy + Send + Sync {
    fn f(self) -> f32;
}
impl Sample for u8 {
    fn f(self) -> f32 {
        self as f32
    }
}
impl Sample for u16 {
    fn f(self) -> f32 {
        self as f32
    }
}
impl Sample for f32 {
    fn f(self) -> f32 {
        self
    }
}

/// Centred, colour-transformed, planar f32 samples (lfw §3.2).
fn fill_planes_f32(field: &LightField, colour: Colour, centre: f32, planes: &mut [f32]) {
    fn go<T: Sample>(src: &[T], c: usize, colour: Colour, centre: f32, planes: &mut [f32]) {
        let n = src.len() / c;
        planes
            .par_chunks_mut(n)
            .enumerate()
            .for_each(|(ch, plane)| {
                plane
                    .par_chunks_mut(1 << 14)
                    .enumerate()
                    .for_each(|(bi, blk)| {
                        let base = bi << 14;
                        for (j, out) in blk.iter_mut().enumerate() {
                            let s = &src[(base + j) * c..(base + j + 1) * c];
                            *out = if colour == Colour::Orthonormal && ch < 3 {
                                let rgb = [s[0].f() - centre, s[1].f() - centre, s[2].f() - centre];
                                let m = &colour::ORTHO[ch];
                                m[0] * rgb[0] + m[1] * rgb[1] + m[2] * rgb[2]
                            } else {
                                s[ch].f() - centre
                            };
                        }
                    });
            });
    }
    let c = field.channels();
    match field.samples() {
        Samples::U8(v) => go(v, c, colour, centre, planes),
        Samples::U16(v) => go(v, c, colour, centre, planes),
        Samples::F32(v) => go(v, c, colour, centre, planes),
    }
}

/// Centred, colour-transformed, planar integer samples (lfw §3.2).
fn fill_planes_i32(field: &LightField, colour: Colour, centre: i32, planes: &mut [i32]) {
    fn go<T: Sample>(src: &[T], c: usize, colour: Colour, centre: i32, planes: &mut [i32]) {
        let n = src.len() / c;
        planes
            .par_chunks_mut(n)
            .enumerate()
            .for_each(|(ch, plane)| {
                plane
                    .par_chunks_mut(1 << 14)
                    .enumerate()
                    .for_each(|(bi, blk)| {
                        let base = bi << 14;
                        for (j, out) in blk.iter_mut().enumerate() {
                            let s = &src[(base + j) * c..(base + j + 1) * c];
                            let v = |k: usize| s[k].f() as i32 - centre;
                            *out = if colour == Colour::YcocgR && ch < 3 {
                                colour::ycocg_forward([v(0), v(1), v(2)])[ch]
                            } else {
                                v(ch)
                            };
                        }
                    });
            });
    }
    let c = field.channels();
    match field.samples() {
        Samples::U8(v) => go(v, c, colour, centre, planes),
        Samples::U16(v) => go(v, c, colour, centre, planes),
        Samples::F32(v) => go(v, c, colour, centre, planes),
    }
}

/// Builds the pruned tree of the quantised planes and writes header and
/// chunks (lfw §4, §5). Sets `header.total_nodes` and `total_chunks`.
fn serialise(
    layout: &Layout,
    q: &[i32],
    header: &mut Header,
    opts: &EncodeOptions,
) -> Result<(Vec<u8>, EncodeStats)> {
    let c = header.channels;
    let n: usize = layout.dims().iter().product();
    let planes: Vec<&[i32]> = q.chunks(n).collect();
    let pruned = tree::build(layout, &planes);
    // Stream index of each level's first node.
    let mut level_start = Vec::with_capacity(pruned.levels.len());
    let mut s = 0u64;
    for lv in &pruned.levels {
        level_start.push(s);
        s += lv.nodes.len() as u64;
    }
    // Pieces of <= chunk_nodes nodes, encoded in parallel.
    struct Piece<'a> {
        level: usize,
        first: u64,
        children_before: u64,
        nodes: &'a [u64],
        masks: &'a [u16],
    }
    let mut pieces = Vec::new();
    for (li, lv) in pruned.levels.iter().enumerate() {
        let next_start = level_start.get(li + 1).copied().unwrap_or(s);
        let mut cb = next_start.max(1) - 1;
        for (pi, (nodes, masks)) in lv
            .nodes
            .chunks(opts.chunk_nodes)
            .zip(lv.masks.chunks(opts.chunk_nodes))
            .enumerate()
        {
            pieces.push(Piece {
                level: lv.level,
                first: level_start[li] + (pi * opts.chunk_nodes) as u64,
                children_before: cb,
                nodes,
                masks,
            });
            cb += masks.iter().map(|m| m.count_ones() as u64).sum::<u64>();
        }
    }
    let encoded: Vec<(Vec<u8>, u64, u64)> = pieces
        .par_iter()
        .map(|p| {
            encode_piece(
                layout,
                &planes,
                c,
                p.level,
                p.first,
                p.children_before,
                p.nodes,
                p.masks,
                opts,
            )
        })
        .collect::<Result<_>>()?;
    let chunks: u64 = encoded.iter().map(|e| e.1).sum();
    let coefficients: u64 = encoded.iter().map(|e| e.2).sum();
    header.total_nodes = pruned.kept_nodes;
    header.total_chunks = chunks;
    let mut out = header.to_bytes();
    out.reserve(encoded.iter().map(|e| e.0.len()).sum());
    for e in &encoded {
        out.extend_from_slice(&e.0);
    }
    let stats = EncodeStats {
        bytes: out.len() as u64,
        bpp: 8.0 * out.len() as f64 / n as f64,
        step: 0.0,
        steps: Vec::new(),
        psnr_estimate: None,
        levels: layout.levels(),
        nodes_full: pruned.full_nodes,
        nodes_kept: pruned.kept_nodes,
        coefficients,
        chunks,
        trials: 1,
    };
    Ok((out, stats))
}

/// Encodes a run of nodes of one level into one or more chunks (closing a
/// chunk when its raw records reach `opts.chunk_bytes`). Returns the bytes,
/// the number of chunks and of nonzero coefficients.
#[allow(clippy::too_many_arguments)]
fn encode_piece(
    layout: &Layout,
    planes: &[&[i32]],
    c: usize,
    level: usize,
    first: u64,
    children_before: u64,
    nodes: &[u64],
    masks: &[u16],
    opts: &EncodeOptions,
) -> Result<(Vec<u8>, u64, u64)> {
    let g = layout.grid(level);
    let root = level == layout.levels();
    let mut out = Vec::new();
    let mut count = 0u64;
    let mut coefs = 0u64;
    let mut cur = ChunkNodes::default();
    let mut cur_first = first;
    let mut cur_cb = children_before;
    let mut raw_bytes = 0usize;
    let mut run_children = 0u64;
    let mut raw = Vec::new();
    let mut flush = |cur: &mut ChunkNodes, cur_first: u64, cur_cb: u64| -> Result<()> {
        raw.clear();
        chunk::encode_raw(level, cur, &mut raw);
        let payload = zstd::bulk::compress(&raw, opts.zstd_level)
            .map_err(|e| Error::param(format!("zstd: {e}")))?;
        let h = ChunkHeader {
            level,
            first_node: cur_first,
            nodes: cur.sig.len() as u64 / c as u64,
            children_before: cur_cb,
            payload_len: payload.len() as u64,
            raw_len: raw.len() as u64,
            payload_crc: crc32fast::hash(&payload),
        };
        out.reserve(CHUNK_HEADER_LEN + payload.len());
        out.extend_from_slice(&h.to_bytes());
        out.extend_from_slice(&payload);
        count += 1;
        cur.masks.clear();
        cur.sig.clear();
        cur.vals.clear();
        Ok(())
    };
    for (j, (&node, &mask)) in nodes.iter().zip(masks).enumerate() {
        let t = tree::unravel(node, g);
        let hx = layout.high_mask(level, t);
        cur.masks.push(mask);
        run_children += mask.count_ones() as u64;
        raw_bytes += if level >= 2 { 2 } else { 0 } + 2 * c;
        for plane in planes {
            let mut sig = 0u16;
            let lo = if root { 0 } else { 1 };
            for s in lo..16u8 {
                if s & !hx != 0 {
                    continue;
                }
                let v = plane[layout.coef_index(level, t, s)];
                if v != 0 {
                    sig |= 1 << s;
                    cur.vals.push(v);
                    let z = ((v << 1) ^ (v >> 31)) as u32;
                    raw_bytes += (32 - z.leading_zeros() as usize).div_ceil(7).max(1);
                    coefs += 1;
                }
            }
            cur.sig.push(sig);
        }
        let last = j + 1 == nodes.len();
        if raw_bytes >= opts.chunk_bytes || last {
            flush(&mut cur, cur_first, cur_cb)?;
            cur_first = first + j as u64 + 1;
            cur_cb = children_before + run_children;
            raw_bytes = 0;
        }
    }
    Ok((out, count, coefs))
}
