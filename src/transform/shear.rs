//! View shear (lfw §3.5): re-parametrising the light field on the plane of
//! the scene's dominant depth before the wavelet transform.
//!
//! A camera array sees a point at depth `z` shifted by a disparity of `p`
//! pixels per view step. Along the camera axes `x1, x2` the wavelet then
//! meets samples that move by `p` pixels from one view to the next, and
//! every edge leaves detail coefficients. Shifting view `(i1, i2)` by
//! `-p (i1 - N1/2)` and `-p (i2 - N2/2)` pixels aligns that depth: the views
//! agree there and the camera-axis details vanish. This is the two-plane
//! parametrisation with the `u, v` plane moved to depth `z` (a shear of ray
//! space, the paper's transport operator applied to the sampling plane),
//! restricted to whole pixels so that it is a permutation of the samples:
//! exact, lossless, and free at decode time (an index offset per view).
//!
//! Convention: with shear `[s1, s2]` the stored field is
//! `G[i1, i2, i3, i4] = L[i1, i2, (i3 + o3(i1)) mod N3, (i4 + o4(i2)) mod N4]`
//! with `o3(i1) = s1 (i1 - N1/2)` and `o4(i2) = s2 (i2 - N2/2)` (integer
//! division `N/2`). The shift is circular so that no sample is lost; the
//! few wrapped rows at a view's border cost some bits, which the estimator
//! weighs in.

use crate::error::{Error, Result};
use crate::field::{LightField, Samples};
use crate::transform::compensate::Taps;
use crate::transform::{DisparityMap, Side};
use rayon::prelude::*;

/// Largest shear magnitude the estimator tries, in pixels per view step.
pub const MAX_SHEAR: i8 = 12;

/// A view shear with its per-view index offsets precomputed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Shear {
    dims: [usize; 4],
    /// The shear, pixels per view step on each camera axis.
    s: [i8; 2],
    /// `(-o3(i1)) mod N3` per `i1`: added to an original `d1` index to give
    /// the stored one. Empty when the axis is longer than [`TABLE_MAX`]
    /// (offsets are then computed per call: a header may claim any length,
    /// and the table must not cost memory in proportion to it).
    to_stored3: Vec<usize>,
    /// `(-o4(i2)) mod N4` per `i2` (empty as above).
    to_stored4: Vec<usize>,
}

/// Longest camera axis whose offsets are tabulated.
const TABLE_MAX: usize = 1 << 16;

/// `(-o(i)) mod N` for camera index `i` on axis `k` (0 or 1) of a shear `s`.
fn to_stored(s: i8, i: usize, dims: [usize; 4], k: usize) -> usize {
    let m = dims[k + 2];
    (m - offset(s, i, dims[k], m)) % m
}

/// `s (i - n/2) mod m`, in `0..m`.
fn offset(s: i8, i: usize, n: usize, m: usize) -> usize {
    let v = s as i64 * (i as i64 - (n / 2) as i64);
    v.rem_euclid(m as i64) as usize
}

impl Shear {
    /// The shear `s` of a field of `dims`.
    pub fn new(dims: [usize; 4], s: [i8; 2]) -> Shear {
        let table = |k: usize| -> Vec<usize> {
            if dims[k] > TABLE_MAX {
                return Vec::new();
            }
            (0..dims[k]).map(|i| to_stored(s[k], i, dims, k)).collect()
        };
        Shear {
            dims,
            s,
            to_stored3: table(0),
            to_stored4: table(1),
        }
    }

    /// The offset added to the `d` index of camera index `i` on axis `k` (0 or 1).
    #[inline]
    fn add(&self, k: usize, i: usize) -> usize {
        let t = if k == 0 {
            &self.to_stored3
        } else {
            &self.to_stored4
        };
        match t.get(i) {
            Some(&a) => a,
            None => to_stored(self.s[k], i, self.dims, k),
        }
    }

    /// Whether this shear moves any sample.
    pub fn is_identity(&self) -> bool {
        (self.s[0] == 0 || self.dims[2] == 1 || self.dims[0] == 1)
            && (self.s[1] == 0 || self.dims[3] == 1 || self.dims[1] == 1)
            || self
                .to_stored3
                .iter()
                .chain(&self.to_stored4)
                .all(|&o| o == 0)
                && self.to_stored3.len() == self.dims[0]
                && self.to_stored4.len() == self.dims[1]
    }

