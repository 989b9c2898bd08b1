//! Quality layers (lfw §4.4): the quantisation indices split into bit-plane
//! refinements, one breadth-first tree of chunks per layer.
//!
//! With `K` layers and final step `Δ`, layer `k` holds the field at step
//! `Δ_k = Δ * 2^(K-1-k)`. The deadzone quantiser is embedded at power-of-two
//! steps (`floor(floor(|w|/Δ) / 2^s) = floor(|w| / (Δ 2^s))`), so the index
//! at layer `k` is `q_k = sign(q) * (|q| >> (K-1-k))` of the final index `q`:
//! layer 0 codes `q_0` itself, and layer `k >= 1` codes the one bit that
//! turns `q_{k-1}` into `q_k`: for a coefficient already significant
//! (`q_{k-1} != 0`) the refinement bit `r` as the value 1 (the sign is known),
//! for a newly significant one `sign(q) * r`. Zero values are not coded, so
//! a node whose refinements are all zero is pruned like any zero node.
//!
//! A prefix holds every complete layer and the coarse levels of the next, so
//! it is the stream at a coarse step plus a refinement of the coarse levels:
//! a prefix close to the size of a layer boundary is about as good as a full
//! encode of that size (issue 6). Each chunk still decodes on its own; the
//! decoder then combines the layers node by node (`layers::merge`) into the
//! single tree that the point queries walk.

use crate::decode::Coefs;
use crate::error::{Error, Result};
use crate::quant::Quantiser;
use crate::stream::chunk::{ChunkHeader, ChunkNodes, CHUNK_HEADER_LEN};
use crate::stream::header::{Header, Mode};
use crate::stream::reader::{ChunkInfo, StreamIndex};
use crate::stream::writer::{self, EncodeOptions, EncodeStats};
use crate::tree::{self, Layout};
use rayon::prelude::*;

/// Most quality layers a stream may declare (header byte 60): the coarsest
/// step is then `Δ * 2^15`, far coarser than any useful preview.
pub const MAX_LAYERS: usize = 16;

/// The minor version that introduced quality layers (lfw §3.1, §4.4): a
/// layered stream says at least this, so a 1.0 reader, which decodes layer
/// 0 and then rejects layer 1's root chunk, is told why.
pub const VERSION_MINOR_LAYERS: u16 = 1;

/// The layer count of header byte 60 (lfw §3.1): 0 and 1 both mean a
/// single layer; more than [`MAX_LAYERS`], or layers in lossless mode, is an
/// error.
pub(crate) fn parse_count(b: u8, mode: Mode) -> Result<usize> {
    let k = (b as usize).max(1);
    if k > MAX_LAYERS {
        return Err(Error::format(
            60,
            format!("{k} quality layers (at most {MAX_LAYERS})"),
        ));
    }
    if k > 1 && mode == Mode::Lossless {
        return Err(Error::format(60, "quality layers need lossy mode"));
    }
    Ok(k)
}

/// Checks the encoder's layer count: 1..=[`MAX_LAYERS`], more than 1 only lossy.
pub(crate) fn check_options(layers: usize, lossless: bool) -> Result<()> {
    if !(1..=MAX_LAYERS).contains(&layers) {
        return Err(Error::param(format!(
            "layers must be in 1..={MAX_LAYERS}, got {layers}"
        )));
    }
    if layers > 1 && lossless {
        return Err(Error::param(
            "quality layers need a lossy rate (not --lossless)",
        ));
    }
    Ok(())
}

/// The chunk-lazy readers (`stream::lazy`, `stream::incremental`) walk one
/// tree: a layered stream is an [`Error::Param`] there.
pub(crate) fn require_single(header: &Header) -> Result<()> {
    if header.layers > 1 {
        return Err(Error::param(format!(
            "this stream has {} quality layers (lfw §4.4): open it with the \
             in-memory decoder (lfw::decode::Decoder), the chunk-lazy readers \
             walk a single layer",
            header.layers
        )));
    }
    Ok(())
}

