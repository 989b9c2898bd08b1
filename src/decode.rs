//! Point queries (single-chain traversal, paper eqs. 21-22), region and whole-field decode.
//!
//! [`Decoder`] reads a `.lfw` stream, or any prefix of one, from a byte
//! slice: it parses the chunk index ([`crate::stream::reader::scan`]), decodes
//! every complete chunk on its own ([`crate::stream::reader::decode_chunk`]) and
//! links the nodes into arrays that a query walks by pointer chasing.
//! Missing nodes (pruned, beyond the prefix, or in a damaged chunk in
//! salvage mode) contribute zero (lfw §6).

use crate::error::{Error, Result};
use crate::field::{memory, Geometry, LightField, RaySource, SampleType, Samples};
use crate::quant::Quantiser;
use crate::stream::chunk::{ChunkHeader, ChunkNodes};
use crate::stream::colour;
use crate::stream::embedded::BlockReader;
use crate::stream::header::{Colour, Header, Mode};
use crate::stream::reader::{self, StreamIndex};
use crate::stream::Limits;
use crate::transform::shear::Shear;
use crate::transform::{self, Wavelet};
use crate::tree::{self, Layout};
use rayon::prelude::*;

/// Decoder settings.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecodeOptions {
    /// Bounds on sizes read from the stream.
    pub limits: Limits,
    /// Treat damaged chunks as missing instead of failing (lfw §6.3).
    pub salvage: bool,
}

/// How much of the stream a decoder used.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Usage {
    /// Bytes up to the end of the last complete chunk.
    pub bytes: u64,
    /// Chunks decoded.
    pub chunks: u64,
    /// Nodes available (decoded, not counting lost ones).
    pub nodes: u64,
    /// Levels (of the header's `levels`, counted from the root) whose nodes are all present.
    pub levels_complete: usize,
    /// True when the whole stream was present and intact.
    pub complete: bool,
    /// Quality layers (lfw §4.4) whose chunks all arrived; with several
    /// layers, `levels_complete` counts the levels of the next one.
    pub layers_complete: usize,
    /// Byte offsets of the chunks lost to damage (salvage mode).
    pub lost_chunks: Vec<u64>,
    /// Chunks lost besides those of `lost_chunks`: damage that destroyed
    /// several chunk headers in a row hides where the later ones were, but
    /// not how many there were (the header's chunk count, once the last
    /// chunk is present; single-layer streams).
    pub lost_unlocated: u64,
    /// Bytes after the end of the stream (another stream appended, or
    /// garbage), ignored in salvage mode; a strict decoder refuses them.
    pub trailing_bytes: u64,
}

// The chunk-lazy stores (`stream::lazy`) walk through these; the in-memory
// `Decoder` has its own arena walk over the same arithmetic.
#[cfg_attr(not(test), allow(dead_code))]
/// One node as the query walks it (lfw §5: links computed from the chunk headers).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Node {
    /// Index of the node's first value in the coefficient array of its store.
    pub(crate) coef: u64,
    /// Stream index of the first child (u32::MAX: none reachable).
    pub(crate) first_child: u32,
    /// Child mask.
    pub(crate) mask: u16,
    /// Significance mask per channel.
    pub(crate) sig: [u16; 4],
}

// The chunk-lazy stores (`stream::lazy`) walk through these; the in-memory
// `Decoder` has its own arena walk over the same arithmetic.
#[cfg_attr(not(test), allow(dead_code))]
/// Where a chain walk finds its nodes: the arrays of [`Decoder`], or chunks
/// decoded on demand (`stream::lazy`). One query engine, several stores.
pub(crate) trait NodeStore<T> {
    /// Calls `f` with node `i` (stream index, expected at level `level`)
    /// and the store's values from the node's first one on; `None` when the
    /// node is not available (pruned, beyond a prefix, lost, or at another level).
    fn with_node<R>(&self, i: usize, level: usize, f: impl FnOnce(&Node, &[T]) -> R) -> Option<R>;
    /// Starts loading node `i` (the next on the chain) into the cache while
    /// the current node's values are summed: random queries are bound by
    /// memory latency, one miss per level.
    #[inline]
    fn prefetch(&self, _i: usize, _level: usize) {}
}

// The chunk-lazy stores (`stream::lazy`) walk through these; the in-memory
// `Decoder` has its own arena walk over the same arithmetic.
#[cfg_attr(not(test), allow(dead_code))]
/// Links the records of one chunk (lfw §5): node `j` gets its first value at
/// `base + ` the values before it, and its first child from the chunk's
/// `children_before` plus the children of the nodes before it. Returns the
/// nodes and the children of all nodes up to the chunk's end.
pub(crate) fn link_chunk(
    cn: &ChunkNodes,
    h: &ChunkHeader,
    c: usize,
    base: u64,
) -> (Vec<Node>, u64) {
    let mut p = base;
    let mut child = 1 + h.children_before;
    let mut out = Vec::with_capacity(h.nodes as usize);
    for j in 0..h.nodes as usize {
        let mut sig = [0u16; 4];
        sig[..c].copy_from_slice(&cn.sig[j * c..(j + 1) * c]);
        let mask = cn.masks[j];
        out.push(Node {
            coef: p,
            first_child: u32::try_from(child).unwrap_or(u32::MAX),
            mask,
            sig,
        });
        p += sig.iter().map(|s| s.count_ones() as u64).sum::<u64>();
        child += mask.count_ones() as u64;
    }
    (out, child - 1)
}

/// The values of a decoded chunk in the form the chain walks: exact
/// integers (lossless, range-checked) or dequantised floats.
pub(crate) fn chunk_values(
    nodes: &ChunkNodes,
    header: &Header,
    level: usize,
    offset: u64,
) -> Result<Coefs> {
    if header.mode == Mode::Lossless {
        if let Some(v) = nodes.vals.iter().find(|v| v.unsigned_abs() > 1 << 26) {
            return Err(Error::format(
                offset,
                format!("lossless value {v} out of range"),
            ));
        }
        Ok(Coefs::I32(nodes.vals.clone()))
    } else {
        Ok(Coefs::F32(dequantise(nodes, header, level)?))
    }
}

/// Coefficient values of a store.
#[derive(Clone, Debug)]
pub(crate) enum Coefs {
    /// Dequantised values (lossy).
    F32(Vec<f32>),
    /// Exact integer values (lossless).
    I32(Vec<i32>),
}

/// What a chain walk needs besides the nodes: per-level constants and the
/// header fields of the final colour transform.
#[derive(Clone, Debug)]
pub(crate) struct Chain {
    header: Header,
    /// The view shear (lfw §3.5): original sample index to stored index.
    pub(crate) shear: Shear,
    /// `scale[l] = 2^(-a_l / 2)`, `a_l` = axes split at level `l` (Haar synthesis gain).
    scale: Vec<f32>,
    /// `cum[l] = scale[1] * ... * scale[l]`.
    cum: Vec<f32>,
    split: Vec<u8>,
    /// Per view the gain of lfw §3.7 (empty: none).
    gains: Vec<f32>,
}

/// Marks a missing record in the arena.
const NONE: u32 = u32::MAX;

/// A run of consecutive nodes whose records were decoded (one chunk).
#[derive(Clone, Copy, Debug)]
struct Span {
    level: usize,
    first: u64,
    count: u64,
    children_before: u64,
    /// Arena offset of the first record.
    off: usize,
}

/// A decoder over a `.lfw` stream (or a prefix of one) held in memory.
/// `Send + Sync`: share it between threads by reference.
///
/// The nodes live in one arena of 32-bit words, in stream order, one
/// record per node: `hw` header words (child mask in the low half of word
/// 0, then the significance masks of the channels, 16 bits each), then the
/// arena offset of every present child (in slot order, `NONE` (`u32::MAX`) when the
/// child is not available), then the values (f32 bits, or i32 in lossless
/// mode). A point query reads one record per level, so it touches about one
/// cache line per level.
#[derive(Clone, Debug)]
pub struct Decoder {
    header: Header,
    layout: Layout,
    arena: Vec<u32>,
    spans: Vec<Span>,
    /// Arena offset of the root record (NONE when the root chunk is missing).
    root: u32,
    lossless: bool,
    /// Header words per record.
    hw: usize,
    usage: Usage,
    chain: Chain,
    /// Placed (not inverted) coefficient planes of a biorthogonal stream,
    /// built on the first point query: CDF synthesis functions overlap, so
    /// a query reads the chain plus its neighbours (issue 4, eval_point).
    placed: std::sync::OnceLock<Placed>,
    /// The whole field (interleaved, clamped values) of a stream with
    /// disparity-compensated lifting, built on the first point query (of a
    /// version 2 stream: once its tiles hold a quarter of the field).
    decoded: std::sync::OnceLock<Vec<f32>>,
    /// The code-blocks of a version 2 stream, decoded on first use.
    blocks: Option<std::sync::Arc<crate::stream::embedded::BlockReader>>,
    /// Tiles of a version 2 stream decoded for point queries.
    tiles: std::sync::Arc<Tiles>,
    /// The whole field in its sample type, once a render needed it.
    field: std::sync::OnceLock<LightField>,
}

