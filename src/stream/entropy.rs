//! Adaptive binary range coder and integer binarisations for chunk payloads.
//!
//! A carry-propagating range coder in the style of LZMA's `rc` (32-bit
//! range, 8-bit renormalisation, a cached byte plus a run of pending `0xFF`
//! bytes to resolve carries), with 16-bit probabilities. Each [`Context`]
//! learns at a rate that starts fast and settles (roughly `1/(n+2)` after
//! `n` decisions, down to `2^-MAX_SHIFT`), so a context that is reset at the
//! start of every chunk still converges within a few dozen decisions.
//!
//! **Streams.** [`Encoder::finish`] writes the shortest tail that pins the
//! final interval, then drops up to [`MAX_TAIL_ZEROS`] trailing zero bytes:
//! the [`Decoder`] reads zeros past the end of its slice, so they are
//! implicit. A decoder therefore never needs more than `MAX_TAIL_ZEROS`
//! bytes beyond the end of a stream it is asked to decode correctly; when it
//! has read more, the caller is asking for more symbols than the stream
//! holds (a truncated or corrupt chunk), and [`Decoder::check`] says so with
//! [`Error::Truncated`]. `decode_*` calls themselves never fail, never panic
//! and never read out of bounds, whatever the bytes: callers bound their own
//! loops by the structure they decode and call `check` once per record.
//!
//! [`UIntModel`] is a general adaptive integer model (context-coded unary
//! prefix, then Exp-Golomb with bypass suffix bits).
//!
//! [`encode_nodes`] / [`decode_nodes`] code one chunk's node records
//! ([`ChunkNodes`], lfw §5.2, §4.2a) with these, as an alternative to zstd
//! of the raw records (lfw §4.2), with their own binarisation and contexts
//! (docs/rd-entropy-coder.md §3): on the shared light fields about 10% fewer
//! payload bytes than the first version of this coder on lossless 5/3
//! trees of hci-antinous (4% on lytro-flowers1) and 3-5% on lossy ones, at
//! about 1.35x its decode instructions.

use crate::stream::chunk::ChunkNodes;
use crate::{Error, Result};

/// Probability precision: probabilities are in units of `2^-PROB_BITS`.
const PROB_BITS: u32 = 16;
/// Renormalise when the range drops below this.
const TOP: u32 = 1 << 24;
/// The slowest adaptation rate: a context moves `2^-MAX_SHIFT` of the way per decision.
pub const MAX_SHIFT: u32 = 7;
/// Trailing zero bytes that [`Encoder::finish`] may leave implicit.
pub const MAX_TAIL_ZEROS: usize = 4;
/// The longest Exp-Golomb prefix a [`UIntModel`] writes (values below `2^32`).
const MAX_EG_PREFIX: u32 = 31;

/// An adaptive binary model: the probability that the next bit is 1, and how
/// many bits it has seen (which sets its learning rate).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Context {
    /// P(bit = 1) in units of 2^-16, always in 1..=65535.
    p1: u16,
    /// Decisions seen so far, saturating.
    n: u8,
}

impl Default for Context {
    fn default() -> Self {
        Self::new()
    }
}

impl Context {
    /// A fresh context: P(1) = 1/2, fastest learning rate.
    pub const fn new() -> Self {
        Context { p1: 1 << 15, n: 0 }
    }

    /// The current estimate of P(bit = 1), in 0..1.
    pub fn p1(&self) -> f64 {
        f64::from(self.p1) / f64::from(1u32 << PROB_BITS)
    }

    #[inline(always)]
    fn update(&mut self, bit: bool) {
        // Rate 2^-floor(log2(n + 2)): a cheap stand-in for the KT estimator's
        // 1/(n + 2) that settles at 2^-MAX_SHIFT.
        let shift = u32::from(SHIFTS[usize::from(self.n)]);
        let p = u32::from(self.p1);
        // p stays within [2^shift - 1, 2^16 - 2^shift + 1] ⊂ [1, 65535] for shift >= 1.
        let up = p + (((1 << PROB_BITS) - p) >> shift);
        let down = p - (p >> shift);
        // A select by mask, not a branch: the decoded bit is what an
        // arithmetic decoder cannot predict.
        let m = 0u32.wrapping_sub(u32::from(bit));
        self.p1 = ((up & m) | (down & !m)) as u16;
        self.n = self.n.saturating_add(1);
    }
}

/// The adaptation shift of a context that has seen `n` decisions:
/// `floor(log2(n + 2))`, at most [`MAX_SHIFT`].
const SHIFTS: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut n = 0;
    while n < 256 {
        let s = 31 - (n as u32 + 2).leading_zeros();
        t[n] = if s < MAX_SHIFT {
            s as u8
        } else {
            MAX_SHIFT as u8
        };
        n += 1;
    }
    t
};

