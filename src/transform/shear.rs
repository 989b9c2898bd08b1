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
use rayon::prelude::*;

/// Largest shear magnitude the estimator tries, in pixels per view step.
pub const MAX_SHEAR: i8 = 12;

/// A view shear with its per-view index offsets precomputed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Shear {
    dims: [usize; 4],
    /// `(-o3(i1)) mod N3` per `i1`: added to an original `d1` index to give the stored one.
    to_stored3: Vec<usize>,
    /// `(-o4(i2)) mod N4` per `i2`.
    to_stored4: Vec<usize>,
}

/// `s (i - n/2) mod m`, in `0..m`.
fn offset(s: i8, i: usize, n: usize, m: usize) -> usize {
    let v = s as i64 * (i as i64 - (n / 2) as i64);
    v.rem_euclid(m as i64) as usize
}

impl Shear {
    /// The shear `s` of a field of `dims`.
    pub fn new(dims: [usize; 4], s: [i8; 2]) -> Shear {
        let to_stored3 = (0..dims[0])
            .map(|i| (dims[2] - offset(s[0], i, dims[0], dims[2])) % dims[2])
            .collect();
        let to_stored4 = (0..dims[1])
            .map(|i| (dims[3] - offset(s[1], i, dims[1], dims[3])) % dims[3])
            .collect();
        Shear {
            dims,
            to_stored3,
            to_stored4,
        }
    }

    /// Whether this shear moves any sample.
    pub fn is_identity(&self) -> bool {
        self.to_stored3
            .iter()
            .chain(&self.to_stored4)
            .all(|&o| o == 0)
    }

    /// The stored index of original sample `idx` (in range).
    #[inline]
    pub fn stored(&self, idx: [usize; 4]) -> [usize; 4] {
        let wrap = |v: usize, n: usize| if v >= n { v - n } else { v };
        [
            idx[0],
            idx[1],
            wrap(idx[2] + self.to_stored3[idx[0]], self.dims[2]),
            wrap(idx[3] + self.to_stored4[idx[1]], self.dims[3]),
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
            let (a3, a4) = (self.to_stored3[v / n2], self.to_stored4[v % n2]);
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

/// The integer shear `[s1, s2]` in `-MAX_SHEAR..=MAX_SHEAR` that best aligns
/// neighbouring views of `field`: per axis pair, the shift minimising the
/// mean absolute difference between each view and its neighbour on that
/// camera axis (all channels, on a subsample of about 2^20 pixel pairs per
/// candidate). A candidate must beat no shear by 3%, so fields without a
/// dominant disparity (or with dense camera axes) keep `[0, 0]`.
pub fn estimate(field: &LightField) -> [i8; 2] {
    let d = field.dims();
    let c = field.channels();
    let s = field.samples();
    let at = |i: [usize; 4], ch: usize| {
        s.get((((i[0] * d[1] + i[1]) * d[2] + i[2]) * d[3] + i[3]) * c + ch)
    };
    let mut best = [0i8; 2];
    for axis in 0..2 {
        let (nv, np) = (d[axis], d[axis + 2]);
        if nv < 2 || np < 4 {
            continue;
        }
        let pairs = (nv - 1) * d[1 - axis] * d[2] * d[3];
        let stride = (pairs / (1 << 20)).max(1);
        let max = (MAX_SHEAR as usize).min((np - 1) / 4) as i8;
        let cost = |sh: i8| -> f64 {
            let (mut sum, mut count) = (0f64, 0u64);
            let mut k = 0usize;
            while k < pairs {
                // k enumerates (view pair, other camera index, i3, i4).
                let i4 = k % d[3];
                let i3 = (k / d[3]) % d[2];
                let o = (k / (d[3] * d[2])) % d[1 - axis];
                let v = k / (d[3] * d[2] * d[1 - axis]);
                k += stride;
                let a = if axis == 0 {
                    [v, o, i3, i4]
                } else {
                    [o, v, i3, i4]
                };
                let mut b = a;
                b[axis] += 1;
                // The neighbour view at pixel + shift (inside the view only):
                // content that moves by `sh` per view step is aligned by shear `sh`.
                let p = a[axis + 2] as i64 + sh as i64;
                if p < 0 || p >= np as i64 {
                    continue;
                }
                b[axis + 2] = p as usize;
                for ch in 0..c {
                    sum += (at(b, ch) - at(a, ch)).abs() as f64;
                }
                count += 1;
            }
            if count == 0 {
                f64::INFINITY
            } else {
                sum / count as f64
            }
        };
        let costs: Vec<(i8, f64)> = (-max..=max)
            .into_par_iter()
            .map(|sh| (sh, cost(sh)))
            .collect();
        let zero = costs
            .iter()
            .find(|x| x.0 == 0)
            .map_or(f64::INFINITY, |x| x.1);
        if let Some(&(sh, v)) = costs
            .iter()
            .filter(|x| x.1.is_finite())
            .min_by(|x, y| x.1.total_cmp(&y.1))
        {
            if v < 0.97 * zero {
                best[axis] = sh;
            }
        }
    }
    best
}