/// The coefficients of one channel of a version 2 stream, as a local
/// inverse reads them, counting the reads (the tile cache's ski rental).
struct ChannelCoefs<'a> {
    r: &'a BlockReader,
    ch: usize,
    reads: std::cell::Cell<usize>,
}

impl<T: crate::stream::embedded::BlockValue> transform::Coefs<T> for ChannelCoefs<'_> {
    fn at(&self, p: [usize; 4]) -> T {
        self.reads.set(self.reads.get() + 1);
        self.r.coef(self.ch, p)
    }
    fn run(&self, p: [usize; 4], out: &mut [T]) {
        self.reads.set(self.reads.get() + out.len());
        self.r.run(self.ch, p, out)
    }
}

/// Side of a query tile on the pixel axes (one view high and wide on the
/// camera axes): point queries on a version 2 stream decode the tile that
/// holds them ([`Decoder::decode_region`]'s local inverse) and keep it.
pub const TILE_SIDE: usize = 64;

/// The tile cache of a version 2 stream's point queries.
#[derive(Debug, Default)]
struct Tiles {
    map: std::sync::Mutex<std::collections::HashMap<[usize; 4], std::sync::Arc<Vec<f32>>>>,
    /// Coefficients the tiles decoded so far have read.
    reads: std::sync::atomic::AtomicUsize,
}

/// Coefficient planes in the Mallat layout of the transform, one per channel.
#[derive(Clone, Debug)]
enum Placed {
    F32(Vec<f32>),
    I32(Vec<i32>),
}

impl Decoder {
    /// Opens a stream or any prefix of one that holds the header.
    pub fn new(bytes: &[u8]) -> Result<Decoder> {
        Self::with_options(bytes, DecodeOptions::default())
    }

    /// Opens with explicit limits and salvage mode.
    pub fn with_options(bytes: &[u8], opts: DecodeOptions) -> Result<Decoder> {
        Self::open_inner(bytes, None, opts)
    }

    /// Opens bytes it may keep without copying: a version 2 stream (lfw
    /// §9) reads its code-blocks from `bytes` on first use, so a memory map
    /// ([`crate::stream::mmap::MappedFile`]) is paged in only where queries
    /// and regions go. Other versions decode into the decoder's own arena
    /// and let `bytes` go.
    pub fn from_shared(bytes: crate::stream::SharedBytes, opts: DecodeOptions) -> Result<Decoder> {
        Self::open_inner((*bytes).as_ref(), Some(&bytes), opts)
    }

    fn open_inner(
        bytes: &[u8],
        shared: Option<&crate::stream::SharedBytes>,
        opts: DecodeOptions,
    ) -> Result<Decoder> {
        let mut clock = std::time::Instant::now();
        let header = Header::parse(bytes, &opts.limits)?;
        if header.embedded() {
            return Self::from_embedded(bytes, shared, header, opts);
        }
        let index = reader::scan(bytes, &opts.limits, opts.salvage)?;
        crate::stream::writer::phase("scan", &mut clock);
        let d = Self::from_index(bytes, index, opts);
        crate::stream::writer::phase("chunks + link", &mut clock);
        d
    }

    /// Opens a version 2 stream (lfw §9): reads the tables; the blocks are
    /// decoded on first use, from `shared` or else from a copy of the bytes
    /// the tables use.
    fn from_embedded(
        bytes: &[u8],
        shared: Option<&crate::stream::SharedBytes>,
        header: Header,
        opts: DecodeOptions,
    ) -> Result<Decoder> {
        let mut clock = std::time::Instant::now();
        // The coefficient planes (4 bytes a value) and the block tables,
        // both sized by the header, before anything is allocated.
        let n: usize = header.dims.iter().product();
        memory::check(
            "bytes of the coefficient planes (memory budget)",
            ((n * header.channels) as u64).checked_mul(4),
        )?;
        check_block_tables(&header)?;
        let index = crate::stream::embedded::scan(bytes, &header, &opts.limits, opts.salvage)?;
        if !opts.salvage {
            reader::check_trailing(bytes.len() as u64, index.trailing, index.trailing_stream)?;
        }
        crate::stream::writer::phase("tables", &mut clock);
        let lossless = header.mode == Mode::Lossless;
        let usage = Usage {
            bytes: index.bytes_used,
            chunks: index.packets,
            nodes: index.blocks.iter().filter(|b| b.passes > 0).count() as u64,
            levels_complete: if index.complete { header.levels } else { 0 },
            complete: index.complete,
            layers_complete: index.layers_complete,
            lost_chunks: index.lost.clone(),
            lost_unlocated: 0,
            trailing_bytes: index.trailing,
        };
        let kept: crate::stream::SharedBytes = match shared {
            Some(b) => b.clone(),
            None => {
                let used = (index.bytes_used as usize).min(bytes.len());
                std::sync::Arc::new(bytes[..used].to_vec())
            }
        };
        let reader = crate::stream::embedded::BlockReader::new(kept, &header, index)?;
        crate::stream::writer::phase("block reader", &mut clock);
        let c = header.channels;
        Ok(Decoder {
            chain: Chain::new(&header),
            layout: header.layout(),
            header,
            arena: Vec::new(),
            spans: Vec::new(),
            root: NONE,
            lossless,
            hw: 1 + c / 2,
            usage,
            placed: std::sync::OnceLock::new(),
            decoded: std::sync::OnceLock::new(),
            blocks: Some(std::sync::Arc::new(reader)),
            tiles: Default::default(),
            field: std::sync::OnceLock::new(),
        })
    }