/// Range encoder writing into a `Vec<u8>`.
#[derive(Debug, Clone)]
pub struct Encoder {
    /// Low end of the interval; bit 32 is a pending carry.
    low: u64,
    range: u32,
    /// The last byte not yet written (it may still receive a carry).
    cache: u8,
    /// Number of 0xFF bytes pending after `cache`.
    pending: u64,
    /// False until the first byte has been shifted out (LZMA's leading 0 byte is never written).
    started: bool,
    out: Vec<u8>,
}

impl Default for Encoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Encoder {
    /// An empty encoder.
    pub fn new() -> Self {
        Encoder {
            low: 0,
            range: u32::MAX,
            cache: 0,
            pending: 0,
            started: false,
            out: Vec::new(),
        }
    }

    #[inline(always)]
    fn shift_low(&mut self) {
        if self.low < 0xFF00_0000 || self.low >= 1 << 32 {
            let carry = (self.low >> 32) as u8;
            if self.started {
                self.out.push(self.cache.wrapping_add(carry));
            }
            self.started = true;
            for _ in 0..self.pending {
                self.out.push(0xFFu8.wrapping_add(carry));
            }
            self.pending = 0;
            self.cache = (self.low >> 24) as u8;
        } else {
            self.pending += 1;
        }
        self.low = (self.low << 8) & 0xFFFF_FFFF;
    }

    #[inline(always)]
    fn normalize(&mut self) {
        while self.range < TOP {
            self.range <<= 8;
            self.shift_low();
        }
    }

    /// Codes `bit` with the adaptive model `ctx`, then updates it.
    #[inline(always)]
    pub fn encode_bit(&mut self, ctx: &mut Context, bit: bool) {
        let bound = (self.range >> PROB_BITS) * u32::from(ctx.p1);
        // By mask, as the decoder: the coded bits are as hard to predict.
        let m = 0u32.wrapping_sub(u32::from(bit));
        self.low += u64::from(bound & !m);
        self.range = (bound & m) | ((self.range - bound) & !m);
        ctx.update(bit);
        self.normalize();
    }

    /// Codes the low `nbits` bits of `value` (most significant first) at p = 1/2.
    #[inline]
    pub fn encode_bits_bypass(&mut self, value: u32, nbits: u32) {
        debug_assert!(nbits <= 32);
        for i in (0..nbits).rev() {
            self.range >>= 1;
            if (value >> i) & 1 != 0 {
                self.low += u64::from(self.range);
            }
            self.normalize();
        }
    }

    /// Codes one bit at p = 1/2.
    #[inline]
    pub fn encode_bit_bypass(&mut self, bit: bool) {
        self.encode_bits_bypass(u32::from(bit), 1);
    }

    /// Bytes written so far (the final size is within 5 bytes of this).
    pub fn len(&self) -> usize {
        self.out.len() + self.pending as usize + usize::from(self.started)
    }

    /// The bytes emitted or held (as [`len`](Self::len)) and the low 32
    /// bits of the interval's base: what a truncation length needs (lfw §9.4).
    pub fn state(&self) -> (usize, u32) {
        (self.len(), self.low as u32)
    }

    /// Whether nothing has been written yet.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Flushes the interval and returns the stream.
    pub fn finish(mut self) -> Vec<u8> {
        // Pick the value in [low, low + range) with the most trailing zero
        // bits, so the flush costs as few bytes as possible.
        let lo = self.low;
        let hi = self.low + u64::from(self.range) - 1;
        let mut value = lo;
        for k in (0..32).rev() {
            let mask = (1u64 << k) - 1;
            let v = (lo + mask) & !mask;
            if v <= hi {
                value = v;
                break;
            }
        }
        self.low = value;
        for _ in 0..5 {
            self.shift_low();
        }
        let mut out = self.out;
        for _ in 0..MAX_TAIL_ZEROS {
            if out.last() == Some(&0) {
                out.pop();
            } else {
                break;
            }
        }
        out
    }
}

/// Range decoder over a byte slice. Past the end it reads zeros.
#[derive(Debug, Clone)]
pub struct Decoder<'a> {
    data: &'a [u8],
    pos: usize,
    code: u32,
    range: u32,
}

impl<'a> Decoder<'a> {
    /// Starts decoding `data` (a stream from [`Encoder::finish`]).
    pub fn new(data: &'a [u8]) -> Self {
        let mut d = Decoder {
            data,
            pos: 0,
            code: 0,
            range: u32::MAX,
        };
        for _ in 0..4 {
            d.code = (d.code << 8) | u32::from(d.next_byte());
        }
        d
    }

    #[inline(always)]
    fn next_byte(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        b
    }