    /// The stored index of original sample `idx` (in range).
    #[inline]
    pub fn stored(&self, idx: [usize; 4]) -> [usize; 4] {
        let wrap = |v: usize, n: usize| if v >= n { v - n } else { v };
        [
            idx[0],
            idx[1],
            wrap(idx[2] + self.add(0, idx[0]), self.dims[2]),
            wrap(idx[3] + self.add(1, idx[1]), self.dims[3]),
        ]
    }

    /// Rearranges interleaved samples (`c` per ray, C order of `dims`) from
    /// the original to the stored order (`forward`) or back.
    pub fn apply<T: Copy + Send + Sync>(&self, data: &mut [T], c: usize, forward: bool) {
        let [_, n2, n3, n4] = self.dims;
        let view = n3 * n4 * c;
        if view == 0 || self.is_identity() {
            return;
        }
        data.par_chunks_mut(view).enumerate().for_each(|(v, out)| {
            let (a3, a4) = (self.add(0, v / n2), self.add(1, v % n2));
            if a3 == 0 && a4 == 0 {
                return;
            }
            let src = out.to_vec();
            for g3 in 0..n3 {
                // Stored row g3 holds original row j3 with g3 = j3 + a3 (mod n3).
                let j3 = (g3 + n3 - a3) % n3;
                for g4 in 0..n4 {
                    let j4 = (g4 + n4 - a4) % n4;
                    let (g, j) = ((g3 * n4 + g4) * c, (j3 * n4 + j4) * c);
                    if forward {
                        out[g..g + c].copy_from_slice(&src[j..j + c]);
                    } else {
                        out[j..j + c].copy_from_slice(&src[g..g + c]);
                    }
                }
            }
        });
    }

    /// A copy of `field` in stored order.
    pub fn forward_field(&self, field: &LightField) -> Result<LightField> {
        if field.dims() != self.dims {
            return Err(Error::param("shear built for other dims"));
        }
        let c = field.channels();
        let samples = match field.samples() {
            Samples::U8(v) => Samples::U8(self.sheared(v, c)),
            Samples::U16(v) => Samples::U16(self.sheared(v, c)),
            Samples::F32(v) => Samples::F32(self.sheared(v, c)),
        };
        LightField::new(self.dims, c, samples)?.with_geometry(field.geometry)
    }

    fn sheared<T: Copy + Send + Sync>(&self, v: &[T], c: usize) -> Vec<T> {
        let mut out = v.to_vec();
        self.apply(&mut out, c, true);
        out
    }
}

/// One float plane of a field (the mean of its channels) for the shift
/// estimators, which compare neighbouring views row by row.
struct Probe {
    g: Vec<f32>,
    d: [usize; 4],
}

impl Probe {
    fn new(field: &LightField) -> Probe {
        let (d, c) = (field.dims(), field.channels());
        let s = field.samples();
        let n: usize = d.iter().product();
        // Per type and in runs of rays, so the loop is not a dispatch per
        // sample; the channels add in order, as a sum from zero would.
        fn mean<T: Copy + Sync>(v: &[T], c: usize, f: impl Fn(T) -> f32 + Sync) -> Vec<f32> {
            let mut g = vec![0f32; v.len() / c.max(1)];
            g.par_chunks_mut(1 << 14)
                .zip(v.par_chunks(c.max(1) << 14))
                .for_each(|(g, v)| {
                    for (g, ray) in g.iter_mut().zip(v.chunks_exact(c)) {
                        *g = ray.iter().fold(-0.0f32, |a, &x| a + f(x)) / c as f32;
                    }
                });
            g
        }
        let g = match s {
            Samples::U8(v) => mean(&v[..n * c], c, |x| x as f32),
            Samples::U16(v) => mean(&v[..n * c], c, |x| x as f32),
            Samples::F32(v) => mean(&v[..n * c], c, |x| x),
        };
        Probe { g, d }
    }

