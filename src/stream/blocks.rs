//! Code-blocks of a version 2 stream (lfw §9.2-§9.4): where they lie in
//! the coefficient planes, and their bit-plane coder.
//!
//! One function (`code_block`) is both the encoder and the decoder, as
//! in [`crate::stream::entropy`], so that the two cannot drift apart: the
//! encoder passes the true magnitudes and records, after every pass, the
//! truncation state and the decrease in squared error; the decoder passes
//! none and stops after the passes it has bytes for.

use crate::stream::entropy::{BitIo, Context, Decoder, Encoder};
use crate::transform;

/// Block side on the camera axes (lfw §9.2).
pub const CAMERA_SIDE: usize = 4;
/// Block side on the pixel axes (lfw §9.2).
pub const PIXEL_SIDE: usize = 64;
/// Most bit-planes of a block: magnitudes stay below `2^30` (lfw §3.3).
pub const MAX_PLANES: u32 = 31;

/// One code-block: a box of one channel's coefficient plane.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockDesc {
    /// Channel.
    pub ch: u8,
    /// Level `m` of the block (lfw §9.2): `levels + 1` for the DC block.
    pub level: u8,
    /// First coefficient on each axis.
    pub lo: [u32; 4],
    /// Extent on each axis (each >= 1).
    pub ext: [u32; 4],
}

impl BlockDesc {
    /// Coefficients in the block.
    pub fn len(&self) -> usize {
        self.ext.iter().map(|&e| e as usize).product()
    }

    /// Whether the block is empty (never: extents are >= 1).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Passes of a block with `planes` bit-planes (lfw §9.4).
    pub fn passes(planes: u32) -> u32 {
        if planes == 0 {
            0
        } else {
            3 * planes - 2
        }
    }
}

/// Segments of one axis of length `n` with block side `side` (lfw §9.2):
/// `(start, end, band level)` with level 0 for the merged low corner.
fn segments(n: usize, side: usize) -> Vec<(usize, usize, usize)> {
    let mut g = vec![n];
    while *g.last().unwrap_or(&1) > 1 {
        let m = g[g.len() - 1];
        g.push(m.div_ceil(2));
    }
    // g[j] = G_j; band j = [g[j], g[j-1]).
    let mut corner = 1;
    for &e in g.iter().rev() {
        if e <= side {
            corner = e;
        }
    }
    let mut out = vec![(0, corner, 0)];
    for j in (1..g.len()).rev() {
        if g[j - 1] > side {
            out.push((g[j], g[j - 1], j));
        }
    }
    out
}

/// Band level of position `x` on an axis of length `n` (0 for band 0,
/// the last low coefficient; else the level `j` of `[G_j, G_{j-1})`).
pub(crate) fn band_level(n: usize, x: usize) -> usize {
    if x == 0 {
        return 0;
    }
    let mut hi = n;
    let mut j = 1;
    loop {
        let lo = hi.div_ceil(2);
        if x >= lo {
            return j;
        }
        hi = lo;
        j += 1;
    }
}

/// The pieces of an axis of length `n` with block side `side` (lfw
/// §9.2): `(segment index, piece index, start, extent)`, in order; they
/// partition the axis.
fn pieces(n: usize, side: usize) -> Vec<(usize, usize, usize, usize)> {
    let mut v = Vec::new();
    for (si, &(a, b, _)) in segments(n, side).iter().enumerate() {
        let mut s = a;
        let mut pi = 0;
        while s < b {
            let e = (b - s).min(side);
            v.push((si, pi, s, e));
            s += e;
            pi += 1;
        }
    }
    v
}

/// Where the pieces of the first axis (of length `n`) start, then `n`:
/// every block's first-axis extent is one of these intervals, in every
/// channel and level.
pub(crate) fn first_axis_cuts(n: usize) -> Vec<usize> {
    let mut cuts: Vec<usize> = pieces(n, CAMERA_SIDE).iter().map(|p| p.2).collect();
    cuts.push(n);
    cuts
}

