//! Deadzone uniform scalar quantiser and step search.
//!
//! `q = sign(c) * floor(|c| / step)`: the zero bin is `(-step, step)`, twice
//! as wide as the others (the deadzone). A nonzero index reconstructs at
//! `sign(q) * (|q| + offset) * step`, with the reconstruction offset
//! recorded in the stream header (lfw §3, default [`DEFAULT_OFFSET`]).
//! Every coefficient is then off by less than one step, and since the lossy
//! colour and wavelet transforms are orthonormal the mean squared error of
//! the reconstruction is below `step^2` (before the final rounding to integer
//! samples).

use crate::transform::Wavelet;

/// Default reconstruction offset: a little below the bin centre (0.5),
/// because wavelet details are peaked around zero.
pub const DEFAULT_OFFSET: f32 = 0.375;

/// Largest quantisation index magnitude (keeps every index in a 5-byte varint
/// and every sum in `i64`).
pub const MAX_INDEX: i32 = 1 << 30;

/// A deadzone uniform scalar quantiser.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quantiser {
    /// Bin width, > 0.
    pub step: f32,
    /// Reconstruction offset within a bin, in `[0, 1)`.
    pub offset: f32,
}

impl Quantiser {
    /// A quantiser with the default offset.
    pub fn new(step: f32) -> Self {
        Quantiser {
            step,
            offset: DEFAULT_OFFSET,
        }
    }

    /// The index of coefficient `c`.
    #[inline]
    pub fn quantise(&self, c: f32) -> i32 {
        let q = (c.abs() / self.step).floor();
        let q = if q >= MAX_INDEX as f32 {
            MAX_INDEX
        } else {
            q as i32
        };
        if c < 0.0 {
            -q
        } else {
            q
        }
    }

    /// This quantiser with reconstruction offset `offset`.
    pub fn with_offset(self, offset: f32) -> Self {
        Quantiser { offset, ..self }
    }

    /// [`quantise`](Self::quantise) with `inv = 1 / step` precomputed: a
    /// multiply instead of a divide (it may differ from the divide by one
    /// bin for values within an ulp of a bin edge; only the encoder uses it).
    #[inline]
    pub fn quantise_with_inverse(&self, c: f32, inv: f32) -> i32 {
        // Truncation of a non-negative value is the floor; `as` saturates.
        let q = ((c.abs() * inv) as i32).min(MAX_INDEX);
        if c < 0.0 {
            -q
        } else {
            q
        }
    }

    /// The reconstruction of index `q`.
    #[inline]
    pub fn dequantise(&self, q: i32) -> f32 {
        match q {
            0 => 0.0,
            q if q > 0 => (q as f32 + self.offset) * self.step,
            q => (q as f32 - self.offset) * self.step,
        }
    }

    /// Squared error of quantising then reconstructing `c`.
    #[inline]
    pub fn sq_error(&self, c: f32) -> f64 {
        let e = (c - self.dequantise(self.quantise(c))) as f64;
        e * e
    }
}

/// Denominator of the subband weights: a weight is a multiple of `1/64`
/// (lfw §3.3), so that any decoder that computes the synthesis norms to
/// better than about 1e-6 gets the same weights.
pub const WEIGHT_DEN: f64 = 64.0;

/// L2 norms of the 1D synthesis functions of one axis of length `n`
/// (lfw §3.3): entry `l - 1`, for each level `l` that splits the axis, is
/// `[low, high]`, the norm of the function that a unit low coefficient
/// (after `l` levels) and a unit high coefficient (of level `l`) at the
/// middle of their band synthesise through levels `l..=1`. Empty for `n = 1`.
///
/// A function of a fine level on a long axis lies far from both ends, where
/// every position synthesises the same values: it is computed on a line of
/// [`NORM_LINE`] `<< l` samples instead of `n` (the same norms, bit for
/// bit: the same lifting on the same values, the rest zeros), so the cost
/// is that of the few coarse levels, not `n` per level.
pub fn axis_norms(w: Wavelet, n: usize) -> Vec<[f64; 2]> {
    let levels = grids(n).len() - 1;
    (1..=levels)
        .map(|l| {
            // The band of level l holds NORM_LINE coefficients on the short
            // line: its middle is NORM_LINE / 2 >= 16 band positions (16 << l
            // samples) from either end, beyond any support (at most 8 << l).
            let m = match NORM_LINE.checked_shl(l as u32) {
                Some(short) if short < n => short,
                _ => n,
            };
            line_norms(w, m, l)
        })
        .collect()
}

/// Low-band lengths of a line of `n` samples: `n`, `ceil(n / 2)`, ... 1.
fn grids(n: usize) -> Vec<usize> {
    let mut g = vec![n];
    while *g.last().unwrap_or(&1) > 1 {
        let m = g[g.len() - 1];
        g.push(m.div_ceil(2));
    }
    g
}

/// Coefficients in the band of level `l` of the short line of
/// [`axis_norms`].
pub const NORM_LINE: usize = 32;

/// `[low, high]` norms of level `l` on a line of `n` samples (`l` <= its levels).
fn line_norms(w: Wavelet, n: usize, l: usize) -> [f64; 2] {
    let g = grids(n);
    let (low, high) = (g[l], g[l - 1] / 2);
    let norm = |pos: usize| -> f64 {
        let mut x = vec![0f64; n];
        x[pos] = 1.0;
        for k in (1..=l).rev() {
            inverse_1d_f64(w, &mut x[..g[k - 1]]);
        }
        x.iter().map(|v| v * v).sum::<f64>().sqrt()
    };
    [norm(low / 2), norm(low + high / 2)]
}