    /// `|S_t b - a|` on row `y` of views `a` and `b` into `acc[lo..hi]`,
    /// the columns whose reads stay inside the view (`None` when the row's
    /// reads leave it): the neighbour `b` read `t` pixels further along
    /// pixel axis `axis + 2`, Lanczos-3 interpolated (lfw §3.6).
    fn diff_row(
        &self,
        axis: usize,
        taps: &Taps,
        a: &[f32],
        b: &[f32],
        y: usize,
        acc: &mut [f32],
    ) -> Option<(usize, usize)> {
        let (h, w) = (self.d[2], self.d[3]);
        let ra = &a[y * w..(y + 1) * w];
        acc.iter_mut().for_each(|x| *x = 0.0);
        let (lo, hi) = if axis == 0 {
            // Rows y + q + k of the neighbour.
            let (y0, y1) = (
                y as i64 + taps.q + taps.span().0,
                y as i64 + taps.q + taps.span().1,
            );
            if y0 < 0 || y1 >= h as i64 {
                return None;
            }
            for (off, wk) in taps.offsets() {
                let yy = (y as i64 + taps.q + off) as usize;
                let rb = &b[yy * w..(yy + 1) * w];
                acc.iter_mut().zip(rb).for_each(|(x, &v)| *x += wk * v);
            }
            (0, w)
        } else {
            // Columns x + q + k of the neighbour's row y.
            let lo = (-(taps.q + taps.span().0)).clamp(0, w as i64) as usize;
            let hi = (w as i64 - (taps.q + taps.span().1)).clamp(lo as i64, w as i64) as usize;
            if hi == lo {
                return None;
            }
            let rb = &b[y * w..(y + 1) * w];
            for (off, wk) in taps.offsets() {
                let s0 = (lo as i64 + taps.q + off) as usize;
                acc[lo..hi]
                    .iter_mut()
                    .zip(&rb[s0..s0 + (hi - lo)])
                    .for_each(|(x, &v)| *x += wk * v);
            }
            (lo, hi)
        };
        acc[lo..hi]
            .iter_mut()
            .zip(&ra[lo..hi])
            .for_each(|(p, a)| *p = (*p - a).abs());
        Some((lo, hi))
    }

    /// View `v` on camera axis `axis` at index `o` of the other camera axis.
    fn view(&self, axis: usize, v: usize, o: usize) -> &[f32] {
        let d = self.d;
        let img = d[2] * d[3];
        let (i1, i2) = if axis == 0 { (v, o) } else { (o, v) };
        &self.g[(i1 * d[1] + i2) * img..(i1 * d[1] + i2 + 1) * img]
    }

    /// Mean absolute difference between each view and its neighbour on
    /// camera axis `axis`, read `t` pixels further along pixel axis
    /// `axis + 2` ([`Probe::diff_row`]), on every `r`-th row (about 2^20
    /// pixel pairs). Infinite when no read stays inside the views.
    fn cost(&self, axis: usize, t: f64) -> f64 {
        let d = self.d;
        let taps = Taps::new(t);
        let pairs = (d[axis] - 1) * d[1 - axis];
        let r = (pairs * d[2] * d[3] / (1 << 20)).max(1);
        let (sum, count) = (0..pairs)
            .into_par_iter()
            .map(|k| {
                let (v, o) = (k / d[1 - axis], k % d[1 - axis]);
                let (a, b) = (self.view(axis, v, o), self.view(axis, v + 1, o));
                let (mut sum, mut count) = (0f64, 0u64);
                let mut acc = vec![0f32; d[3]];
                for y in (0..d[2]).step_by(r) {
                    if let Some((lo, hi)) = self.diff_row(axis, &taps, a, b, y, &mut acc) {
                        sum += lane_sum(&acc[lo..hi]) as f64;
                        count += (hi - lo) as u64;
                    }
                }
                (sum, count)
            })
            .reduce(|| (0.0, 0), |x, y| (x.0 + y.0, x.1 + y.1));
        if count == 0 {
            f64::INFINITY
        } else {
            sum / count as f64
        }
    }