    /// Decodes every chunk of a parsed index and links the records.
    fn from_index(bytes: &[u8], index: StreamIndex, opts: DecodeOptions) -> Result<Decoder> {
        let header = index.header.clone();
        let layout = header.layout();
        let c = header.channels;
        let hw = 1 + c / 2;
        let lossless = header.mode == Mode::Lossless;
        let mut decoded: Vec<Result<(ChunkNodes, Coefs)>> = index
            .chunks
            .par_iter()
            .map(|info| {
                let nodes = reader::decode_chunk(bytes, &header, info)?;
                let vals = chunk_values(&nodes, &header, info.header.level, info.offset)?;
                Ok((nodes, vals))
            })
            .collect();
        if !opts.salvage {
            index.check_trailing(bytes.len() as u64)?;
        }
        let mut usage = Usage {
            bytes: index.bytes_used,
            trailing_bytes: index.trailing,
            ..Usage::default()
        };
        // Pass 1: checks, spans and record offsets.
        let mut expect_cb: Option<u64> = None;
        let mut level_first_cb: Option<(usize, u64)> = None;
        let mut min_level = header.levels + 1;
        let mut spans = Vec::new();
        let mut parts = Vec::new();
        let mut words = 0usize;
        // Fail (strict) before building anything.
        if !opts.salvage {
            if let Some(i) = decoded.iter().position(Result::is_err) {
                decoded.swap_remove(i)?;
            }
        }
        // Quality layers (lfw §4.4): combined into one tree first.
        let merged = if header.layers > 1 {
            let m = crate::stream::layers::merge(&header, &index, decoded, opts.salvage)?;
            decoded = m.parts;
            Some((
                m.infos,
                m.chunks,
                m.nodes,
                m.lost,
                m.layers_complete,
                m.levels_complete,
            ))
        } else {
            None
        };
        let chunk_infos = merged.as_ref().map_or(&index.chunks[..], |m| &m.0[..]);
        // Record offsets per decoded chunk: memory follows the data present,
        // never a node count read from the stream.
        let mut span_offs: Vec<Vec<u32>> = Vec::new();
        for (info, d) in chunk_infos.iter().zip(decoded) {
            let h = &info.header;
            let (cn, vals) = match d {
                Ok(x) => x,
                Err(e)
                    if opts.salvage
                        && matches!(e, Error::Checksum { .. } | Error::Format { .. }) =>
                {
                    usage.lost_chunks.push(info.offset);
                    expect_cb = None;
                    continue;
                }
                Err(e) => return Err(e),
            };
            let children: u64 = cn.masks.iter().map(|m| m.count_ones() as u64).sum();
            if !opts.salvage {
                // Links must agree with the records (lfw §4.3).
                if expect_cb.is_some_and(|cb| cb != h.children_before) {
                    return Err(Error::format(
                        info.offset,
                        "children count disagrees with the previous chunk",
                    ));
                }
                match level_first_cb {
                    Some((l, cb)) if l != h.level && h.first_node != cb + 1 => {
                        return Err(Error::format(info.offset, "level starts at the wrong node"));
                    }
                    Some((l, _)) if l == h.level => {}
                    _ => level_first_cb = Some((h.level, h.children_before)),
                }
            }
            expect_cb = Some(h.children_before + children);
            min_level = min_level.min(h.level);
            let off = words;
            let mut v = 0usize;
            let mut offs = Vec::with_capacity(h.nodes as usize);
            for j in 0..h.nodes as usize {
                offs.push(u32::try_from(words).unwrap_or(NONE));
                let nv: usize = cn.sig[j * c..(j + 1) * c]
                    .iter()
                    .map(|s| s.count_ones() as usize)
                    .sum();
                words += hw + cn.masks[j].count_ones() as usize + nv;
                v += nv;
            }
            debug_assert_eq!(
                v,
                match &vals {
                    Coefs::F32(x) => x.len(),
                    Coefs::I32(x) => x.len(),
                }
            );
            let _ = lossless;
            if words >= NONE as usize {
                return Err(Error::Limit {
                    what: "decoded words in memory",
                    value: words as u64,
                    limit: NONE as u64 - 1,
                });
            }
            spans.push(Span {
                level: h.level,
                first: h.first_node,
                count: h.nodes,
                children_before: h.children_before,
                off,
            });
            parts.push((cn, vals));
            span_offs.push(offs);
            usage.chunks += 1;
            usage.nodes += h.nodes;
        }
        // Pass 2: write the records, chunk by chunk in parallel.
        let mut arena = memory::try_vec("bytes of the node arena (memory budget)", words, 0u32)?;
        let mut slices = Vec::with_capacity(spans.len());
        let mut rest: &mut [u32] = &mut arena;
        for (k, sp) in spans.iter().enumerate() {
            let len = spans.get(k + 1).map_or(words, |n| n.off) - sp.off;
            let (a, b) = rest.split_at_mut(len);
            slices.push(a);
            rest = b;
        }
        slices
            .into_par_iter()
            .zip(spans.par_iter().zip(parts.par_iter()))
            .for_each(|(out, (sp, (cn, vals)))| {
                let mut o = 0usize;
                let mut v = 0usize;
                let mut child = 1 + sp.children_before;
                for j in 0..sp.count as usize {
                    let sig = &cn.sig[j * c..(j + 1) * c];
                    let mask = cn.masks[j];
                    out[o] = mask as u32 | (sig[0] as u32) << 16;
                    for (w, pair) in sig[1..].chunks(2).enumerate() {
                        out[o + 1 + w] =
                            pair[0] as u32 | pair.get(1).map_or(0, |&x| (x as u32) << 16);
                    }
                    o += hw;
                    for _ in 0..mask.count_ones() {
                        out[o] = locate(&spans, child).map_or(NONE, |(k, j)| span_offs[k][j]);
                        o += 1;
                        child += 1;
                    }
                    let nv: usize = sig.iter().map(|s| s.count_ones() as usize).sum();
                    let dst = &mut out[o..o + nv];
                    match vals {
                        Coefs::F32(x) => {
                            for (d, y) in dst.iter_mut().zip(&x[v..v + nv]) {
                                *d = y.to_bits();
                            }
                        }
                        Coefs::I32(x) => {
                            for (d, y) in dst.iter_mut().zip(&x[v..v + nv]) {
                                *d = *y as u32;
                            }
                        }
                    }
                    o += nv;
                    v += nv;
                }
            });
        let root = locate(&spans, 0).map_or(NONE, |(k, j)| span_offs[k][j]);
        // Chunks behind a damaged header are lost too (lfw §6.4).
        usage.lost_chunks.extend_from_slice(&index.damaged_headers);
        usage.lost_chunks.sort_unstable();
        usage.complete = index.complete && usage.lost_chunks.is_empty();
        let at_end = index.chunks.last().is_some_and(|c| {
            c.header.first_node.saturating_add(c.header.nodes) == header.total_nodes
        });
        if header.layers == 1 && at_end {
            usage.lost_unlocated = header
                .total_chunks
                .saturating_sub(index.chunks.len() as u64)
                .saturating_sub(index.damaged_headers.len() as u64);
        }
        usage.complete &= usage.lost_unlocated == 0;
        usage.levels_complete = if usage.complete {
            header.levels
        } else if usage.lost_chunks.is_empty() && min_level <= header.levels {
            // Levels strictly above the finest one seen are complete.
            header.levels - min_level
        } else {
            0
        };
        usage.layers_complete = usize::from(usage.complete);
        if let Some((_, chunks, nodes, lost, layers, levels)) = merged {
            usage.chunks = chunks;
            usage.nodes = nodes;
            usage.lost_chunks = lost;
            usage.lost_chunks.extend_from_slice(&index.damaged_headers);
            usage.lost_chunks.sort_unstable();
            usage.complete = index.complete && usage.lost_chunks.is_empty();
            usage.layers_complete = layers;
            usage.levels_complete = levels;
        }
        Ok(Decoder {
            chain: Chain::new(&header),
            header,
            layout,
            arena,
            spans,
            root,
            lossless,
            hw,
            usage,
            placed: std::sync::OnceLock::new(),
            decoded: std::sync::OnceLock::new(),
            blocks: None,
            tiles: Default::default(),
            field: std::sync::OnceLock::new(),
        })
    }

    /// The stream header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// How much of the stream was used.
    pub fn usage(&self) -> &Usage {
        &self.usage
    }

    /// Code-blocks of a version 2 stream decoded so far, and how many it
    /// has (`None` for version 1 streams): region decodes and point
    /// queries decode only the blocks whose coefficients reach them.
    pub fn blocks_decoded(&self) -> Option<(usize, usize)> {
        self.blocks
            .as_ref()
            .map(|r| (r.decoded(), r.index().descs.len()))
    }

    /// Bytes of decoded node data held in memory.
    pub fn memory_bytes(&self) -> usize {
        4 * self.arena.len()
    }

    /// The values of the `channels` channels of sample `idx` (the
    /// reconstruction clamped to the sample range, not rounded), by walking
    /// the single chain of nodes whose support holds it (eqs. 21-22).
    /// Haar streams only (lfw §6.2); other wavelets are a [`Error::Param`].
    pub fn query(&self, idx: [usize; 4], out: &mut [f32]) -> Result<()> {
        let d = self.header.dims;
        if (0..4).any(|k| idx[k] >= d[k]) {
            return Err(Error::param(format!("sample {idx:?} outside dims {d:?}")));
        }
        if out.len() < self.header.channels {
            return Err(Error::param("output shorter than the channel count"));
        }
        self.query_in_range(idx, out);
        Ok(())
    }

    /// [`query`](Self::query) for many samples: `out` holds `channels` values per index.
    pub fn query_batch(&self, idx: &[[usize; 4]], out: &mut [f32]) -> Result<()> {
        let c = self.header.channels;
        if out.len() != idx.len() * c {
            return Err(Error::param("output length must be indices * channels"));
        }
        let d = self.header.dims;
        if let Some(i) = idx.iter().find(|i| (0..4).any(|k| i[k] >= d[k])) {
            return Err(Error::param(format!("sample {i:?} outside dims {d:?}")));
        }
        out.par_chunks_mut(c * 1024)
            .zip(idx.par_chunks(1024))
            .for_each(|(o, ix)| {
                for (oo, &i) in o.chunks_mut(c).zip(ix) {
                    self.query_in_range(i, oo);
                }
            });
        Ok(())
    }

    #[inline]
    fn query_in_range(&self, idx: [usize; 4], out: &mut [f32]) {
        if let Some(r) = &self.blocks {
            return self.query_tiled(r, idx, out);
        }
        // Version 1 compensated streams are read from their decoded field.
        if self.header.compensated() {
            return self.query_compensated(idx, out);
        }
        let idx = self.chain.shear.stored(idx);
        if self.header.wavelets != [Wavelet::Haar; 2] {
            self.query_biorthogonal(idx, out);
        } else if self.lossless {
            let s = self.chain_i32(idx);
            self.chain.finish_i32(s, out);
        } else {
            let s = self.chain_f32(idx);
            self.chain.finish_f32(s, self.chain.view(idx), out);
        }
    }

