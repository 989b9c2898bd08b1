//! 4D wavelet transforms: Haar (orthonormal and integer S-transform), CDF 5/3 and CDF 9/7 lifting.
//!
//! # 1D kernels
//!
//! The 1D kernels are the contract between the pyramid (which walks the 4D
//! field axis by axis, level by level) and the filters. Every kernel works
//! in place on one contiguous line `x` of any length `n >= 1` and leaves it
//! *deinterleaved*: the `ceil(n/2)` low-pass (scaling) coefficients first,
//! then the `floor(n/2)` high-pass (detail) coefficients. Sample `x[2i]`
//! feeds low coefficient `i`, sample `x[2i+1]` feeds high coefficient `i`.
//! A line of length 1 is left unchanged (the pyramid never splits it).
//!
//! **Haar, float** (orthonormal). For each pair `a = x[2i]`, `b = x[2i+1]`:
//! `low_i = (a + b) / sqrt2`, `high_i = (a - b) / sqrt2`. For odd `n > 1`
//! the unpaired last sample `x[n-1]` is carried into the last low
//! coefficient as `x[n-1] * sqrt2`, so that it stays at the scale of its
//! neighbours (a constant line gives a constant low band); the inverse
//! divides it by `sqrt2`. Even-length lines are transformed orthonormally
//! (energy is preserved).
//!
//! **Haar, integer** (the S-transform, lossless). For each pair:
//! `h = a - b`, `l = b + floor(h / 2)` (which equals `floor((a + b) / 2)`);
//! inverse `b = l - floor(h / 2)`, `a = b + h`. The unpaired last sample of
//! an odd line is carried unchanged.
//!
//! **CDF 5/3 and CDF 9/7** are computed by lifting (Daubechies & Sweldens
//! 1998) on the even samples `s_i = x[2i]` and odd samples `d_i = x[2i+1]`
//! with whole-sample symmetric boundary extension (`x[-k] = x[k]`,
//! `x[n-1+k] = x[n-1-k]`), as in JPEG 2000 Part 1 Annex F. In lifting form
//! the extension means: a missing right neighbour `s_{i+1}` of `d_i` is
//! replaced by `s_i`, a missing left neighbour `d_{-1}` of `s_0` by `d_0`,
//! and a missing right neighbour `d_i` of the last `s_i` by `d_{i-1}`.
//!
//! * *Predict* with coefficient `a`: `d_i += a * (s_i + s_{i+1})`.
//! * *Update* with coefficient `b`: `s_i += b * (d_{i-1} + d_i)`.
//!
//! CDF 5/3 float: predict [`CDF53_PREDICT`] = -1/2, update [`CDF53_UPDATE`] = 1/4,
//! then low `*=` [`CDF53_LOW_GAIN`], high `*=` [`CDF53_HIGH_GAIN`].
//! CDF 5/3 integer (reversible, JPEG 2000 eq. F-5/F-6):
//! `d_i -= floor((s_i + s_{i+1}) / 2)`, then `s_i += floor((d_{i-1} + d_i + 2) / 4)`;
//! no scaling. CDF 9/7 float: predict [`CDF97_ALPHA`], update [`CDF97_BETA`],
//! predict [`CDF97_GAMMA`], update [`CDF97_DELTA`], then low `*=`
//! [`CDF97_LOW_GAIN`], high `*=` [`CDF97_HIGH_GAIN`]. CDF 9/7 has no
//! integer form.
//!
//! **Normalisation of the float kernels.** Every float analysis low-pass has
//! DC gain `sqrt2` (a constant line `c` gives low coefficients `c * sqrt2`, as
//! Haar does), and the high-pass gain is chosen so that the one-level
//! synthesis function of a high coefficient has unit L2 norm. The transform
//! is then near-orthonormal: one quantiser step gives about the same error
//! in every subband and at every level.
//!
//! # 4D pyramid
//!
//! [`forward_f32`] and friends apply the non-standard (pyramid) decomposition
//! to one channel plane stored in C order of `(x1, x2, d1, d2)`. Level 1 is
//! the finest. At each level the current low (scaling) block is the box
//! `[0, low_dims(dims, level-1)[k])` on each axis `k`; along every axis whose
//! low-block length is `> 1` (see [`split_axes`]), in the order 0, 1, 2, 3,
//! all lines of that box along that axis are transformed by the axis' 1D
//! kernel and left deinterleaved in place (Mallat layout). The next level
//! works on the box `[0, low_dims(dims, level)[k])`. An axis that reaches
//! length 1 stops splitting, so a level splits 1 to 4 axes. The inverse
//! undoes the levels from coarsest to finest and, within a level, the axes
//! in the order 3, 2, 1, 0 (which makes the integer forms exactly
//! reversible: their rounding does not commute between axes).
//!
//! # Point and region evaluation
//!
//! [`eval_point`], [`eval_region`] and their `_i32` forms return what the
//! full inverse would produce at one sample or on a box, reading only the
//! coefficients whose synthesis functions reach it (a local inverse over a
//! small window per level; for Haar the single chain of paper eqs. 21-22).
//! They repeat the inverse's arithmetic step for step, so they are
//! bit-identical to [`inverse_f32`] / [`inverse_i32`].
//!
//! # Choosing wavelets
//!
//! Measured on the luma of `lytro-flowers1` and `hci-antinous`
//! (`cargo run --release --example transform_bench -- compaction DIR`),
//! CDF 9/7 on all four axes compacts best at every budget tried; 5/3 on the
//! camera axes costs 0.2-0.5 dB of N-term PSNR, Haar there 1.5-2.5 dB. For
//! the integer forms 5/3 on all axes gives the lowest coefficient entropy.
//! A point query costs far more with 9/7 on every axis (about 30 000
//! coefficients on a 128x128x64x64 field, against 94 for Haar), so Haar or
//! 5/3 on the camera axes with 9/7 on the pixel axes is the compromise when
//! random access matters.