/// The value layer `k` of `layers` codes for the final index `q` (lfw §4.4).
#[inline]
pub fn layer_value(q: i32, k: usize, layers: usize) -> i32 {
    let s = (layers - 1 - k) as u32;
    let m = q.unsigned_abs();
    let sign = if q < 0 { -1 } else { 1 };
    if k == 0 {
        return sign * (m >> s) as i32;
    }
    let bit = ((m >> s) & 1) as i32;
    if m >> (s + 1) != 0 {
        bit
    } else {
        sign * bit
    }
}

/// The index after layer `k >= 1`, from the index `acc` after layer `k - 1`
/// and the layer's value `d` (0 where the layer has none): the inverse of
/// [`layer_value`], saturating on hostile values.
#[inline]
pub fn refine(acc: i64, d: i32) -> i64 {
    let d = d as i64;
    let lim = 1i64 << 40;
    (2 * acc + if acc != 0 { acc.signum() * d } else { d }).clamp(-lim, lim)
}

/// One layer of a quantised source, as the tree builder reads it.
struct LayerSource<'a, S: ?Sized> {
    src: &'a S,
    k: usize,
    layers: usize,
}

impl<S: tree::Source + ?Sized> tree::Source for LayerSource<'_, S> {
    fn channels(&self) -> usize {
        self.src.channels()
    }
    #[inline]
    fn value(&self, ch: usize, i: usize) -> i32 {
        layer_value(self.src.value(ch, i), self.k, self.layers)
    }
}

/// Writes header and chunks: one tree ([`writer::serialise`]) when
/// `header.layers <= 1`, else one tree per layer, chunk headers stamped with
/// their layer, the header's node and chunk counts summed over the layers.
pub(crate) fn serialise<S: tree::Source + ?Sized>(
    layout: &Layout,
    src: &S,
    header: &mut Header,
    opts: &EncodeOptions,
) -> Result<(Vec<u8>, EncodeStats)> {
    let layers = header.layers;
    if layers <= 1 {
        return writer::serialise(layout, src, header, opts);
    }
    let mut body = Vec::new();
    let mut total: Option<EncodeStats> = None;
    let mut layer_bytes = Vec::with_capacity(layers);
    let (mut nodes, mut chunks) = (0u64, 0u64);
    // The header's length (a disparity map makes it longer than 1.0's).
    let hl = header.to_bytes().len();
    for k in 0..layers {
        let mut h = header.clone();
        let (mut bytes, st) =
            writer::serialise(layout, &LayerSource { src, k, layers }, &mut h, opts)?;
        stamp_layer(&mut bytes[hl..], k)?;
        body.extend_from_slice(&bytes[hl..]);
        layer_bytes.push((hl + body.len()) as u64);
        nodes += h.total_nodes;
        chunks += h.total_chunks;
        total = Some(match total {
            None => st,
            Some(mut t) => {
                t.nodes_kept += st.nodes_kept;
                t.coefficients += st.coefficients;
                t.chunks += st.chunks;
                t
            }
        });
    }
    if chunks > u32::MAX as u64 {
        return Err(Error::param("too many chunks for one stream"));
    }
    header.total_nodes = nodes;
    header.total_chunks = chunks;
    header.version_minor = header.version_minor.max(VERSION_MINOR_LAYERS);
    // The header holds layer 0's steps (lfw §4.4): a reader that predates
    // layers decodes a prefix of layer 0 correctly and stops, with a format
    // error, at layer 1's root chunk.
    let coarse = (1u32 << (layers - 1)) as f32;
    let final_steps = header.steps;
    for s in header.steps.iter_mut().take(header.channels) {
        *s *= coarse;
    }
    let mut out = header.to_bytes();
    header.steps = final_steps;
    out.extend_from_slice(&body);
    let mut stats = total.ok_or_else(|| Error::param("no layers"))?;
    let n: usize = layout.dims().iter().product();
    stats.bytes = out.len() as u64;
    stats.bpp = 8.0 * out.len() as f64 / n as f64;
    stats.layer_bytes = layer_bytes;
    Ok((out, stats))
}

