//! Haar kernels on deinterleaved rows: orthonormal float and the integer S-transform.
//!
//! Every kernel takes the even rows `s` (`ceil(m/2)` rows) and the odd rows
//! `d` (`floor(m/2)` rows) of `m` rows of width `w`, already split apart, and
//! turns them into the low and high bands in place. A 1D line is the case
//! `w = 1`; the pyramid uses wider rows so that the inner loops run over
//! contiguous memory. See the module docs of [`super`] for the formulas.

use std::f32::consts::{FRAC_1_SQRT_2, SQRT_2};

/// Forward orthonormal Haar: `(a, b) -> ((a+b)/sqrt2, (a-b)/sqrt2)`; an
/// unpaired last even row is carried as `x * sqrt2`.
pub(super) fn fwd_f32(s: &mut [f32], d: &mut [f32], w: usize) {
    let nd = d.len() / w;
    // Rows align, so pair j of the flattened halves is sample j of a pair of rows.
    for (a, b) in s.iter_mut().zip(d.iter_mut()) {
        let (x, y) = (*a, *b);
        *a = (x + y) * FRAC_1_SQRT_2;
        *b = (x - y) * FRAC_1_SQRT_2;
    }
    if nd > 0 && s.len() > d.len() {
        let last = s.len() - w;
        s[last..].iter_mut().for_each(|v| *v *= SQRT_2);
    }
}

/// Inverse of [`fwd_f32`].
pub(super) fn inv_f32(s: &mut [f32], d: &mut [f32], w: usize) {
    let nd = d.len() / w;
    for (a, b) in s.iter_mut().zip(d.iter_mut()) {
        let (l, h) = (*a, *b);
        *a = (l + h) * FRAC_1_SQRT_2;
        *b = (l - h) * FRAC_1_SQRT_2;
    }
    if nd > 0 && s.len() > d.len() {
        let last = s.len() - w;
        s[last..].iter_mut().for_each(|v| *v /= SQRT_2);
    }
}

/// Forward S-transform: `h = a - b`, `l = b + floor(h/2)`; an unpaired
/// last even row is carried unchanged. Wrapping arithmetic keeps it a
/// bijection on every input.
pub(super) fn fwd_i32(s: &mut [i32], d: &mut [i32], _w: usize) {
    for (a, b) in s.iter_mut().zip(d.iter_mut()) {
        let h = a.wrapping_sub(*b);
        *a = b.wrapping_add(h >> 1);
        *b = h;
    }
}

/// Inverse S-transform: `b = l - floor(h/2)`, `a = b + h`.
pub(super) fn inv_i32(s: &mut [i32], d: &mut [i32], _w: usize) {
    for (a, b) in s.iter_mut().zip(d.iter_mut()) {
        let (l, h) = (*a, *b);
        let y = l.wrapping_sub(h >> 1);
        *a = y.wrapping_add(h);
        *b = y;
    }
}