/// Inverse 1D transform of one deinterleaved line in f64 (lfw §3.4:
/// `ceil(m/2)` low then `floor(m/2)` high coefficients; a line of length 1
/// is left as it is).
fn inverse_1d_f64(w: Wavelet, x: &mut [f64]) {
    use crate::transform as t;
    let m = x.len();
    if m < 2 {
        return;
    }
    let (ns, nd) = (m.div_ceil(2), m / 2);
    let (mut s, mut d) = (x[..ns].to_vec(), x[ns..].to_vec());
    // Whole-sample symmetric extension in lifting form (lfw §3.4).
    let predict = |s: &[f64], d: &mut [f64], a: f64| {
        for i in 0..nd {
            let r = if i + 1 < ns { s[i + 1] } else { s[i] };
            d[i] -= a * (s[i] + r);
        }
    };
    let update = |s: &mut [f64], d: &[f64], b: f64| {
        for i in 0..ns {
            let l = if i >= 1 { d[i - 1] } else { d[0] };
            let r = if i < nd { d[i] } else { d[nd - 1] };
            s[i] -= b * (l + r);
        }
    };
    match w {
        Wavelet::Haar => {
            let r = std::f64::consts::FRAC_1_SQRT_2;
            for i in 0..nd {
                let (l, h) = (s[i], d[i]);
                x[2 * i] = (l + h) * r;
                x[2 * i + 1] = (l - h) * r;
            }
            if ns > nd {
                x[m - 1] = s[ns - 1] * r;
            }
            return;
        }
        Wavelet::Cdf53 => {
            s.iter_mut().for_each(|v| *v /= t::CDF53_LOW_GAIN as f64);
            d.iter_mut().for_each(|v| *v /= t::CDF53_HIGH_GAIN as f64);
            update(&mut s, &d, t::CDF53_UPDATE as f64);
            predict(&s, &mut d, t::CDF53_PREDICT as f64);
        }
        Wavelet::Cdf97 => {
            s.iter_mut().for_each(|v| *v /= t::CDF97_LOW_GAIN as f64);
            d.iter_mut().for_each(|v| *v /= t::CDF97_HIGH_GAIN as f64);
            update(&mut s, &d, t::CDF97_DELTA as f64);
            predict(&s, &mut d, t::CDF97_GAMMA as f64);
            update(&mut s, &d, t::CDF97_BETA as f64);
            predict(&s, &mut d, t::CDF97_ALPHA as f64);
        }
    }
    for i in 0..ns {
        x[2 * i] = s[i];
    }
    for i in 0..nd {
        x[2 * i + 1] = d[i];
    }
}

/// Subband weights of a weighted lossy stream (lfw §3.3): `w[l][s]` for
/// levels `l = 0..=L` (0 unused) and subband masks `s` (bit `3 - k` for a
/// high band on axis `k`, lfw §5.1) is the product over the axes of their
/// synthesis norms ([`axis_norms`]: the high norm of level `l` on the axes
/// of `s`, on the others the low norm of level `min(l, L_k)`, `L_k` the
/// axis' last level), rounded to a multiple of `1 / WEIGHT_DEN` (at least
/// one such unit). A coefficient of level `l`, subband `s`, channel `c` has
/// the step `Δ_c / w[l][s]`.
pub fn subband_weights(dims: [usize; 4], wavelets: [Wavelet; 2]) -> Vec<[f32; 16]> {
    let levels = crate::transform::levels(dims);
    let norms: Vec<Vec<[f64; 2]>> = (0..4)
        .map(|k| axis_norms(wavelets[k / 2], dims[k]))
        .collect();
    let mut out = vec![[1f32; 16]; levels + 1];
    for (l, row) in out.iter_mut().enumerate().skip(1) {
        for (s, w) in row.iter_mut().enumerate() {
            let mut p = 1f64;
            for (k, nk) in norms.iter().enumerate() {
                let high = s >> (3 - k) & 1 == 1;
                p *= axis_factor(nk, l, high);
            }
            *w = ((p * WEIGHT_DEN).round().max(1.0) / WEIGHT_DEN) as f32;
        }
    }
    out
}

/// One weight table of [`PositionWeights`] and the band level of every
/// position along each axis (`usize::MAX` for the last low one).
struct WeightTable {
    wt: std::sync::Arc<Vec<[f32; 16]>>,
    lev: [Vec<usize>; 4],
}

impl WeightTable {
    fn new(dims: [usize; 4], wavelets: [Wavelet; 2]) -> crate::Result<WeightTable> {
        let wt = cached_subband_weights(dims, wavelets)?;
        let lev = std::array::from_fn(|k| band_levels(dims[k]));
        Ok(WeightTable { wt, lev })
    }

    /// The weight of position `p` (an axis of one sample reads index 0).
    fn at(&self, p: [usize; 4]) -> f32 {
        let a: [usize; 4] =
            std::array::from_fn(|k| self.lev[k].get(p[k]).copied().unwrap_or(usize::MAX));
        let m = a.iter().copied().min().unwrap_or(usize::MAX);
        let levels = self.wt.len().saturating_sub(1);
        if m == usize::MAX {
            return self.wt[levels][0];
        }
        let s = (0..4).fold(0usize, |s, k| s | usize::from(a[k] == m) << (3 - k));
        self.wt[m][s]
    }
}