/// Sets the layer byte (and the header CRC) of every chunk in `chunks`,
/// a run of whole chunks as [`writer::serialise`] writes them.
fn stamp_layer(chunks: &mut [u8], k: usize) -> Result<()> {
    let mut o = 0usize;
    while o < chunks.len() {
        let b = chunks
            .get_mut(o..o + CHUNK_HEADER_LEN)
            .ok_or_else(|| Error::param("internal: partial chunk header"))?;
        let mut h = ChunkHeader::parse(b).ok_or_else(|| Error::param("internal: bad chunk"))?;
        h.layer = k;
        b.copy_from_slice(&h.to_bytes());
        o += CHUNK_HEADER_LEN + h.payload_len as usize;
    }
    Ok(())
}

/// Where a node stands in one layer while the layers are merged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum St {
    /// Its record is in chunk `.0` (index into the decoded chunks), node `.1`.
    Present(u32, u32),
    /// Known to be zero: pruned (its parent's child bit is clear) or a
    /// descendant of a pruned node.
    Zero,
    /// Not known: beyond the prefix, or lost.
    Unknown,
}

/// One decoded chunk of a layer, with what the merge looks up.
struct LayerChunk<'a> {
    info: &'a ChunkInfo,
    nodes: &'a ChunkNodes,
    /// First value of each node, and one past the last.
    val_start: Vec<usize>,
    /// Stream index (in its layer) of each node's first child.
    first_child: Vec<u64>,
}

/// The layers combined into one tree, in the form `Decoder` links:
/// synthetic chunk infos (level, node numbering, links) and their records
/// with dequantised values.
pub(crate) struct Merged {
    /// Synthetic chunks of the merged tree, in breadth-first order.
    pub(crate) infos: Vec<ChunkInfo>,
    /// Their records (values empty) and dequantised values.
    pub(crate) parts: Vec<Result<(ChunkNodes, Coefs)>>,
    /// Real chunks used and their nodes.
    pub(crate) chunks: u64,
    /// Nodes in the real chunks used.
    pub(crate) nodes: u64,
    /// Offsets of chunks lost to damage (salvage mode).
    pub(crate) lost: Vec<u64>,
    /// Leading layers whose nodes all arrived.
    pub(crate) layers_complete: usize,
    /// Levels complete in the first incomplete layer (all when complete).
    pub(crate) levels_complete: usize,
}

/// Nodes per synthetic chunk of the merged tree (the decoder links chunks
/// in parallel).
const MERGED_CHUNK: usize = 4096;

