//! Version 2 streams (lfw §9): code-blocks in bit-planes, quality layers
//! formed by rate-distortion slope, and the tables that locate every
//! block's bytes.
//!
//! The encoder codes every block down to plane 0 at the base step
//! ([`blocks::encode_block`]), keeps each block's passes on their convex
//! hull of (bytes, squared error), and cuts the hulls at decreasing slope
//! thresholds into layers whose cumulative sizes follow a geometric series
//! (post-compression rate-distortion optimisation, JPEG 2000 Annex J). A
//! byte prefix therefore holds, at each layer boundary, the best stream of
//! its size that these codes allow; inside a layer it holds the complete
//! packets, coarse blocks first.

use crate::error::{Error, Result};
use crate::stream::blocks::{self, BlockCode, BlockDesc, BlockState};
use crate::stream::entropy::{Context, Decoder, Encoder, UIntModel};
use crate::stream::header::Header;
use crate::stream::Limits;
use rayon::prelude::*;

/// Magic of the block table (lfw §9.5).
pub const TABLE_MAGIC: [u8; 4] = *b"LFWB";
/// Magic of a layer chunk (lfw §9.5).
pub const LAYER_MAGIC: [u8; 2] = *b"LL";
/// Fixed part of the block table.
pub const TABLE_HEAD: usize = 16;
/// Most bytes of a layer chunk's head: magic, three varints, two CRCs.
pub const LAYER_HEAD_MAX: usize = 2 + 3 * 10 + 2 + 4;

/// Appends `v` as an unsigned LEB128 varint.
fn put_var(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8 & 0x7f) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// The unsigned LEB128 varint at `b[*at..]` (advancing `at`), or `None`
/// when it runs past `b` or past 64 bits.
fn get_var(b: &[u8], at: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    for k in 0..10 {
        let byte = *b.get(*at)?;
        *at += 1;
        let bits = u64::from(byte & 0x7f);
        if k == 9 && bits > 1 {
            return None;
        }
        v |= bits << (7 * k);
        if byte & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}
/// Most bytes a packet gathers before it closes (lfw §9.5).
pub const PACKET_BYTES: u64 = 4096;
/// Fewest bytes a packet gathers before it closes (lfw §9.5).
pub const PACKET_MIN_BYTES: u64 = 256;

/// A layer's packets close once they hold this many bytes (lfw §9.5):
/// an eighth of the body within `[PACKET_MIN_BYTES, PACKET_BYTES]`, so a
/// cut inside a small layer still keeps most of what arrived.
pub fn packet_target(body: u64) -> u64 {
    (body / 8).clamp(PACKET_MIN_BYTES, PACKET_BYTES)
}
/// Most layers of a stream (lfw §9.1).
pub const MAX_LAYERS: u64 = 4096;
/// Smallest layer target of the reference encoder, in bytes.
const FIRST_TARGET: f64 = 32.0;
/// Fewest body bytes a layer of the reference encoder adds: about four
/// times what a layer's header, tables and CRCs cost.
const MIN_LAYER_BYTES: u64 = 160;
/// Layer targets per octave of the reference encoder.
const PER_OCTAVE: f64 = 4.0;

/// The coefficients a stream codes: weighted float planes at base steps
/// (lossy), or integer transform coefficients (lossless).
pub enum Planes<'a> {
    /// Weighted planes (lfw §3.3 mode 2) and the base step per channel.
    Lossy {
        /// `C` planes of `n` coefficients.
        planes: &'a [f32],
        /// Base step `Δ_c`.
        steps: [f32; 4],
        /// Reconstruction offset `δ`.
        offset: f32,
    },
    /// Integer coefficients and the weight of each position's subband
    /// (for the distortion of lossy prefixes).
    Lossless {
        /// `C` planes of `n` coefficients.
        planes: &'a [i32],
    },
}

/// What the encoder targets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Budget {
    /// Every pass of every block.
    All,
    /// At most this many bytes in all.
    Bytes(u64),
}

/// The result of [`encode`]: the stream bytes after the header, and figures.
pub struct Coded {
    /// Block table and layer chunks.
    pub body: Vec<u8>,
    /// Number of blocks.
    pub blocks: u64,
    /// Number of layers.
    pub layers: u64,
    /// Stream bytes (header included) at the end of each layer.
    pub layer_bytes: Vec<u64>,
}

/// Position of coefficient `j` of block `b` in the plane, per axis.
#[inline]
fn pos_in(b: &BlockDesc, j: usize) -> [usize; 4] {
    let e = b.ext.map(|v| v as usize);
    let i3 = j % e[3];
    let i2 = (j / e[3]) % e[2];
    let i1 = (j / (e[3] * e[2])) % e[1];
    let i0 = j / (e[3] * e[2] * e[1]);
    [
        b.lo[0] as usize + i0,
        b.lo[1] as usize + i1,
        b.lo[2] as usize + i2,
        b.lo[3] as usize + i3,
    ]
}

/// Codes every block of the planes; with each code, the block's squared
/// error with no pass decoded (its energy, weighted as the gains are).
fn code_blocks(
    header: &Header,
    src: &Planes,
    descs: &[BlockDesc],
) -> Result<Vec<(BlockCode, f64)>> {
    let dims = header.dims;
    let n: usize = dims.iter().product();
    Ok(match src {
        Planes::Lossy {
            planes,
            steps,
            offset,
        } => descs
            .par_iter()
            .map_init(Vec::new, |buf: &mut Vec<f32>, b| {
                let ch = b.ch as usize;
                blocks::gather(&planes[ch * n..(ch + 1) * n], dims, b, buf);
                let step = steps[ch];
                let quant = crate::quant::Quantiser::new(step);
                let inv = 1.0 / step;
                let q: Vec<i32> = buf
                    .iter()
                    .map(|&w| quant.quantise_with_inverse(w, inv))
                    .collect();
                let d = *offset as f64;
                let st = step as f64;
                let ext = b.ext.map(|v| v as usize);
                let w = &*buf;
                let energy: f64 = w.iter().map(|&x| (x as f64).powi(2)).sum();
                let code = blocks::encode_block(&q, ext, |i, p, m| {
                    let x = (w[i] as f64).abs();
                    let sc = st * (1u64 << p) as f64;
                    let new = (m as f64 + d) * sc;
                    let old = if m == 1 {
                        0.0
                    } else {
                        ((m >> 1) as f64 + d) * 2.0 * sc
                    };
                    (x - old).powi(2) - (x - new).powi(2)
                });
                (code, energy)
            })
            .collect(),
        Planes::Lossless { planes } => {
            let weight =
                crate::quant::PositionWeights::new(dims, header.wavelets, header.weight_levels())?;
            descs
                .par_iter()
                .map_init(Vec::new, |buf: &mut Vec<i32>, b| {
                    let ch = b.ch as usize;
                    blocks::gather(&planes[ch * n..(ch + 1) * n], dims, b, buf);
                    let ext = b.ext.map(|v| v as usize);
                    let w2: Vec<f32> = (0..buf.len())
                        .map(|j| weight.at(pos_in(b, j)).powi(2))
                        .collect();
                    let q = &*buf;
                    let energy: f64 = q
                        .iter()
                        .zip(&w2)
                        .map(|(&x, &w)| w as f64 * (x as f64).powi(2))
                        .sum();
                    let code = blocks::encode_block(q, ext, |i, p, m| {
                        let x = q[i].unsigned_abs() as f64;
                        let new = lossless_value(m, p) as f64;
                        let old = if m == 1 {
                            0.0
                        } else {
                            lossless_value(m >> 1, p + 1) as f64
                        };
                        w2[i] as f64 * ((x - old).powi(2) - (x - new).powi(2))
                    });
                    (code, energy)
                })
                .collect()
        }
    })
}