/// The subband weight of every position of a plane (lfw §3.3): of its
/// level and subband in the 4D pyramid, or, for the camera-first order
/// with separable weights (lfw §3.6), the product of its weight in the 2D
/// pyramid of the camera axes and in that of the pixel axes, which is
/// what its synthesis norm is there.
pub struct PositionWeights {
    dims: [usize; 4],
    /// The 4D table, or the camera table then the pixel table.
    tables: Vec<WeightTable>,
    /// The hybrid order's per-axis levels and norms.
    hybrid: Option<Hybrid>,
}

/// The band level of every index of an axis of `n` samples (its level in
/// the axis's own pyramid, `usize::MAX` for index 0 after the last level).
fn band_levels(n: usize) -> Vec<usize> {
    let mut v = vec![usize::MAX; n];
    let (mut hi, mut l) = (n, 0);
    while hi > 1 {
        l += 1;
        let lo = hi.div_ceil(2);
        v[lo..hi].iter_mut().for_each(|x| *x = l);
        hi = lo;
    }
    v
}

/// The factor of one axis, whose per-level norms are `nk`, in the weight
/// of a band at level `l` that is high (`high`) or low on that axis.
fn axis_factor(nk: &[[f64; 2]], l: usize, high: bool) -> f64 {
    match (nk.len(), high) {
        (0, _) => 1.0,
        (lk, true) if l <= lk => nk[l - 1][1],
        // A high band on an axis that does not split: no such subband.
        (_, true) => 1.0,
        (lk, false) => nk[l.min(lk) - 1][0],
    }
}

/// Per position of an axis with band levels `lev`: the index of its level
/// among the distinct ones, and one position of each of them.
fn level_slots(lev: &[usize]) -> (Vec<usize>, Vec<usize>) {
    let mut reps: Vec<usize> = Vec::new();
    let slots = lev
        .iter()
        .enumerate()
        .map(|(x, &l)| match reps.iter().position(|&r| lev[r] == l) {
            Some(s) => s,
            None => {
                reps.push(x);
                reps.len() - 1
            }
        })
        .collect();
    (slots, reps)
}

/// A weight rounded as the tables of [`subband_weights`] are.
fn round_weight(w: f64) -> f32 {
    ((w * WEIGHT_DEN).round().max(1.0) / WEIGHT_DEN) as f32
}

/// Weights of the hybrid order: `h` camera levels on whole views, then the
/// 4D pyramid on the camera low block.
struct Hybrid {
    h: usize,
    lev: [Vec<usize>; 4],
    norms: [Vec<[f64; 2]>; 4],
    lsub: usize,
    lpix: usize,
}

impl Hybrid {
    fn new(dims: [usize; 4], wavelets: [Wavelet; 2], h: usize) -> Hybrid {
        let lev = std::array::from_fn(|k| band_levels(dims[k]));
        let norms = std::array::from_fn(|k| axis_norms(wavelets[k / 2], dims[k]));
        let cam = [dims[0], dims[1], 1, 1];
        let c = crate::transform::low_dims(cam, h);
        Hybrid {
            h,
            lev,
            norms,
            lsub: crate::transform::levels([c[0], c[1], dims[2], dims[3]]),
            lpix: crate::transform::levels([1, 1, dims[2], dims[3]]),
        }
    }

    fn norm(&self, k: usize, l: usize, high: bool) -> f64 {
        axis_factor(&self.norms[k], l, high)
    }

    /// The camera factor of a view whose camera level is on whole views.
    fn camera_at(&self, i0: usize, i1: usize) -> f32 {
        let (a0, a1) = (self.lev[0][i0], self.lev[1][i1]);
        let mc = a0.min(a1);
        round_weight(self.norm(0, mc, a0 == mc) * self.norm(1, mc, a1 == mc))
    }

    /// The pixel factor there: the 2D pyramid's weight.
    fn pixel_at(&self, p: [usize; 4]) -> f32 {
        let (a2, a3) = (self.lev[2][p[2]], self.lev[3][p[3]]);
        let mp = a2.min(a3);
        round_weight(if mp == usize::MAX {
            self.norm(2, self.lpix, false) * self.norm(3, self.lpix, false)
        } else {
            self.norm(2, mp, a2 == mp) * self.norm(3, mp, a3 == mp)
        })
    }

    fn at(&self, p: [usize; 4]) -> f32 {
        let round = round_weight;
        let a: [usize; 4] = std::array::from_fn(|k| self.lev[k][p[k]]);
        let mc = a[0].min(a[1]);
        if mc <= self.h {
            return self.camera_at(p[0], p[1]) * self.pixel_at(p);
        }
        let s: [usize; 4] = std::array::from_fn(|k| {
            if k < 2 && a[k] != usize::MAX {
                a[k] - self.h
            } else {
                a[k]
            }
        });
        let m = s.iter().copied().min().unwrap_or(usize::MAX);
        let (m, any) = if m == usize::MAX {
            (self.lsub, false)
        } else {
            (m, true)
        };
        let w: f64 = (0..4)
            .map(|k| {
                let l = if k < 2 { m + self.h } else { m };
                self.norm(k, l, any && s[k] == m)
            })
            .product();
        round(w)
    }
}

