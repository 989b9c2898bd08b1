//! Point queries (single-chain traversal, paper eqs. 21-22), region and whole-field decode.
//!
//! [`Decoder`] reads a `.lfw` stream, or any prefix of one, from a byte
//! slice: it parses the chunk index ([`stream::reader::scan`]), decodes
//! every complete chunk on its own ([`stream::reader::decode_chunk`]) and
//! links the nodes into arrays that a query walks by pointer chasing.
//! Missing nodes (pruned, beyond the prefix, or in a damaged chunk in
//! salvage mode) contribute zero (lfw §6).

use crate::error::{Error, Result};
use crate::field::{Geometry, LightField, RaySource, SampleType, Samples};
use crate::quant::Quantiser;
use crate::stream::chunk::{ChunkHeader, ChunkNodes};
use crate::stream::colour;
use crate::stream::header::{Colour, Header, Mode};
use crate::stream::reader::{self, StreamIndex};
use crate::stream::Limits;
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
    /// Byte offsets of the chunks lost to damage (salvage mode).
    pub lost_chunks: Vec<u64>,
}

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

/// Where a chain walk finds its nodes: the arrays of [`Decoder`], or chunks
/// decoded on demand (`stream::lazy`). One query engine, several stores.
pub(crate) trait NodeStore<T> {
    /// Calls `f` with node `i` (stream index, expected at level `level`)
    /// and the store's values from the node's first one on; `None` when the
    /// node is not available (pruned, beyond a prefix, lost, or at another level).
    fn with_node<R>(&self, i: usize, level: usize, f: impl FnOnce(&Node, &[T]) -> R) -> Option<R>;
}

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
pub(crate) fn chunk_values(nodes: &ChunkNodes, header: &Header, offset: u64) -> Result<Coefs> {
    if header.mode == Mode::Lossless {
        if let Some(v) = nodes.vals.iter().find(|v| v.unsigned_abs() > 1 << 26) {
            return Err(Error::format(
                offset,
                format!("lossless value {v} out of range"),
            ));
        }
        Ok(Coefs::I32(nodes.vals.clone()))
    } else {
        Ok(Coefs::F32(dequantise(nodes, header)))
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

/// A decoder over a `.lfw` stream (or a prefix of one) held in memory.
/// `Send + Sync`: share it between threads by reference.
#[derive(Clone, Debug)]
pub struct Decoder {
    header: Header,
    layout: Layout,
    nodes: Vec<Node>,
    coefs: Coefs,
    usage: Usage,
    chain: Chain,
}

/// What a chain walk needs besides the nodes: per-level constants and the
/// header fields of the final colour transform.
#[derive(Clone, Debug)]
pub(crate) struct Chain {
    header: Header,
    /// `scale[l] = 2^(-a_l / 2)`, `a_l` = axes split at level `l` (Haar synthesis gain).
    scale: Vec<f32>,
    /// `cum[l] = scale[1] * ... * scale[l]`.
    cum: Vec<f32>,
    split: Vec<u8>,
}

impl Decoder {
    /// Opens a stream or any prefix of one that holds the header.
    pub fn new(bytes: &[u8]) -> Result<Decoder> {
        Self::with_options(bytes, DecodeOptions::default())
    }

    /// Opens with explicit limits and salvage mode.
    pub fn with_options(bytes: &[u8], opts: DecodeOptions) -> Result<Decoder> {
        let index = reader::scan(bytes, &opts.limits, opts.salvage)?;
        Self::from_index(bytes, index, opts)
    }

    /// Decodes every chunk of a parsed index and links the nodes.
    fn from_index(bytes: &[u8], index: StreamIndex, opts: DecodeOptions) -> Result<Decoder> {
        let header = index.header.clone();
        let layout = header.layout();
        let c = header.channels;
        let lossless = header.mode == Mode::Lossless;
        let decoded: Vec<Result<(ChunkNodes, Coefs)>> = index
            .chunks
            .par_iter()
            .map(|info| {
                let nodes = reader::decode_chunk(bytes, &header, info)?;
                let vals = chunk_values(&nodes, &header, info.offset)?;
                Ok((nodes, vals))
            })
            .collect();
        let end = index
            .chunks
            .last()
            .map_or(0, |ch| ch.header.first_node + ch.header.nodes);
        let mut nodes = vec![Node::default(); end as usize];
        let mut coefs = if lossless {
            Coefs::I32(Vec::new())
        } else {
            Coefs::F32(Vec::new())
        };
        let mut usage = Usage {
            bytes: index.bytes_used,
            ..Usage::default()
        };
        let mut expect_cb: Option<u64> = None;
        let mut level_first_cb: Option<(usize, u64)> = None;
        let mut min_level = header.levels + 1;
        for (info, d) in index.chunks.iter().zip(decoded) {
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
            min_level = min_level.min(h.level);
            let base = match (&mut coefs, vals) {
                (Coefs::F32(all), Coefs::F32(v)) => {
                    let b = all.len() as u64;
                    all.extend_from_slice(&v);
                    b
                }
                (Coefs::I32(all), Coefs::I32(v)) => {
                    let b = all.len() as u64;
                    all.extend_from_slice(&v);
                    b
                }
                _ => unreachable!("one coefficient type per stream"),
            };
            let (linked, children) = link_chunk(&cn, h, c, base);
            let first = h.first_node as usize;
            nodes[first..first + linked.len()].copy_from_slice(&linked);
            expect_cb = Some(children);
            usage.chunks += 1;
            usage.nodes += h.nodes;
        }
        usage.complete = index.complete && usage.lost_chunks.is_empty();
        usage.levels_complete = if usage.complete {
            header.levels
        } else {
            // Levels strictly above the finest one seen are complete (when nothing was lost).
            if usage.lost_chunks.is_empty() && min_level <= header.levels {
                header.levels - min_level
            } else {
                0
            }
        };
        Ok(Decoder {
            chain: Chain::new(&header),
            header,
            layout,
            nodes,
            coefs,
            usage,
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

    /// The values of the `channels` channels of sample `idx` (the
    /// reconstruction clamped to the sample range, not rounded), by walking
    /// the single chain of nodes whose support holds it (eqs. 21-22).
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
        match &self.coefs {
            Coefs::F32(v) => {
                let s = self.chain.walk_f32(
                    &Arrays {
                        nodes: &self.nodes,
                        vals: v,
                    },
                    idx,
                );
                self.chain.finish_f32(s, out);
            }
            Coefs::I32(v) => {
                let s = self.chain.walk_i32(
                    &Arrays {
                        nodes: &self.nodes,
                        vals: v,
                    },
                    idx,
                );
                self.chain.finish_i32(s, out);
            }
        }
    }
}

/// The in-memory store of [`Decoder`]: all nodes in one array, all values in another.
struct Arrays<'a, T> {
    nodes: &'a [Node],
    vals: &'a [T],
}

impl<T> NodeStore<T> for Arrays<'_, T> {
    #[inline]
    fn with_node<R>(&self, i: usize, _level: usize, f: impl FnOnce(&Node, &[T]) -> R) -> Option<R> {
        let nd = self.nodes.get(i)?;
        Some(f(nd, self.vals.get(nd.coef as usize..)?))
    }
}

impl Chain {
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
            scale,
            cum,
            split,
        }
    }

    /// The root's DC values (a pyramid of 0 levels).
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

    /// Top-down walk for the float (orthonormal Haar) pyramid: returns the
    /// transformed-domain value of every channel at `idx`.
    #[inline]
    pub(crate) fn walk_f32(&self, store: &impl NodeStore<f32>, idx: [usize; 4]) -> [f32; 4] {
        let c = self.header.channels;
        let mut l = self.header.levels;
        if l == 0 {
            return self.root_only(store);
        }
        let mut s = [0f32; 4];
        let mut node = Some(0usize);
        while l >= 1 {
            let Some(ni) = node else { break };
            let slot = slot_of(idx, l);
            let scale = self.scale[l];
            let next = store.with_node(ni, l, |nd, vals| {
                let mut p = 0;
                for (ch, sc) in s.iter_mut().enumerate().take(c) {
                    let mut acc = *sc;
                    let mut m = nd.sig[ch];
                    while m != 0 {
                        let b = m.trailing_zeros();
                        m &= m - 1;
                        let v = vals.get(p).copied().unwrap_or(0.0);
                        p += 1;
                        if (b & slot).count_ones() & 1 == 0 {
                            acc += v;
                        } else {
                            acc -= v;
                        }
                    }
                    *sc = acc * scale;
                }
                child(nd, slot)
            });
            let Some(next) = next else { break };
            node = next;
            l -= 1;
        }
        if l >= 1 {
            for sc in s.iter_mut() {
                *sc *= self.cum[l];
            }
        }
        s
    }

    /// Top-down walk for the integer S-transform pyramid: per level, the
    /// inverse of every split axis in the order 3, 2, 1, 0 on the node's
    /// 2 x .. x 2 block, keeping the half that holds `idx` (bit-exact with
    /// the full inverse).
    #[inline]
    pub(crate) fn walk_i32(&self, store: &impl NodeStore<i32>, idx: [usize; 4]) -> [i32; 4] {
        let c = self.header.channels;
        let levels = self.header.levels;
        if levels == 0 {
            return self.root_only(store);
        }
        let mut s = [0i32; 4];
        let mut node = Some(0usize);
        for l in (1..=levels).rev() {
            // A missing node has zero details: the S-transform inverse then
            // copies the scaling value down unchanged.
            let Some(ni) = node else { break };
            let slot = slot_of(idx, l) as u8;
            let split = self.split[l];
            let next = store.with_node(ni, l, |nd, vals| {
                let mut p = 0;
                for (ch, sc) in s.iter_mut().enumerate().take(c) {
                    let mut blk = [0i32; 16];
                    blk[0] = *sc;
                    let mut m = nd.sig[ch];
                    while m != 0 {
                        let b = m.trailing_zeros() as usize;
                        m &= m - 1;
                        blk[b] = vals.get(p).copied().unwrap_or(0);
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
                child(nd, slot as u32)
            });
            let Some(next) = next else { break };
            node = next;
        }
        s
    }

    /// Inverse colour transform, centre, clamp (lfw §3.2).
    #[inline]
    pub(crate) fn finish_f32(&self, s: [f32; 4], out: &mut [f32]) {
        let c = self.header.channels;
        let centre = self.header.centre();
        let mut v = s;
        if self.header.colour == Colour::Orthonormal {
            let rgb = colour::ortho_inverse([s[0], s[1], s[2]]);
            v[..3].copy_from_slice(&rgb);
        }
        let peak = self.header.sample_type.peak() as f32;
        for (o, x) in out.iter_mut().zip(v).take(c) {
            let y = x + centre;
            *o = if self.header.sample_type == SampleType::F32 {
                y
            } else {
                y.clamp(0.0, peak)
            };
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

/// Stream index of the child of `nd` in `slot`, if it has one.
#[inline]
fn child(nd: &Node, slot: u32) -> Option<usize> {
    if nd.mask & (1 << slot) == 0 || nd.first_child == u32::MAX {
        return None;
    }
    Some(nd.first_child as usize + (nd.mask & ((1u16 << slot) - 1)).count_ones() as usize)
}

impl Decoder {
    /// Positions of the reachable nodes: `(level, grid index)` per stream
    /// index, `None` where unreachable (lfw §5.3). Fails on a child bit for
    /// a child that does not exist.
    fn positions(&self) -> Result<Vec<Option<(u8, u64)>>> {
        let mut pos: Vec<Option<(u8, u64)>> = vec![None; self.nodes.len()];
        if let Some(p) = pos.first_mut() {
            *p = Some((self.header.levels as u8, 0));
        }
        for i in 0..self.nodes.len() {
            let Some((l, g)) = pos[i] else { continue };
            let nd = self.nodes[i];
            let l = l as usize;
            if l < 2 || nd.mask == 0 {
                continue;
            }
            let t = tree::unravel(g, self.layout.grid(l));
            if nd.mask & !self.layout.child_slots(l, t) != 0 {
                return Err(Error::format(
                    0,
                    format!("node {i}: child bit for a child that does not exist"),
                ));
            }
            let pg = self.layout.grid(l - 1);
            let mut m = nd.mask;
            let mut r = 0usize;
            while m != 0 {
                let c = m.trailing_zeros() as u8;
                m &= m - 1;
                let ci = nd.first_child as usize + r;
                r += 1;
                if nd.first_child != u32::MAX && ci < pos.len() && ci > i {
                    pos[ci] = Some(((l - 1) as u8, tree::ravel(self.layout.child(l, t, c), pg)));
                }
            }
        }
        Ok(pos)
    }

    /// The whole field in the transform domain, by placing every available
    /// coefficient and running the inverse transform (lfw §6.1).
    fn planes<T: Copy + Default + Send + Sync>(
        &self,
        vals: &[T],
        inverse: impl Fn(&mut [T], [usize; 4], [Wavelet; 4]) -> Result<()> + Sync,
    ) -> Result<Vec<T>> {
        let n: usize = self.header.dims.iter().product();
        let c = self.header.channels;
        let pos = self.positions()?;
        let mut planes = vec![T::default(); n * c];
        planes
            .par_chunks_mut(n)
            .enumerate()
            .try_for_each(|(ch, plane)| -> Result<()> {
                for (nd, p) in self.nodes.iter().zip(&pos) {
                    let Some((l, g)) = *p else { continue };
                    let l = l as usize;
                    let t = tree::unravel(g, self.layout.grid(l));
                    let root = if l == self.header.levels { 1 } else { 0 };
                    let allowed = (tree::subbands(self.layout.high_mask(l, t)) & !1) | root;
                    let mut q = nd.coef as usize
                        + nd.sig[..ch]
                            .iter()
                            .map(|s| s.count_ones() as usize)
                            .sum::<usize>();
                    let mut m = nd.sig[ch];
                    if m & !allowed != 0 {
                        return Err(Error::format(
                            0,
                            "coefficient for a subband that does not exist",
                        ));
                    }
                    while m != 0 {
                        let s = m.trailing_zeros() as u8;
                        m &= m - 1;
                        plane[self.layout.coef_index(l, t, s)] = vals[q];
                        q += 1;
                    }
                }
                inverse(plane, self.header.dims, self.header.axis_wavelets())
            })?;
        Ok(planes)
    }

    /// The whole field as interleaved f32 values, clamped to the sample
    /// range but not rounded (what [`query`](Self::query) returns per sample).
    pub fn decode_values(&self) -> Result<Vec<f32>> {
        let n: usize = self.header.dims.iter().product();
        let c = self.header.channels;
        let mut out = vec![0f32; n * c];
        match &self.coefs {
            Coefs::F32(v) => {
                let planes = self.planes(v, transform::inverse_f32)?;
                out.par_chunks_mut(c * 4096).enumerate().for_each(|(b, o)| {
                    for (j, oo) in o.chunks_mut(c).enumerate() {
                        let i = b * 4096 + j;
                        let mut s = [0f32; 4];
                        for (ch, x) in s.iter_mut().enumerate().take(c) {
                            *x = planes[ch * n + i];
                        }
                        self.chain.finish_f32(s, oo);
                    }
                });
            }
            Coefs::I32(v) => {
                let planes = self.planes(v, transform::inverse_i32)?;
                out.par_chunks_mut(c * 4096).enumerate().for_each(|(b, o)| {
                    for (j, oo) in o.chunks_mut(c).enumerate() {
                        let i = b * 4096 + j;
                        let mut s = [0i32; 4];
                        for (ch, x) in s.iter_mut().enumerate().take(c) {
                            *x = planes[ch * n + i];
                        }
                        self.chain.finish_i32(s, oo);
                    }
                });
            }
        }
        Ok(out)
    }

    /// The whole field in its original sample type (rounded and clamped),
    /// through the inverse transform.
    pub fn decode_field(&self) -> Result<LightField> {
        let v = self.decode_values()?;
        let lf = LightField::new(
            self.header.dims,
            self.header.channels,
            Samples::from_f32(self.header.sample_type, &v),
        )?;
        lf.with_geometry(self.header.geometry)
    }

    /// The box `lo..hi` (half-open per axis) as a field of its own, with the
    /// geometry of those samples, by point queries in parallel (Haar only).
    pub fn decode_region(&self, lo: [usize; 4], hi: [usize; 4]) -> Result<LightField> {
        let d = self.header.dims;
        if (0..4).any(|k| lo[k] >= hi[k] || hi[k] > d[k]) {
            return Err(Error::param(format!(
                "bad region {lo:?}..{hi:?} for dims {d:?}"
            )));
        }
        if self.header.wavelets != [Wavelet::Haar; 2] {
            return Err(Error::param("decode_region needs a Haar stream"));
        }
        let c = self.header.channels;
        let rd = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], hi[3] - lo[3]];
        let count: usize = rd.iter().product();
        crate::field::checked_len(rd, c)?;
        let mut out = vec![0f32; count * c];
        // Rows of the box (fixed x1, x2, d1) in parallel; each walks the
        // chains once per row, sharing the coarse part of the walk.
        let row = rd[3];
        out.par_chunks_mut(row * c).enumerate().for_each(|(r, o)| {
            let i2 = r % rd[2];
            let i1 = (r / rd[2]) % rd[1];
            let i0 = r / (rd[2] * rd[1]);
            for (j, oo) in o.chunks_mut(c).enumerate() {
                self.query_in_range([lo[0] + i0, lo[1] + i1, lo[2] + i2, lo[3] + j], oo);
            }
        });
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

/// Dequantised values of a chunk, with the step of each value's channel.
fn dequantise(nodes: &ChunkNodes, header: &Header) -> Vec<f32> {
    let c = header.channels;
    let q: Vec<Quantiser> = (0..c)
        .map(|ch| Quantiser {
            step: header.steps[ch],
            offset: header.offset,
        })
        .collect();
    let mut out = Vec::with_capacity(nodes.vals.len());
    let mut p = 0usize;
    for sig in nodes.sig.chunks(c) {
        for (ch, s) in sig.iter().enumerate() {
            for _ in 0..s.count_ones() {
                out.push(q[ch].dequantise(nodes.vals[p]));
                p += 1;
            }
        }
    }
    out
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
    fn sample(&self, idx: [usize; 4], out: &mut [f32]) {
        let d = self.header.dims;
        let i = [0, 1, 2, 3].map(|k| idx[k].min(d[k] - 1));
        self.query_in_range(i, out);
    }
}