mod compensate;
pub use compensate::{DisparityMap, Side};
mod eval;
pub(crate) use eval::Coefs;
mod haar;
mod lifting;
mod pyramid;
pub mod shear;
mod window;

use crate::{Error, Result};

/// A wavelet filter along one axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Wavelet {
    /// Haar: orthonormal (float) or the integer S-transform (lossless).
    Haar,
    /// CDF 5/3 (LeGall), integer-reversible lifting.
    Cdf53,
    /// CDF 9/7, float lifting (lossy only).
    Cdf97,
}

pub use lifting::{
    CDF53_HIGH_GAIN, CDF53_LOW_GAIN, CDF53_PREDICT, CDF53_UPDATE, CDF97_ALPHA, CDF97_BETA,
    CDF97_DELTA, CDF97_GAMMA, CDF97_HIGH_GAIN, CDF97_LOW_GAIN,
};

/// Levels of the non-standard (pyramid) decomposition: each level splits
/// every axis whose current low-block length is > 1, until all are 1.
///
/// This is `max_k ceil(log2(dims[k]))`; e.g. `[9, 9, 512, 512]` has 9 levels
/// (the camera axes run out after 4: 9, 5, 3, 2, 1).
pub fn levels(dims: [usize; 4]) -> usize {
    dims.iter()
        .map(|&n| {
            let mut n = n;
            let mut l = 0;
            while n > 1 {
                n = n.div_ceil(2);
                l += 1;
            }
            l
        })
        .max()
        .unwrap_or(0)
}