    #[inline(always)]
    fn normalize(&mut self) {
        while self.range < TOP {
            self.range <<= 8;
            self.code = (self.code << 8) | u32::from(self.next_byte());
        }
    }

    /// Decodes one bit with the adaptive model `ctx`, then updates it.
    #[inline(always)]
    pub fn decode_bit(&mut self, ctx: &mut Context) -> bool {
        let bound = (self.range >> PROB_BITS) * u32::from(ctx.p1);
        // On a corrupt stream `code` may exceed `range`; the arithmetic below
        // stays in bounds (wrapping) and the result is merely garbage bits.
        let bit = self.code < bound;
        // Bit: the interval's low part; else its high part (by mask, as
        // in `Context::update`).
        let m = 0u32.wrapping_sub(u32::from(bit));
        self.code = self.code.wrapping_sub(bound & !m);
        self.range = (bound & m) | (self.range.wrapping_sub(bound) & !m);
        ctx.update(bit);
        self.normalize();
        bit
    }

    /// Decodes `nbits` bits at p = 1/2 (most significant first).
    #[inline]
    pub fn decode_bits_bypass(&mut self, nbits: u32) -> u32 {
        debug_assert!(nbits <= 32);
        let mut v = 0u32;
        for _ in 0..nbits {
            self.range >>= 1;
            let bit = self.code >= self.range;
            if bit {
                self.code = self.code.wrapping_sub(self.range);
            }
            v = (v << 1) | u32::from(bit);
            self.normalize();
        }
        v
    }

    /// Decodes one bit at p = 1/2.
    #[inline]
    pub fn decode_bit_bypass(&mut self) -> bool {
        self.decode_bits_bypass(1) != 0
    }

    /// Bytes consumed beyond the end of the slice so far.
    pub fn overrun(&self) -> usize {
        self.pos.saturating_sub(self.data.len())
    }

    /// Errs when more has been decoded than the stream can hold: the decoder
    /// has read further past the end than a finished stream ever needs.
    pub fn check(&self) -> Result<()> {
        if self.overrun() > MAX_TAIL_ZEROS {
            return Err(Error::Truncated {
                offset: 0,
                needed: (self.pos - MAX_TAIL_ZEROS) as u64,
                available: self.data.len() as u64,
            });
        }
        Ok(())
    }
}

/// Adaptive model for unsigned integers: `UNARY` context-coded
/// "greater than i" bins, then Exp-Golomb (order 0) of the remainder with a
/// context per prefix bin and bypass suffix bits.
///
/// Small values (the common case for quantised wavelet coefficients) cost a
/// few well-modelled decisions; large ones cost about `2 log2(v)` bits.
#[derive(Debug, Clone)]
pub struct UIntModel {
    unary: [Context; Self::UNARY],
    prefix: [Context; Self::PREFIX],
}

impl Default for UIntModel {
    fn default() -> Self {
        Self::new()
    }
}

impl UIntModel {
    /// Context-coded unary bins before the Exp-Golomb escape.
    pub const UNARY: usize = 4;
    /// Contexts for the Exp-Golomb prefix, one per bin: a shared tail context
    /// would cost about log2(k) bits on every large value.
    pub const PREFIX: usize = MAX_EG_PREFIX as usize + 1;

    /// Fresh contexts.
    pub const fn new() -> Self {
        UIntModel {
            unary: [Context::new(); Self::UNARY],
            prefix: [Context::new(); Self::PREFIX],
        }
    }

    /// Codes `v`.
    pub fn encode(&mut self, enc: &mut Encoder, v: u32) {
        for (i, ctx) in self.unary.iter_mut().enumerate() {
            let more = v > i as u32;
            enc.encode_bit(ctx, more);
            if !more {
                return;
            }
        }
        // Exp-Golomb of r = v - UNARY: k ones, a zero, then the k low bits of r + 1.
        let r1 = u64::from(v - Self::UNARY as u32) + 1;
        let k = 63 - r1.leading_zeros();
        for j in 0..=k {
            let ctx = &mut self.prefix[(j as usize).min(Self::PREFIX - 1)];
            enc.encode_bit(ctx, j < k);
        }
        // r1 < 2^32, so k <= 31 and the suffix fits a u32.
        enc.encode_bits_bypass(r1 as u32, k);
    }