/// Every code-block of a field of `dims` with `channels` channels, in
/// block order (lfw §9.2).
pub fn blocks(dims: [usize; 4], channels: usize) -> Vec<BlockDesc> {
    let levels = transform::levels(dims);
    let sides = [CAMERA_SIDE, CAMERA_SIDE, PIXEL_SIDE, PIXEL_SIDE];
    let pieces: Vec<Vec<(usize, usize, usize, usize)>> =
        (0..4).map(|k| pieces(dims[k], sides[k])).collect();
    let mut keyed = Vec::new();
    for ch in 0..channels {
        for p0 in &pieces[0] {
            for p1 in &pieces[1] {
                for p2 in &pieces[2] {
                    for p3 in &pieces[3] {
                        let ps = [p0, p1, p2, p3];
                        let m = (0..4)
                            .map(|k| band_level(dims[k], ps[k].2))
                            .filter(|&j| j > 0)
                            .min()
                            .unwrap_or(levels + 1);
                        let key = (
                            std::cmp::Reverse(m),
                            ch,
                            [ps[0].0, ps[1].0, ps[2].0, ps[3].0],
                            [ps[0].1, ps[1].1, ps[2].1, ps[3].1],
                        );
                        let d = BlockDesc {
                            ch: ch as u8,
                            level: m as u8,
                            lo: ps.map(|p| p.2 as u32),
                            ext: ps.map(|p| p.3 as u32),
                        };
                        keyed.push((key, d));
                    }
                }
            }
        }
    }
    keyed.sort_by_key(|a| a.0);
    keyed.into_iter().map(|(_, d)| d).collect()
}

/// Copies block `b` out of plane `plane` (C order of `dims`) into `out`.
pub fn gather<T: Copy>(plane: &[T], dims: [usize; 4], b: &BlockDesc, out: &mut Vec<T>) {
    out.clear();
    let st = [dims[1] * dims[2] * dims[3], dims[2] * dims[3], dims[3]];
    let [l0, l1, l2, l3] = b.lo.map(|v| v as usize);
    let [e0, e1, e2, e3] = b.ext.map(|v| v as usize);
    for i0 in l0..l0 + e0 {
        for i1 in l1..l1 + e1 {
            for i2 in l2..l2 + e2 {
                let o = i0 * st[0] + i1 * st[1] + i2 * st[2] + l3;
                out.extend_from_slice(&plane[o..o + e3]);
            }
        }
    }
}

/// Writes `vals` (block `b`'s coefficients in C order) into `plane`.
pub fn scatter<T: Copy>(plane: &mut [T], dims: [usize; 4], b: &BlockDesc, vals: &[T]) {
    let st = [dims[1] * dims[2] * dims[3], dims[2] * dims[3], dims[3]];
    let [l0, l1, l2, l3] = b.lo.map(|v| v as usize);
    let [e0, e1, e2, e3] = b.ext.map(|v| v as usize);
    let mut r = vals.chunks_exact(e3);
    for i0 in l0..l0 + e0 {
        for i1 in l1..l1 + e1 {
            for i2 in l2..l2 + e2 {
                let o = i0 * st[0] + i1 * st[1] + i2 * st[2] + l3;
                if let Some(row) = r.next() {
                    plane[o..o + e3].copy_from_slice(row);
                }
            }
        }
    }
}

// Flags per coefficient.
/// Flag bit: the coefficient is significant.
pub(crate) const SIG: u8 = 1;
const VISITED: u8 = 2;
const REFINED: u8 = 4;
const NEG: u8 = 8;

const SIG_CTX: usize = 33;
const SIGN_CTX: usize = 27;
const REF_CTX: usize = 3;

/// The contexts of one block (lfw §9.4), all new at the block's start.
struct Models {
    sig: [Context; SIG_CTX],
    sign: [Context; SIGN_CTX],
    refine: [Context; REF_CTX],
    run: Context,
}