impl PositionWeights {
    /// The weights of a plane of `dims` in the order with `camera_levels`
    /// camera levels on whole views ([`crate::transform::DisparityMap::camera_levels`]):
    /// 0 for the 4D table of lfw §3.3, the camera grid's level count or
    /// more for the separable weights of camera first, the hybrid weights
    /// in between (lfw §3.6).
    pub fn new(
        dims: [usize; 4],
        wavelets: [Wavelet; 2],
        camera_levels: usize,
    ) -> crate::Result<PositionWeights> {
        let lc = crate::transform::levels([dims[0], dims[1], 1, 1]);
        if camera_levels > 0 && camera_levels < lc {
            // The table holds a line as long as the longest axis.
            crate::field::memory::check(
                "bytes to compute the subband weights (memory budget)",
                (dims.iter().copied().max().unwrap_or(1) as u64).checked_mul(8),
            )?;
            return Ok(PositionWeights {
                dims,
                tables: Vec::new(),
                hybrid: Some(Hybrid::new(dims, wavelets, camera_levels)),
            });
        }
        let tables = if camera_levels > 0 {
            vec![
                WeightTable::new([dims[0], dims[1], 1, 1], wavelets)?,
                WeightTable::new([1, 1, dims[2], dims[3]], wavelets)?,
            ]
        } else {
            vec![WeightTable::new(dims, wavelets)?]
        };
        Ok(PositionWeights {
            dims,
            tables,
            hybrid: None,
        })
    }

    /// The weight of position `p`.
    pub fn at(&self, p: [usize; 4]) -> f32 {
        if let Some(h) = &self.hybrid {
            return h.at(p);
        }
        match &self.tables[..] {
            [t] => t.at(p),
            [c, q] => c.at([p[0], p[1], 0, 0]) * q.at([0, 0, p[2], p[3]]),
            _ => 1.0,
        }
    }

    /// The hybrid order's weights by view class (a whole-view camera
    /// weight, or the same camera levels in the 4D pyramid of the low
    /// block), one pixel-weight image per class: per view its factor
    /// ([`Hybrid::camera_at`] in a whole-view class, else 1) and the index
    /// of its class's image, and the images. A weight is factor x image.
    fn hybrid_images(&self, h: &Hybrid) -> (Vec<(f32, usize)>, Vec<Vec<f32>>) {
        use rayon::prelude::*;
        let d = self.dims;
        let img = d[2] * d[3];
        let mut images: Vec<((bool, usize, usize), Vec<f32>)> = Vec::new();
        let keys: Vec<(bool, usize, usize)> = (0..d[0] * d[1])
            .map(|v| {
                let (a0, a1) = (h.lev[0][v / d[1]], h.lev[1][v % d[1]]);
                if a0.min(a1) <= h.h {
                    (true, 0, 0)
                } else {
                    (false, a0, a1)
                }
            })
            .collect();
        // A pixel's weight depends on its position only through its
        // band level on each pixel axis: one value per pair of levels.
        let (slot2, rep2) = level_slots(&h.lev[2]);
        let (slot3, rep3) = level_slots(&h.lev[3]);
        for (v, k) in keys.iter().enumerate() {
            if images.iter().any(|(e, _)| e == k) {
                continue;
            }
            let (i0, i1) = (v / d[1], v % d[1]);
            let table: Vec<Vec<f32>> = rep2
                .iter()
                .map(|&y| {
                    rep3.iter()
                        .map(|&x| {
                            let p = [i0, i1, y, x];
                            if k.0 {
                                h.pixel_at(p)
                            } else {
                                h.at(p)
                            }
                        })
                        .collect()
                })
                .collect();
            let im: Vec<f32> = (0..img)
                .into_par_iter()
                .map(|j| table[slot2[j / d[3]]][slot3[j % d[3]]])
                .collect();
            images.push((*k, im));
        }
        let views = keys
            .iter()
            .enumerate()
            .map(|(v, k)| {
                let f = if k.0 {
                    h.camera_at(v / d[1], v % d[1])
                } else {
                    1.0
                };
                (f, images.iter().position(|(e, _)| e == k).unwrap_or(0))
            })
            .collect();
        (views, images.into_iter().map(|(_, im)| im).collect())
    }

    /// `plane[j]` times its weight, the product [`apply`](Self::apply)
    /// makes, for every `j` with `j % run % stride == 0`, in increasing
    /// `j`: the sample of the weighted plane that an estimate reads,
    /// taken without weighing (or copying) the whole plane.
    pub(crate) fn weighted_sample(&self, plane: &[f32], run: usize, stride: usize) -> Vec<f32> {
        use rayon::prelude::*;
        let d = self.dims;
        let img = d[2] * d[3];
        if img == 0 || run == 0 || stride == 0 {
            return Vec::new();
        }
        // Every sampled position of view `v`, times `wt(v, x)`.
        let sample = |wt: &(dyn Fn(usize, usize) -> f32 + Sync)| -> Vec<f32> {
            plane
                .par_chunks(img)
                .enumerate()
                .flat_map_iter(|(v, view)| {
                    let (lo, hi) = (v * img, v * img + view.len());
                    let mut out = Vec::with_capacity(view.len() / stride + 2);
                    let mut r0 = lo / run * run;
                    while r0 < hi {
                        let a = lo.max(r0);
                        let b = hi.min(r0 + run);
                        let mut j = r0 + (a - r0).div_ceil(stride) * stride;
                        while j < b {
                            out.push(view[j - lo] * wt(v, j - lo));
                            j += stride;
                        }
                        r0 += run;
                    }
                    out
                })
                .collect()
        };
        if let Some(h) = &self.hybrid {
            let (views, images) = self.hybrid_images(h);
            return sample(&|v, x| {
                let (f, i) = views[v];
                f * images[i][x]
            });
        }
        match &self.tables[..] {
            [c, q] => {
                let pix: Vec<f32> = (0..img).map(|j| q.at([0, 0, j / d[3], j % d[3]])).collect();
                let cam: Vec<f32> = (0..d[0] * d[1])
                    .map(|v| c.at([v / d[1], v % d[1], 0, 0]))
                    .collect();
                sample(&|v, x| cam[v] * pix[x])
            }
            [t] => sample(&|v, x| t.at([v / d[1], v % d[1], x / d[3], x % d[3]])),
            _ => sample(&|_, _| 1.0),
        }
    }