/// Combines the decoded chunks of a layered stream (lfw §4.4) into one tree.
///
/// Every node gets, per layer, a state: present, known zero, or unknown.
/// Its values are those of the deepest layer `j` up to which it is known
/// in every layer: `q_j` from [`refine`], dequantised at the header's step
/// (layer 0's) divided by `2^j`.
/// A node unknown in layer 0 has no values.
pub(crate) fn merge(
    header: &Header,
    index: &StreamIndex,
    decoded: Vec<Result<(ChunkNodes, Coefs)>>,
    salvage: bool,
) -> Result<Merged> {
    let k_layers = header.layers;
    let c = header.channels;
    let layout = header.layout();
    let levels = header.levels;
    let mut lost = Vec::new();
    // Per layer, the decoded chunks in stream order.
    let mut per: Vec<Vec<LayerChunk>> = (0..k_layers).map(|_| Vec::new()).collect();
    let decoded: Vec<Option<(ChunkNodes, Coefs)>> = decoded
        .into_iter()
        .zip(&index.chunks)
        .map(|(d, info)| match d {
            Ok(x) => Ok(Some(x)),
            Err(e) if salvage && matches!(e, Error::Checksum { .. } | Error::Format { .. }) => {
                lost.push(info.offset);
                Ok(None)
            }
            Err(e) => Err(e),
        })
        .collect::<Result<_>>()?;
    let (mut chunks, mut nodes) = (0u64, 0u64);
    for (info, d) in index.chunks.iter().zip(&decoded) {
        let Some((cn, _)) = d else { continue };
        let h = &info.header;
        let mut val_start = Vec::with_capacity(h.nodes as usize + 1);
        let mut first_child = Vec::with_capacity(h.nodes as usize);
        let (mut v, mut child) = (0usize, 1 + h.children_before);
        for j in 0..h.nodes as usize {
            val_start.push(v);
            first_child.push(child);
            v += cn.sig[j * c..(j + 1) * c]
                .iter()
                .map(|s| s.count_ones() as usize)
                .sum::<usize>();
            child += cn.masks[j].count_ones() as u64;
        }
        val_start.push(v);
        if v != cn.vals.len() {
            return Err(Error::format(
                info.offset,
                "chunk values disagree with its masks",
            ));
        }
        chunks += 1;
        nodes += h.nodes;
        per[h.layer.min(k_layers - 1)].push(LayerChunk {
            info,
            nodes: cn,
            val_start,
            first_child,
        });
    }
    if !salvage {
        for layer in &per {
            check_links(layer)?;
        }
        // A prefix holds whole layers and then a part of one: chunks of a
        // layer after one that is missing or incomplete mean a layer (or
        // its end) was cut out of the middle of the stream.
        let whole = per.iter().take_while(|l| layer_whole(l)).count();
        if let Some((k, l)) = per
            .iter()
            .enumerate()
            .skip(whole + 1)
            .find(|(_, l)| !l.is_empty())
        {
            let what = if per[whole].is_empty() {
                "missing"
            } else {
                "incomplete"
            };
            return Err(Error::format(
                l[0].info.offset,
                format!(
                    "quality layer {} follows layer {whole}, which is {what}: part of the \
                     stream was cut out (--salvage decodes the layers before the gap)",
                    k
                ),
            ));
        }
    }
    let locate = |k: usize, i: u64, level: usize| -> St {
        let lc = &per[k];
        let Some(p) = lc
            .partition_point(|x| x.info.header.first_node <= i)
            .checked_sub(1)
        else {
            return St::Unknown;
        };
        let h = &lc[p].info.header;
        if i < h.first_node + h.nodes && h.level == level {
            St::Present(p as u32, (i - h.first_node) as u32)
        } else {
            St::Unknown
        }
    };
    let steps: Vec<Vec<Quantiser>> = (0..k_layers)
        .map(|j| {
            // Layer j's step: the header's (layer 0's) halved j times, exact.
            let scale = 1.0 / (1u32 << j) as f32;
            (0..c)
                .map(|ch| Quantiser {
                    step: header.steps[ch] * scale,
                    offset: header.offset,
                })
                .collect()
        })
        .collect();
    // Weighted mode (lfw §3.3): each subband's step is divided by its weight.
    let weights = (header.mode == crate::stream::Mode::LossyWeighted)
        .then(|| crate::quant::cached_subband_weights(header.dims, header.wavelets))
        .transpose()?;
    // Breadth-first over the merged tree: per node its grid position and
    // its state in every layer (`k_layers` states per node).
    let mut pos: Vec<[usize; 4]> = vec![[0; 4]];
    let mut st: Vec<St> = (0..k_layers).map(|k| locate(k, 0, levels)).collect();
    let mut out = Merged {
        infos: Vec::new(),
        parts: Vec::new(),
        chunks,
        nodes,
        lost,
        layers_complete: 0,
        levels_complete: 0,
    };
    let mut next_index = 0u64;
    let mut children_total = 0u64;
    let mut level = levels;
    loop {
        // Blocks of nodes merge in parallel; their order is kept.
        let blocks: Vec<Block> = pos
            .par_chunks(MERGED_CHUNK)
            .zip(st.par_chunks(MERGED_CHUNK * k_layers))
            .map(|(p, s)| {
                let mut b = Block::default();
                for (t, ns) in p.iter().zip(s.chunks(k_layers)) {
                    let w = weights.as_ref().and_then(|w| w.get(level)).copied();
                    merge_node(
                        &per, &locate, &steps, w, &layout, level, levels, c, *t, ns, &mut b,
                    )?;
                }
                Ok(b)
            })
            .collect::<Result<_>>()?;
        pos = Vec::new();
        st = Vec::new();
        for b in blocks {
            let n = b.masks.len() as u64;
            out.infos.push(ChunkInfo {
                index: out.infos.len() as u64,
                offset: 0,
                header: ChunkHeader {
                    level,
                    first_node: next_index,
                    nodes: n,
                    children_before: children_total,
                    payload_len: 0,
                    raw_len: 0,
                    payload_crc: 0,
                    layer: 0,
                },
            });
            next_index += n;
            children_total += b.pos_below.len() as u64;
            pos.extend_from_slice(&b.pos_below);
            st.extend_from_slice(&b.st_below);
            out.parts.push(Ok((
                ChunkNodes {
                    masks: b.masks,
                    sig: b.sigs,
                    vals: Vec::new(),
                },
                Coefs::F32(b.vals),
            )));
        }
        if level <= 1 || pos.is_empty() {
            break;
        }
        level -= 1;
    }
    // Progress: a layer is complete when its nodes are its root and every
    // child its masks announce (lfw §4.3); then the levels of the next one.
    if out.lost.is_empty() {
        let done = per.iter().take_while(|l| layer_whole(l)).count();
        out.layers_complete = done;
        out.levels_complete = match per.get(done) {
            None => levels,
            Some(l) => l
                .iter()
                .map(|c| c.info.header.level)
                .min()
                .map_or(0, |m| levels - m),
        };
    }
    Ok(out)
}