impl Models {
    fn new() -> Self {
        Models {
            sig: [Context::new(); SIG_CTX],
            sign: [Context::new(); SIGN_CTX],
            refine: [Context::new(); REF_CTX],
            run: Context::new(),
        }
    }
}

/// What the coder tells its caller as it goes.
pub(crate) trait Observer {
    /// Coefficient `i` became significant at plane `p`.
    fn significant(&mut self, i: usize, p: u32);
    /// Coefficient `i` had bit `p` refined.
    fn refined(&mut self, i: usize, p: u32);
    /// A pass ended.
    fn pass_end<I: BitIo>(&mut self, io: &I);
}

/// The state a block's coder keeps: known magnitude bits, flags, per
/// coefficient the lowest plane its magnitude is known to, and its
/// neighbourhood word (see [`NB_BIAS`]).
pub(crate) struct BlockState {
    /// Extents of the block.
    pub ext: [usize; 4],
    /// Magnitude bits known so far (the encoder's truth is separate).
    pub mag: Vec<u32>,
    /// Flags (significant, visited, refined, negative).
    pub flags: Vec<u8>,
    /// Lowest plane each significant coefficient is known to.
    pub plane: Vec<u8>,
    /// Per coefficient: its significant neighbours and their sign sums,
    /// kept up to date as coefficients become significant, so a context
    /// costs one load instead of twelve.
    nb: Vec<u32>,
}

// Neighbourhood word: counts of significant neighbours along d2 (bits
// 0-1), d1 (2-3), diagonal (4-6), camera (7-9), then the sign sums plus a
// bias: d2 (10-12, +2), d1 (13-15, +2), camera (16-19, +4).
const NB_H: u32 = 1;
const NB_V: u32 = 1 << 2;
const NB_D: u32 = 1 << 4;
const NB_K: u32 = 1 << 7;
const NB_SH: u32 = 1 << 10;
const NB_SV: u32 = 1 << 13;
const NB_SK: u32 = 1 << 16;
/// The word of a coefficient with no significant neighbour.
const NB_BIAS: u32 = 2 * NB_SH + 2 * NB_SV + 4 * NB_SK;
/// The count bits: nonzero when any neighbour is significant.
const NB_ANY: u32 = (1 << 10) - 1;

impl BlockState {
    /// A block of `ext` with nothing known.
    pub fn new(ext: [usize; 4]) -> Self {
        let n = ext.iter().product();
        BlockState {
            ext,
            mag: vec![0; n],
            flags: vec![0; n],
            plane: vec![0; n],
            nb: vec![NB_BIAS; n],
        }
    }

    /// This state emptied for a block of `ext`, its buffers kept: a fresh
    /// allocation per block costs page faults and zeroing on every block.
    pub fn reset(&mut self, ext: [usize; 4]) {
        let n = ext.iter().product();
        self.ext = ext;
        for (v, fill) in [(&mut self.mag, 0), (&mut self.nb, NB_BIAS)] {
            v.clear();
            v.resize(n, fill);
        }
        for v in [&mut self.flags, &mut self.plane] {
            v.clear();
            v.resize(n, 0);
        }
    }

    /// Whether coefficient `i` is negative.
    pub fn negative(&self, i: usize) -> bool {
        self.flags[i] & NEG != 0
    }

    /// Whether coefficient `i` is significant.
    pub fn significant(&self, i: usize) -> bool {
        self.flags[i] & SIG != 0
    }

