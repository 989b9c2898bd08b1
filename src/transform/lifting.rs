//! Biorthogonal lifting kernels (CDF 5/3 and CDF 9/7) on deinterleaved rows.
//!
//! Same row convention as [`super::haar`]: `s` holds the `ceil(m/2)` even
//! rows, `d` the `floor(m/2)` odd rows, each of width `w`. Boundaries use
//! whole-sample symmetric extension (JPEG 2000 Part 1, Annex F.3.7), which in
//! lifting form reduces to reusing the nearest existing neighbour row:
//! `s_{ns} -> s_{ns-1}`, `d_{-1} -> d_0`, `d_{nd} -> d_{nd-1}`.

/// CDF 5/3 predict coefficient: `d_i += -1/2 (s_i + s_{i+1})`.
pub const CDF53_PREDICT: f32 = -0.5;
/// CDF 5/3 update coefficient: `s_i += 1/4 (d_{i-1} + d_i)`.
pub const CDF53_UPDATE: f32 = 0.25;
/// CDF 5/3 float low-band gain: the lifting steps have DC gain 1, so
/// `sqrt2` gives the Haar-like DC gain `sqrt2`.
pub const CDF53_LOW_GAIN: f32 = std::f32::consts::SQRT_2;
/// CDF 5/3 float high-band gain: the norm of the unscaled one-level
/// synthesis function of a detail coefficient, `(-1/8, -1/4, 3/4, -1/4, -1/8)`,
/// i.e. `sqrt(23/32)`, so that the scaled synthesis function has unit norm.
pub const CDF53_HIGH_GAIN: f32 = 0.847_791_247_890_659_f64 as f32;

/// CDF 9/7 first predict coefficient (JPEG 2000 Table F.4, alpha).
pub const CDF97_ALPHA: f32 = -1.586_134_342_059_924_f64 as f32;
/// CDF 9/7 first update coefficient (beta).
pub const CDF97_BETA: f32 = -0.052_980_118_572_961_f64 as f32;
/// CDF 9/7 second predict coefficient (gamma).
pub const CDF97_GAMMA: f32 = 0.882_911_075_530_934_f64 as f32;
/// CDF 9/7 second update coefficient (delta).
pub const CDF97_DELTA: f32 = 0.443_506_852_043_971_f64 as f32;
/// CDF 9/7 low-band gain: `sqrt2 / K` with `K = 1.230174104914001`, the DC
/// gain of the four lifting steps, so the low band has DC gain `sqrt2`.
pub const CDF97_LOW_GAIN: f32 = 1.149_604_398_860_245_f64 as f32;
/// CDF 9/7 high-band gain: the L2 norm of the unscaled one-level synthesis
/// function of a detail coefficient (computed from the lifting steps in
/// f64), so that the scaled synthesis function has unit norm.
pub const CDF97_HIGH_GAIN: f32 = 0.887_277_075_635_907_f64 as f32;

// The steps below run over whole flattened row ranges (row i of `s` is
// `s[i*w..(i+1)*w]`), so there is no per-row overhead and the loops
// vectorise for any width, including the 1D case w = 1.

/// `d_i += a * (s_i + s_{i+1})`, with `s_{ns} -> s_{ns-1}`.
fn predict_f32(s: &[f32], d: &mut [f32], w: usize, a: f32) {
    let (ns, nd) = (s.len() / w, d.len() / w);
    // Rows with a right neighbour.
    let k = nd.min(ns.saturating_sub(1));
    for ((dv, &p), &q) in d[..k * w]
        .iter_mut()
        .zip(&s[..k * w])
        .zip(&s[w..(k + 1) * w])
    {
        *dv += a * (p + q);
    }
    if k < nd {
        let (dl, sl) = (&mut d[k * w..(k + 1) * w], &s[k * w..(k + 1) * w]);
        for (dv, &p) in dl.iter_mut().zip(sl) {
            *dv += a * (p + p);
        }
    }
}

/// `s_i += b * (d_{i-1} + d_i)`, with `d_{-1} -> d_0` and `d_{nd} -> d_{nd-1}`.
fn update_f32(s: &mut [f32], d: &[f32], w: usize, b: f32) {
    let (ns, nd) = (s.len() / w, d.len() / w);
    if nd == 0 {
        return;
    }
    for (sv, &p) in s[..w].iter_mut().zip(&d[..w]) {
        *sv += b * (p + p);
    }
    for ((sv, &p), &q) in s[w..nd * w]
        .iter_mut()
        .zip(&d[..(nd - 1) * w])
        .zip(&d[w..nd * w])
    {
        *sv += b * (p + q);
    }
    if ns > nd {
        let last = &d[(nd - 1) * w..nd * w];
        for (sv, &p) in s[nd * w..(nd + 1) * w].iter_mut().zip(last) {
            *sv += b * (p + p);
        }
    }
}

fn scale_f32(x: &mut [f32], k: f32) {
    x.iter_mut().for_each(|v| *v *= k);
}