/// Whether the chunks of one layer are the whole layer: its root and every
/// child its masks announce (lfw §4.3).
fn layer_whole(l: &[LayerChunk]) -> bool {
    let n: u64 = l.iter().map(|c| c.info.header.nodes).sum();
    let kids: u64 = l
        .iter()
        .flat_map(|c| &c.nodes.masks)
        .map(|m| m.count_ones() as u64)
        .sum();
    l.first().is_some_and(|c| c.info.header.first_node == 0) && n == kids + 1
}

/// The merged records of a run of nodes of one level, and their children.
#[derive(Default)]
struct Block {
    masks: Vec<u16>,
    sigs: Vec<u16>,
    vals: Vec<f32>,
    pos_below: Vec<[usize; 4]>,
    st_below: Vec<St>,
}

/// Merges one node (lfw §4.4): its values at the deepest known layer, and
/// its children that are present in some layer, with their states.
#[allow(clippy::too_many_arguments)]
fn merge_node(
    per: &[Vec<LayerChunk>],
    locate: &(impl Fn(usize, u64, usize) -> St + Sync),
    steps: &[Vec<Quantiser>],
    weights: Option<[f32; 16]>,
    layout: &Layout,
    level: usize,
    levels: usize,
    c: usize,
    t: [usize; 4],
    st: &[St],
    out: &mut Block,
) -> Result<()> {
    let k_layers = st.len();
    let depth = st
        .iter()
        .position(|s| *s == St::Unknown)
        .unwrap_or(k_layers);
    let slots = layout.child_slots(level, t);
    let allowed = (tree::subbands(layout.high_mask(level, t)) & !1) | u16::from(level == levels);
    let mut union_mask = 0u16;
    for (k, s) in st.iter().enumerate() {
        if let St::Present(p, j) = *s {
            let lc = &per[k][p as usize];
            let j = j as usize;
            let m = lc.nodes.masks[j];
            if m & !slots != 0
                || lc.nodes.sig[j * c..(j + 1) * c]
                    .iter()
                    .any(|&x| x & !allowed != 0)
            {
                return Err(Error::format(
                    lc.info.offset,
                    "layer node with a child or coefficient that does not exist",
                ));
            }
            union_mask |= m;
        }
    }
    // Values: q_(depth-1) of every subband coded in a known layer. `ch`
    // indexes the steps, the masks and the values of every layer.
    #[allow(clippy::needless_range_loop)]
    for ch in 0..c {
        let mut sig = 0u16;
        if depth > 0 {
            let mut union_sig = 0u16;
            for (k, s) in st.iter().enumerate().take(depth) {
                if let St::Present(p, j) = *s {
                    union_sig |= per[k][p as usize].nodes.sig[j as usize * c + ch];
                }
            }
            let q = &steps[depth - 1][ch];
            let mut m = union_sig;
            while m != 0 {
                let b = m.trailing_zeros();
                m &= m - 1;
                let mut acc = 0i64;
                for (k, s) in st.iter().enumerate().take(depth) {
                    let d = match *s {
                        St::Present(p, j) => layer_val(&per[k][p as usize], j as usize, c, ch, b),
                        _ => 0,
                    };
                    acc = if k == 0 { d as i64 } else { refine(acc, d) };
                }
                if acc != 0 {
                    sig |= 1 << b;
                    let qi = acc.clamp(-(1 << 30), 1 << 30) as i32;
                    let w = weights.map_or(1.0, |r| r[b as usize]);
                    let qb = Quantiser {
                        step: q.step / w,
                        offset: q.offset,
                    };
                    out.vals.push(qb.dequantise(qi));
                }
            }
        }
        out.sigs.push(sig);
    }
    // Children present in some layer.
    let mut mask = 0u16;
    let mut m = union_mask;
    let mut cst = [St::Unknown; MAX_LAYERS];
    while m != 0 {
        let cs = m.trailing_zeros();
        m &= m - 1;
        let mut any = false;
        for (k, s) in st.iter().enumerate() {
            cst[k] = match *s {
                St::Present(p, j) => {
                    let lc = &per[k][p as usize];
                    let nm = lc.nodes.masks[j as usize];
                    if nm & (1 << cs) == 0 {
                        St::Zero
                    } else {
                        let i = lc.first_child[j as usize]
                            + (nm & ((1u16 << cs) - 1)).count_ones() as u64;
                        let x = locate(k, i, level - 1);
                        any |= matches!(x, St::Present(..));
                        x
                    }
                }
                other => other,
            };
        }
        if any {
            mask |= 1 << cs;
            out.pos_below.push(layout.child(level, t, cs as u8));
            out.st_below.extend_from_slice(&cst[..k_layers]);
        }
    }
    out.masks.push(mask);
    Ok(())
}