    /// Marks coefficient `i` at `pos` significant at plane `p` with its
    /// sign, and tells its neighbours.
    #[inline(always)]
    fn set_significant(&mut self, i: usize, pos: [usize; 4], st: [usize; 3], neg: bool, p: u32) {
        self.flags[i] |= SIG | if neg { NEG } else { 0 };
        self.mag[i] = 1;
        self.plane[i] = p as u8;
        let [e0, e1, e2, e3] = self.ext;
        let [i0, i1, i2, i3] = pos;
        let nb = &mut self.nb;
        // Add `count + sign * sum` (wrapping: the biased sums never leave their fields).
        let add = |w: &mut u32, count: u32, sum: u32| {
            *w = w.wrapping_add(count);
            *w = if neg {
                w.wrapping_sub(sum)
            } else {
                w.wrapping_add(sum)
            };
        };
        let left = i3 > 0;
        let right = i3 + 1 < e3;
        if left {
            add(&mut nb[i - 1], NB_H, NB_SH);
        }
        if right {
            add(&mut nb[i + 1], NB_H, NB_SH);
        }
        if i2 > 0 {
            let u = i - st[2];
            add(&mut nb[u], NB_V, NB_SV);
            if left {
                nb[u - 1] += NB_D;
            }
            if right {
                nb[u + 1] += NB_D;
            }
        }
        if i2 + 1 < e2 {
            let u = i + st[2];
            add(&mut nb[u], NB_V, NB_SV);
            if left {
                nb[u - 1] += NB_D;
            }
            if right {
                nb[u + 1] += NB_D;
            }
        }
        if i1 > 0 {
            add(&mut nb[i - st[1]], NB_K, NB_SK);
        }
        if i1 + 1 < e1 {
            add(&mut nb[i + st[1]], NB_K, NB_SK);
        }
        if i0 > 0 {
            add(&mut nb[i - st[0]], NB_K, NB_SK);
        }
        if i0 + 1 < e0 {
            add(&mut nb[i + st[0]], NB_K, NB_SK);
        }
    }
}

/// Significance context of a neighbourhood word (lfw §9.4).
#[inline(always)]
fn sig_ctx(w: u32) -> usize {
    let (h, v, d, k) = (w & 3, (w >> 2) & 3, (w >> 4) & 7, (w >> 7) & 7);
    let a = (2 * (h + v) + d.min(2)).min(10) as usize;
    3 * a + k.min(2) as usize
}

/// Sign context of a neighbourhood word (lfw §9.4).
#[inline(always)]
fn sign_ctx(w: u32) -> usize {
    let c = |s: i32| (s.signum() + 1) as usize;
    let sh = ((w >> 10) & 7) as i32 - 2;
    let sv = ((w >> 13) & 7) as i32 - 2;
    let sk = ((w >> 16) & 15) as i32 - 4;
    9 * c(sh) + 3 * c(sv) + c(sk)
}