    /// Decodes a value coded by [`UIntModel::encode`]. Errs on a prefix that
    /// no value below 2^32 has (a corrupt stream).
    pub fn decode(&mut self, dec: &mut Decoder<'_>) -> Result<u32> {
        for (i, ctx) in self.unary.iter_mut().enumerate() {
            if !dec.decode_bit(ctx) {
                return Ok(i as u32);
            }
        }
        let mut k = 0u32;
        loop {
            let ctx = &mut self.prefix[(k as usize).min(Self::PREFIX - 1)];
            if !dec.decode_bit(ctx) {
                break;
            }
            k += 1;
            if k > MAX_EG_PREFIX {
                return Err(Error::format(0, "range coder: integer prefix too long"));
            }
        }
        let suffix = u64::from(dec.decode_bits_bypass(k));
        let r1 = (1u64 << k) | suffix;
        let v = r1 - 1 + Self::UNARY as u64;
        u32::try_from(v).map_err(|_| Error::format(0, "range coder: integer out of range"))
    }

    /// Codes a signed value: magnitude with this model, then the sign (bypass) if nonzero.
    pub fn encode_signed(&mut self, enc: &mut Encoder, v: i32) {
        self.encode(enc, v.unsigned_abs());
        if v != 0 {
            enc.encode_bit_bypass(v < 0);
        }
    }

    /// Decodes a value coded by [`UIntModel::encode_signed`].
    pub fn decode_signed(&mut self, dec: &mut Decoder<'_>) -> Result<i32> {
        let m = self.decode(dec)?;
        if m == 0 {
            return Ok(0);
        }
        let neg = dec.decode_bit_bypass();
        if neg {
            if m > 1 << 31 {
                return Err(Error::format(0, "range coder: signed value out of range"));
            }
            Ok((m as i64).wrapping_neg() as i32)
        } else {
            i32::try_from(m).map_err(|_| Error::format(0, "range coder: signed value out of range"))
        }
    }
}

// Context-modelled coding of one chunk's node records (lfw §5.2, §4.2a;
// docs/rd-entropy-coder.md §3 is the normative description). Every model is
// reset at the start of the chunk, so a chunk decodes on its own. Per node,
// for each channel: a "mask is nonzero" flag, then for each allowed subband
// its significance bit and, when set, the magnitude and the sign, so each
// coefficient's contexts see the coefficients coded before it; then the
// child mask. The contexts (measured on hci-antinous and lytro-flowers1,
// docs/rd-entropy-coder.md):
//
// - a magnitude estimate from the same subband in the two previous nodes
//   (Z-order neighbours) and in the earlier channels of this node, in
//   half-octave buckets, selects the significance, prefix and suffix models;
// - a run count (previous nodes where the subband was zero in every channel)
//   lets subbands that do not exist at the edges of odd-length axes, and
//   other long zero runs, cost almost nothing;
// - signs are context-coded from the signs of the same subband in the
//   previous node and in channels 0 and c - 1: the YCoCg / opponent-colour
//   channels' high-pass signs agree far more often than chance;
// - per-subband models would learn too slowly in a chunk, so a per-subband
//   context starts from its per-bucket "coarse" context when first used
//   ([`hbit`]), and the coarse one keeps learning from every subband.
//
// Parent significance as a context was measured in the first version of
// this coder and gained under 1% (pruning makes the child masks carry it),
// so chunks need nothing from other chunks.

/// Magnitude-estimate buckets.
const NB: usize = 14;
/// Exp-Golomb prefix models per bucket (longer prefixes share the last).
const NK: usize = 20;
/// Channel classes: 0, 1, 2+.
const NC: usize = 3;
/// `n` a per-subband context starts with when it borrows its coarse context's
/// probability (its learning rate starts at 1/8 rather than 1/2).
const BORROW_N: u8 = 6;
/// A coarse context learns from a per-subband context's decisions while
/// that has seen fewer than this many (counting from `BORROW_N`).
const COARSE_UNTIL: u8 = 32;
/// Most channels of a stream (lfw §3.1).
const MAX_CH: usize = 4;
/// Cap of the magnitudes kept for contexts (see [`NodeModel::prev`]).
const MAG_CAP: u32 = 255;
/// Suffix bits (below the leading one) coded with contexts; the rest bypass.
const SUFFIX_CTX_BITS: u32 = 2;

const ZERO_CTX: usize = NC * 3 * 3 * NB;
const SIG_COARSE: usize = NC * NB * 9;
const SIG_CTX: usize = 16 * SIG_COARSE;
const PRE_COARSE: usize = NC * NB * NK;
const PRE_CTX: usize = 16 * PRE_COARSE;
const SUF_CTX: usize = PRE_COARSE * 3;
const SIGN_CTX: usize = NC * 16 * 27;
const MASK_CTX: usize = 3 * 2 * 3;

/// One binary decision in either direction, so one function ([`code_nodes`],
/// and the block coder of `stream::blocks`) is both the encoder and the
/// decoder and they cannot drift apart.
pub(crate) trait BitIo {
    /// Encodes `bit` (or ignores it and decodes one) with `ctx`.
    fn bit(&mut self, ctx: &mut Context, bit: bool) -> bool;
    /// Encodes the low `n` bits of `v` (or decodes `n` bits) at p = 1/2.
    fn bypass(&mut self, v: u32, n: u32) -> u32;
    /// The encoder's [`Encoder::state`] (truncation lengths, lfw §9.4);
    /// nothing for a decoder.
    fn mark(&self) -> (usize, u32) {
        (0, 0)
    }
}