/// Low (scaling) block size per axis after `level` levels (level 0 = dims);
/// ceil-halving; an axis of length 1 stays 1.
pub fn low_dims(dims: [usize; 4], level: usize) -> [usize; 4] {
    let mut d = dims;
    for _ in 0..level {
        let mut changed = false;
        for n in &mut d {
            if *n > 1 {
                *n = n.div_ceil(2);
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    d
}

/// Axes split at level `level` (1-based, 1 = finest): those with
/// `low_dims(dims, level-1)[k] > 1`. Level 0 splits nothing.
pub fn split_axes(dims: [usize; 4], level: usize) -> [bool; 4] {
    if level == 0 {
        return [false; 4];
    }
    let lo = low_dims(dims, level - 1);
    lo.map(|n| n > 1)
}

/// Number of samples of `dims`, or an error when an axis is 0 or the product overflows.
fn checked_len(dims: [usize; 4]) -> Result<usize> {
    if dims.contains(&0) {
        return Err(Error::param(format!("zero-length axis in dims {dims:?}")));
    }
    dims.iter()
        .try_fold(1usize, |acc, &n| acc.checked_mul(n))
        .ok_or_else(|| Error::param(format!("dims {dims:?} overflow")))
}

fn check_plane(len: usize, dims: [usize; 4]) -> Result<()> {
    let n = checked_len(dims)?;
    if n != len {
        return Err(Error::param(format!(
            "plane has {len} samples, dims {dims:?} need {n}"
        )));
    }
    Ok(())
}

fn check_integer(wavelets: [Wavelet; 4]) -> Result<()> {
    if wavelets.contains(&Wavelet::Cdf97) {
        return Err(Error::param(
            "CDF 9/7 has no integer-reversible form (use haar or cdf53 for lossless)",
        ));
    }
    Ok(())
}

/// In-place forward 4D pyramid of ONE channel plane in C order `(x1, x2, d1, d2)`.
///
/// Mallat layout: at every level, along every split axis in the order
/// 0, 1, 2, 3, the current low block's lines are transformed and left
/// deinterleaved (`ceil(m/2)` low first, `floor(m/2)` high after); then the
/// pyramid recurses on the low block. `wavelets[k]` is the filter along axis
/// `k`. Errors when `data.len()` does not match `dims` or an axis is 0.
pub fn forward_f32(data: &mut [f32], dims: [usize; 4], wavelets: [Wavelet; 4]) -> Result<()> {
    check_plane(data.len(), dims)?;
    pyramid::forward(data, dims, wavelets, &pyramid::F32Kernels);
    Ok(())
}

/// Inverse of [`forward_f32`]: undoes levels coarse to fine and, within a
/// level, the axes in the order 3, 2, 1, 0.
pub fn inverse_f32(data: &mut [f32], dims: [usize; 4], wavelets: [Wavelet; 4]) -> Result<()> {
    check_plane(data.len(), dims)?;
    pyramid::inverse(data, dims, wavelets, &pyramid::F32Kernels);
    Ok(())
}

/// Largest disparity magnitude of [`forward_f32_compensated`], in pixels per view step.
pub const MAX_DISPARITY: f64 = 16.0;

fn check_compensated(dims: [usize; 4], wavelets: [Wavelet; 4], map: &DisparityMap) -> Result<()> {
    if wavelets[0] == Wavelet::Haar || wavelets[1] == Wavelet::Haar {
        return Err(Error::param(
            "disparity-compensated lifting needs CDF 5/3 or 9/7 on the camera axes",
        ));
    }
    map.validate(dims)
}

/// [`forward_f32`] with disparity-compensated lifting along the camera
/// axes (lfw §3.6): each lifting step along `x1` (`x2`) reads its
/// neighbour views shifted by the disparity of the pixel's block in
/// `map.px[0]` (`map.px[1]`), pixels of `d1` (`d2`) per view step,
/// interpolated. Needs CDF 5/3 or 9/7 on axes 0 and 1; a zero map gives
/// [`forward_f32`] up to rounding.
pub fn forward_f32_compensated(
    data: &mut [f32],
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    map: &DisparityMap,
) -> Result<()> {
    check_plane(data.len(), dims)?;
    check_compensated(dims, wavelets, map)?;
    compensate::forward(data, dims, wavelets, map, &pyramid::F32Kernels);
    Ok(())
}

/// [`forward_f32_compensated`] of `data` in every order with camera
/// levels on whole views ([`DisparityMap::camera_levels`] `= 1, 2, ...`
/// up to camera first; `map`'s own is ignored), each handed to `each(h,
/// coefficients)` in turn: what the encoder weighs the orders with, at
/// little more than the cost of one transform.
pub(crate) fn forward_f32_compensated_orders(
    data: &[f32],
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    map: &DisparityMap,
    mut each: impl FnMut(usize, &[f32]) -> Result<()>,
) -> Result<()> {
    check_plane(data.len(), dims)?;
    check_compensated(dims, wavelets, map)?;
    compensate::forward_orders(data, dims, wavelets, map, &pyramid::F32Kernels, &mut each)
}

/// Inverse of [`forward_f32_compensated`].
pub fn inverse_f32_compensated(
    data: &mut [f32],
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    map: &DisparityMap,
) -> Result<()> {
    check_plane(data.len(), dims)?;
    check_compensated(dims, wavelets, map)?;
    compensate::inverse(data, dims, wavelets, map, &pyramid::F32Kernels);
    Ok(())
}

/// Integer form of [`forward_f32_compensated`] for lossless streams: the
/// reversible 5/3 with shifted reads on the camera axes (lfw §3.6), exact
/// with [`inverse_i32_compensated`]. Needs CDF 5/3 on axes 0 and 1 (Haar
/// or 5/3 on the pixel axes).
pub fn forward_i32_compensated(
    data: &mut [i32],
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    map: &DisparityMap,
) -> Result<()> {
    check_integer(wavelets)?;
    check_plane(data.len(), dims)?;
    check_compensated(dims, wavelets, map)?;
    compensate::forward(data, dims, wavelets, map, &pyramid::I32Kernels);
    Ok(())
}

/// Inverse of [`forward_i32_compensated`]; bit-exact.
pub fn inverse_i32_compensated(
    data: &mut [i32],
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    map: &DisparityMap,
) -> Result<()> {
    check_integer(wavelets)?;
    check_plane(data.len(), dims)?;
    check_compensated(dims, wavelets, map)?;
    compensate::inverse(data, dims, wavelets, map, &pyramid::I32Kernels);
    Ok(())
}

/// Integer-reversible forward pyramid: Haar = S-transform, Cdf53 =
/// reversible 5/3 (JPEG 2000 style); same layout as [`forward_f32`].
///
/// Arithmetic wraps on overflow, so the pair stays an exact bijection on
/// any input (sample magnitudes below about 2^28 never wrap).
/// `Cdf97` gives [`Error::Param`].
pub fn forward_i32(data: &mut [i32], dims: [usize; 4], wavelets: [Wavelet; 4]) -> Result<()> {
    check_integer(wavelets)?;
    check_plane(data.len(), dims)?;
    pyramid::forward(data, dims, wavelets, &pyramid::I32Kernels);
    Ok(())
}

/// Inverse of [`forward_i32`]; bit-exact. `Cdf97` gives [`Error::Param`].
pub fn inverse_i32(data: &mut [i32], dims: [usize; 4], wavelets: [Wavelet; 4]) -> Result<()> {
    check_integer(wavelets)?;
    check_plane(data.len(), dims)?;
    pyramid::inverse(data, dims, wavelets, &pyramid::I32Kernels);
    Ok(())
}

/// 1D forward float kernel, in place, any `n >= 1` (`n <= 1` unchanged),
/// leaving the line deinterleaved (low then high). `tmp` is scratch.
pub fn forward_1d_f32(w: Wavelet, x: &mut [f32], tmp: &mut Vec<f32>) {
    pyramid::forward_line(x, tmp, |s, d| pyramid::fwd_rows_f32(w, s, d, 1));
}

/// Inverse of [`forward_1d_f32`].
pub fn inverse_1d_f32(w: Wavelet, x: &mut [f32], tmp: &mut Vec<f32>) {
    pyramid::inverse_line(x, tmp, |s, d| pyramid::inv_rows_f32(w, s, d, 1));
}

/// 1D forward integer kernel (S-transform or reversible 5/3), in place,
/// any `n >= 1`, deinterleaved. `tmp` is scratch.
///
/// # Panics
/// If `w` is [`Wavelet::Cdf97`], which has no integer form; the 4D
/// functions ([`forward_i32`]) return [`Error::Param`] instead.
pub fn forward_1d_i32(w: Wavelet, x: &mut [i32], tmp: &mut Vec<i32>) {
    assert!(w != Wavelet::Cdf97, "CDF 9/7 has no integer form");
    pyramid::forward_line(x, tmp, |s, d| pyramid::fwd_rows_i32(w, s, d, 1));
}

/// Inverse of [`forward_1d_i32`]; bit-exact.
///
/// # Panics
/// If `w` is [`Wavelet::Cdf97`] (see [`forward_1d_i32`]).
pub fn inverse_1d_i32(w: Wavelet, x: &mut [i32], tmp: &mut Vec<i32>) {
    assert!(w != Wavelet::Cdf97, "CDF 9/7 has no integer form");
    pyramid::inverse_line(x, tmp, |s, d| pyramid::inv_rows_i32(w, s, d, 1));
}

fn check_box(dims: [usize; 4], lo: [usize; 4], hi: [usize; 4]) -> Result<()> {
    checked_len(dims)?;
    if (0..4).any(|k| lo[k] >= hi[k] || hi[k] > dims[k]) {
        return Err(Error::param(format!(
            "box {lo:?}..{hi:?} is empty or not inside dims {dims:?}"
        )));
    }
    Ok(())
}

/// The value [`inverse_f32`] would produce at sample `pos`, computed from
/// the coefficients alone (a local inverse; see the `eval` module docs).
///
/// `coef(i)` returns the coefficient at index `i` of the Mallat layout that
/// [`forward_f32`] produces (a missing coefficient is 0). Only coefficients
/// whose synthesis functions can reach `pos` are read: one chain of 15 or
/// fewer per level for Haar (paper eqs. 21-22), a few hundred per level
/// for CDF 5/3 and some thousands for CDF 9/7 (4D). The arithmetic is that
/// of [`inverse_f32`], step for step, so the result is bit-identical.
/// Returns NaN when `pos` is outside `dims` or an axis is 0.
pub fn eval_point(
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    coef: impl Fn([usize; 4]) -> f32,
    pos: [usize; 4],
) -> f32 {
    let hi = pos.map(|p| p.saturating_add(1));
    if check_box(dims, pos, hi).is_err() {
        return f32::NAN;
    }
    eval::eval_box::<f32>(dims, wavelets, &coef, pos, hi)
        .first()
        .copied()
        .unwrap_or(f32::NAN)
}

/// Integer form of [`eval_point`] for [`forward_i32`] coefficients;
/// bit-identical to [`inverse_i32`]. Errors on `Cdf97`, a zero axis or
/// `pos` outside `dims`.
pub fn eval_point_i32(
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    coef: impl Fn([usize; 4]) -> i32,
    pos: [usize; 4],
) -> Result<i32> {
    check_integer(wavelets)?;
    let hi = pos.map(|p| p.saturating_add(1));
    check_box(dims, pos, hi)?;
    eval::eval_box::<i32>(dims, wavelets, &coef, pos, hi)
        .first()
        .copied()
        .ok_or_else(|| Error::param("empty evaluation"))
}

/// The values [`inverse_f32`] would produce on the box `[lo, hi)` (C order,
/// shape `hi - lo`), from the coefficients alone. Cheaper per sample than
/// [`eval_point`] for neighbouring samples, as the windows are shared.
pub fn eval_region(
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    coef: impl Fn([usize; 4]) -> f32,
    lo: [usize; 4],
    hi: [usize; 4],
) -> Result<Vec<f32>> {
    region_f32(dims, wavelets, None, &coef, lo, hi)
}

/// Integer form of [`eval_region`]; bit-identical to [`inverse_i32`].
pub fn eval_region_i32(
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    coef: impl Fn([usize; 4]) -> i32,
    lo: [usize; 4],
    hi: [usize; 4],
) -> Result<Vec<i32>> {
    region_i32(dims, wavelets, None, &coef, lo, hi)
}

/// The values [`inverse_f32_compensated`] would produce on the box
/// `[lo, hi)` (C order, shape `hi - lo`), from the coefficients alone:
/// `coef(i)` returns the coefficient at index `i` of the Mallat layout of
/// [`forward_f32_compensated`] (a missing one is 0). Reads only the
/// coefficients whose synthesis reaches the box (widened on the pixel axes
/// by the map's largest shifted read at each camera level), with the
/// arithmetic of the full inverse, so the values are bit-identical.
pub fn eval_region_compensated(
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    map: &DisparityMap,
    coef: impl Fn([usize; 4]) -> f32,
    lo: [usize; 4],
    hi: [usize; 4],
) -> Result<Vec<f32>> {
    region_f32(dims, wavelets, Some(map), &coef, lo, hi)
}

/// [`eval_region`] or [`eval_region_compensated`] (with `map`) over any
/// [`Coefs`] (the decoder's copies runs out of its code-blocks): where the
/// public region functions land.
pub(crate) fn region_f32(
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    map: Option<&DisparityMap>,
    coef: &dyn Coefs<f32>,
    lo: [usize; 4],
    hi: [usize; 4],
) -> Result<Vec<f32>> {
    check_box(dims, lo, hi)?;
    Ok(match map {
        None => eval::eval_box::<f32>(dims, wavelets, coef, lo, hi),
        Some(m) => {
            check_compensated(dims, wavelets, m)?;
            window::eval_box::<f32>(dims, wavelets, m, coef, lo, hi)
        }
    })
}

/// Integer form of [`region_f32`].
pub(crate) fn region_i32(
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    map: Option<&DisparityMap>,
    coef: &dyn Coefs<i32>,
    lo: [usize; 4],
    hi: [usize; 4],
) -> Result<Vec<i32>> {
    check_integer(wavelets)?;
    check_box(dims, lo, hi)?;
    Ok(match map {
        None => eval::eval_box::<i32>(dims, wavelets, coef, lo, hi),
        Some(m) => {
            check_compensated(dims, wavelets, m)?;
            window::eval_box::<i32>(dims, wavelets, m, coef, lo, hi)
        }
    })
}

/// Integer form of [`eval_region_compensated`]; bit-identical to
/// [`inverse_i32_compensated`].
pub fn eval_region_compensated_i32(
    dims: [usize; 4],
    wavelets: [Wavelet; 4],
    map: &DisparityMap,
    coef: impl Fn([usize; 4]) -> i32,
    lo: [usize; 4],
    hi: [usize; 4],
) -> Result<Vec<i32>> {
    region_i32(dims, wavelets, Some(map), &coef, lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_bookkeeping() {
        assert_eq!(levels([9, 9, 512, 512]), 9);
        assert_eq!(levels([1, 1, 1, 1]), 0);
        assert_eq!(levels([1, 2, 1, 1]), 1);
        assert_eq!(levels([3, 5, 7, 11]), 4);
        assert_eq!(low_dims([9, 9, 512, 512], 1), [5, 5, 256, 256]);
        assert_eq!(low_dims([9, 9, 512, 512], 4), [1, 1, 32, 32]);
        assert_eq!(low_dims([9, 9, 512, 512], 9), [1, 1, 1, 1]);
        assert_eq!(low_dims([9, 9, 512, 512], 20), [1, 1, 1, 1]);
        assert_eq!(split_axes([9, 9, 512, 512], 4), [true, true, true, true]);
        assert_eq!(split_axes([9, 9, 512, 512], 5), [false, false, true, true]);
        assert_eq!(split_axes([1, 4, 1, 2], 2), [false, true, false, false]);
        assert_eq!(split_axes([1, 4, 1, 2], 0), [false; 4]);
    }

    #[test]
    fn bad_dims_are_errors() {
        let mut v = vec![0f32; 10];
        assert!(forward_f32(&mut v, [2, 5, 1, 2], [Wavelet::Haar; 4]).is_err());
        assert!(forward_f32(&mut v, [0, 5, 1, 2], [Wavelet::Haar; 4]).is_err());
        assert!(forward_f32(&mut v, [usize::MAX, 5, 1, 2], [Wavelet::Haar; 4]).is_err());
        let mut w = vec![0i32; 10];
        assert!(forward_i32(&mut w, [1, 5, 1, 2], [Wavelet::Cdf97; 4]).is_err());
        assert!(inverse_i32(&mut w, [1, 5, 1, 2], [Wavelet::Haar; 4]).is_ok());
    }
}