    /// Per block of `block` pixels of the predicted views: the sum and count
    /// of [`Probe::diff_row`] between each odd view on camera axis `axis`
    /// (in the middle of the other camera axis) and its neighbours read at
    /// `p -+ t`, every other row. The blocks lie on the grid of the view the
    /// first camera level predicts, where the lifting applies the map
    /// (lfw §3.6).
    fn block_cost(&self, axis: usize, t: f64, block: usize) -> Vec<(f64, u64)> {
        let d = self.d;
        let (rows, cols) = (d[2].div_ceil(block), d[3].div_ceil(block));
        let taps = [Taps::new(-t), Taps::new(t)];
        let o = d[1 - axis] / 2;
        let reads: Vec<(usize, usize, usize)> = (1..d[axis])
            .step_by(2)
            .flat_map(|v| [(v, v - 1, 0), (v, v + 1, 1)])
            .filter(|&(_, n, _)| n < d[axis])
            .collect();
        reads
            .into_par_iter()
            .map(|(v, n, k)| {
                let (a, b) = (self.view(axis, v, o), self.view(axis, n, o));
                let mut out = vec![(0f64, 0u64); rows * cols];
                let mut acc = vec![0f32; d[3]];
                for y in (0..d[2]).step_by(2) {
                    let Some((lo, hi)) = self.diff_row(axis, &taps[k], a, b, y, &mut acc) else {
                        continue;
                    };
                    let (b0, b1) = (lo / block, hi.div_ceil(block));
                    let row = &mut out[(y / block) * cols + b0..(y / block) * cols + b1];
                    for (e, bc) in row.iter_mut().zip(b0..b1) {
                        let (x0, x1) = ((bc * block).max(lo), ((bc + 1) * block).min(hi));
                        // In order from zero, as `sum` adds.
                        let s = acc[x0..x1].iter().fold(-0.0f32, |a, &x| a + x);
                        e.0 += s as f64;
                        e.1 += (x1 - x0) as u64;
                    }
                }
                out
            })
            .reduce(
                || vec![(0f64, 0u64); rows * cols],
                |mut x, y| {
                    x.iter_mut().zip(&y).for_each(|(p, q)| {
                        p.0 += q.0;
                        p.1 += q.1
                    });
                    x
                },
            )
    }

    /// The integer shift of [`estimate`] on camera axis `axis` (0 if none).
    fn whole(&self, axis: usize) -> i8 {
        let (nv, np) = (self.d[axis], self.d[axis + 2]);
        if nv < 2 || np < 4 {
            return 0;
        }
        let max = (MAX_SHEAR as usize).min((np - 1) / 4) as i8;
        let costs: Vec<(i8, f64)> = (-max..=max)
            .into_par_iter()
            .map(|sh| (sh, self.cost(axis, sh as f64)))
            .collect();
        let zero = costs
            .iter()
            .find(|x| x.0 == 0)
            .map_or(f64::INFINITY, |x| x.1);
        pick(&costs, zero).unwrap_or(0)
    }
}

/// The sum of `v` in eight interleaved partial sums, which the compiler
/// keeps in one vector register (a sum in order is one dependent add per
/// value, most of a cost's time).
fn lane_sum(v: &[f32]) -> f32 {
    let mut lanes = [0f32; 8];
    let chunks = v.chunks_exact(8);
    let tail = chunks.remainder().iter().fold(0f32, |a, &x| a + x);
    for c in chunks {
        lanes.iter_mut().zip(c).for_each(|(l, &x)| *l += x);
    }
    lanes.iter().fold(tail, |a, &x| a + x)
}

/// The candidate of `costs` with the least finite cost, if it beats shift 0 by 3%.
fn pick<T: Copy>(costs: &[(T, f64)], zero: f64) -> Option<T> {
    costs
        .iter()
        .filter(|x| x.1.is_finite())
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .filter(|x| x.1 < 0.97 * zero)
        .map(|x| x.0)
}

/// The integer shear `[s1, s2]` in `-MAX_SHEAR..=MAX_SHEAR` that best aligns
/// neighbouring views of `field`: per axis pair, the shift minimising the
/// mean absolute difference between each view and its neighbour on that
/// camera axis (the mean of the channels, on about 2^20 pixel pairs per
/// candidate). A candidate must beat no shear by 3%, so fields without a
/// dominant disparity (or with dense camera axes) keep `[0, 0]`.
pub fn estimate(field: &LightField) -> [i8; 2] {
    let p = Probe::new(field);
    [p.whole(0), p.whole(1)]
}

/// The disparity `[δ1, δ2]` of the compensated lifting (lfw §3.6), in
/// eighths of a pixel per view step: per camera axis the integer shear of
/// [`estimate`], refined to the eighth of a pixel within one pixel of it
/// that minimises the interpolated mean absolute difference of
/// neighbouring views. `[0, 0]` where no shift beats none by 3%.
pub fn estimate_disparity(field: &LightField) -> [i8; 2] {
    disparity_of(&Probe::new(field))
}