impl BitIo for Encoder {
    #[inline(always)]
    fn bit(&mut self, ctx: &mut Context, bit: bool) -> bool {
        self.encode_bit(ctx, bit);
        bit
    }
    #[inline(always)]
    fn bypass(&mut self, v: u32, n: u32) -> u32 {
        self.encode_bits_bypass(v, n);
        v & ((1u64 << n) - 1) as u32
    }
    fn mark(&self) -> (usize, u32) {
        self.state()
    }
}

impl BitIo for Decoder<'_> {
    #[inline(always)]
    fn bit(&mut self, ctx: &mut Context, _bit: bool) -> bool {
        self.decode_bit(ctx)
    }
    #[inline(always)]
    fn bypass(&mut self, _v: u32, n: u32) -> u32 {
        self.decode_bits_bypass(n)
    }
}

/// Codes a bit with the per-subband context `fine[fi]`, which on its first
/// use takes the probability of `coarse[ci]`; `coarse[ci]` learns from the
/// bit too. Indices are in bounds by construction of the callers.
#[inline(always)]
fn hbit<I: BitIo>(
    io: &mut I,
    fine: &mut [Context],
    coarse: &mut [Context],
    fi: usize,
    ci: usize,
    bit: bool,
) -> bool {
    let f = &mut fine[fi];
    let c = &mut coarse[ci];
    if f.n == 0 {
        f.p1 = c.p1;
        f.n = BORROW_N;
    }
    let young = f.n < COARSE_UNTIL;
    let b = io.bit(f, bit);
    if young {
        c.update(b);
    }
    b
}

/// `0, 1, 2` for `0`, `1..=2`, `3+`.
#[inline(always)]
fn cls3(n: u32) -> usize {
    match n {
        0 => 0,
        1 | 2 => 1,
        _ => 2,
    }
}

/// Half-octave bucket of `x` (16 times a magnitude estimate): 0 for
/// `x < 2`, else `2 floor(log2 x) + (the bit below the leading one)`,
/// at most `NB - 1`.
#[inline(always)]
fn bucket(x: u32) -> usize {
    if x < 2 {
        return 0;
    }
    let l = 31 - x.leading_zeros();
    let half = (x >> (l - 1)) & 1;
    ((2 * l + half) as usize).min(NB - 1)
}

/// The models and the neighbourhood state of one chunk.
struct NodeModel {
    zero: Vec<Context>,
    sig: Vec<Context>,
    sig_coarse: Vec<Context>,
    pre: Vec<Context>,
    pre_coarse: Vec<Context>,
    suf: Vec<Context>,
    sign: Vec<Context>,
    mask: Vec<Context>,
    /// Per channel and subband: magnitudes of the previous two nodes and of
    /// this node as far as coded (0 where not significant), capped at
    /// [`MAG_CAP`]: any capped term puts its bucket at the top, as the
    /// uncapped value would, so the cap changes no context and keeps the
    /// sums in `u32`.
    prev: [[u8; 16]; MAX_CH],
    prev2: [[u8; 16]; MAX_CH],
    cur: [[u8; 16]; MAX_CH],
    /// Per channel: the sums of `prev` and of `cur`.
    prev_sum: [u32; MAX_CH],
    cur_sum: [u32; MAX_CH],
    /// Per channel and subband: sign of the previous node's and this node's
    /// value, as 0 (negative), 1 (zero) and 2 (positive).
    sprev: [[u8; 16]; MAX_CH],
    scur: [[u8; 16]; MAX_CH],
    /// Per channel: the previous node's significance mask.
    prev_sig: [u16; MAX_CH],
    prev_mask: u16,
    /// Per subband: previous nodes in a row where it was zero in every channel.
    zrun: [u32; 16],
    /// Per subband: 3 times the class of `zrun` (0, 1..=3, 4+).
    run3: [u8; 16],
}

impl NodeModel {
    fn new() -> Self {
        NodeModel {
            zero: vec![Context::new(); ZERO_CTX],
            sig: vec![Context::new(); SIG_CTX],
            sig_coarse: vec![Context::new(); SIG_COARSE],
            pre: vec![Context::new(); PRE_CTX],
            pre_coarse: vec![Context::new(); PRE_COARSE],
            suf: vec![Context::new(); SUF_CTX],
            sign: vec![Context::new(); SIGN_CTX],
            mask: vec![Context::new(); MASK_CTX],
            prev: [[0; 16]; MAX_CH],
            prev2: [[0; 16]; MAX_CH],
            cur: [[0; 16]; MAX_CH],
            prev_sum: [0; MAX_CH],
            cur_sum: [0; MAX_CH],
            sprev: [[1; 16]; MAX_CH],
            scur: [[1; 16]; MAX_CH],
            prev_sig: [0; MAX_CH],
            prev_mask: 0,
            zrun: [0; 16],
            run3: [0; 16],
        }
    }