    /// Multiplies every coefficient of `plane` (the Mallat layout of the
    /// dims) by its weight, so that one step per channel quantises it with
    /// the step `Δ_c / w`.
    pub fn apply(&self, plane: &mut [f32]) {
        use rayon::prelude::*;
        let d = self.dims;
        let img = d[2] * d[3];
        if img == 0 {
            return;
        }
        if let Some(h) = &self.hybrid {
            let (views, images) = self.hybrid_images(h);
            plane.par_chunks_mut(img).enumerate().for_each(|(v, view)| {
                let (f, i) = views[v];
                for (x, &w) in view.iter_mut().zip(&images[i]) {
                    *x *= f * w;
                }
            });
            return;
        }
        match &self.tables[..] {
            [c, q] => {
                let pix: Vec<f32> = (0..img).map(|j| q.at([0, 0, j / d[3], j % d[3]])).collect();
                plane.par_chunks_mut(img).enumerate().for_each(|(v, view)| {
                    let f = c.at([v / d[1], v % d[1], 0, 0]);
                    for (x, &w) in view.iter_mut().zip(&pix) {
                        *x *= f * w;
                    }
                });
            }
            [t] => {
                let levels = t.wt.len().saturating_sub(1);
                let lev = &t.lev;
                plane.par_chunks_mut(img).enumerate().for_each(|(v, view)| {
                    let (a, b) = (lev[0][v / d[1]], lev[1][v % d[1]]);
                    for (row, &c) in view.chunks_exact_mut(d[3]).zip(&lev[2]) {
                        let m3 = a.min(b).min(c);
                        for (x, &e) in row.iter_mut().zip(&lev[3]) {
                            let m = m3.min(e);
                            *x *= if m == usize::MAX {
                                t.wt[levels][0]
                            } else {
                                let s = ((a == m) as usize) << 3
                                    | ((b == m) as usize) << 2
                                    | ((c == m) as usize) << 1
                                    | (e == m) as usize;
                                t.wt[m][s]
                            };
                        }
                    }
                });
            }
            _ => {}
        }
    }
}

/// [`subband_weights`] of the last few layouts asked for (a decoder asks
/// once per chunk). The computation holds a line as long as the longest
/// axis (8 bytes a sample): dims from a stream header are checked against
/// the memory budget first ([`Error::Limit`](crate::Error::Limit)).
pub fn cached_subband_weights(
    dims: [usize; 4],
    wavelets: [Wavelet; 2],
) -> crate::Result<std::sync::Arc<Vec<[f32; 16]>>> {
    let longest = dims.iter().copied().max().unwrap_or(1) as u64;
    crate::field::memory::check(
        "bytes to compute the subband weights (memory budget)",
        longest.checked_mul(8),
    )?;
    type Entry = ([usize; 4], [Wavelet; 2], std::sync::Arc<Vec<[f32; 16]>>);
    static CACHE: std::sync::Mutex<Vec<Entry>> = std::sync::Mutex::new(Vec::new());
    if let Ok(c) = CACHE.lock() {
        if let Some(e) = c.iter().find(|e| e.0 == dims && e.1 == wavelets) {
            return Ok(e.2.clone());
        }
    }
    let w = std::sync::Arc::new(subband_weights(dims, wavelets));
    if let Ok(mut c) = CACHE.lock() {
        if c.len() >= 8 {
            c.remove(0);
        }
        c.push((dims, wavelets, w.clone()));
    }
    Ok(w)
}

/// The step for `--quality Q` (1..=100) on data whose peak value is `peak`:
/// `step = peak / 255 * 0.5 * 2^((100 - Q) / 11)`, so Q = 100 gives step 0.5
/// (for 8-bit data, near lossless), Q = 67 about 4, Q = 34 about 32 and
/// Q = 1 about 256; every 11 points of quality halve the step.
pub fn quality_to_step(quality: u8, peak: f64) -> f32 {
    let q = quality.clamp(1, 100) as f64;
    (peak / 255.0 * 0.5 * 2f64.powf((100.0 - q) / 11.0)) as f32
}