    /// Exact point query of a stream with CDF 5/3 or 9/7 axes: the values
    /// the full inverse gives at `idx`, reading only the coefficients whose
    /// synthesis support covers it ([`transform::eval_point`]).
    #[cold]
    fn query_biorthogonal(&self, idx: [usize; 4], out: &mut [f32]) {
        let dims = self.header.dims;
        let w = self.header.axis_wavelets();
        let n: usize = dims.iter().product();
        let st = crate::field::strides(dims, 1);
        let flat = |p: [usize; 4]| p[0] * st[0] + p[1] * st[1] + p[2] * st[2] + p[3];
        let placed = self.placed.get_or_init(|| {
            // Placement cannot fail on a decoded arena; an empty plane reads as zero.
            if self.lossless {
                Placed::I32(
                    self.planes(|v| v as i32, |_, _, _| Ok(()))
                        .unwrap_or_default(),
                )
            } else {
                Placed::F32(
                    self.planes(f32::from_bits, |_, _, _| Ok(()))
                        .unwrap_or_default(),
                )
            }
        });
        let c = self.header.channels;
        match placed {
            Placed::F32(p) => {
                let mut s = [0f32; 4];
                for (ch, x) in s.iter_mut().enumerate().take(c) {
                    let get = |q: [usize; 4]| p.get(ch * n + flat(q)).copied().unwrap_or(0.0);
                    *x = transform::eval_point(dims, w, get, idx);
                }
                self.chain.finish_f32(s, self.chain.view(idx), out);
            }
            Placed::I32(p) => {
                let mut s = [0i32; 4];
                for (ch, x) in s.iter_mut().enumerate().take(c) {
                    let get = |q: [usize; 4]| p.get(ch * n + flat(q)).copied().unwrap_or(0);
                    *x = transform::eval_point_i32(dims, w, get, idx).unwrap_or(0);
                }
                self.chain.finish_i32(s, out);
            }
        }
    }

    /// Point query of a stream with disparity-compensated lifting (lfw
    /// §3.6): the shifted reads of every camera-axis step widen the support
    /// of a sample to whole rows of views, so the first query decodes the
    /// whole field once and later ones read it.
    #[cold]
    fn query_compensated(&self, idx: [usize; 4], out: &mut [f32]) {
        let values = self
            .decoded
            .get_or_init(|| self.decode_values().unwrap_or_default());
        let c = self.header.channels;
        let st = crate::field::strides(self.header.dims, c);
        let o = idx[0] * st[0] + idx[1] * st[1] + idx[2] * st[2] + idx[3] * c;
        for (ch, x) in out.iter_mut().enumerate().take(c) {
            *x = values.get(o + ch).copied().unwrap_or(0.0);
        }
    }

    /// A point query on a version 2 stream: from the tile that holds it
    /// (decoded by the local inverse on first use), or from the whole
    /// field once the tiles decoded have read half as many coefficients
    /// as the field has (queries spread over the field then cost at most
    /// about 1.5 whole decodes, as in ski rental; queries in a few tiles
    /// never pay for one).
    fn query_tiled(&self, r: &BlockReader, idx: [usize; 4], out: &mut [f32]) {
        let (d, c) = (self.header.dims, self.header.channels);
        if let Some(values) = self.decoded.get() {
            let st = crate::field::strides(d, c);
            let o = idx[0] * st[0] + idx[1] * st[1] + idx[2] * st[2] + idx[3] * c;
            for (ch, x) in out.iter_mut().enumerate().take(c) {
                *x = values.get(o + ch).copied().unwrap_or(0.0);
            }
            return;
        }
        let key = [idx[0], idx[1], idx[2] / TILE_SIDE, idx[3] / TILE_SIDE];
        let lo = [key[0], key[1], key[2] * TILE_SIDE, key[3] * TILE_SIDE];
        let hi = [
            lo[0] + 1,
            lo[1] + 1,
            (lo[2] + TILE_SIDE).min(d[2]),
            (lo[3] + TILE_SIDE).min(d[3]),
        ];
        let held = self
            .tiles
            .map
            .lock()
            .ok()
            .and_then(|m| m.get(&key).cloned());
        let tile = match held {
            Some(t) => t,
            None => {
                use std::sync::atomic::Ordering;
                let n: usize = d.iter().product::<usize>() * c;
                if self.tiles.reads.load(Ordering::Relaxed) * 2 >= n {
                    self.decoded
                        .get_or_init(|| self.decode_values().unwrap_or_default());
                    if let Ok(mut m) = self.tiles.map.lock() {
                        m.clear();
                    }
                    return self.query_tiled(r, idx, out);
                }
                let (t, reads) = self.region_embedded(r, lo, hi).unwrap_or_default();
                let t = std::sync::Arc::new(t);
                if let Ok(mut m) = self.tiles.map.lock() {
                    if m.insert(key, t.clone()).is_none() {
                        self.tiles.reads.fetch_add(reads, Ordering::Relaxed);
                    }
                }
                t
            }
        };
        let o = ((idx[2] - lo[2]) * (hi[3] - lo[3]) + idx[3] - lo[3]) * c;
        for (ch, x) in out.iter_mut().enumerate().take(c) {
            *x = tile.get(o + ch).copied().unwrap_or(0.0);
        }
    }

    /// The interleaved values (clamped, not rounded) of the box `lo..hi`
    /// of a version 2 stream, by the local inverse of each channel plane
    /// over the code-blocks whose coefficients reach the box
    /// ([`transform::eval_region_compensated`], [`transform::eval_region`]),
    /// and the number of coefficients read.
    fn region_embedded(
        &self,
        r: &BlockReader,
        lo: [usize; 4],
        hi: [usize; 4],
    ) -> Result<(Vec<f32>, usize)> {
        let h = &self.header;
        let (dims, c) = (h.dims, h.channels);
        let wav = h.axis_wavelets();
        let shear = &self.chain.shear;
        // A view shear wraps the pixel axes: evaluate whole views then.
        let (elo, ehi) = if shear.is_identity() {
            (lo, hi)
        } else {
            ([lo[0], lo[1], 0, 0], [hi[0], hi[1], dims[2], dims[3]])
        };
        let ed: [usize; 4] = std::array::from_fn(|k| ehi[k] - elo[k]);
        let count: usize = (0..4).map(|k| hi[k] - lo[k]).product();
        let mut out = memory::try_vec(
            "bytes of the decoded region (memory budget)",
            count * c,
            0f32,
        )?;
        memory::check(
            "bytes of the region's planes (memory budget)",
            (ed.iter().product::<usize>() as u64).checked_mul(4 * c as u64 + 16),
        )?;
        let disp = h.disparity();
        enum P {
            F(Vec<f32>),
            I(Vec<i32>),
        }
        let planes: Vec<Result<(P, usize)>> = (0..c)
            .into_par_iter()
            .map(|ch| {
                let coef = ChannelCoefs {
                    r,
                    ch,
                    reads: std::cell::Cell::new(0),
                };
                let p = if self.lossless {
                    P::I(transform::region_i32(
                        dims,
                        wav,
                        disp.as_ref(),
                        &coef,
                        elo,
                        ehi,
                    )?)
                } else {
                    P::F(transform::region_f32(
                        dims,
                        wav,
                        disp.as_ref(),
                        &coef,
                        elo,
                        ehi,
                    )?)
                };
                Ok((p, coef.reads.get()))
            })
            .collect();
        let planes: Vec<(P, usize)> = planes.into_iter().collect::<Result<_>>()?;
        let reads = planes.iter().map(|p| p.1).sum();
        let planes: Vec<P> = planes.into_iter().map(|p| p.0).collect();
        let rd: [usize; 4] = std::array::from_fn(|k| hi[k] - lo[k]);
        let mut f = [0f32; 4];
        for (j, oo) in out.chunks_mut(c).enumerate() {
            let i3 = j % rd[3];
            let i2 = (j / rd[3]) % rd[2];
            let i1 = (j / (rd[3] * rd[2])) % rd[1];
            let i0 = j / (rd[3] * rd[2] * rd[1]);
            let st = shear.stored([lo[0] + i0, lo[1] + i1, lo[2] + i2, lo[3] + i3]);
            let q: [usize; 4] = std::array::from_fn(|k| st[k] - elo[k]);
            let o = ((q[0] * ed[1] + q[1]) * ed[2] + q[2]) * ed[3] + q[3];
            if self.lossless {
                let mut s = [0i32; 4];
                for (x, p) in s.iter_mut().zip(&planes) {
                    if let P::I(v) = p {
                        *x = v[o];
                    }
                }
                self.chain.finish_i32(s, &mut f);
            } else {
                let mut s = [0f32; 4];
                for (x, p) in s.iter_mut().zip(&planes) {
                    if let P::F(v) = p {
                        *x = v[o];
                    }
                }
                let view = self.chain.view([lo[0] + i0, lo[1] + i1, 0, 0]);
                self.chain.finish_f32(s, view, &mut f);
            }
            oo.copy_from_slice(&f[..c]);
        }
        Ok((out, reads))
    }

    /// Child mask and significance masks of the record at `o`.
    #[inline]
    fn record(&self, o: usize) -> (u16, [u16; 4]) {
        let a = &self.arena;
        let w0 = a[o];
        let mut sig = [(w0 >> 16) as u16, 0, 0, 0];
        for w in 1..self.hw {
            let x = a[o + w];
            sig[2 * w - 1] = x as u16;
            if w == 1 {
                sig[2] = (x >> 16) as u16;
            }
        }
        (w0 as u16, sig)
    }