/// Value of subband `b` of channel `ch` of node `j` of a layer chunk (0 when not coded).
#[inline]
fn layer_val(lc: &LayerChunk, j: usize, c: usize, ch: usize, b: u32) -> i32 {
    let sig = &lc.nodes.sig[j * c..(j + 1) * c];
    if sig[ch] & (1 << b) == 0 {
        return 0;
    }
    let p = lc.val_start[j]
        + sig[..ch]
            .iter()
            .map(|s| s.count_ones() as usize)
            .sum::<usize>()
        + (sig[ch] & ((1u16 << b) - 1)).count_ones() as usize;
    lc.nodes.vals.get(p).copied().unwrap_or(0)
}

/// The link checks of one layer's chunks (lfw §4.3), as the single-layer
/// decoder makes them: children counts carry over, each level starts at
/// the node after its parents' children.
fn check_links(layer: &[LayerChunk]) -> Result<()> {
    let mut expect_cb: Option<u64> = None;
    let mut level_first_cb: Option<(usize, u64)> = None;
    for lc in layer {
        let h = &lc.info.header;
        if expect_cb.is_some_and(|cb| cb != h.children_before) {
            return Err(Error::format(
                lc.info.offset,
                "children count disagrees with the previous chunk",
            ));
        }
        match level_first_cb {
            Some((l, cb)) if l != h.level && h.first_node != cb + 1 => {
                return Err(Error::format(
                    lc.info.offset,
                    "level starts at the wrong node",
                ));
            }
            Some((l, _)) if l == h.level => {}
            _ => level_first_cb = Some((h.level, h.children_before)),
        }
        let children: u64 = lc.nodes.masks.iter().map(|m| m.count_ones() as u64).sum();
        expect_cb = Some(h.children_before + children);
    }
    Ok(())
}