/// Codes (encoder: `truth` holds the block's values) or decodes
/// (`truth = None`) the first `max_passes` passes of a block with `planes`
/// bit-planes (lfw §9.4), updating `state` and telling `obs` as it goes.
pub(crate) fn code_block<I: BitIo, O: Observer>(
    io: &mut I,
    state: &mut BlockState,
    truth: Option<&[i32]>,
    planes: u32,
    max_passes: u32,
    obs: &mut O,
) {
    let ext = state.ext;
    let st = [ext[1] * ext[2] * ext[3], ext[2] * ext[3], ext[3]];
    let mut m = Models::new();
    let mut pass = 0u32;
    let bit_of =
        |i: usize, p: u32| -> bool { truth.is_some_and(|t| (t[i].unsigned_abs() >> p) & 1 != 0) };
    let neg_of = |i: usize| -> bool { truth.is_some_and(|t| t[i] < 0) };
    for p in (0..planes).rev() {
        let top = p + 1 == planes;
        if !top {
            // Significance propagation.
            if pass >= max_passes {
                return;
            }
            let mut i = 0;
            for i0 in 0..ext[0] {
                for i1 in 0..ext[1] {
                    for i2 in 0..ext[2] {
                        // A row with no insignificant coefficient beside a
                        // significant one has nothing to code: only a
                        // decision in this row could make one (the rows
                        // before it are done), so it is skipped whole.
                        let row = i..i + ext[3];
                        let any = state.flags[row.clone()]
                            .iter()
                            .zip(&state.nb[row])
                            .fold(0u32, |a, (&f, &w)| {
                                a | (w & NB_ANY & u32::from(f & SIG).wrapping_sub(1))
                            });
                        if any == 0 {
                            i += ext[3];
                            continue;
                        }
                        for i3 in 0..ext[3] {
                            let w = state.nb[i];
                            if state.flags[i] & SIG == 0 && w & NB_ANY != 0 {
                                let b = io.bit(&mut m.sig[sig_ctx(w)], bit_of(i, p));
                                state.flags[i] |= VISITED;
                                if b {
                                    let n = io.bit(&mut m.sign[sign_ctx(w)], neg_of(i));
                                    state.set_significant(i, [i0, i1, i2, i3], st, n, p);
                                    obs.significant(i, p);
                                }
                            }
                            i += 1;
                        }
                    }
                }
            }
            obs.pass_end(io);
            pass += 1;
            // Refinement.
            if pass >= max_passes {
                return;
            }
            // Refinement touches only the significant coefficients: the
            // flags are read eight at a time (SIG is bit 0 of each byte,
            // VISITED bit 1) and a word with none to refine is skipped.
            const LOW: u64 = 0x0101_0101_0101_0101;
            let n = state.flags.len();
            for c in (0..n).step_by(8) {
                let end = (c + 8).min(n);
                if end == c + 8 {
                    let mut x = [0u8; 8];
                    x.copy_from_slice(&state.flags[c..end]);
                    let x = u64::from_le_bytes(x);
                    if x & !(x >> 1) & LOW == 0 {
                        continue;
                    }
                }
                for i in c..end {
                    let fl = state.flags[i];
                    if fl & SIG != 0 && fl & VISITED == 0 {
                        let c = if fl & REFINED != 0 {
                            2
                        } else {
                            usize::from(state.nb[i] & NB_ANY != 0)
                        };
                        let b = io.bit(&mut m.refine[c], bit_of(i, p));
                        state.mag[i] = state.mag[i] << 1 | u32::from(b);
                        state.plane[i] = p as u8;
                        state.flags[i] = fl | REFINED;
                        obs.refined(i, p);
                    }
                }
            }
            obs.pass_end(io);
            pass += 1;
        }
        // Cleanup.
        if pass >= max_passes {
            return;
        }
        let mut i = 0;
        for i0 in 0..ext[0] {
            for i1 in 0..ext[1] {
                for i2 in 0..ext[2] {
                    // A row whose coefficients are all significant or
                    // visited has nothing left to code.
                    if state.flags[i..i + ext[3]]
                        .iter()
                        .all(|&f| f & (SIG | VISITED) != 0)
                    {
                        i += ext[3];
                        continue;
                    }
                    let mut i3 = 0;
                    while i3 < ext[3] {
                        // Run mode over four coefficients along d2.
                        if i3 % 4 == 0 && i3 + 4 <= ext[3] {
                            let mut f4 = [0u8; 4];
                            f4.copy_from_slice(&state.flags[i..i + 4]);
                            let nb4 = &state.nb[i..i + 4];
                            // SIG and VISITED are the low two bits of each flag byte.
                            let quiet = u32::from_le_bytes(f4) & 0x0303_0303 == 0
                                && (nb4[0] | nb4[1] | nb4[2] | nb4[3]) & NB_ANY == 0;
                            if quiet {
                                let first = (0..4).find(|&r| bit_of(i + r, p));
                                let any = io.bit(&mut m.run, first.is_some());
                                if !any {
                                    i += 4;
                                    i3 += 4;
                                    continue;
                                }
                                let r = io.bypass(first.unwrap_or(0) as u32, 2) as usize;
                                let j = i + r;
                                let n = io.bit(&mut m.sign[sign_ctx(state.nb[j])], neg_of(j));
                                state.set_significant(j, [i0, i1, i2, i3 + r], st, n, p);
                                obs.significant(j, p);
                                i += r + 1;
                                i3 += r + 1;
                                continue;
                            }
                        }
                        if state.flags[i] & (SIG | VISITED) == 0 {
                            let w = state.nb[i];
                            let b = io.bit(&mut m.sig[sig_ctx(w)], bit_of(i, p));
                            if b {
                                let n = io.bit(&mut m.sign[sign_ctx(w)], neg_of(i));
                                state.set_significant(i, [i0, i1, i2, i3], st, n, p);
                                obs.significant(i, p);
                            }
                        }
                        i += 1;
                        i3 += 1;
                    }
                }
            }
        }
        // Clear the visited marks for the next plane.
        for f in state.flags.iter_mut() {
            *f &= !VISITED;
        }
        obs.pass_end(io);
        pass += 1;
    }
}