/// Bisection on `log(step)` over `[lo, hi]` for a measure that decreases
/// as the step grows (bytes, PSNR), `iters` halvings of the bracket.
///
/// With `at_least`, finds the coarsest step whose measure is `>= target`
/// (a PSNR target); otherwise the finest step whose measure is `<= target`
/// (a size target). Returns the step and its measure; when no tried step
/// meets the target, the tried step closest to meeting it.
pub fn search_step(
    lo: f32,
    hi: f32,
    iters: usize,
    target: f64,
    at_least: bool,
    mut measure: impl FnMut(f32) -> crate::Result<f64>,
) -> crate::Result<(f32, f64)> {
    let (mut a, mut b) = ((lo as f64).ln(), (hi as f64).ln());
    let mut best: Option<(f32, f64)> = None;
    let mut fallback: Option<(f32, f64)> = None;
    for _ in 0..iters {
        let m = 0.5 * (a + b);
        let step = m.exp() as f32;
        let v = measure(step)?;
        let ok = if at_least { v >= target } else { v <= target };
        // Meeting the target, a PSNR search goes coarser and a size search finer.
        if ok == at_least {
            a = m;
        } else {
            b = m;
        }
        if ok {
            let better = match best {
                None => true,
                Some((s, _)) => (step > s) == at_least,
            };
            if better {
                best = Some((step, v));
            }
        } else {
            let closer = match fallback {
                None => true,
                Some((_, f)) => (v > f) == at_least,
            };
            if closer {
                fallback = Some((step, v));
            }
        }
    }
    best.or(fallback)
        .ok_or_else(|| crate::Error::param("step search needs at least one iteration"))
}

#[cfg(test)]
mod tests {
    /// The norms on the whole line of `n` samples, every level.
    fn full_line_norms(w: Wavelet, n: usize) -> Vec<[f64; 2]> {
        (1..grids(n).len()).map(|l| line_norms(w, n, l)).collect()
    }

    /// The short lines of fine levels give the whole line's norms, bit for bit.
    #[test]
    fn short_lines_give_the_same_norms() {
        for w in [Wavelet::Haar, Wavelet::Cdf53, Wavelet::Cdf97] {
            for n in (1..=1200).chain([2047, 2048, 2049, 4096, 5000, 8191]) {
                let a = axis_norms(w, n);
                let b = full_line_norms(w, n);
                assert_eq!(a.len(), b.len());
                for (l, (x, y)) in a.iter().zip(&b).enumerate() {
                    assert_eq!(
                        x[0].to_bits(),
                        y[0].to_bits(),
                        "{w:?} n {n} level {}",
                        l + 1
                    );
                    assert_eq!(
                        x[1].to_bits(),
                        y[1].to_bits(),
                        "{w:?} n {n} level {}",
                        l + 1
                    );
                }
            }
        }
    }

    use super::*;

    #[test]
    fn deadzone_bins_and_reconstruction() {
        let q = Quantiser {
            step: 2.0,
            offset: 0.5,
        };
        // Hand-computed: |c| < 2 -> 0; [2,4) -> 1 -> 3.0; [4,6) -> 2 -> 5.0.
        assert_eq!(q.quantise(1.99), 0);
        assert_eq!(q.quantise(-1.99), 0);
        assert_eq!(q.quantise(2.0), 1);
        assert_eq!(q.quantise(-5.5), -2);
        assert_eq!(q.dequantise(1), 3.0);
        assert_eq!(q.dequantise(-2), -5.0);
        assert_eq!(q.dequantise(0), 0.0);
        for i in -1000..1000 {
            let c = i as f32 * 0.0137;
            assert!(q.sq_error(c) < 4.0);
        }
        assert_eq!(q.quantise(1e30), MAX_INDEX);
    }

    /// Norm of what the crate's own 4D inverse makes of a unit coefficient
    /// at `pos` of a `[1, 1, 1, n]` plane: an independent path to the norms.
    fn impulse_norm(w: Wavelet, n: usize, pos: usize) -> f64 {
        let mut x = vec![0f32; n];
        x[pos] = 1.0;
        crate::transform::inverse_f32(&mut x, [1, 1, 1, n], [w; 4]).unwrap();
        x.iter().map(|&v| (v as f64).powi(2)).sum::<f64>().sqrt()
    }