/// [`estimate_disparity`] and then the candidate disparity maps on one
/// reading of the field (what the encoder asks for): the global disparity
/// in eighths of a pixel and the maps that pay, finest first, one per side
/// of [`MAP_BLOCKS`] whose grid fits the header. Per camera axis and
/// block: the quarter pixel that minimises the interpolated mean absolute
/// difference of the neighbouring views in the middle row (column) of the
/// camera grid (whole pixels up to 15 px, or a quarter of the view, either
/// side of the global value, then quarter pixels within one pixel of each
/// 16-pixel block's best whole pixel), kept where it beats the global value
/// by 3%, then a 3x3 median. A map pays when it lowers the total difference
/// by 5% over the global value. With a global value of 0 the maps are
/// offered only where the whole-pixel shear is 0 as well.
pub fn estimate_alignment(field: &LightField) -> ([i8; 2], Vec<DisparityMap>) {
    let p = Probe::new(field);
    let g = disparity_of(&p);
    // Where no one disparity pays, the dominant depth sits at 0 (a focal
    // plane) and other depths may still move: the maps are offered then
    // too, unless a whole-pixel shear is what the field wants, and the
    // encoder weighs them against no compensation at all.
    let maps = if g != [0, 0] || [p.whole(0), p.whole(1)] == [0, 0] {
        maps_of(&p, g)
    } else {
        Vec::new()
    };
    (g, maps)
}

fn disparity_of(p: &Probe) -> [i8; 2] {
    let mut best = [0i8; 2];
    for (axis, b) in best.iter_mut().enumerate() {
        let (nv, np) = (p.d[axis], p.d[axis + 2]);
        if nv < 2 || np < 16 {
            continue;
        }
        let centre = p.whole(axis) as i32 * 8;
        let costs: Vec<(i8, f64)> = (centre - 7..=centre + 7)
            .into_par_iter()
            .filter(|e| e.abs() <= 127)
            .map(|e| (e as i8, p.cost(axis, e as f64 / 8.0)))
            .collect();
        let zero = p.cost(axis, 0.0);
        *b = pick(&costs, zero).unwrap_or(0);
    }
    best
}

/// Per-view gains for a field whose views differ in exposure (vignetting
/// of a plenoptic capture, lfw §3.7): per view `(i1, i2)` (index `i1 N2 +
/// i2`) the gain code of its mean over the brightest view's mean, or none
/// (empty) when the gains differ from one by less than 3% or do not make
/// neighbouring views alike: the mean absolute difference of each view
/// and its neighbour, read `t[axis]` pixels along (the global disparity),
/// must fall by 3% with the gains divided out (measured in the divided
/// units, which favours no gains). Parallax alone moves the means too
/// (blender-shop's by 6.8%) but leaves the difference as it is.
pub fn estimate_gains(field: &LightField, t: [f64; 2]) -> Vec<u16> {
    use crate::stream::header::GAIN_ONE;
    let d = field.dims();
    let img = d[2] * d[3];
    if d[0] * d[1] < 2 || img == 0 {
        return Vec::new();
    }
    // The means straight from the samples (every channel alike, as the
    // probe's luma): most fields stop at the spread test below, before a
    // probe of the whole field is built.
    let c = field.channels();
    fn sums<T: Copy + Sync>(v: &[T], per: usize, f: impl Fn(T) -> f64 + Sync) -> Vec<f64> {
        v.par_chunks(per.max(1))
            .map(|w| w.iter().map(|&x| f(x)).sum())
            .collect()
    }
    let per = img * c;
    let means: Vec<f64> = match field.samples() {
        Samples::U8(v) => sums(v, per, |x| x as f64),
        Samples::U16(v) => sums(v, per, |x| x as f64),
        Samples::F32(v) => sums(v, per, |x| x as f64),
    }
    .into_iter()
    .map(|s| s / per as f64)
    .collect();
    let top = means.iter().copied().fold(0.0, f64::max);
    if !(top.is_finite() && top > 0.0) {
        return Vec::new();
    }
    let one = GAIN_ONE as f64;
    let codes: Vec<u16> = means
        .iter()
        .map(|&m| (m / top * one).round().clamp(1.0, one) as u16)
        .collect();
    if codes.iter().all(|&c| c as f64 >= 0.97 * one) {
        return Vec::new();
    }
    let p = Probe::new(field);
    let g =
        p.g.par_chunks(img)
            .zip(&codes)
            .flat_map_iter(|(v, &c)| {
                let s = GAIN_ONE / c as f32;
                v.iter().map(move |&x| x * s)
            })
            .collect();
    let divided = Probe { g, d };
    let cost = |q: &Probe| -> f64 { (0..2).filter(|&a| d[a] > 1).map(|a| q.cost(a, t[a])).sum() };
    if cost(&divided) < 0.97 * cost(&p) {
        codes
    } else {
        Vec::new()
    }
}