    /// The root's DC values (a pyramid of 0 levels).
    #[inline]
    fn root_only(&self) -> [u32; 4] {
        let mut s = [0u32; 4];
        if self.root != NONE {
            let o = self.root as usize;
            let (_, sig) = self.record(o);
            let mut p = o + self.hw;
            for (ch, sc) in s.iter_mut().enumerate().take(self.header.channels) {
                if sig[ch] & 1 != 0 {
                    *sc = self.arena[p];
                    p += 1;
                }
            }
        }
        s
    }

    /// Top-down walk of the arena for the float (orthonormal Haar)
    /// pyramid: the transformed-domain value of every channel at `idx`
    /// (lfw §6.2; the arithmetic is [`Chain::step_f32`]).
    #[inline]
    fn chain_f32(&self, idx: [usize; 4]) -> [f32; 4] {
        let a = &self.arena;
        let mut l = self.header.levels;
        if l == 0 {
            return self.root_only().map(f32::from_bits);
        }
        let mut s = [0f32; 4];
        let mut off = self.root;
        while l >= 1 && off != NONE {
            let o = off as usize;
            let (mask, sig) = self.record(o);
            let slot = slot_of(idx, l);
            let base = o + self.hw + mask.count_ones() as usize;
            off = if mask & (1 << slot) != 0 {
                a[o + self.hw + (mask & ((1u16 << slot) - 1)).count_ones() as usize]
            } else {
                NONE
            };
            if off != NONE {
                // Start the child's cache miss before summing this node.
                std::hint::black_box(a.get(off as usize).copied());
            }
            self.chain
                .step_f32(l, slot, &sig, |p| f32::from_bits(a[base + p]), &mut s);
            l -= 1;
        }
        self.chain.missing_below(l, &mut s);
        s
    }

    /// Top-down walk of the arena for the integer S-transform pyramid
    /// (lfw §6.2; the arithmetic is [`Chain::step_i32`]).
    #[inline]
    fn chain_i32(&self, idx: [usize; 4]) -> [i32; 4] {
        let a = &self.arena;
        let levels = self.header.levels;
        if levels == 0 {
            return self.root_only().map(|w| w as i32);
        }
        let mut s = [0i32; 4];
        let mut off = self.root;
        for l in (1..=levels).rev() {
            // A missing node has zero details: the S-transform inverse then
            // copies the scaling value down unchanged.
            if off == NONE {
                break;
            }
            let o = off as usize;
            let (mask, sig) = self.record(o);
            let slot = slot_of(idx, l);
            let base = o + self.hw + mask.count_ones() as usize;
            off = if mask & (1 << slot) != 0 {
                a[o + self.hw + (mask & ((1u16 << slot) - 1)).count_ones() as usize]
            } else {
                NONE
            };
            if off != NONE {
                // Start the child's cache miss before summing this node.
                std::hint::black_box(a.get(off as usize).copied());
            }
            self.chain
                .step_i32(l, slot, &sig, |p| a[base + p] as i32, &mut s);
        }
        s
    }

    /// Calls `f(level, grid position, arena offset)` for every reachable
    /// node in stream order (lfw §5.3). Fails on a child bit for a child
    /// that does not exist, or a coefficient that does not exist.
    fn walk(&self, mut f: impl FnMut(usize, [usize; 4], usize)) -> Result<()> {
        let mut pos: Vec<Vec<u64>> = self
            .spans
            .iter()
            .map(|s| vec![u64::MAX; s.count as usize])
            .collect();
        if let Some((k, j)) = locate(&self.spans, 0) {
            pos[k][j] = 0;
        }
        let levels = self.header.levels;
        for (si, sp) in self.spans.iter().enumerate() {
            let l = sp.level;
            let g = self.layout.grid(l);
            let pg = if l >= 1 { self.layout.grid(l - 1) } else { g };
            let mut o = sp.off;
            let mut child = 1 + sp.children_before;
            for j in 0..sp.count {
                let i = (sp.first + j) as usize;
                let (mask, sig) = self.record(o);
                let nv: usize = sig.iter().map(|s| s.count_ones() as usize).sum();
                let here = pos[si][j as usize];
                if here != u64::MAX {
                    let t = tree::unravel(here, g);
                    let allowed =
                        (tree::subbands(self.layout.high_mask(l, t)) & !1) | u16::from(l == levels);
                    if sig.iter().any(|&s| s & !allowed != 0) {
                        return Err(Error::format(
                            0,
                            format!("node {i}: coefficient for a subband that does not exist"),
                        ));
                    }
                    if mask & !self.layout.child_slots(l, t) != 0 {
                        return Err(Error::format(
                            0,
                            format!("node {i}: child bit for a child that does not exist"),
                        ));
                    }
                    let mut m = mask;
                    let mut r = 0u64;
                    while m != 0 {
                        let cs = m.trailing_zeros() as u8;
                        m &= m - 1;
                        if let Some(p) =
                            locate(&self.spans, child + r).map(|(k, jj)| &mut pos[k][jj])
                        {
                            *p = tree::ravel(self.layout.child(l, t, cs), pg);
                        }
                        r += 1;
                    }
                    f(l, t, o);
                }
                child += mask.count_ones() as u64;
                o += self.hw + mask.count_ones() as usize + nv;
            }
        }
        Ok(())
    }

    /// The whole field in the transform domain, by placing every available
    /// coefficient and running the inverse transform (lfw §6.1).
    fn planes<T: Copy + Default + Send + Sync>(
        &self,
        conv: impl Fn(u32) -> T + Sync,
        inverse: impl Fn(&mut [T], [usize; 4], [Wavelet; 4]) -> Result<()> + Sync,
    ) -> Result<Vec<T>> {
        let n: usize = self.header.dims.iter().product();
        let c = self.header.channels;
        let mut clock = std::time::Instant::now();
        if let Some(r) = &self.blocks {
            use crate::stream::embedded::{decode_planes_f32, decode_planes_i32};
            let mut planes: Vec<T> = if self.lossless {
                let p = decode_planes_i32(r.bytes(), &self.header, r.index())?;
                p.into_iter().map(|v| conv(v as u32)).collect()
            } else {
                let p = decode_planes_f32(r.bytes(), &self.header, r.index())?;
                p.into_iter().map(|v| conv(v.to_bits())).collect()
            };
            crate::stream::writer::phase("blocks", &mut clock);
            debug_assert_eq!(planes.len(), n * c);
            planes
                .par_chunks_mut(n)
                .try_for_each(|p| inverse(p, self.header.dims, self.header.axis_wavelets()))?;
            crate::stream::writer::phase("inverse", &mut clock);
            return Ok(planes);
        }
        let mut nodes = Vec::new();
        self.walk(|l, t, o| nodes.push((l as u8, t, o)))?;
        crate::stream::writer::phase("walk", &mut clock);
        let offs: Vec<[usize; 16]> = (0..=self.header.levels)
            .map(|l| std::array::from_fn(|s| self.layout.subband_offset(l, s as u8)))
            .collect();
        let mut planes = memory::try_vec(
            "bytes of the coefficient planes (memory budget)",
            n * c,
            T::default(),
        )?;
        planes
            .par_chunks_mut(n)
            .enumerate()
            .try_for_each(|(ch, plane)| -> Result<()> {
                for &(l, t, o) in &nodes {
                    let l = l as usize;
                    let (mask, sig) = self.record(o);
                    let mut q = o
                        + self.hw
                        + mask.count_ones() as usize
                        + sig[..ch]
                            .iter()
                            .map(|s| s.count_ones() as usize)
                            .sum::<usize>();
                    let base = self.layout.coef_index(l, t, 0);
                    let mut m = sig[ch];
                    while m != 0 {
                        let s = m.trailing_zeros() as u8;
                        m &= m - 1;
                        plane[base + offs[l][s as usize]] = conv(self.arena[q]);
                        q += 1;
                    }
                }
                inverse(plane, self.header.dims, self.header.axis_wavelets())
            })?;
        crate::stream::writer::phase("place + inverse", &mut clock);
        Ok(planes)
    }