/// Reconstructed magnitude of a lossless coefficient known to plane `p`
/// with bits `m` (lfw §9.4).
#[inline]
fn lossless_value(m: u32, p: u32) -> u32 {
    if p == 0 {
        m
    } else {
        (m << p) + (1 << (p - 1))
    }
}

/// The convex hull of a block's (bytes, distortion decrease) points: the
/// pass counts on it and the slope of the segment ending at each, the
/// slopes strictly decreasing.
fn hull(code: &BlockCode) -> Vec<(u32, f64)> {
    let mut h: Vec<(u32, f64, f64)> = Vec::new();
    let mut cum = 0.0;
    let slope = |a: (f64, f64), b: (f64, f64)| {
        if b.0 > a.0 {
            (b.1 - a.1) / (b.0 - a.0)
        } else if b.1 >= a.1 {
            f64::INFINITY
        } else {
            f64::NEG_INFINITY
        }
    };
    for (i, (&len, &d)) in code.lens.iter().zip(&code.dist).enumerate() {
        cum += d;
        let p = (len as f64, cum);
        while let Some(&(_, r, dd)) = h.last() {
            let prev = if h.len() >= 2 {
                (h[h.len() - 2].1, h[h.len() - 2].2)
            } else {
                (0.0, 0.0)
            };
            if slope((r, dd), p) >= slope(prev, (r, dd)) {
                h.pop();
            } else {
                break;
            }
        }
        h.push((i as u32 + 1, p.0, p.1));
    }
    let mut prev = (0.0, 0.0);
    h.iter()
        .map(|&(k, r, d)| {
            let s = slope(prev, (r, d));
            prev = (r, d);
            (k, s)
        })
        .collect()
}

/// Passes of a block kept at slope threshold `lambda` (the hull's slopes
/// decrease).
#[inline]
fn passes_at(h: &[(u32, f64)], lambda: f64) -> u32 {
    match h.partition_point(|x| x.1 >= lambda) {
        0 => 0,
        k => h[k - 1].0,
    }
}

/// Bytes of a block's code up to `passes`.
#[inline]
fn bytes_at(code: &BlockCode, passes: u32) -> u64 {
    if passes == 0 {
        0
    } else {
        code.lens[passes as usize - 1] as u64
    }
}

/// The weight of each coded channel's error in the metric the layers
/// serve: PSNR-YUV of JPEG Pleno, `(6 PSNR_Y + PSNR_U + PSNR_V) / 8`, for
/// colour streams (its channels are the coded ones, lfw §3.2); plain PSNR
/// over all channels, that is equal weights on the squared error, else.
fn metric_weights(header: &Header) -> Option<[f64; 4]> {
    (header.colour != crate::stream::header::Colour::None && header.channels >= 3)
        .then_some([6.0, 1.0, 1.0, 1.0])
}

/// The rate-distortion state of every block: its code, hull and energy.
struct Rd<'a> {
    descs: &'a [BlockDesc],
    codes: &'a [BlockCode],
    hulls: &'a [Vec<(u32, f64)>],
    energy: &'a [f64],
    /// Metric weights of a log-domain metric (PSNR-YUV), or `None` for
    /// plain squared error.
    metric: Option<[f64; 4]>,
}

impl Rd<'_> {
    /// Body bytes of a plan (passes per block).
    fn size(&self, plan: &[u32]) -> u64 {
        self.codes
            .iter()
            .zip(plan)
            .map(|(c, &k)| bytes_at(c, k))
            .sum()
    }

    /// Squared error per channel after a plan.
    fn dist(&self, plan: &[u32]) -> [f64; 4] {
        let mut d = [0f64; 4];
        for (b, &k) in plan.iter().enumerate() {
            let gain: f64 = self.codes[b].dist[..k as usize].iter().sum();
            d[self.descs[b].ch as usize] += (self.energy[b] - gain).max(0.0);
        }
        d
    }

    /// Passes per block at slope `lambda`, channel `c`'s slopes scaled by
    /// `alpha[c]`, at most `cap[b]`.
    fn plan(&self, lambda: f64, alpha: &[f64; 4], cap: &[u32]) -> Vec<u32> {
        self.hulls
            .iter()
            .zip(self.descs)
            .zip(cap)
            .map(|((h, d), &m)| passes_at(h, lambda / alpha[d.ch as usize]).min(m))
            .collect()
    }

    /// The plan of at most `bytes` body bytes (within `cap` per block)
    /// that serves the metric best: the hulls cut at one slope, the
    /// channels' slopes weighted by the metric's marginal value of their
    /// error (`w_c / D_c` for PSNR-YUV, found by iterating on `D_c`), then
    /// the bytes left filled with the steepest next segments.
    fn solve(&self, bytes: u64, cap: &[u32]) -> Vec<u32> {
        let mut alpha = [1f64; 4];
        let mut plan = Vec::new();
        for round in 0..4 {
            let l = bisect(|l| self.size(&self.plan(l, &alpha, cap)) <= bytes);
            plan = self.plan(l, &alpha, cap);
            let Some(w) = self.metric else { break };
            if round == 3 {
                break;
            }
            let d = self.dist(&plan);
            let base = w[0] / d[0].max(1e-12);
            alpha = std::array::from_fn(|c| w[c] / d[c].max(1e-12) / base);
        }
        let mut left = bytes.saturating_sub(self.size(&plan));
        for _ in 0..4 {
            let mut next: Vec<(f64, usize, u32, u64)> = Vec::new();
            for (b, (c, h)) in self.codes.iter().zip(self.hulls).enumerate() {
                if let Some(&(k, s)) = h.iter().find(|x| x.0 > plan[b] && x.0 <= cap[b]) {
                    let a = alpha[self.descs[b].ch as usize];
                    next.push((s * a, b, k, bytes_at(c, k) - bytes_at(c, plan[b])));
                }
            }
            next.sort_by(|x, y| y.0.total_cmp(&x.0));
            let mut took = false;
            for (_, b, k, extra) in next {
                if extra <= left {
                    left -= extra;
                    plan[b] = k;
                    took = true;
                }
            }
            if !took {
                break;
            }
        }
        plan
    }
}