/// An [`Observer`] that does nothing (the decoder).
pub(crate) struct Quiet;

impl Observer for Quiet {
    #[inline(always)]
    fn significant(&mut self, _i: usize, _p: u32) {}
    #[inline(always)]
    fn refined(&mut self, _i: usize, _p: u32) {}
    #[inline(always)]
    fn pass_end<I: BitIo>(&mut self, _io: &I) {}
}

/// Number of bit-planes of the largest magnitude of `q`.
pub fn plane_count(q: &[i32]) -> u32 {
    let m = q.iter().fold(0u32, |a, &v| a | v.unsigned_abs());
    32 - m.leading_zeros()
}

/// A block's code and, per pass, its truncation length and the decrease
/// of (weighted) squared error that pass brings.
#[derive(Clone, Debug, Default)]
pub struct BlockCode {
    /// Bit-planes.
    pub planes: u32,
    /// The whole code.
    pub bytes: Vec<u8>,
    /// Per pass: bytes needed to decode passes up to it (lfw §9.4).
    pub lens: Vec<u32>,
    /// Per pass: decrease of squared error.
    pub dist: Vec<f64>,
}

/// Encoder-side observer: the coder's state and the distortion per pass.
struct Recorder<'a, F: Fn(usize, u32, u32) -> f64> {
    gain: F,
    truth: &'a [i32],
    /// Per pass: (bytes emitted or held, the low 32 bits of `low`).
    ends: Vec<(usize, u32)>,
    dist: Vec<f64>,
    acc: f64,
}

impl<F: Fn(usize, u32, u32) -> f64> Observer for Recorder<'_, F> {
    #[inline(always)]
    fn significant(&mut self, i: usize, p: u32) {
        self.acc += (self.gain)(i, p, self.truth[i].unsigned_abs() >> p);
    }
    #[inline(always)]
    fn refined(&mut self, i: usize, p: u32) {
        self.acc += (self.gain)(i, p, self.truth[i].unsigned_abs() >> p);
    }
    fn pass_end<I: BitIo>(&mut self, io: &I) {
        self.ends.push(io.mark());
        self.dist.push(self.acc);
        self.acc = 0.0;
    }
}