    /// The whole field, interleaved, through `emit(value, out)` per sample
    /// (values clamped to the sample range, not rounded).
    fn field_with<T: Copy + Default + Send + Sync>(
        &self,
        emit: impl Fn(f32) -> T + Sync,
    ) -> Result<Vec<T>> {
        let n: usize = self.header.dims.iter().product();
        let c = self.header.channels;
        // The planes (4 bytes a value) and the interleaved output together.
        let per = 4 + std::mem::size_of::<T>() as u64;
        memory::check(
            "bytes to decode the field (memory budget)",
            ((n * c) as u64).checked_mul(per),
        )?;
        let mut out = memory::try_vec(
            "bytes of the decoded field (memory budget)",
            n * c,
            T::default(),
        )?;
        let mut clock;
        if self.lossless {
            let planes = match self.header.disparity() {
                None => self.planes(|w| w as i32, transform::inverse_i32)?,
                Some(d) => self.planes(
                    |w| w as i32,
                    |p, dims, w| transform::inverse_i32_compensated(p, dims, w, &d),
                )?,
            };
            // The planes time their own phases.
            clock = std::time::Instant::now();
            out.par_chunks_mut(c * 4096).enumerate().for_each(|(b, o)| {
                let mut f = [0f32; 4];
                let (lo, len) = (b * 4096, o.len() / c);
                let ps: [&[i32]; 4] = std::array::from_fn(|ch| {
                    if ch < c {
                        &planes[ch * n + lo..ch * n + lo + len]
                    } else {
                        &[]
                    }
                });
                for (j, oo) in o.chunks_mut(c).enumerate() {
                    let mut s = [0i32; 4];
                    for (x, p) in s.iter_mut().zip(&ps).take(c) {
                        *x = p[j];
                    }
                    self.chain.finish_i32(s, &mut f);
                    for (x, &y) in oo.iter_mut().zip(&f) {
                        *x = emit(y);
                    }
                }
            });
        } else {
            let planes = match self.header.disparity() {
                None => self.planes(f32::from_bits, transform::inverse_f32)?,
                Some(d) => self.planes(f32::from_bits, |p, dims, w| {
                    transform::inverse_f32_compensated(p, dims, w, &d)
                })?,
            };
            clock = std::time::Instant::now();
            let img = (self.header.dims[2] * self.header.dims[3]).max(1);
            out.par_chunks_mut(c * 4096).enumerate().for_each(|(b, o)| {
                let mut f = [0f32; 4];
                let (lo, len) = (b * 4096, o.len() / c);
                let ps: [&[f32]; 4] = std::array::from_fn(|ch| {
                    if ch < c {
                        &planes[ch * n + lo..ch * n + lo + len]
                    } else {
                        &[]
                    }
                });
                // The view (and its gain) changes only at view boundaries.
                let mut j = 0;
                while j < len {
                    let view = (lo + j) / img;
                    let end = ((view + 1) * img - lo).min(len);
                    let fin = self.chain.finisher(view);
                    for (jj, oo) in (j..end).zip(o[j * c..end * c].chunks_exact_mut(c)) {
                        let mut s = [0f32; 4];
                        for (x, p) in s.iter_mut().zip(&ps).take(c) {
                            *x = p[jj];
                        }
                        fin.apply(s, &mut f);
                        for (x, &y) in oo.iter_mut().zip(&f) {
                            *x = emit(y);
                        }
                    }
                    j = end;
                }
            });
        }
        self.chain.shear.apply(&mut out, c, false);
        crate::stream::writer::phase("finish", &mut clock);
        Ok(out)
    }

    /// The whole field as interleaved f32 values, clamped to the sample
    /// range but not rounded (what [`query`](Self::query) returns per sample).
    pub fn decode_values(&self) -> Result<Vec<f32>> {
        self.field_with(|v| v)
    }

    /// The whole field in its original sample type (rounded to nearest and
    /// clamped), through the inverse transform.
    pub fn decode_field(&self) -> Result<LightField> {
        let (d, c) = (self.header.dims, self.header.channels);
        // Values are already clamped to [0, peak]: adding 0.5 and truncating rounds.
        let samples = match self.header.sample_type {
            SampleType::U8 => Samples::U8(self.field_with(|v| (v + 0.5) as u8)?),
            SampleType::U16 => Samples::U16(self.field_with(|v| (v + 0.5) as u16)?),
            SampleType::F32 => Samples::F32(self.field_with(|v| v)?),
        };
        LightField::new(d, c, samples)?.with_geometry(self.header.geometry)
    }

    /// The box `lo..hi` (half-open per axis) as a field of its own, with the
    /// geometry of those samples: for a version 2 stream by the local
    /// inverse, which decodes only the code-blocks whose coefficients reach
    /// the box and gives the values of the whole-field decode bit for bit;
    /// for a version 1 Haar or compensated stream by point queries.
    pub fn decode_region(&self, lo: [usize; 4], hi: [usize; 4]) -> Result<LightField> {
        let d = self.header.dims;
        if (0..4).any(|k| lo[k] >= hi[k] || hi[k] > d[k]) {
            return Err(Error::param(format!(
                "bad region {lo:?}..{hi:?} for dims {d:?}"
            )));
        }
        if self.header.wavelets != [Wavelet::Haar; 2]
            && !self.header.compensated()
            && !self.header.embedded()
        {
            return Err(Error::param(
                "decode_region needs a Haar, compensated or version 2 stream",
            ));
        }
        let c = self.header.channels;
        let rd = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], hi[3] - lo[3]];
        let count: usize = rd.iter().product();
        crate::field::checked_len(rd, c)?;
        let mut out = memory::try_vec(
            "bytes of the decoded region (memory budget)",
            count * c,
            0f32,
        )?;
        if let Some(r) = &self.blocks {
            out = self.region_embedded(r, lo, hi)?.0;
        } else {
            let row = rd[3];
            out.par_chunks_mut(row * c).enumerate().for_each(|(r, o)| {
                let i2 = r % rd[2];
                let i1 = (r / rd[2]) % rd[1];
                let i0 = r / (rd[2] * rd[1]);
                for (j, oo) in o.chunks_mut(c).enumerate() {
                    self.query_in_range([lo[0] + i0, lo[1] + i1, lo[2] + i2, lo[3] + j], oo);
                }
            });
        }
        let lf = LightField::new(rd, c, Samples::from_f32(self.header.sample_type, &out))?;
        let g = self.header.geometry;
        let mut sub = Geometry {
            lo: [0.0; 4],
            hi: [0.0; 4],
        };
        for k in 0..4 {
            sub.lo[k] = g.coord(d, k, lo[k] as f64);
            sub.hi[k] = g.coord(d, k, (hi[k] - 1) as f64);
        }
        lf.with_geometry(sub)
    }
}

/// Bytes the tables of one code-block may take while a version 2 stream
/// is read (its description, sort key and read state; generous).
const BLOCK_TABLE_BYTES: u64 = 256;

/// Checks that the code-block tables of a version 2 stream (lfw §9.2)
/// fit the memory budget, from the header alone: an axis of length `d`
/// and block side `s` has at most `ceil(d / s)` pieces plus one per band
/// (`ceil(log2 d) + 1` bands), so a header claiming a 2^32-sample axis is
/// an [`Error::Limit`] before the tables are built.
pub fn check_block_tables(header: &Header) -> Result<()> {
    use crate::stream::blocks::{CAMERA_SIDE, PIXEL_SIDE};
    let sides = [CAMERA_SIDE, CAMERA_SIDE, PIXEL_SIDE, PIXEL_SIDE];
    let blocks = (0..4).try_fold(header.channels as u64, |acc, k| {
        let d = header.dims[k].max(1);
        let bands = (usize::BITS - (d - 1).leading_zeros()) as u64 + 1;
        acc.checked_mul(d.div_ceil(sides[k]) as u64 + bands)
    });
    memory::check(
        "bytes of the code-block tables (memory budget)",
        blocks.and_then(|b| b.checked_mul(BLOCK_TABLE_BYTES)),
    )?;
    Ok(())
}

/// The span holding stream node `i`, and its index in the span.
fn locate(spans: &[Span], i: u64) -> Option<(usize, usize)> {
    let k = spans.partition_point(|s| s.first <= i).checked_sub(1)?;
    let s = &spans[k];
    (i < s.first + s.count).then(|| (k, (i - s.first) as usize))
}

/// Child slot of the level-`l` node holding sample `idx`: bit `3 - k` is
/// bit `l - 1` of `idx[k]` (0 on axes the level does not split, since those
/// indices are below `2^(l-1)`).
#[inline]
fn slot_of(idx: [usize; 4], l: usize) -> u32 {
    let sh = l - 1;
    (((idx[0] >> sh) & 1) << 3
        | ((idx[1] >> sh) & 1) << 2
        | ((idx[2] >> sh) & 1) << 1
        | ((idx[3] >> sh) & 1)) as u32
}

/// Dequantised values of a chunk of `level`, with the step of each value's
/// channel (and subband, in weighted mode: lfw §3.3).
fn dequantise(nodes: &ChunkNodes, header: &Header, level: usize) -> Result<Vec<f32>> {
    let c = header.channels;
    let weights = (header.mode == Mode::LossyWeighted)
        .then(|| crate::quant::cached_subband_weights(header.dims, header.wavelets))
        .transpose()?;
    let row = weights.as_ref().and_then(|w| w.get(level)).copied();
    let q: Vec<[Quantiser; 16]> = (0..c)
        .map(|ch| {
            std::array::from_fn(|b| Quantiser {
                step: header.steps[ch] / row.map_or(1.0, |r| r[b]),
                offset: header.offset,
            })
        })
        .collect();
    let mut out = Vec::with_capacity(nodes.vals.len());
    let mut vals = nodes.vals.iter();
    for sig in nodes.sig.chunks(c) {
        for (qc, &s) in q.iter().zip(sig) {
            let mut m = s;
            while m != 0 {
                let b = m.trailing_zeros() as usize;
                m &= m - 1;
                out.push(qc[b].dequantise(vals.next().copied().unwrap_or(0)));
            }
        }
    }
    Ok(out)
}