/// Encodes the planes into the block table and layers (lfw §9.5). The
/// header's steps must be set; `head_len` is the header's length, counted
/// in the budget.
pub fn encode(header: &Header, src: &Planes, budget: Budget, head_len: usize) -> Result<Coded> {
    let descs = blocks::blocks(header.dims, header.channels);
    let coded = code_blocks(header, src, &descs)?;
    let (codes, energy): (Vec<BlockCode>, Vec<f64>) = coded.into_iter().unzip();
    let hulls: Vec<Vec<(u32, f64)>> = codes.par_iter().map(hull).collect();
    let rd = Rd {
        descs: &descs,
        codes: &codes,
        hulls: &hulls,
        energy: &energy,
        metric: metric_weights(header),
    };
    let full: u64 = codes.iter().map(|c| c.bytes.len() as u64).sum();
    // Overhead outside the bodies, estimated for the layer schedule.
    let fixed = head_len as u64 + TABLE_HEAD as u64 + descs.len() as u64 / 4;
    let cap = match budget {
        Budget::All => u64::MAX,
        Budget::Bytes(b) => b,
    };
    let all: Vec<u32> = codes.iter().map(|c| c.lens.len() as u32).collect();
    let plan_for = |body_cap: u64| -> Vec<Vec<u32>> {
        // The last layer: every pass, or the best plan within the budget.
        let last: Vec<u32> = if full <= body_cap {
            all.clone()
        } else {
            rd.solve(body_cap, &all)
        };
        let total = rd.size(&last);
        // Layer targets: geometric up to the total, then the total.
        let mut plans: Vec<Vec<u32>> = Vec::new();
        let mut t = FIRST_TARGET;
        while (t as u64) < total && (plans.len() as u64) < MAX_LAYERS - 1 {
            let mut p = rd.solve(t as u64, &last);
            // Embedded: a layer never takes back what an earlier one gave.
            if let Some(prev) = plans.last() {
                for (x, &y) in p.iter_mut().zip(prev) {
                    *x = (*x).max(y);
                }
            }
            // A layer must add several times its own overhead.
            // (the first only needs to hold something: a big header, such
            // as a disparity map, should not keep the first layer late).
            let enough = match plans.last() {
                None => rd.size(&p) > 0,
                Some(q) => q != &p && rd.size(&p) >= rd.size(q) + MIN_LAYER_BYTES,
            };
            if enough {
                plans.push(p);
            }
            t *= 2f64.powf(1.0 / PER_OCTAVE);
        }
        if plans.last() != Some(&last) {
            plans.push(last);
        }
        plans
    };
    let mut plans = plan_for(cap.saturating_sub(fixed));
    let mut out = write(&descs, &codes, &plans)?;
    // The tables' true size differs from the estimate: take the overhead
    // the last try measured, and land in [0.995, 1] of the budget.
    if let Budget::Bytes(b) = budget {
        let mut body_cap = b.saturating_sub(fixed);
        for round in 0..8 {
            let total = head_len as u64 + out.0.len() as u64;
            let body = plans.last().map_or(0, |p| rd.size(p));
            let overhead = total - body;
            let all_in = plans.last() == Some(&all);
            if total <= b && (all_in || ((b - total) as f64) < 0.005 * b as f64) {
                break;
            }
            body_cap = if round == 0 {
                b.saturating_sub(overhead)
            } else if total > b {
                // Tables grow with the plan: step down by the excess.
                body_cap.saturating_sub(total - b)
            } else {
                body_cap + (b - total).div_ceil(2)
            };
            plans = plan_for(body_cap);
            out = write(&descs, &codes, &plans)?;
        }
        while head_len as u64 + out.0.len() as u64 > b && body_cap > 0 {
            // Never above the budget.
            body_cap = body_cap.saturating_sub((b / 100).max(16));
            plans = plan_for(body_cap);
            out = write(&descs, &codes, &plans)?;
        }
    }
    let (body, ends) = out;
    Ok(Coded {
        body,
        blocks: descs.len() as u64,
        layers: plans.len() as u64,
        layer_bytes: ends.iter().map(|&e| e + head_len as u64).collect(),
    })
}