    #[test]
    fn synthesis_norms_match_hand_values_and_the_inverse_transform() {
        // Haar is orthonormal: every interior norm is 1.
        for [lo, hi] in axis_norms(Wavelet::Haar, 64) {
            assert!((lo - 1.0).abs() < 1e-12 && (hi - 1.0).abs() < 1e-12);
        }
        // 5/3, one level: low synthesis (1/2, 1, 1/2) / sqrt2 has norm
        // sqrt(3)/2; the high band is scaled to norm 1 (lfw §3.4).
        let n53 = axis_norms(Wavelet::Cdf53, 64);
        assert!((n53[0][0] - 0.75f64.sqrt()).abs() < 1e-6, "{:?}", n53[0]);
        assert!((n53[0][1] - 1.0).abs() < 1e-6);
        // Away from the ends the scaling function of 5/3 tends to the hat
        // function, norm sqrt(2/3); deeper details are far below 1 (about
        // 0.72): the reason for the weights.
        let long = axis_norms(Wavelet::Cdf53, 512);
        assert!(
            (long[4][0] - (2.0f64 / 3.0).sqrt()).abs() < 0.01,
            "{:?}",
            long[4]
        );
        assert!(long[3][1] < 0.8, "{:?}", long[3]);
        // The DC of a constant line: every low pass has DC gain sqrt2, so a
        // unit DC after L levels synthesises 2^(-L/2) on all n samples:
        // n = 9 (4 levels) gives 3/4, n = 10 gives sqrt(10)/4 (to the f32
        // precision of the lifting gains).
        for w in [Wavelet::Haar, Wavelet::Cdf53, Wavelet::Cdf97] {
            let a = axis_norms(w, 9);
            assert_eq!(a.len(), 4);
            assert!((a[3][0] - 0.75).abs() < 1e-6, "{w:?} {:?}", a[3]);
            let b = axis_norms(w, 10);
            assert!(
                (b[3][0] - 10f64.sqrt() / 4.0).abs() < 1e-6,
                "{w:?} {:?}",
                b[3]
            );
        }
        assert!(axis_norms(Wavelet::Cdf97, 1).is_empty());
        // Against the f32 pyramid: a unit coefficient of the level-l bands.
        for w in [Wavelet::Haar, Wavelet::Cdf53, Wavelet::Cdf97] {
            for n in [2, 3, 9, 10, 37, 64] {
                let norms = axis_norms(w, n);
                let mut g = vec![n];
                while g[g.len() - 1] > 1 {
                    g.push(g[g.len() - 1].div_ceil(2));
                }
                for (l, [lo, hi]) in norms.iter().enumerate() {
                    let (low, high) = (g[l + 1], g[l] / 2);
                    // The low coefficient after l + 1 levels only exists in
                    // the full pyramid at the top; the high one always does.
                    let h = impulse_norm(w, n, low + high / 2);
                    assert!((h - hi).abs() < 1e-5, "{w:?} n={n} l={} {h} {hi}", l + 1);
                    if l + 2 == g.len() {
                        let d = impulse_norm(w, n, 0);
                        assert!((d - lo).abs() < 1e-5, "{w:?} n={n} dc {d} {lo}");
                    }
                }
            }
        }
    }