impl RaySource for Decoder {
    fn dims(&self) -> [usize; 4] {
        self.header.dims
    }
    fn channels(&self) -> usize {
        self.header.channels
    }
    fn geometry(&self) -> Geometry {
        self.header.geometry
    }
    /// [`Decoder::query`] with the index clamped into range: the single
    /// chain for Haar streams, the chain plus overlapping neighbours
    /// (`transform::eval_point`) for CDF 5/3 and 9/7 streams.
    fn sample(&self, idx: [usize; 4], out: &mut [f32]) {
        let d = self.header.dims;
        let i = [0, 1, 2, 3].map(|k| idx[k].min(d[k] - 1));
        self.query_in_range(i, out);
    }
    /// The whole field once a render or query has decoded it (kept for
    /// the next frames, which then read it straight from memory).
    fn as_light_field(&self) -> Option<&LightField> {
        self.field.get()
    }
    fn wants_footprint(&self) -> bool {
        self.blocks.is_some()
    }
    /// A version 2 stream: the frame's footprint decoded alone, in the
    /// sample type (the values a render of [`Decoder::decode_field`]
    /// reads); the whole field, decoded once and kept, when the footprint
    /// holds a sixteenth of it (the local inverse of a box costs several
    /// times a whole decode's share per sample: its windows widen by the
    /// filters and the disparities at every level) or the regions decoded
    /// so far have read half the coefficients (a sequence of frames then
    /// pays at most about one and a half whole decodes).
    fn windowed(&self, lo: [usize; 4], hi: [usize; 4]) -> Option<Box<dyn RaySource + '_>> {
        use std::sync::atomic::Ordering;
        let (d, c) = (self.header.dims, self.header.channels);
        let n: usize = d.iter().product();
        let whole = || -> Option<Box<dyn RaySource + '_>> {
            if self.field.get().is_none() {
                let f = self.decode_field().ok()?;
                let _ = self.field.set(f);
            }
            let f = self.field.get()?;
            Some(Box::new(crate::field::Window {
                lo: [0; 4],
                field: std::borrow::Cow::Borrowed(f),
                dims: d,
                geometry: self.header.geometry,
            }))
        };
        let boxed: usize = (0..4).map(|k| hi[k].saturating_sub(lo[k])).product();
        if self.field.get().is_some()
            || boxed * 16 >= n
            || self.tiles.reads.load(Ordering::Relaxed) * 2 >= n * c
        {
            return whole();
        }
        let r = self.blocks.as_ref()?;
        let (vals, reads) = self.region_embedded(r, lo, hi).ok()?;
        self.tiles.reads.fetch_add(reads, Ordering::Relaxed);
        let rd: [usize; 4] = std::array::from_fn(|k| hi[k] - lo[k]);
        let samples = Samples::from_f32(self.header.sample_type, &vals);
        let field = LightField::new(rd, c, samples).ok()?;
        Some(Box::new(crate::field::Window {
            lo,
            field: std::borrow::Cow::Owned(field),
            dims: d,
            geometry: self.header.geometry,
        }))
    }
}

/// A [`NodeStore`] of plain arrays (all nodes in one, all values in another),
/// used to check the generic walk against the arena walk.
#[cfg(test)]
struct Arrays<'a, T> {
    nodes: &'a [Node],
    vals: &'a [T],
}

#[cfg(test)]
impl<T> NodeStore<T> for Arrays<'_, T> {
    #[inline]
    fn with_node<R>(&self, i: usize, _level: usize, f: impl FnOnce(&Node, &[T]) -> R) -> Option<R> {
        let nd = self.nodes.get(i)?;
        Some(f(nd, self.vals.get(nd.coef as usize..)?))
    }
    #[inline]
    fn prefetch(&self, i: usize, _level: usize) {
        if let Some(nd) = self.nodes.get(i) {
            // A load whose result nobody waits for: out-of-order execution
            // overlaps its miss with the current node's arithmetic.
            std::hint::black_box(nd.coef);
        }
    }
}

/// The value type of a Haar chain walk (lfw §6.2): `f32` for the
/// orthonormal (lossy) pyramid, `i32` for the S-transform (lossless) one.
pub(crate) trait ChainValue: Copy + Default {
    /// One level of the chain ([`Chain::step_f32`], [`Chain::step_i32`]).
    fn step(
        chain: &Chain,
        l: usize,
        slot: u32,
        sig: &[u16; 4],
        val: impl Fn(usize) -> Self,
        s: &mut [Self; 4],
    );
    /// The levels `l..=1` below the last node found, whose details are zero.
    fn missing_below(chain: &Chain, l: usize, s: &mut [Self; 4]);
}

impl ChainValue for f32 {
    #[inline]
    fn step(
        chain: &Chain,
        l: usize,
        slot: u32,
        sig: &[u16; 4],
        val: impl Fn(usize) -> f32,
        s: &mut [f32; 4],
    ) {
        chain.step_f32(l, slot, sig, val, s);
    }
    #[inline]
    fn missing_below(chain: &Chain, l: usize, s: &mut [f32; 4]) {
        chain.missing_below(l, s);
    }
}

impl ChainValue for i32 {
    #[inline]
    fn step(
        chain: &Chain,
        l: usize,
        slot: u32,
        sig: &[u16; 4],
        val: impl Fn(usize) -> i32,
        s: &mut [i32; 4],
    ) {
        chain.step_i32(l, slot, sig, val, s);
    }
    /// Zero details leave an S-transform scaling value as it is
    /// (`b = l - floor(0/2)`, `a = b + 0`).
    #[inline]
    fn missing_below(_: &Chain, _: usize, _: &mut [i32; 4]) {}
}

impl Chain {
    /// The view index `i1 N2 + i2` of sample `idx` (its gain's, lfw §3.7).
    #[inline]
    pub(crate) fn view(&self, idx: [usize; 4]) -> usize {
        idx[0] * self.header.dims[1] + idx[1]
    }

    /// The per-level constants of `header`'s pyramid.
    pub(crate) fn new(header: &Header) -> Chain {
        let layout = header.layout();
        let levels = header.levels;
        let mut scale = vec![1f32; levels + 1];
        let mut cum = vec![1f32; levels + 1];
        let mut split = vec![0u8; levels + 1];
        for l in 1..=levels {
            split[l] = layout.split_mask(l);
            scale[l] = (0.5f64.sqrt()).powi(split[l].count_ones() as i32) as f32;
            cum[l] = cum[l - 1] * scale[l];
        }
        Chain {
            header: header.clone(),
            shear: Shear::new(header.dims, header.shear),
            scale,
            cum,
            split,
            gains: header.gains(),
        }
    }

    /// The root's DC values (a pyramid of 0 levels).
    #[cfg_attr(not(test), allow(dead_code))]
    #[inline]
    fn root_only<T: Copy + Default>(&self, store: &impl NodeStore<T>) -> [T; 4] {
        let c = self.header.channels;
        let mut s = [T::default(); 4];
        store.with_node(0, 0, |nd, vals| {
            let mut p = 0;
            for (ch, sc) in s.iter_mut().enumerate().take(c) {
                if nd.sig[ch] & 1 != 0 {
                    if let Some(&v) = vals.get(p) {
                        *sc = v;
                    }
                    p += 1;
                }
            }
        });
        s
    }

    /// One level of the lossy Haar chain (lfw §6.2): folds the node's values
    /// (`val(p)` is its `p`-th value, channel by channel, subband by subband)
    /// into the scaling values `s` of the child in `slot`.
    #[inline]
    pub(crate) fn step_f32(
        &self,
        l: usize,
        slot: u32,
        sig: &[u16; 4],
        val: impl Fn(usize) -> f32,
        s: &mut [f32; 4],
    ) {
        let mut p = 0;
        let scale = self.scale[l];
        for (ch, sc) in s.iter_mut().enumerate().take(self.header.channels) {
            let mut acc = *sc;
            let mut m = sig[ch];
            while m != 0 {
                let b = m.trailing_zeros();
                m &= m - 1;
                // (-1)^popcount(b & slot), branch-free: flip the sign bit.
                let flip = ((b & slot).count_ones() & 1) << 31;
                acc += f32::from_bits(val(p).to_bits() ^ flip);
                p += 1;
            }
            *sc = acc * scale;
        }
    }

    /// Scales `s` through the levels `l..=1` of missing nodes (zero details).
    #[inline]
    pub(crate) fn missing_below(&self, l: usize, s: &mut [f32; 4]) {
        if l >= 1 {
            for sc in s.iter_mut() {
                *sc *= self.cum[l];
            }
        }
    }