    /// Bucket of the magnitude estimate of channel `c`, subband `s`:
    /// `16 (2 a + b + 2 x + y) / (2 + 1 + 2 + 1)` over the terms that exist,
    /// `a`, `b` the previous two nodes, `x` channel `c - 1`, `y` channel 0
    /// (for `c >= 2`) of this node.
    #[inline(always)]
    fn bucket(&self, c: usize, s: usize) -> usize {
        let ab = 2 * u32::from(self.prev[c][s]) + u32::from(self.prev2[c][s]);
        let x = match c {
            0 => 16 * ab / 3,
            1 => 16 * (ab + 2 * u32::from(self.cur[0][s])) / 5,
            _ => 16 * (ab + 2 * u32::from(self.cur[c - 1][s]) + u32::from(self.cur[0][s])) / 6,
        };
        bucket(x)
    }

    /// Moves this node's state into "previous node".
    fn next_node(&mut self, sig: &[u16], mask: u16) {
        self.prev_sig[..sig.len()].copy_from_slice(sig);
        self.prev2 = self.prev;
        self.prev = self.cur;
        self.prev_sum = self.cur_sum;
        self.sprev = self.scur;
        self.prev_mask = mask;
        let any = sig.iter().fold(0u16, |a, &m| a | m);
        for s in 0..16 {
            let z = if any >> s & 1 != 0 {
                0
            } else {
                self.zrun[s].saturating_add(1)
            };
            self.zrun[s] = z;
            self.run3[s] = match z {
                0 => 0,
                1..=3 => 3,
                _ => 6,
            };
        }
    }
}

/// What every node of a chunk shares (lfw §4.1, §5.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkShape {
    /// Level of the chunk's nodes (child masks exist from level 2 up).
    pub level: usize,
    /// Channels per node.
    pub channels: usize,
    /// Mask of the axes the level splits (bit `3 - k` for axis `k`): child
    /// slots and subbands are subsets of it.
    pub split: u8,
    /// Whether the chunk starts at the root, whose subband 0 (DC) is coded.
    pub root: bool,
}

impl ChunkShape {
    /// Allowed child slots and subbands, as bit masks over 0..16.
    fn allowed(&self) -> (u16, u16) {
        let slots: u16 = (0..16u16)
            .filter(|&c| c as u8 & !self.split == 0)
            .fold(0, |m, c| m | 1 << c);
        let sig = slots & if self.root { 0xffff } else { 0xfffe };
        (if self.level >= 2 { slots } else { 0 }, sig)
    }
}