    #[test]
    fn weights_shape_noise_flat_in_each_order() {
        // Noise of variance 1 / w^2 at each position (what one step does to
        // weighted coefficients), inverse transformed, comes out at about
        // unit power per sample when the weights are the synthesis norms:
        // then one step means one distortion in either order.
        use crate::transform::{inverse_f32_compensated, DisparityMap};
        let dims = [9, 9, 32, 32];
        let w = [Wavelet::Cdf53, Wavelet::Cdf97];
        let axis_w = [w[0], w[0], w[1], w[1]];
        let n: usize = dims.iter().product();
        let mut seed = 11u64;
        let noise: Vec<f32> = (0..n)
            .map(|_| {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
                // Uniform on [-sqrt 3, sqrt 3]: variance 1.
                ((seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 2.0 * 3f32.sqrt()
            })
            .collect();
        let power = |camera_levels: usize, weight_levels: usize| {
            let pw = PositionWeights::new(dims, w, weight_levels).unwrap();
            let mut x = noise.clone();
            for (i, v) in x.iter_mut().enumerate() {
                let p = [
                    i / (dims[1] * dims[2] * dims[3]),
                    (i / (dims[2] * dims[3])) % dims[1],
                    (i / dims[3]) % dims[2],
                    i % dims[3],
                ];
                *v /= pw.at(p);
            }
            let map = DisparityMap {
                camera_levels,
                ..DisparityMap::uniform(dims, [0.0, 0.0])
            };
            inverse_f32_compensated(&mut x, dims, axis_w, &map).unwrap();
            x.iter().map(|&v| (v as f64).powi(2)).sum::<f64>() / n as f64
        };
        let (four, sep, wrong) = (power(0, 0), power(9, 9), power(9, 0));
        let (one, two, one_wrong) = (power(1, 1), power(2, 2), power(1, 0));
        eprintln!(
            "noise power: 4D {four:.3}, camera first {sep:.3}, with 4D weights {wrong:.3}; \
             hybrid 1 {one:.3} (with 4D weights {one_wrong:.3}), hybrid 2 {two:.3}"
        );
        assert!((four - 1.0).abs() < 0.1, "4D pyramid: {four}");
        assert!((sep - 1.0).abs() < 0.1, "camera first: {sep}");
        assert!((one - 1.0).abs() < 0.1, "hybrid, one level: {one}");
        assert!((two - 1.0).abs() < 0.1, "hybrid, two levels: {two}");
        assert!(
            (wrong - 1.0).abs() > 2.0 * (sep - 1.0).abs(),
            "the 4D weights on the camera-first order: {wrong}"
        );
        assert!(
            (one_wrong - 1.0).abs() > 1.5 * (one - 1.0).abs(),
            "the 4D weights on the hybrid order: {one_wrong} against {one}"
        );
    }

    /// `apply` (one image per class of views, a table per pair of pixel
    /// levels) gives every coefficient its `at` weight, in every order.
    #[test]
    fn applied_weights_are_the_position_weights() {
        let dims = [5, 6, 24, 20];
        let w = [Wavelet::Cdf53, Wavelet::Cdf97];
        for h in 0..=3 {
            let pw = PositionWeights::new(dims, w, h).unwrap();
            let mut ones = vec![1f32; dims.iter().product()];
            pw.apply(&mut ones);
            let mut i = 0;
            for i0 in 0..dims[0] {
                for i1 in 0..dims[1] {
                    for i2 in 0..dims[2] {
                        for i3 in 0..dims[3] {
                            let want = pw.at([i0, i1, i2, i3]);
                            assert_eq!(ones[i], want, "order {h} at {:?}", [i0, i1, i2, i3]);
                            i += 1;
                        }
                    }
                }
            }
        }
    }

    /// The weighted sample is, bit for bit, the sample of the weighed
    /// plane: every order (4D table, hybrid, separable), runs shorter and
    /// longer than a view and not dividing it, strides that do not divide
    /// the run.
    #[test]
    fn weighted_sample_is_the_sample_of_the_weighed_plane() {
        let dims = [5, 6, 24, 20];
        let n: usize = dims.iter().product();
        let w = [Wavelet::Cdf53, Wavelet::Cdf97];
        let plane: Vec<f32> = (0..n)
            .map(|i| ((i * 7919 % 1009) as f32 - 504.5) * 0.37)
            .collect();
        for h in 0..=3 {
            let pw = PositionWeights::new(dims, w, h).unwrap();
            let mut weighed = plane.clone();
            pw.apply(&mut weighed);
            for (run, stride) in [
                (1, 1),
                (100, 7),
                (480, 7),
                (1000, 3),
                (1 << 16, 7),
                (97, 200),
            ] {
                let want: Vec<f32> = weighed
                    .chunks(run)
                    .flat_map(|b| b.iter().step_by(stride).copied())
                    .collect();
                let got = pw.weighted_sample(&plane, run, stride);
                assert_eq!(
                    got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    want.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "order {h}, runs of {run}, every {stride}th"
                );
            }
        }
    }

    #[test]
    fn hybrid_weights_meet_both_ends() {
        // The hybrid formula with no level on whole views is the 4D table
        // (exactly), and its whole-view part is the separable product.
        let dims = [9, 7, 20, 12];
        let w = [Wavelet::Cdf53, Wavelet::Cdf97];
        let four = PositionWeights::new(dims, w, 0).unwrap();
        let sep = PositionWeights::new(dims, w, 9).unwrap();
        let h0 = Hybrid::new(dims, w, 0);
        let h2 = Hybrid::new(dims, w, 2);
        let two = PositionWeights::new(dims, w, 2).unwrap();
        let mut ones = vec![1f32; dims.iter().product()];
        two.apply(&mut ones);
        for (i, &one) in ones.iter().enumerate() {
            let p = [
                i / (dims[1] * dims[2] * dims[3]),
                (i / (dims[2] * dims[3])) % dims[1],
                (i / dims[3]) % dims[2],
                i % dims[3],
            ];
            assert_eq!(h0.at(p), four.at(p), "{p:?}");
            assert_eq!(two.at(p), h2.at(p), "{p:?}");
            assert_eq!(one, two.at(p), "apply at {p:?}");
            // Outside the 3 x 2 camera low block left after two levels.
            if p[0] >= 3 || p[1] >= 2 {
                assert_eq!(h2.at(p), sep.at(p), "{p:?}");
            }
        }
    }

    #[test]
    fn subband_weights_are_products_of_axis_norms() {
        let dims = [9, 9, 16, 16];
        let w = [Wavelet::Cdf53, Wavelet::Cdf97];
        let t = subband_weights(dims, w);
        assert_eq!(t.len(), crate::transform::levels(dims) + 1);
        let a = axis_norms(Wavelet::Cdf53, 9);
        let b = axis_norms(Wavelet::Cdf97, 16);
        let round = |x: f64| ((x * WEIGHT_DEN).round() / WEIGHT_DEN) as f32;
        // Level 1, subband high on x1 only (bit 3): hi(x1) lo(x2) lo(d1) lo(d2).
        assert_eq!(t[1][8], round(a[0][1] * a[0][0] * b[0][0] * b[0][0]));
        // Level 4 (the top, 16 -> 1 needs 4 levels; 9 -> 1 too): the root DC.
        assert_eq!(t[4][0], round(0.75 * 0.75 * b[3][0] * b[3][0]));
        for row in &t[1..] {
            for &x in row {
                assert!(x > 0.0 && (x as f64 * WEIGHT_DEN).fract() == 0.0);
            }
        }
    }

    #[test]
    fn quality_mapping_is_monotone_and_anchored() {
        assert!((quality_to_step(100, 255.0) - 0.5).abs() < 1e-6);
        assert!((quality_to_step(1, 255.0) - 256.0).abs() < 1e-3);
        for q in 1..100u8 {
            assert!(quality_to_step(q, 255.0) > quality_to_step(q + 1, 255.0));
        }
    }

    #[test]
    fn search_finds_the_coarsest_step_meeting_a_target() {
        // measure = 1000 / step: ">= 10" holds for step <= 100, so the
        // coarsest such step is 100; "<= 10" holds for step >= 100.
        let f = |s: f32| Ok(1000.0 / s as f64);
        let (s, v) = search_step(0.01, 10000.0, 40, 10.0, true, f).unwrap();
        assert!((s - 100.0).abs() < 0.01 && s <= 100.0, "{s}");
        assert!(v >= 10.0);
        let (s, v) = search_step(0.01, 10000.0, 40, 10.0, false, f).unwrap();
        assert!((s - 100.0).abs() < 0.01 && s >= 100.0, "{s}");
        assert!(v <= 10.0);
        // Unreachable target: the closest step tried.
        let (s, _) = search_step(0.01, 10000.0, 20, 1e9, true, f).unwrap();
        assert!(s < 0.02, "{s}");
    }
}