/// Encodes a block's indices `q` (C order of `ext`). `gain(i, p, m)` is
/// the decrease of squared error when coefficient `i` becomes known to
/// plane `p` with magnitude bits `m = |q| >> p`, from its previous
/// reconstruction (0, or that of plane `p + 1`).
pub fn encode_block(
    q: &[i32],
    ext: [usize; 4],
    gain: impl Fn(usize, u32, u32) -> f64,
) -> BlockCode {
    let planes = plane_count(q);
    if planes == 0 {
        return BlockCode::default();
    }
    let mut state = BlockState::new(ext);
    let mut enc = Encoder::new();
    let passes = BlockDesc::passes(planes);
    let mut rec = Recorder {
        gain,
        truth: q,
        ends: Vec::with_capacity(passes as usize),
        dist: Vec::with_capacity(passes as usize),
        acc: 0.0,
    };
    code_block(&mut enc, &mut state, Some(q), planes, passes, &mut rec);
    let bytes = enc.finish();
    let mut lens: Vec<u32> = rec
        .ends
        .iter()
        .map(|&(e, low4)| trunc_len(&bytes, e, low4))
        .collect();
    if let Some(l) = lens.last_mut() {
        *l = bytes.len() as u32;
    }
    for k in 1..lens.len() {
        lens[k] = lens[k].max(lens[k - 1]);
    }
    BlockCode {
        planes,
        bytes,
        lens,
        dist: rec.dist,
    }
}

/// Shortest prefix of the final code `s` that decodes every symbol coded
/// before the state `(e, low4)` (lfw §9.4). With `S4` the four bytes of
/// `s` after the first `e`: when `S4 >= low4` no carry reached those `e`
/// bytes after that state, and `k` bytes more suffice when `S4` with its
/// low `4 - k` bytes cleared is still `>= low4`; otherwise a carry did
/// reach them, and the first `e` bytes alone lie inside the interval.
fn trunc_len(s: &[u8], e: usize, low4: u32) -> u32 {
    let byte = |j: usize| u32::from(s.get(j).copied().unwrap_or(0));
    let s4 = byte(e) << 24 | byte(e + 1) << 16 | byte(e + 2) << 8 | byte(e + 3);
    let need = if s4 < low4 {
        0
    } else {
        (0..=4u32)
            .find(|&k| {
                let mask = if k == 0 { 0 } else { u32::MAX << (32 - 8 * k) };
                s4 & mask >= low4
            })
            .unwrap_or(4)
    };
    ((e + need as usize).min(s.len())) as u32
}