fn unscale_f32(x: &mut [f32], k: f32) {
    x.iter_mut().for_each(|v| *v /= k);
}

/// Forward normalised CDF 5/3 (float).
pub(super) fn fwd53_f32(s: &mut [f32], d: &mut [f32], w: usize) {
    if d.is_empty() {
        return;
    }
    predict_f32(s, d, w, CDF53_PREDICT);
    update_f32(s, d, w, CDF53_UPDATE);
    scale_f32(s, CDF53_LOW_GAIN);
    scale_f32(d, CDF53_HIGH_GAIN);
}

/// Inverse of [`fwd53_f32`].
pub(super) fn inv53_f32(s: &mut [f32], d: &mut [f32], w: usize) {
    if d.is_empty() {
        return;
    }
    unscale_f32(s, CDF53_LOW_GAIN);
    unscale_f32(d, CDF53_HIGH_GAIN);
    update_f32(s, d, w, -CDF53_UPDATE);
    predict_f32(s, d, w, -CDF53_PREDICT);
}

/// Forward normalised CDF 9/7 (float).
pub(super) fn fwd97_f32(s: &mut [f32], d: &mut [f32], w: usize) {
    if d.is_empty() {
        return;
    }
    predict_f32(s, d, w, CDF97_ALPHA);
    update_f32(s, d, w, CDF97_BETA);
    predict_f32(s, d, w, CDF97_GAMMA);
    update_f32(s, d, w, CDF97_DELTA);
    scale_f32(s, CDF97_LOW_GAIN);
    scale_f32(d, CDF97_HIGH_GAIN);
}

/// Inverse of [`fwd97_f32`].
pub(super) fn inv97_f32(s: &mut [f32], d: &mut [f32], w: usize) {
    if d.is_empty() {
        return;
    }
    unscale_f32(s, CDF97_LOW_GAIN);
    unscale_f32(d, CDF97_HIGH_GAIN);
    update_f32(s, d, w, -CDF97_DELTA);
    predict_f32(s, d, w, -CDF97_GAMMA);
    update_f32(s, d, w, -CDF97_BETA);
    predict_f32(s, d, w, -CDF97_ALPHA);
}

#[inline]
fn add_or_sub(v: i32, t: i32, sub: bool) -> i32 {
    if sub {
        v.wrapping_sub(t)
    } else {
        v.wrapping_add(t)
    }
}

/// Reversible 5/3 predict: `d_i -= floor((s_i + s_{i+1}) / 2)` (JPEG 2000
/// eq. F-5); `undo` adds it back.
fn predict53_i32(s: &[i32], d: &mut [i32], w: usize, undo: bool) {
    let (ns, nd) = (s.len() / w, d.len() / w);
    let k = nd.min(ns.saturating_sub(1));
    for ((dv, &p), &q) in d[..k * w]
        .iter_mut()
        .zip(&s[..k * w])
        .zip(&s[w..(k + 1) * w])
    {
        *dv = add_or_sub(*dv, p.wrapping_add(q) >> 1, !undo);
    }
    if k < nd {
        let (dl, sl) = (&mut d[k * w..(k + 1) * w], &s[k * w..(k + 1) * w]);
        for (dv, &p) in dl.iter_mut().zip(sl) {
            *dv = add_or_sub(*dv, p.wrapping_add(p) >> 1, !undo);
        }
    }
}

/// Reversible 5/3 update: `s_i += floor((d_{i-1} + d_i + 2) / 4)` (JPEG 2000
/// eq. F-6); `undo` subtracts it.
fn update53_i32(s: &mut [i32], d: &[i32], w: usize, undo: bool) {
    let (ns, nd) = (s.len() / w, d.len() / w);
    if nd == 0 {
        return;
    }
    let t = |p: i32, q: i32| p.wrapping_add(q).wrapping_add(2) >> 2;
    for (sv, &p) in s[..w].iter_mut().zip(&d[..w]) {
        *sv = add_or_sub(*sv, t(p, p), undo);
    }
    for ((sv, &p), &q) in s[w..nd * w]
        .iter_mut()
        .zip(&d[..(nd - 1) * w])
        .zip(&d[w..nd * w])
    {
        *sv = add_or_sub(*sv, t(p, q), undo);
    }
    if ns > nd {
        let last = &d[(nd - 1) * w..nd * w];
        for (sv, &p) in s[nd * w..(nd + 1) * w].iter_mut().zip(last) {
            *sv = add_or_sub(*sv, t(p, p), undo);
        }
    }
}

/// Forward reversible CDF 5/3 (integer).
pub(super) fn fwd53_i32(s: &mut [i32], d: &mut [i32], w: usize) {
    predict53_i32(s, d, w, false);
    update53_i32(s, d, w, false);
}

/// Inverse of [`fwd53_i32`]; bit-exact.
pub(super) fn inv53_i32(s: &mut [i32], d: &mut [i32], w: usize) {
    update53_i32(s, d, w, true);
    predict53_i32(s, d, w, true);
}