/// Codes (with an [`Encoder`] and `input`) or decodes (with a [`Decoder`]
/// and `input = None`) `count` node records; returns the records coded.
/// The encoder's `input` must be consistent (checked by [`encode_nodes`]).
/// Decoding errs on a value no encoder writes and on a payload too short for
/// `count` nodes, never panics, and reserves room for at most `reserve`
/// nodes up front: the rest grows with the nodes actually decoded, so a
/// hostile node count in a chunk header does not size an allocation.
fn code_nodes<I: BitIo>(
    io: &mut I,
    shape: &ChunkShape,
    count: usize,
    reserve: usize,
    input: Option<&ChunkNodes>,
    check: impl Fn(&I) -> Result<()>,
) -> Result<ChunkNodes> {
    let ch = shape.channels;
    if !(1..=MAX_CH).contains(&ch) {
        return Err(Error::param("range coder: channels must be 1..=4"));
    }
    let (slots_ok, sig_ok) = shape.allowed();
    let mut m = NodeModel::new();
    let reserve = reserve.min(count);
    let mut out = ChunkNodes {
        masks: Vec::with_capacity(reserve),
        sig: Vec::with_capacity(reserve.saturating_mul(ch)),
        vals: Vec::with_capacity(input.map_or(reserve.saturating_mul(ch), |r| r.vals.len())),
    };
    for i in 0..count {
        let base = out.sig.len();
        let mut nsig = 0u32;
        for c in 0..ch {
            let cc = c.min(NC - 1);
            let want = input.map_or(0, |r| r.sig[base + c]);
            let cross = if c > 0 { out.sig[base + c - 1] } else { 0 };
            let x = if c == 0 {
                0
            } else {
                1 + usize::from(cross != 0)
            };
            let act = m.prev_sum[c] + if c > 0 { m.cur_sum[c - 1] } else { 0 };
            let z = ((cc * 3 + cls3(m.prev_sig[c].count_ones())) * 3 + x) * NB + bucket(4 * act);
            m.cur[c] = [0; 16];
            m.cur_sum[c] = 0;
            m.scur[c] = [1; 16];
            let mut sg = 0u16;
            if io.bit(&mut m.zero[z], want != 0) {
                let mut set = 0u32;
                let mut bits = sig_ok;
                while bits != 0 {
                    let s = bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    let b = m.bucket(c, s);
                    let third = usize::from(m.run3[s]) + set.min(2) as usize;
                    let coarse = (cc * NB + b) * 9 + third;
                    if !hbit(
                        io,
                        &mut m.sig,
                        &mut m.sig_coarse,
                        s * SIG_COARSE + coarse,
                        coarse,
                        want >> s & 1 != 0,
                    ) {
                        continue;
                    }
                    sg |= 1 << s;
                    set += 1;
                    let v = input.map_or(0, |r| r.vals[out.vals.len()]);
                    let mag = v.unsigned_abs();
                    // |v| = 2^k + suffix: k by contexts, then its k low bits.
                    let want_k = 31 - mag.max(1).leading_zeros();
                    let pbase = (cc * NB + b) * NK;
                    let mut k = 0u32;
                    loop {
                        let j = pbase + (k as usize).min(NK - 1);
                        if !hbit(
                            io,
                            &mut m.pre,
                            &mut m.pre_coarse,
                            s * PRE_COARSE + j,
                            j,
                            k < want_k,
                        ) {
                            break;
                        }
                        k += 1;
                        if k > 31 {
                            return Err(Error::format(0, "range coder: magnitude prefix too long"));
                        }
                    }
                    let sbase = (pbase + (k as usize).min(NK - 1)) * 3;
                    let mut val: u32 = 1;
                    let nctx = k.min(SUFFIX_CTX_BITS);
                    for j in 0..nctx {
                        let node = if j == 0 { 0 } else { 1 + (val & 1) as usize };
                        let bit = io.bit(&mut m.suf[sbase + node], mag >> (k - 1 - j) & 1 != 0);
                        val = val << 1 | u32::from(bit);
                    }
                    let rest = k - nctx;
                    let low = io.bypass(mag, rest);
                    // k <= 31, so val << rest stays below 2^32.
                    let mag = (u64::from(val) << rest | u64::from(low)) as u32;
                    let y = if c >= 2 { m.scur[0][s] } else { 1 };
                    let xs = if c >= 1 { m.scur[c - 1][s] } else { 1 };
                    let sctx = ((cc * 16 + s) * 3 + usize::from(m.sprev[c][s])) * 9
                        + usize::from(xs) * 3
                        + usize::from(y);
                    let neg = io.bit(&mut m.sign[sctx], v < 0);
                    let v = if neg { -i64::from(mag) } else { i64::from(mag) };
                    let v = i32::try_from(v)
                        .map_err(|_| Error::format(0, "range coder: value out of range"))?;
                    out.vals.push(v);
                    let capped = mag.min(MAG_CAP) as u8;
                    m.cur[c][s] = capped;
                    m.cur_sum[c] += u32::from(capped);
                    m.scur[c][s] = if neg { 0 } else { 2 };
                }
                if sg == 0 {
                    return Err(Error::format(0, "range coder: empty mask flagged nonzero"));
                }
            }
            nsig += sg.count_ones();
            out.sig.push(sg);
        }
        let want = input.map_or(0, |r| if shape.level >= 2 { r.masks[i] } else { 0 });
        let (mut mask, mut set) = (0u16, 0u32);
        let mut bits = slots_ok;
        while bits != 0 {
            let k = bits.trailing_zeros();
            bits &= bits - 1;
            let ctx =
                (cls3(nsig) * 2 + usize::from(m.prev_mask >> k & 1 != 0)) * 3 + set.min(2) as usize;
            if io.bit(&mut m.mask[ctx], want >> k & 1 != 0) {
                mask |= 1 << k;
                set += 1;
            }
        }
        out.masks.push(mask);
        m.next_node(&out.sig[base..], mask);
        check(io)?;
    }
    Ok(out)
}