/// Decodes the first `passes` passes of a block with `planes` planes from
/// `bytes` into `state`.
pub(crate) fn decode_block(bytes: &[u8], planes: u32, passes: u32, state: &mut BlockState) {
    let mut dec = Decoder::new(bytes);
    code_block(&mut dec, state, None, planes, passes, &mut Quiet);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rng(seed: &mut u64) -> u64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        *seed
    }

    /// Laplacian-ish indices with clusters, as wavelet detail looks.
    fn sample_block(ext: [usize; 4], seed: u64, scale: f64) -> Vec<i32> {
        let mut s = seed | 1;
        let n: usize = ext.iter().product();
        (0..n)
            .map(|i| {
                let u = (rng(&mut s) % 1_000_000) as f64 / 1e6;
                let near = ((i / 7) % 3 == 0) as u8 as f64;
                let mag = (-(1.0 - u).ln() * scale * (0.2 + near)).floor() as i32;
                if rng(&mut s) & 1 == 0 {
                    mag
                } else {
                    -mag
                }
            })
            .collect()
    }

    fn decoded(state: &BlockState, q: &[i32]) -> Vec<i32> {
        (0..q.len())
            .map(|i| {
                let m = (state.mag[i] << state.plane[i]) as i32;
                if state.negative(i) {
                    -m
                } else {
                    m
                }
            })
            .collect()
    }

    #[test]
    fn full_decode_is_exact() {
        for (k, ext) in [
            [1, 1, 1, 1],
            [2, 3, 5, 7],
            [4, 4, 16, 16],
            [1, 1, 64, 64],
            [3, 1, 9, 4],
        ]
        .into_iter()
        .enumerate()
        {
            for scale in [0.3, 2.0, 40.0, 3000.0] {
                let q = sample_block(ext, 17 + k as u64, scale);
                let code = encode_block(&q, ext, |_, _, _| 1.0);
                let mut st = BlockState::new(ext);
                decode_block(
                    &code.bytes,
                    code.planes,
                    BlockDesc::passes(code.planes),
                    &mut st,
                );
                assert_eq!(decoded(&st, &q), q, "ext {ext:?} scale {scale}");
                assert_eq!(code.lens.len(), BlockDesc::passes(code.planes) as usize);
                assert_eq!(code.dist.len(), code.lens.len());
            }
        }
    }

    #[test]
    fn every_truncation_length_decodes_its_passes() {
        for (k, ext) in [[2, 2, 8, 8], [1, 1, 32, 32], [4, 3, 5, 12]]
            .into_iter()
            .enumerate()
        {
            for scale in [0.5, 5.0, 300.0] {
                let q = sample_block(ext, 99 + k as u64, scale);
                let code = encode_block(&q, ext, |_, _, _| 1.0);
                for (pi, &len) in code.lens.iter().enumerate() {
                    let passes = pi as u32 + 1;
                    let mut full = BlockState::new(ext);
                    decode_block(&code.bytes, code.planes, passes, &mut full);
                    let mut cut = BlockState::new(ext);
                    decode_block(&code.bytes[..len as usize], code.planes, passes, &mut cut);
                    assert_eq!(full.mag, cut.mag, "ext {ext:?} scale {scale} pass {pi}");
                    assert_eq!(full.flags, cut.flags);
                    assert_eq!(full.plane, cut.plane);
                }
            }
        }
    }

    #[test]
    fn truncated_magnitudes_are_the_top_bits() {
        let ext = [2, 2, 16, 16];
        let q = sample_block(ext, 5, 60.0);
        let code = encode_block(&q, ext, |_, _, _| 1.0);
        // After the cleanup pass of plane p every |q| >= 2^p is significant
        // and known to p: its bits are |q| >> p.
        for p in 0..code.planes {
            let passes = BlockDesc::passes(code.planes) - 3 * p;
            let mut st = BlockState::new(ext);
            decode_block(&code.bytes, code.planes, passes, &mut st);
            for (i, &v) in q.iter().enumerate() {
                let m = v.unsigned_abs() >> p;
                if m > 0 {
                    assert!(st.significant(i));
                    assert_eq!(st.mag[i], m);
                    assert_eq!(u32::from(st.plane[i]), p);
                    assert_eq!(st.negative(i), v < 0);
                } else {
                    assert!(!st.significant(i));
                }
            }
        }
    }

    #[test]
    fn blocks_partition_the_planes() {
        for dims in [
            [9, 9, 512, 512],
            [1, 1, 1, 1],
            [3, 3, 70, 130],
            [10, 1, 5, 200],
            [17, 2, 64, 65],
        ] {
            let bs = blocks(dims, 2);
            let n: usize = dims.iter().product();
            let mut seen = vec![0u8; 2 * n];
            let st = [dims[1] * dims[2] * dims[3], dims[2] * dims[3], dims[3]];
            for b in &bs {
                assert!(b
                    .ext
                    .iter()
                    .zip([CAMERA_SIDE, CAMERA_SIDE, PIXEL_SIDE, PIXEL_SIDE])
                    .all(|(&e, s)| e >= 1 && e as usize <= s));
                for i0 in 0..b.ext[0] as usize {
                    for i1 in 0..b.ext[1] as usize {
                        for i2 in 0..b.ext[2] as usize {
                            for i3 in 0..b.ext[3] as usize {
                                let o = (b.lo[0] as usize + i0) * st[0]
                                    + (b.lo[1] as usize + i1) * st[1]
                                    + (b.lo[2] as usize + i2) * st[2]
                                    + b.lo[3] as usize
                                    + i3;
                                seen[b.ch as usize * n + o] += 1;
                            }
                        }
                    }
                }
            }
            assert!(seen.iter().all(|&s| s == 1), "dims {dims:?}");
            // Coarse first: levels never increase along the order.
            assert!(bs.windows(2).all(|w| w[0].level >= w[1].level));
        }
    }
}