    /// One level of the lossless Haar chain (lfw §6.2): the inverse of
    /// every split axis in the order 3, 2, 1, 0 on the node's 2 x .. x 2
    /// block, keeping the half that holds the child in `slot` (bit-exact
    /// with the full inverse).
    #[inline]
    pub(crate) fn step_i32(
        &self,
        l: usize,
        slot: u32,
        sig: &[u16; 4],
        val: impl Fn(usize) -> i32,
        s: &mut [i32; 4],
    ) {
        let mut p = 0;
        let split = self.split[l];
        let slot = slot as u8;
        for (ch, sc) in s.iter_mut().enumerate().take(self.header.channels) {
            let mut blk = [0i32; 16];
            blk[0] = *sc;
            let mut m = sig[ch];
            while m != 0 {
                let b = m.trailing_zeros() as usize;
                m &= m - 1;
                blk[b] = val(p);
                p += 1;
            }
            let mut done = 0u8;
            for k in (0..4).rev() {
                let bit = tree::axis_bit(k);
                if split & bit == 0 {
                    continue;
                }
                for sb in 0..16u8 {
                    if sb & (done | bit) != 0 || sb & !split != 0 {
                        continue;
                    }
                    let lo = blk[sb as usize];
                    let h = blk[(sb | bit) as usize];
                    let b = lo.wrapping_sub(h >> 1);
                    blk[sb as usize] = if slot & bit != 0 {
                        b
                    } else {
                        b.wrapping_add(h)
                    };
                }
                done |= bit;
            }
            *sc = blk[0];
        }
    }

    #[cfg_attr(not(test), allow(dead_code))]
    /// Top-down walk over any [`NodeStore`] (lfw §6.2): the
    /// transformed-domain value of every channel at `idx`, for the float
    /// (orthonormal Haar, `T = f32`) or integer (S-transform, `T = i32`)
    /// pyramid.
    #[inline]
    pub(crate) fn walk<T: ChainValue>(&self, store: &impl NodeStore<T>, idx: [usize; 4]) -> [T; 4] {
        if self.header.levels == 0 {
            return self.root_only(store);
        }
        self.walk_from(store, idx, self.header.levels, 0, [T::default(); 4])
    }

    /// [`walk`](Self::walk) from node `node` of level `l`, entered with
    /// scaling values `s` (the lazy reader's start table begins there).
    #[inline]
    pub(crate) fn walk_from<T: ChainValue>(
        &self,
        store: &impl NodeStore<T>,
        idx: [usize; 4],
        mut l: usize,
        node: usize,
        mut s: [T; 4],
    ) -> [T; 4] {
        let mut node = Some(node);
        while l >= 1 {
            let Some(ni) = node else { break };
            let slot = slot_of(idx, l);
            let next = store.with_node(ni, l, |nd, vals| {
                let next = child(nd, slot);
                if let Some(n) = next {
                    store.prefetch(n, l - 1);
                }
                T::step(
                    self,
                    l,
                    slot,
                    &nd.sig,
                    |p| vals.get(p).copied().unwrap_or_default(),
                    &mut s,
                );
                next
            });
            let Some(next) = next else { break };
            node = next;
            l -= 1;
        }
        T::missing_below(self, l, &mut s);
        s
    }

    /// Inverse colour transform, centre, the gain of view `view` (`i1 N2
    /// + i2`, lfw §3.7), clamp (lfw §3.2).
    #[inline]
    pub(crate) fn finish_f32(&self, s: [f32; 4], view: usize, out: &mut [f32]) {
        self.finisher(view).apply(s, out);
    }

    /// What [`finish_f32`](Self::finish_f32) does to the samples of view
    /// `view`, with the header's choices looked up once.
    pub(crate) fn finisher(&self, view: usize) -> Finisher {
        let h = &self.header;
        Finisher {
            channels: h.channels,
            centre: h.centre(),
            // y * 1.0 is y: without gains the values are as before.
            gain: self.gains.get(view).copied().unwrap_or(1.0),
            matrix: colour::lossy_matrices(h.colour).map(|(_, inv)| inv),
            peak: (h.sample_type != SampleType::F32).then(|| h.sample_type.peak() as f32),
        }
    }

    /// Inverse reversible colour transform, centre, clamp (lfw §3.2).
    #[inline]
    pub(crate) fn finish_i32(&self, s: [i32; 4], out: &mut [f32]) {
        let c = self.header.channels;
        let centre = self.header.centre() as i32;
        let mut v = s;
        if self.header.colour == Colour::YcocgR {
            let rgb = colour::ycocg_inverse([s[0], s[1], s[2]]);
            v[..3].copy_from_slice(&rgb);
        }
        let peak = self.header.sample_type.peak() as i32;
        for (o, x) in out.iter_mut().zip(v).take(c) {
            *o = x.wrapping_add(centre).clamp(0, peak) as f32;
        }
    }
}

// The chunk-lazy stores (`stream::lazy`) walk through these; the in-memory
// `Decoder` has its own arena walk over the same arithmetic.
#[cfg_attr(not(test), allow(dead_code))]
/// Stream index of the child of `nd` in `slot`, if it has one.
#[inline]
fn child(nd: &Node, slot: u32) -> Option<usize> {
    if nd.mask & (1 << slot) == 0 || nd.first_child == u32::MAX {
        return None;
    }
    Some(nd.first_child as usize + (nd.mask & ((1u16 << slot) - 1)).count_ones() as usize)
}

/// The last step of a lossy decode for one view (`Chain::finisher`).
pub(crate) struct Finisher {
    channels: usize,
    centre: f32,
    gain: f32,
    matrix: Option<&'static colour::Matrix>,
    /// The clamp's top; none for float samples.
    peak: Option<f32>,
}

impl Finisher {
    /// Inverse colour transform, centre, gain, clamp of one sample.
    #[inline(always)]
    pub(crate) fn apply(&self, s: [f32; 4], out: &mut [f32]) {
        let mut v = s;
        if let Some(inv) = self.matrix {
            let rgb = colour::matrix_forward(inv, [s[0], s[1], s[2]]);
            v[..3].copy_from_slice(&rgb);
        }
        for (o, x) in out.iter_mut().zip(v).take(self.channels) {
            let y = (x + self.centre) * self.gain;
            *o = match self.peak {
                Some(peak) => y.clamp(0.0, peak),
                None => y,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stream::{encode, EncodeOptions, Rate};

    /// The generic walk over plain arrays (what the lazy stores use) and the
    /// arena walk of [`Decoder`] give identical values everywhere.
    #[test]
    fn store_walk_equals_arena_walk() {
        let dims = [3, 5, 6, 7];
        let n: usize = dims.iter().product();
        let v: Vec<u8> = (0..n * 3).map(|i| ((i * 7919) % 251) as u8).collect();
        let lf = LightField::new(dims, 3, Samples::U8(v)).unwrap();
        for rate in [Rate::Step(6.0), Rate::Lossless] {
            let opts = EncodeOptions {
                rate,
                chunk_nodes: 5,
                ..EncodeOptions::haar_tree()
            };
            let bytes = encode(&lf, &opts).unwrap().bytes;
            let dec = Decoder::new(&bytes).unwrap();
            let index = reader::scan(&bytes, &Limits::default(), false).unwrap();
            let h = &index.header;
            let mut nodes = vec![Node::default(); h.total_nodes as usize];
            let (mut vf, mut vi) = (Vec::new(), Vec::new());
            for info in &index.chunks {
                let cn = reader::decode_chunk(&bytes, h, info).unwrap();
                let base = match chunk_values(&cn, h, info.header.level, info.offset).unwrap() {
                    Coefs::F32(x) => {
                        vf.extend_from_slice(&x);
                        vf.len() - x.len()
                    }
                    Coefs::I32(x) => {
                        vi.extend_from_slice(&x);
                        vi.len() - x.len()
                    }
                };
                let (linked, _) = link_chunk(&cn, &info.header, h.channels, base as u64);
                let f = info.header.first_node as usize;
                nodes[f..f + linked.len()].copy_from_slice(&linked);
            }
            let chain = Chain::new(h);
            for i in 0..n {
                let t = [i / 210, (i / 42) % 5, (i / 7) % 6, i % 7];
                if rate == Rate::Lossless {
                    let a = chain.walk(
                        &Arrays {
                            nodes: &nodes,
                            vals: &vi,
                        },
                        t,
                    );
                    assert_eq!(a, dec.chain_i32(t), "{t:?}");
                } else {
                    let a = chain.walk(
                        &Arrays {
                            nodes: &nodes,
                            vals: &vf,
                        },
                        t,
                    );
                    assert_eq!(a, dec.chain_f32(t), "{t:?}");
                }
            }
        }
    }
}