/// Codes the records of one chunk (lfw §5.2) with the adaptive range coder. Errs when
/// the records are inconsistent: a bit outside the allowed slots or
/// subbands, a zero value, a value count that does not match the
/// significance masks, wrong lengths.
pub fn encode_nodes(shape: &ChunkShape, r: &ChunkNodes) -> Result<Vec<u8>> {
    let (count, ch) = (r.masks.len(), shape.channels);
    if ch == 0 || r.sig.len() != count * ch {
        return Err(Error::param(
            "encode_nodes: sig must hold nodes * channels masks",
        ));
    }
    let nvals: usize = r.sig.iter().map(|s| s.count_ones() as usize).sum();
    if nvals != r.vals.len() {
        return Err(Error::param(
            "encode_nodes: value count does not match the significance masks",
        ));
    }
    let (slots_ok, sig_ok) = shape.allowed();
    if r.sig.iter().any(|&s| s & !sig_ok != 0) {
        return Err(Error::param(
            "encode_nodes: significance bit outside the level's subbands",
        ));
    }
    if shape.level >= 2 && r.masks.iter().any(|&m| m & !slots_ok != 0) {
        return Err(Error::param(
            "encode_nodes: child mask outside the level's split axes",
        ));
    }
    if r.vals.contains(&0) {
        return Err(Error::param("encode_nodes: a significant value is zero"));
    }
    let mut enc = Encoder::new();
    code_nodes(&mut enc, shape, count, count, Some(r), |_| Ok(()))?;
    Ok(enc.finish())
}

/// Decodes `count` nodes coded by [`encode_nodes`] from `data` (one chunk's
/// payload). Never panics; a payload too short for `count` nodes, or a value
/// no encoder writes, is an error at `offset` (the chunk's offset). The
/// caller bounds `count * channels` by its limits before calling.
pub fn decode_nodes(
    data: &[u8],
    shape: &ChunkShape,
    count: usize,
    offset: u64,
) -> Result<ChunkNodes> {
    let mut dec = Decoder::new(data);
    // Nodes cost bits, though adaptive ones well under one each: reserve for
    // what 64 nodes per payload byte would hold and grow past it if need be.
    let reserve = data.len().saturating_mul(64).saturating_add(64);
    code_nodes(&mut dec, shape, count, reserve, None, |d| d.check()).map_err(|e| match e {
        Error::Truncated {
            needed, available, ..
        } => Error::Truncated {
            offset,
            needed,
            available,
        },
        Error::Format { what, .. } => Error::Format { offset, what },
        e => e,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn context_adapts_toward_observed_frequency() {
        let mut c = Context::new();
        for _ in 0..1000 {
            c.update(true);
        }
        // Saturates near 1 - 2^-9 or so, never reaching 1.
        assert!(c.p1() > 0.99 && c.p1() < 1.0, "{}", c.p1());
        for _ in 0..1000 {
            c.update(false);
        }
        assert!(c.p1() < 0.01 && c.p1() > 0.0, "{}", c.p1());
    }

    /// Records with extreme values on 4 channels: every magnitude class up
    /// to |i32::MIN| = 2^31 and both signs survive the round trip.
    #[test]
    fn node_records_round_trip_extreme_values() {
        let shape = ChunkShape {
            level: 3,
            channels: 4,
            split: 0b1111,
            root: true,
        };
        let (slots, sig_ok) = shape.allowed();
        let mut r = ChunkNodes {
            masks: Vec::new(),
            sig: Vec::new(),
            vals: Vec::new(),
        };
        let pool = [
            1,
            -1,
            2,
            -3,
            255,
            256,
            -257,
            1 << 20,
            i32::MAX,
            i32::MIN,
            -(1 << 30),
        ];
        let mut x = 7u32;
        for i in 0..300u32 {
            r.masks.push((i as u16).wrapping_mul(40503) & slots);
            for _ in 0..4 {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                let sg = (x >> 8) as u16 & sig_ok;
                r.sig.push(sg);
                for k in 0..sg.count_ones() {
                    r.vals
                        .push(pool[((x >> 3) as usize + k as usize) % pool.len()]);
                }
            }
        }
        let coded = encode_nodes(&shape, &r).unwrap();
        assert_eq!(decode_nodes(&coded, &shape, 300, 0).unwrap(), r);
        // Asking for more nodes than were coded runs off the end.
        assert!(decode_nodes(&coded, &shape, 301, 0).is_err());
    }

    /// Arbitrary bytes decode to records or to an error, never a panic.
    #[test]
    fn arbitrary_payloads_never_panic() {
        let shape = ChunkShape {
            level: 1,
            channels: 3,
            split: 0b1111,
            root: false,
        };
        let mut x = 1u64;
        for len in 0..200usize {
            let data: Vec<u8> = (0..len)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect();
            if let Ok(r) = decode_nodes(&data, &shape, 50, 9) {
                assert_eq!(r.masks.len(), 50);
                let n: usize = r.sig.iter().map(|s| s.count_ones() as usize).sum();
                assert_eq!(n, r.vals.len());
            }
        }
    }

    #[test]
    fn empty_stream_is_empty() {
        assert!(Encoder::new().finish().is_empty());
    }
}