/// Per camera axis and block of `map`: the neighbours that predict the
/// block best (lfw §3.6, [`Side`]), from the luma `plane` of a field of
/// `dims`. At the first camera level every odd view is predicted from its
/// two neighbours read at `p -+ δ`; per block the mean absolute residual of
/// that prediction is compared with each neighbour's alone, and a block goes
/// one-sided when one neighbour alone leaves less than `keep` times the
/// residual of both (an occlusion: the other neighbour sees something
/// else). Axes with fewer than three views keep both.
pub fn estimate_sides(
    plane: &[f32],
    dims: [usize; 4],
    map: &DisparityMap,
    keep: f64,
) -> [Vec<Side>; 2] {
    let (h, w) = (dims[2], dims[3]);
    let img = h * w;
    let nb = map.rows * map.cols;
    let block_of = |y: usize, x: usize| {
        (y / map.block).min(map.rows - 1) * map.cols + (x / map.block).min(map.cols - 1)
    };
    [0usize, 1].map(|axis| {
        if dims[axis] < 3 || plane.len() < dims.iter().product::<usize>() {
            return Vec::new();
        }
        let taps: [Vec<Taps>; 2] = [-1.0, 1.0].map(|sign| {
            map.px[axis]
                .iter()
                .map(|&d| Taps::new(sign * d as f64))
                .collect()
        });
        let view = |v: usize, o: usize| {
            let (i1, i2) = if axis == 0 { (v, o) } else { (o, v) };
            &plane[(i1 * dims[1] + i2) * img..(i1 * dims[1] + i2 + 1) * img]
        };
        // `(S_t x)[y, x]` along pixel axis `axis + 2`, reads clamped to the view.
        let read = |src: &[f32], t: &Taps, y: usize, x: usize| -> f32 {
            t.offsets()
                .map(|(k, wk)| {
                    let (yy, xx) = if axis == 0 {
                        ((y as i64 + t.q + k).clamp(0, h as i64 - 1) as usize, x)
                    } else {
                        (y, (x as i64 + t.q + k).clamp(0, w as i64 - 1) as usize)
                    };
                    wk * src[yy * w + xx]
                })
                .sum()
        };
        let lines: Vec<(usize, usize)> = (0..dims[1 - axis])
            .flat_map(|o| (1..dims[axis] - 1).step_by(2).map(move |v| (v, o)))
            .collect();
        // Per block: |both|, |lower alone|, |higher alone|.
        let cost = lines
            .par_iter()
            .map(|&(v, o)| {
                let (a, c, b) = (view(v - 1, o), view(v, o), view(v + 1, o));
                let mut acc = vec![[0f64; 3]; nb];
                for y in (0..h).step_by(2) {
                    for x in 0..w {
                        let k = block_of(y, x);
                        let el = read(a, &taps[0][k], y, x) - c[y * w + x];
                        let er = read(b, &taps[1][k], y, x) - c[y * w + x];
                        let e = &mut acc[k];
                        e[0] += (0.5 * (el + er)).abs() as f64;
                        e[1] += el.abs() as f64;
                        e[2] += er.abs() as f64;
                    }
                }
                acc
            })
            .reduce(
                || vec![[0f64; 3]; nb],
                |mut x, y| {
                    x.iter_mut()
                        .zip(&y)
                        .for_each(|(p, q)| (0..3).for_each(|i| p[i] += q[i]));
                    x
                },
            );
        let sides: Vec<Side> = cost
            .iter()
            .map(|e| {
                let (k, best) = if e[1] <= e[2] {
                    (Side::Lower, e[1])
                } else {
                    (Side::Higher, e[2])
                };
                if best < keep * e[0] {
                    k
                } else {
                    Side::Both
                }
            })
            .collect();
        if sides.iter().all(|&s| s == Side::Both) {
            Vec::new()
        } else {
            sides
        }
    })
}

/// Block side of the disparity map [`estimate_disparity_map`] returns, in pixels.
pub const MAP_BLOCK: usize = 16;

/// Block sides of the candidate maps [`estimate_alignment`] offers the
/// encoder, which picks one by rate (a finer map predicts better and costs
/// more header bytes).
pub const MAP_BLOCKS: [usize; 5] = [4, 8, 16, 32, 64];

/// A disparity per block of [`MAP_BLOCK`] pixels (lfw §3.6) for a scene
/// whose depth varies, or `None` when one disparity (`global`, eighths of a
/// pixel, from [`estimate_disparity`]) does as well: the 16-pixel candidate of
/// [`estimate_alignment`].
pub fn estimate_disparity_map(field: &LightField, global: [i8; 2]) -> Option<DisparityMap> {
    maps_of(&Probe::new(field), global)
        .into_iter()
        .find(|m| m.block == MAP_BLOCK)
}