/// The largest slope threshold for which `fits` holds (`fits` is monotone:
/// true for large thresholds).
fn bisect(fits: impl Fn(f64) -> bool) -> f64 {
    let (mut lo, mut hi) = (1e-30f64, 1e30f64);
    if fits(lo) {
        return lo;
    }
    for _ in 0..64 {
        let mid = (lo * hi).sqrt();
        if fits(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// Serialises the block table and the layers of `plans` (cumulative passes
/// per block at the end of each layer). Returns the bytes and the offset
/// (from the end of the header) of each layer's end.
fn write(
    descs: &[BlockDesc],
    codes: &[BlockCode],
    plans: &[Vec<u32>],
) -> Result<(Vec<u8>, Vec<u64>)> {
    let mut out = Vec::new();
    // Block table.
    let mut enc = Encoder::new();
    let mut tm = TableModels::new();
    let mut prev = 0u32;
    for c in codes {
        tm.encode_planes(&mut enc, prev, c.planes);
        prev = c.planes;
    }
    let t = enc.finish();
    out.extend_from_slice(&TABLE_MAGIC);
    out.extend_from_slice(&(t.len() as u32).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&t).to_le_bytes());
    let crc = crc32fast::hash(&out[..12]);
    out.extend_from_slice(&crc.to_le_bytes());
    out.extend_from_slice(&t);
    let _ = descs;
    // Layers.
    let mut done = vec![0u32; codes.len()];
    let mut um = UnitModels::new(codes.len());
    let mut ends = Vec::with_capacity(plans.len());
    for (k, plan) in plans.iter().enumerate() {
        let mut enc = Encoder::new();
        let mut body = Vec::new();
        let mut unit_ends = Vec::new();
        let mut prev_in = false;
        for (b, c) in codes.iter().enumerate() {
            let total = blocks::BlockDesc::passes(c.planes);
            if total == 0 || done[b] >= total {
                continue;
            }
            let add = plan[b].saturating_sub(done[b]);
            let inc = add > 0;
            let lo = bytes_at(c, done[b]) as usize;
            let hi = bytes_at(c, plan[b]) as usize;
            um.encode_unit(&mut enc, b, prev_in, inc.then_some((add, (hi - lo) as u32)));
            prev_in = inc;
            if inc {
                body.extend_from_slice(&c.bytes[lo..hi]);
                unit_ends.push(body.len());
                done[b] = plan[b];
            }
        }
        // Packets close at the first unit end past the target (lfw §9.5).
        let target = packet_target(body.len() as u64) as usize;
        let mut packets = Vec::new();
        let mut pk_start = 0usize;
        for &e in &unit_ends {
            if e - pk_start >= target {
                packets.push(crc32fast::hash(&body[pk_start..e]));
                pk_start = e;
            }
        }
        if body.len() > pk_start || packets.is_empty() {
            packets.push(crc32fast::hash(&body[pk_start..]));
        }
        let table = enc.finish();
        // lfw §9.5: magic, k, A, D as varints, the low half of their
        // CRC-32, the CRC-32 of the unit table.
        let mut h = Vec::with_capacity(LAYER_HEAD_MAX);
        h.extend_from_slice(&LAYER_MAGIC);
        put_var(&mut h, k as u64);
        put_var(&mut h, table.len() as u64);
        put_var(&mut h, body.len() as u64);
        let head_crc = crc32fast::hash(&h) as u16;
        h.extend_from_slice(&head_crc.to_le_bytes());
        h.extend_from_slice(&crc32fast::hash(&table).to_le_bytes());
        out.extend_from_slice(&h);
        out.extend_from_slice(&table);
        for p in &packets {
            out.extend_from_slice(&p.to_le_bytes());
        }
        out.extend_from_slice(&body);
        ends.push(out.len() as u64);
    }
    Ok((out, ends))
}

/// Models of the block table (lfw §9.6).
struct TableModels {
    planes: [UIntModel; 4],
}

impl TableModels {
    fn new() -> Self {
        TableModels {
            planes: std::array::from_fn(|_| UIntModel::new()),
        }
    }
    fn encode_planes(&mut self, enc: &mut Encoder, prev: u32, p: u32) {
        let d = p as i32 - prev as i32;
        let z = ((d << 1) ^ (d >> 31)) as u32;
        self.planes[prev.min(3) as usize].encode(enc, z);
    }
    fn decode_planes(&mut self, dec: &mut Decoder, prev: u32) -> Result<u32> {
        let z = self.planes[prev.min(3) as usize].decode(dec)?;
        let d = (z >> 1) as i32 ^ -((z & 1) as i32);
        let p = prev as i64 + d as i64;
        if !(0..=blocks::MAX_PLANES as i64).contains(&p) {
            return Err(Error::format(0, "block table: plane count out of range"));
        }
        Ok(p as u32)
    }
}

/// Models of the unit tables (lfw §9.6), kept across layers, with each
/// block's previous unit.
struct UnitModels {
    incl: [Context; 4],
    passes: [UIntModel; 4],
    len: Vec<UIntModel>,
    /// Per block: passes and bytes of its previous unit (0, 0 for none).
    last: Vec<(u32, u32)>,
}

/// Half-octave class of a length (0 for none).
fn len_class(b: u32) -> usize {
    if b == 0 {
        return 0;
    }
    let l = 31 - b.leading_zeros();
    let half = if l >= 1 { (b >> (l - 1)) & 1 } else { 0 };
    ((1 + 2 * l + half) as usize).min(31)
}

fn pass_class(n: u32) -> usize {
    match n {
        0 => 0,
        1 | 2 => 1,
        3..=5 => 2,
        _ => 3,
    }
}

impl UnitModels {
    fn new(blocks: usize) -> Self {
        UnitModels {
            incl: [Context::new(); 4],
            passes: std::array::from_fn(|_| UIntModel::new()),
            len: (0..32).map(|_| UIntModel::new()).collect(),
            last: vec![(0, 0); blocks],
        }
    }

    fn encode_unit(
        &mut self,
        enc: &mut Encoder,
        b: usize,
        prev_in: bool,
        unit: Option<(u32, u32)>,
    ) {
        let (lp, lb) = self.last[b];
        let ctx = 2 * usize::from(lp > 0) + usize::from(prev_in);
        enc.encode_bit(&mut self.incl[ctx], unit.is_some());
        if let Some((n, bytes)) = unit {
            self.passes[pass_class(lp)].encode(enc, n - 1);
            self.len[len_class(lb)].encode(enc, bytes);
            self.last[b] = (n, bytes);
        }
    }

    fn decode_unit(
        &mut self,
        dec: &mut Decoder,
        b: usize,
        prev_in: bool,
    ) -> Result<Option<(u32, u32)>> {
        let (lp, lb) = self.last[b];
        let ctx = 2 * usize::from(lp > 0) + usize::from(prev_in);
        if !dec.decode_bit(&mut self.incl[ctx]) {
            return Ok(None);
        }
        let n = self.passes[pass_class(lp)].decode(dec)?.saturating_add(1);
        let bytes = self.len[len_class(lb)].decode(dec)?;
        self.last[b] = (n, bytes);
        Ok(Some((n, bytes)))
    }
}

/// One block as a reader sees it: its plane count, the passes usable and
/// where their bytes lie in the stream (one range per layer).
#[derive(Clone, Debug, Default)]
pub struct BlockRead {
    /// Bit-planes.
    pub planes: u32,
    /// Passes whose bytes are usable.
    pub passes: u32,
    /// Byte ranges `(offset, len)` in the stream, layer by layer.
    pub parts: Vec<(u64, u32)>,
    /// Set once a unit of the block was lost: later units are unusable.
    broken: bool,
}

/// A parsed version 2 stream (or prefix): the blocks and what is usable.
#[derive(Clone, Debug)]
pub struct Index {
    /// Blocks in block order.
    pub descs: Vec<BlockDesc>,
    /// What each block has.
    pub blocks: Vec<BlockRead>,
    /// Layers whose every packet is usable.
    pub layers_complete: usize,
    /// Layers in the stream (header).
    pub layers: usize,
    /// Bytes up to the end of the last usable packet.
    pub bytes_used: u64,
    /// Packets decoded.
    pub packets: u64,
    /// Byte offsets of damaged packets or tables (salvage mode).
    pub lost: Vec<u64>,
    /// Whether the whole stream was present and intact.
    pub complete: bool,
    /// Bytes after the last layer (another stream appended, or garbage).
    pub trailing: u64,
    /// True when [`Index::trailing`] starts with a stream header's magic.
    pub trailing_stream: bool,
}

/// Parses the block table and every layer chunk of `bytes` after the
/// header (lfw §9.7).
pub fn scan(bytes: &[u8], header: &Header, limits: &Limits, salvage: bool) -> Result<Index> {
    let descs = blocks::blocks(header.dims, header.channels);
    if descs.len() as u64 != header.total_nodes {
        return Err(Error::format(
            128,
            format!(
                "{} code-blocks recorded, the dims have {}",
                header.total_nodes,
                descs.len()
            ),
        ));
    }
    let _ = limits;
    let at = header.len;
    // Block table. A prefix that ends inside it holds no coefficients.
    let empty = |descs: Vec<BlockDesc>| Index {
        blocks: vec![BlockRead::default(); descs.len()],
        descs,
        layers_complete: 0,
        layers: header.total_chunks as usize,
        bytes_used: at as u64,
        packets: 0,
        lost: Vec::new(),
        complete: false,
        trailing: 0,
        trailing_stream: false,
    };
    if bytes.len() < at + TABLE_HEAD {
        return Ok(empty(descs));
    }
    let th = &bytes[at..at + TABLE_HEAD];
    if th[..4] != TABLE_MAGIC || u32_at(th, 12) != crc32fast::hash(&th[..12]) {
        return Err(Error::format(at as u64, "bad block table header"));
    }
    let tlen = u32_at(th, 4) as usize;
    let tend = at + TABLE_HEAD + tlen;
    if bytes.len() < tend {
        return Ok(empty(descs));
    }
    let table = &bytes[at + TABLE_HEAD..tend];
    if crc32fast::hash(table) != u32_at(th, 8) {
        return Err(Error::Checksum {
            chunk: 0,
            offset: at as u64,
        });
    }
    let mut dec = Decoder::new(table);
    let mut tm = TableModels::new();
    let mut reads: Vec<BlockRead> = Vec::with_capacity(descs.len());
    let mut prev = 0;
    for _ in 0..descs.len() {
        let p = tm.decode_planes(&mut dec, prev)?;
        dec.check()
            .map_err(|_| Error::format(at as u64, "block table too short"))?;
        reads.push(BlockRead {
            planes: p,
            ..BlockRead::default()
        });
        prev = p;
    }
    // Layers.
    let layers = header.total_chunks as usize;
    let mut pos = tend;
    let mut um = UnitModels::new(descs.len());
    let mut index = Index {
        descs,
        blocks: Vec::new(),
        layers_complete: 0,
        layers,
        bytes_used: tend as u64,
        packets: 0,
        lost: Vec::new(),
        complete: false,
        trailing: 0,
        trailing_stream: false,
    };
    let mut done = vec![0u32; reads.len()];
    let mut all_complete = true;
    let mut layers_read = 0;
    for k in 0..layers {
        // The head: magic, k, A, D, CRC (lfw §9.5). A prefix may end in it.
        let mut at = pos + 2;
        let fields = (|| {
            Some((
                get_var(bytes, &mut at)?,
                get_var(bytes, &mut at)?,
                get_var(bytes, &mut at)?,
            ))
        })();
        let head = fields.filter(|_| at + 6 <= bytes.len());
        // A head that is whole (or cannot be a cut) but wrong is damage.
        let damaged = match head {
            None => {
                bytes.len() >= pos + LAYER_HEAD_MAX
                    || bytes.get(pos..pos + 2).is_some_and(|m| m != LAYER_MAGIC)
            }
            Some(_) => {
                let head_crc = u16::from_le_bytes([bytes[at], bytes[at + 1]]);
                bytes[pos..pos + 2] != LAYER_MAGIC
                    || head_crc != crc32fast::hash(&bytes[pos..at]) as u16
            }
        };
        if damaged && !salvage {
            return Err(Error::format(
                pos as u64,
                format!("bad header of layer {k}"),
            ));
        }
        let Some((lk, alen, dlen)) = head.filter(|_| !damaged) else {
            if damaged {
                index.lost.push(pos as u64);
            }
            all_complete = false;
            break;
        };
        let head_end = at;
        let tstart = head_end + 6;
        let avail = (bytes.len() - tstart) as u64;
        // Every count is bounded by the bytes present before use.
        if alen > avail {
            all_complete = false;
            break;
        }
        let table = &bytes[tstart..tstart + alen as usize];
        if crc32fast::hash(table) != u32_at(bytes, head_end + 2) {
            if salvage {
                index.lost.push(pos as u64);
                all_complete = false;
                break;
            }
            return Err(Error::Checksum {
                chunk: k as u64 + 1,
                offset: pos as u64,
            });
        }
        if lk != k as u64 {
            return Err(Error::format(
                pos as u64,
                format!("layer {lk} where {k} was expected"),
            ));
        }
        // Units of this layer.
        let mut dec = Decoder::new(table);
        let mut units: Vec<(usize, u32, u32)> = Vec::new();
        let mut prev_in = false;
        for (b, r) in reads.iter().enumerate() {
            let total = BlockDesc::passes(r.planes);
            if total == 0 || done[b] >= total {
                continue;
            }
            let u = um.decode_unit(&mut dec, b, prev_in)?;
            prev_in = u.is_some();
            if let Some((n, len)) = u {
                if n > total - done[b] {
                    return Err(Error::format(
                        pos as u64,
                        format!("block {b}: more passes than planes allow"),
                    ));
                }
                done[b] += n;
                units.push((b, n, len));
            }
        }
        dec.check()
            .map_err(|_| Error::format(pos as u64, "layer table too short"))?;
        let sum: u64 = units.iter().map(|u| u.2 as u64).sum();
        if sum != dlen {
            return Err(Error::format(
                pos as u64,
                "unit lengths disagree with the body length",
            ));
        }
        // Packets, as the writer closed them: their count from the unit
        // lengths alone, then their CRCs, then the body.
        let target = packet_target(dlen);
        let mut npk = 0usize;
        let mut run = 0u64;
        for u in &units {
            run += u.2 as u64;
            if run >= target {
                npk += 1;
                run = 0;
            }
        }
        if run > 0 || npk == 0 {
            npk += 1;
        }
        let crcs_at = tstart + alen as usize;
        if (bytes.len() - crcs_at) / 4 < npk {
            all_complete = false;
            break;
        }
        let body_at = crcs_at + 4 * npk;
        let mut off = body_at as u64;
        let mut pk = 0usize;
        let mut pk_units: Vec<(usize, u32, u32, u64)> = Vec::new();
        let mut pk_len = 0u64;
        let mut layer_ok = true;
        let flush = |pk_units: &mut Vec<(usize, u32, u32, u64)>,
                     pk_len: u64,
                     pk: usize,
                     index: &mut Index,
                     reads: &mut [BlockRead]|
         -> Result<bool> {
            let start = pk_units.first().map_or(body_at as u64, |u| u.3);
            let end = start + pk_len;
            let present = end <= bytes.len() as u64;
            let crc_ok = present
                && crc32fast::hash(&bytes[start as usize..end as usize])
                    == u32_at(bytes, crcs_at + 4 * pk);
            if present && !crc_ok && !salvage {
                return Err(Error::Checksum {
                    chunk: k as u64 + 1,
                    offset: start,
                });
            }
            // The packet the end of the input cuts (a prefix): its units
            // that lie whole before the end are used as they are, without
            // the CRC that cannot be checked (lfw §9.7), so a prefix loses
            // only the unit it cuts, not the rest of its packet.
            let cut = !present;
            for &(b, n, len, o) in pk_units.iter() {
                let r = &mut reads[b];
                let whole = o + len as u64 <= bytes.len() as u64;
                if (crc_ok || (cut && whole)) && !r.broken {
                    r.passes += n;
                    r.parts.push((o, len));
                    if cut {
                        index.bytes_used = index.bytes_used.max(o + len as u64);
                    }
                } else {
                    r.broken = true;
                }
            }
            if crc_ok {
                index.packets += 1;
                index.bytes_used = end;
            } else if present {
                index.lost.push(start);
            }
            pk_units.clear();
            Ok(crc_ok)
        };
        let mut last_ok = true;
        for (b, n, len) in units {
            pk_units.push((b, n, len, off));
            off += len as u64;
            pk_len += len as u64;
            if pk_len >= target {
                last_ok = flush(&mut pk_units, pk_len, pk, &mut index, &mut reads)?;
                layer_ok &= last_ok;
                pk += 1;
                pk_len = 0;
            }
        }
        if pk_len > 0 || pk == 0 {
            layer_ok &= flush(&mut pk_units, pk_len, pk, &mut index, &mut reads)?;
        } else {
            // Units of no bytes after the last packet closed belong to it.
            for &(b, n, len, o) in &pk_units {
                let r = &mut reads[b];
                if last_ok && !r.broken {
                    r.passes += n;
                    r.parts.push((o, len));
                } else {
                    r.broken = true;
                }
            }
        }
        if layer_ok && index.layers_complete == k {
            index.layers_complete = k + 1;
        }
        all_complete &= layer_ok;
        pos = body_at + dlen as usize;
        if pos > bytes.len() {
            all_complete = false;
            break;
        }
        layers_read += 1;
    }
    if layers_read == layers && pos < bytes.len() {
        index.trailing = (bytes.len() - pos) as u64;
        index.trailing_stream = bytes[pos..].starts_with(&crate::stream::header::MAGIC);
    }
    index.complete = all_complete && index.layers_complete == layers && index.lost.is_empty();
    index.blocks = reads;
    Ok(index)
}

fn u32_at(b: &[u8], o: usize) -> u32 {
    b.get(o..o + 4)
        .map_or(0, |s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

/// Decodes every usable block of `index` and places `values(block,
/// state)` (the block's coefficients in its own order) in planes of the
/// transform domain.
fn decode_planes<T: Copy + Default + Send + Sync>(
    bytes: &[u8],
    header: &Header,
    index: &Index,
    write: impl Fn(&BlockDesc, &BlockState, Into4<'_, T>) + Sync,
) -> Result<Vec<T>> {
    let dims = header.dims;
    let n: usize = dims.iter().product();
    let mut planes = zeroed::<T>(n * header.channels)?;
    let slab = n / dims[0].max(1);
    // The blocks' extents on the first axis partition it the same way in
    // every channel and level (lfw §9.2), so the planes split into one
    // part per channel and interval that no two blocks share: each
    // decoded block is written into its part at once, under that part's
    // lock, and no copy of the planes is held beside them.
    let cuts = blocks::first_axis_cuts(dims[0]);
    if slab == 0 {
        return Ok(planes);
    }
    let intervals = cuts.len() - 1;
    let mut parts: Vec<std::sync::Mutex<&mut [T]>> =
        Vec::with_capacity(intervals * header.channels);
    for ch_plane in planes.chunks_mut(n) {
        let mut rest = ch_plane;
        for w in cuts.windows(2) {
            let (part, tail) = rest.split_at_mut((w[1] - w[0]) * slab);
            parts.push(std::sync::Mutex::new(part));
            rest = tail;
        }
    }
    index
        .blocks
        .par_iter()
        .enumerate()
        .filter(|(_, r)| r.passes > 0)
        .for_each(|(b, r)| {
            let d = &index.descs[b];
            let k = cuts.partition_point(|&c| c <= d.lo[0] as usize) - 1;
            with_state(bytes, d, r, |st| {
                let part = &parts[d.ch as usize * intervals + k];
                // A poisoned lock means another block's write panicked,
                // which the panic itself reports; this block still lands.
                let mut out = part.lock().unwrap_or_else(|e| e.into_inner());
                let lo = [cuts[k], 0, 0, 0];
                write(
                    d,
                    st,
                    Into4 {
                        out: &mut out,
                        dims: [cuts[k + 1] - cuts[k], dims[1], dims[2], dims[3]],
                        lo,
                    },
                )
            });
        });
    drop(parts);
    Ok(planes)
}

/// Where a block's values go: a C-order box `out` of `dims` whose first
/// sample is at `lo` in the planes of one channel.
pub(crate) struct Into4<'a, T> {
    out: &'a mut [T],
    dims: [usize; 4],
    lo: [usize; 4],
}

impl<T> Into4<'_, T> {
    /// Index in `out` of the first sample of row `(i0, i1, i2)` of block
    /// `d` (the row runs along the last axis).
    #[inline]
    fn row(&self, d: &BlockDesc, i: [usize; 3]) -> usize {
        let p = [
            d.lo[0] as usize + i[0] - self.lo[0],
            d.lo[1] as usize + i[1] - self.lo[1],
            d.lo[2] as usize + i[2] - self.lo[2],
        ];
        ((p[0] * self.dims[1] + p[1]) * self.dims[2] + p[2]) * self.dims[3] + d.lo[3] as usize
            - self.lo[3]
    }
}

/// The dequantiser of a version 2 stream (lfw §9.4): a block's decoded
/// state to transform-domain coefficients.
struct Dequant {
    steps: [f64; 4],
    offset: f64,
    /// Subband weights by position (lossy weighted mode only).
    weight: Option<crate::quant::PositionWeights>,
}

impl Dequant {
    /// Coefficient `j` of a block whose subband weight there is `w`.
    #[inline(always)]
    fn f32_at(&self, d: &BlockDesc, st: &BlockState, j: usize, w: f64) -> f32 {
        if !st.significant(j) {
            return 0.0;
        }
        let step = self.steps[d.ch as usize];
        let v = (st.mag[j] as f64 + self.offset) * step * (1u64 << st.plane[j]) as f64;
        let v = (v / w) as f32;
        if st.negative(j) {
            -v
        } else {
            v
        }
    }

    /// The coefficients of block `d`, in its order.
    fn block_f32(&self, dims: [usize; 4], d: &BlockDesc, st: &BlockState) -> Vec<f32> {
        let e = d.ext.map(|v| v as usize);
        let mut out = vec![0f32; d.len()];
        let lo = d.lo.map(|v| v as usize);
        self.write_f32(
            dims,
            d,
            st,
            Into4 {
                out: &mut out,
                dims: e,
                lo,
            },
        );
        out
    }

    /// Writes the significant coefficients of block `d` into `to` (the
    /// others are zero there already). A weight depends on the band level
    /// of each axis alone (`quant::PositionWeights`), so it is looked up
    /// once per run of one level along each row.
    fn write_f32(&self, dims: [usize; 4], d: &BlockDesc, st: &BlockState, to: Into4<'_, f32>) {
        let e = d.ext.map(|v| v as usize);
        let lo = d.lo.map(|v| v as usize);
        // Runs of one band level along the last axis, within the block.
        let mut runs: Vec<(usize, usize, usize)> = Vec::new();
        for i3 in 0..e[3] {
            let l = blocks::band_level(dims[3], lo[3] + i3);
            match runs.last_mut() {
                Some(r) if r.2 == l => r.1 = i3 + 1,
                _ => runs.push((i3, i3 + 1, l)),
            }
        }
        let mut row = 0;
        for i0 in 0..e[0] {
            for i1 in 0..e[1] {
                for i2 in 0..e[2] {
                    let o = to.row(d, [i0, i1, i2]);
                    for &(a, b, _) in &runs {
                        let (ja, jb) = (row + a, row + b);
                        if st.flags[ja..jb].iter().all(|&f| f & blocks::SIG == 0) {
                            continue;
                        }
                        let w = match &self.weight {
                            Some(w) => w.at([lo[0] + i0, lo[1] + i1, lo[2] + i2, lo[3] + a]) as f64,
                            None => 1.0,
                        };
                        for (j, v) in to.out[o + a..o + b].iter_mut().enumerate() {
                            *v = self.f32_at(d, st, ja + j, w);
                        }
                    }
                    row += e[3];
                }
            }
        }
    }

    /// The coefficients of a lossless block, in its order.
    fn block_i32(&self, d: &BlockDesc, st: &BlockState) -> Vec<i32> {
        (0..d.len()).map(|j| self.i32(st, j)).collect()
    }

    /// Writes the coefficients of lossless block `d` into `to`.
    fn write_i32(&self, d: &BlockDesc, st: &BlockState, to: Into4<'_, i32>) {
        let e = d.ext.map(|v| v as usize);
        let mut row = 0;
        for i0 in 0..e[0] {
            for i1 in 0..e[1] {
                for i2 in 0..e[2] {
                    let o = to.row(d, [i0, i1, i2]);
                    for (j, v) in to.out[o..o + e[3]].iter_mut().enumerate() {
                        *v = self.i32(st, row + j);
                    }
                    row += e[3];
                }
            }
        }
    }

    fn i32(&self, st: &BlockState, j: usize) -> i32 {
        if !st.significant(j) {
            return 0;
        }
        let v = lossless_value(st.mag[j], u32::from(st.plane[j])) as i32;
        if st.negative(j) {
            -v
        } else {
            v
        }
    }
}

fn dequant(header: &Header) -> Result<Dequant> {
    let weighted = header.mode == crate::stream::header::Mode::LossyWeighted;
    Ok(Dequant {
        steps: header.steps.map(f64::from),
        offset: header.offset as f64,
        weight: if weighted {
            Some(crate::quant::PositionWeights::new(
                header.dims,
                header.wavelets,
                header.weight_levels(),
            )?)
        } else {
            None
        },
    })
}

/// Decodes every usable block of `index` into coefficient planes in the
/// transform domain: dequantised (lfw §9.4) and divided by the subband
/// weights.
pub fn decode_planes_f32(bytes: &[u8], header: &Header, index: &Index) -> Result<Vec<f32>> {
    let dq = dequant(header)?;
    decode_planes(bytes, header, index, |d, st, to| {
        dq.write_f32(header.dims, d, st, to)
    })
}

/// [`decode_planes_f32`] for lossless streams: exact integers where every
/// pass is present, the approximation of lfw §9.4 elsewhere.
pub fn decode_planes_i32(bytes: &[u8], header: &Header, index: &Index) -> Result<Vec<i32>> {
    let dq = dequant(header)?;
    decode_planes(bytes, header, index, |d, st, to| dq.write_i32(d, st, to))
}

/// Decoded values of one code-block.
pub(crate) enum Vals {
    F32(Vec<f32>),
    I32(Vec<i32>),
}

/// Random access to the coefficients of a version 2 stream (or prefix):
/// each code-block is decoded the first time one of its coefficients is
/// read, and kept. Memory: the stream's usable bytes, the tables, and the
/// blocks read so far (at most the coefficient planes, 4 bytes a value).
pub struct BlockReader {
    bytes: super::SharedBytes,
    /// Bytes of `bytes` the tables use.
    used: usize,
    header: Header,
    index: Index,
    dq: Dequant,
    /// Piece index of every coefficient position, per axis.
    piece: [Vec<u32>; 4],
    pieces: [usize; 4],
    /// Block number of each (channel, piece grid cell).
    at: Vec<u32>,
    vals: Vec<std::sync::OnceLock<Vals>>,
}

impl std::fmt::Debug for BlockReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BlockReader")
            .field("blocks", &self.vals.len())
            .field("decoded", &self.decoded())
            .finish()
    }
}

impl BlockReader {
    /// A reader over the stream `bytes` parsed into `index` (shares them:
    /// a memory map stays a map).
    pub fn new(bytes: super::SharedBytes, header: &Header, index: Index) -> Result<BlockReader> {
        let used = (index.bytes_used as usize).min((*bytes).as_ref().len());
        let dq = dequant(header)?;
        let dims = header.dims;
        // Pieces start where a block starts on that axis.
        let piece: [Vec<u32>; 4] = std::array::from_fn(|k| {
            let mut starts: Vec<usize> = index.descs.iter().map(|b| b.lo[k] as usize).collect();
            starts.sort_unstable();
            starts.dedup();
            let mut v = vec![0u32; dims[k]];
            for (p, w) in starts.windows(2).enumerate() {
                v[w[0]..w[1]].iter_mut().for_each(|x| *x = p as u32);
            }
            if let Some(&last) = starts.last() {
                let p = starts.len() - 1;
                v[last.min(dims[k])..]
                    .iter_mut()
                    .for_each(|x| *x = p as u32);
            }
            v
        });
        let pieces: [usize; 4] =
            std::array::from_fn(|k| piece[k].last().map_or(1, |&p| p as usize + 1));
        let cells: usize = pieces.iter().product();
        let mut at = vec![u32::MAX; cells * header.channels];
        for (b, d) in index.descs.iter().enumerate() {
            let p: [usize; 4] = std::array::from_fn(|k| piece[k][d.lo[k] as usize] as usize);
            let cell = ((p[0] * pieces[1] + p[1]) * pieces[2] + p[2]) * pieces[3] + p[3];
            at[d.ch as usize * cells + cell] = b as u32;
        }
        let vals = (0..index.descs.len())
            .map(|_| std::sync::OnceLock::new())
            .collect();
        Ok(BlockReader {
            bytes,
            used,
            header: header.clone(),
            index,
            dq,
            piece,
            pieces,
            at,
            vals,
        })
    }

    /// The parsed tables.
    pub fn index(&self) -> &Index {
        &self.index
    }

    /// The stream bytes the tables use.
    pub fn bytes(&self) -> &[u8] {
        &(*self.bytes).as_ref()[..self.used]
    }

    /// Blocks decoded so far.
    pub fn decoded(&self) -> usize {
        self.vals.iter().filter(|v| v.get().is_some()).count()
    }

    /// The block holding coefficient `pos` of channel `ch` (in the plane's
    /// Mallat layout; `pos` inside the dims).
    pub fn block_of(&self, ch: usize, pos: [usize; 4]) -> usize {
        let p = self.pieces;
        let cell = pos.iter().enumerate().fold(0usize, |acc, (k, &x)| {
            acc * p[k] + self.piece[k][x] as usize
        });
        let cells: usize = p.iter().product();
        self.at[ch * cells + cell] as usize
    }

    fn block(&self, b: usize) -> &Vals {
        self.vals[b].get_or_init(|| {
            let d = &self.index.descs[b];
            let r = &self.index.blocks[b];
            let lossless = self.header.mode == crate::stream::header::Mode::Lossless;
            if r.passes == 0 {
                return if lossless {
                    Vals::I32(Vec::new())
                } else {
                    Vals::F32(Vec::new())
                };
            }
            with_state(self.bytes(), d, r, |st| {
                if lossless {
                    Vals::I32(self.dq.block_i32(d, st))
                } else {
                    Vals::F32(self.dq.block_f32(self.header.dims, d, st))
                }
            })
        })
    }

    fn offset(&self, b: usize, pos: [usize; 4]) -> usize {
        let d = &self.index.descs[b];
        let e = d.ext.map(|v| v as usize);
        let r: [usize; 4] = std::array::from_fn(|k| pos[k] - d.lo[k] as usize);
        ((r[0] * e[1] + r[1]) * e[2] + r[2]) * e[3] + r[3]
    }

    /// Coefficient `pos` of channel `ch` (0 when absent): f32 of a lossy
    /// stream, i32 of a lossless one.
    pub(crate) fn coef<T: BlockValue>(&self, ch: usize, pos: [usize; 4]) -> T {
        let b = self.block_of(ch, pos);
        self.vals
            .get(b)
            .and_then(|_| T::of(self.block(b)))
            .and_then(|v| v.get(self.offset(b, pos)).copied())
            .unwrap_or_default()
    }

    /// Coefficients `pos`, `pos + (0, 0, 0, 1)`, ... of channel `ch` into
    /// `out` (0 where absent), a block's row at a time: the region reader's
    /// fill, one block lookup per run instead of per coefficient.
    pub(crate) fn run<T: BlockValue>(&self, ch: usize, pos: [usize; 4], out: &mut [T]) {
        let mut k = 0;
        while k < out.len() {
            let p = [pos[0], pos[1], pos[2], pos[3] + k];
            let b = self.block_of(ch, p);
            let (Some(d), Some(_)) = (self.index.descs.get(b), self.vals.get(b)) else {
                out[k..].fill(T::default());
                return;
            };
            // The block's end on the last axis bounds this piece of the run.
            let end = (d.lo[3] + d.ext[3]) as usize;
            let n = end.saturating_sub(p[3]).clamp(1, out.len() - k);
            let o = self.offset(b, p);
            match T::of(self.block(b)).and_then(|v| v.get(o..o + n)) {
                Some(src) => out[k..k + n].copy_from_slice(src),
                None => out[k..k + n].fill(T::default()),
            }
            k += n;
        }
    }
}

/// The value types of decoded blocks: f32 (lossy streams) and i32
/// (lossless ones).
pub(crate) trait BlockValue: Copy + Default {
    /// The values of a block decoded as this type, if it was.
    fn of(v: &Vals) -> Option<&[Self]>;
}

impl BlockValue for f32 {
    fn of(v: &Vals) -> Option<&[f32]> {
        match v {
            Vals::F32(v) => Some(v),
            Vals::I32(_) => None,
        }
    }
}

impl BlockValue for i32 {
    fn of(v: &Vals) -> Option<&[i32]> {
        match v {
            Vals::I32(v) => Some(v),
            Vals::F32(_) => None,
        }
    }
}

/// Decodes one block's usable passes into this thread's block state and
/// hands it to `f` (the state's buffers are kept for the thread's next
/// block).
fn with_state<R>(
    bytes: &[u8],
    d: &BlockDesc,
    r: &BlockRead,
    f: impl FnOnce(&BlockState) -> R,
) -> R {
    thread_local! {
        static STATE: std::cell::RefCell<Option<(Vec<u8>, BlockState)>> =
            const { std::cell::RefCell::new(None) };
    }
    STATE.with(|cell| {
        // A nested call (none today) would find the state taken: it gets its own.
        let (mut code, mut st) = cell
            .borrow_mut()
            .take()
            .unwrap_or_else(|| (Vec::new(), BlockState::new([0; 4])));
        code.clear();
        for &(o, l) in &r.parts {
            if let Some(s) = bytes.get(o as usize..o as usize + l as usize) {
                code.extend_from_slice(s);
            }
        }
        st.reset(d.ext.map(|v| v as usize));
        blocks::decode_block(&code, r.planes, r.passes, &mut st);
        let out = f(&st);
        *cell.borrow_mut() = Some((code, st));
        out
    })
}

/// A zeroed vector, or an error instead of an abort when memory is short.
fn zeroed<T: Default + Clone>(n: usize) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| Error::Limit {
        what: "bytes of decoded coefficient planes",
        value: (n as u64).saturating_mul(std::mem::size_of::<T>() as u64),
        limit: isize::MAX as u64,
    })?;
    v.resize(n, T::default());
    Ok(v)
}