/// Per block of `f` x `f` cells of a `rows` x `cols` grid: the sums of `cells`.
fn aggregate(cells: &[(f64, u64)], rows: usize, cols: usize, f: usize) -> Vec<(f64, u64)> {
    if f == 1 {
        return cells.to_vec();
    }
    let (br, bc) = (rows.div_ceil(f), cols.div_ceil(f));
    let mut out = vec![(0f64, 0u64); br * bc];
    // Each block adds its cells row by row, left to right.
    for (r, line) in cells.chunks_exact(cols).enumerate() {
        let o = &mut out[(r / f) * bc..(r / f + 1) * bc];
        for (e, run) in o.iter_mut().zip(line.chunks(f)) {
            for x in run {
                e.0 += x.0;
                e.1 += x.1;
            }
        }
    }
    out
}

fn mean_cost(c: (f64, u64)) -> f64 {
    if c.1 == 0 {
        f64::INFINITY
    } else {
        c.0 / c.1 as f64
    }
}

/// The candidate disparity maps, one per block side of [`MAP_BLOCKS`] whose
/// grid fits the header (at least 2 x 2, at most `MAX_MAP_BLOCKS`) and
/// that pays, finest first. Per camera axis and block: the quarter pixel
/// that minimises the interpolated mean absolute difference of the
/// neighbouring views in the middle row (column) of the camera grid (whole
/// pixels up to 15 px, or a quarter of the view, either side of `global`,
/// then quarter pixels within
/// one pixel of each 16-pixel block's best whole pixel), kept only where it
/// beats `global` by 3%, then a 3x3 median. A map pays when it lowers the
/// total difference by 5% over `global`. The costs are read once, per cell
/// of the finest side, and summed per block.
fn maps_of(p: &Probe, global: [i8; 2]) -> Vec<DisparityMap> {
    let d = p.d;
    // The cells bound the cost tables: at most 2^16 cells a candidate.
    let mut cell = MAP_BLOCKS[0];
    while d[2].div_ceil(cell) * d[3].div_ceil(cell) > 1 << 16 {
        cell *= 2;
    }
    let (crows, ccols) = (d[2].div_ceil(cell), d[3].div_ceil(cell));
    // Per axis: the candidates (ascending eighths), their cell costs, and
    // the index of `global`; `None` for an axis with one view.
    let mut axes = Vec::with_capacity(2);
    for axis in 0..2 {
        let g = global[axis] as i32;
        if d[axis] < 2 {
            axes.push(None);
            continue;
        }
        // At most a quarter of the view's length along the shift.
        let reach = (d[axis + 2] as i32 / 4).clamp(1, 15);
        let whole: Vec<i32> = (-reach..=reach)
            .map(|k| g + 8 * k)
            .filter(|e| e.abs() <= 127)
            .collect();
        let whole_costs: Vec<Vec<(f64, u64)>> = whole
            .par_iter()
            .map(|&e| p.block_cost(axis, e as f64 / 8.0, cell))
            .collect();
        let f = (MAP_BLOCK / cell).max(1);
        let coarse: Vec<Vec<(f64, u64)>> = whole_costs
            .iter()
            .map(|c| aggregate(c, crows, ccols, f))
            .collect();
        let mut wanted = std::collections::BTreeSet::from([g]);
        let blocks = coarse.first().map_or(0, Vec::len);
        let best_whole = (0..blocks).filter_map(|b| {
            (0..whole.len())
                .min_by(|&x, &y| mean_cost(coarse[x][b]).total_cmp(&mean_cost(coarse[y][b])))
        });
        for k in best_whole.collect::<Vec<_>>() {
            wanted.extend(
                (-4..=4)
                    .map(|q| whole[k] + 2 * q)
                    .filter(|e| e.abs() <= 127),
            );
        }
        let cands: Vec<i32> = wanted.into_iter().collect();
        let costs: Vec<Vec<(f64, u64)>> = cands
            .par_iter()
            .map(|&e| match whole.iter().position(|&w| w == e) {
                Some(k) => whole_costs[k].clone(),
                None => p.block_cost(axis, e as f64 / 8.0, cell),
            })
            .collect();
        let gi = cands.iter().position(|&e| e == g).unwrap_or(0);
        axes.push(Some((cands, costs, gi)));
    }
    let map_of = |block: usize| {
        let (rows, cols) = (d[2].div_ceil(block), d[3].div_ceil(block));
        if rows < 2 || cols < 2 || rows * cols > crate::stream::header::MAX_MAP_BLOCKS {
            return None;
        }
        let mut px: [Vec<f32>; 2] = [vec![0.0; rows * cols], vec![0.0; rows * cols]];
        let (mut map_total, mut global_total) = (0f64, 0f64);
        for (axis, a) in axes.iter().enumerate() {
            px[axis].fill(global[axis] as f32 / 8.0);
            let Some((cands, cell_costs, gi)) = a else {
                continue;
            };
            let costs: Vec<Vec<(f64, u64)>> = cell_costs
                .iter()
                .map(|c| aggregate(c, crows, ccols, block / cell))
                .collect();
            let gi = *gi;
            let raw: Vec<usize> = (0..rows * cols)
                .map(|b| {
                    let best = (0..cands.len())
                        .min_by(|&x, &y| mean_cost(costs[x][b]).total_cmp(&mean_cost(costs[y][b])))
                        .unwrap_or(gi);
                    if mean_cost(costs[best][b]) < 0.97 * mean_cost(costs[gi][b]) {
                        best
                    } else {
                        gi
                    }
                })
                .collect();
            // 3x3 median of the candidate indices (ordered like the disparities).
            for r in 0..rows {
                for c in 0..cols {
                    let mut nb: Vec<usize> = (r.saturating_sub(1)..(r + 2).min(rows))
                        .flat_map(|rr| {
                            (c.saturating_sub(1)..(c + 2).min(cols)).map(move |cc| (rr, cc))
                        })
                        .map(|(rr, cc)| raw[rr * cols + cc])
                        .collect();
                    nb.sort_unstable();
                    let (b, k) = (r * cols + c, nb[nb.len() / 2]);
                    px[axis][b] = cands[k] as f32 / 8.0;
                    map_total += costs[k][b].0;
                    global_total += costs[gi][b].0;
                }
            }
        }
        (map_total < 0.95 * global_total).then_some(DisparityMap {
            warped: false,
            block,
            rows,
            cols,
            px,
            camera_levels: 0,
            sides: [Vec::new(), Vec::new()],
        })
    };
    MAP_BLOCKS
        .into_par_iter()
        .filter(|&b| b >= cell)
        .filter_map(map_of)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::Samples;

    /// Every length, the tail past the last eight included.
    #[test]
    fn lane_sum_adds_every_value() {
        for n in 0..40usize {
            let v: Vec<f32> = (0..n).map(|i| 0.25 + i as f32 * 1.5).collect();
            let exact: f64 = v.iter().map(|&x| x as f64).sum();
            assert!(
                (lane_sum(&v) as f64 - exact).abs() <= 1e-6 * exact.max(1.0),
                "n = {n}"
            );
        }
    }

    /// A block's cost counts the pixel pairs of the view the lifting
    /// predicts (lfw §3.6): damage to the lower view where only the second
    /// block of the middle view reads it leaves the first block at zero.
    #[test]
    fn block_costs_lie_on_the_predicted_view() {
        let (w, t) = (64usize, 8usize);
        let tex = |x: i64| {
            (100.0 + 60.0 * (0.37 * x as f64).sin() + 30.0 * (0.11 * x as f64).cos()) as f32
        };
        let mut v = Vec::with_capacity(3 * 4 * w);
        for view in 0..3i64 {
            for _y in 0..4 {
                for x in 0..w as i64 {
                    // Content moves +t per view step: view k at x shows T(x - t (k - 1)).
                    let mut s = tex(x - t as i64 * (view - 1));
                    // The lower view's columns 8..24 are read by the middle
                    // view's columns 16..32 (its second block) only.
                    if view == 0 && (8..24).contains(&x) {
                        s += 80.0;
                    }
                    v.push(s);
                }
            }
        }
        let lf = LightField::new([1, 3, 4, w], 1, Samples::F32(v)).unwrap();
        let p = Probe::new(&lf);
        let c = p.block_cost(1, t as f64, 16);
        assert_eq!(c.len(), 4);
        assert!(c[0].1 > 0 && c[0].0 < 1e-3, "first block {:?}", c[0]);
        assert!(mean_cost(c[1]) > 20.0, "second block {:?}", c[1]);
        assert!(c[2].0 < 1e-3 && c[3].0 < 1e-3, "{c:?}");
    }
}
