//! Exact point and region evaluation of a pyramid from its coefficients (a local inverse).
//!
//! For a sample box `[lo, hi)` the full inverse is needed only on a window
//! of each level's low block. Per axis and level, the *plan* is found by
//! walking the inverse lifting steps backwards from the wanted samples: a
//! predict step needs `s_i, s_{i+1}` for every wanted `d_i`, an update step
//! `d_{i-1}, d_i` for every wanted `s_i` (with the same symmetric mirroring
//! as the kernels), a Haar pair needs its own `(s_i, d_i)`. The window of
//! low coefficients it ends with is the box the next coarser level must
//! deliver. Evaluation then runs from the coarsest level down: the window of
//! each level is filled with the low values from the coarser level and the
//! detail coefficients read through the caller's `coef`, and the inverse
//! steps run on the window in exactly the order and arithmetic of the full
//! inverse (axes 3, 2, 1, 0), so the result is bit-identical to
//! [`inverse_f32`](super::inverse_f32) / [`inverse_i32`](super::inverse_i32).
//! Entries of a window whose inputs lie outside it are left stale; the
//! backward walk guarantees that no wanted value depends on them.
//!
//! For Haar every window has one low (and at most one detail) coefficient
//! per axis: this is the single chain of paper eqs. 21-22. Per level a
//! query reads about `(a + b)^4` coefficients, with `a` low and `b` detail
//! coefficients per axis: 2 for Haar, about 5 for CDF 5/3 and 13 for CDF
//! 9/7 at the coarser levels.

use super::{
    levels, low_dims, pyramid, Wavelet, CDF53_HIGH_GAIN, CDF53_LOW_GAIN, CDF53_PREDICT,
    CDF53_UPDATE, CDF97_ALPHA, CDF97_BETA, CDF97_DELTA, CDF97_GAMMA, CDF97_HIGH_GAIN,
    CDF97_LOW_GAIN,
};
use std::f32::consts::{FRAC_1_SQRT_2, SQRT_2};

/// One inverse step on the `(s, d)` halves of a line.
#[derive(Clone, Copy, Debug)]
pub(super) enum Op {
    /// `s_i /= k`.
    UnscaleS(f32),
    /// `d_i /= k`.
    UnscaleD(f32),
    /// `s_i += c (d_{i-1} + d_i)` (reversible 5/3: its integer undo).
    Update(f32),
    /// `d_i += c (s_i + s_{i+1})` (reversible 5/3: its integer undo).
    Predict(f32),
    /// The Haar / S-transform pair inverse, with the odd carry.
    Haar,
}

const HAAR: &[Op] = &[Op::Haar];
const F53: &[Op] = &[
    Op::UnscaleS(CDF53_LOW_GAIN),
    Op::UnscaleD(CDF53_HIGH_GAIN),
    Op::Update(-CDF53_UPDATE),
    Op::Predict(-CDF53_PREDICT),
];
const F97: &[Op] = &[
    Op::UnscaleS(CDF97_LOW_GAIN),
    Op::UnscaleD(CDF97_HIGH_GAIN),
    Op::Update(-CDF97_DELTA),
    Op::Predict(-CDF97_GAMMA),
    Op::Update(-CDF97_BETA),
    Op::Predict(-CDF97_ALPHA),
];
/// Reversible 5/3: the coefficients are not used by the integer arithmetic.
const I53: &[Op] = &[Op::Update(0.0), Op::Predict(0.0)];

/// A sample type with the arithmetic of the inverse kernels, operation for
/// operation (see `haar.rs` and `lifting.rs`).
pub(super) trait Sample: Copy + Default {
    fn ops(w: Wavelet) -> &'static [Op];
    fn unscale(x: Self, k: f32) -> Self;
    fn update(x: Self, p: Self, q: Self, c: f32) -> Self;
    fn predict(x: Self, p: Self, q: Self, c: f32) -> Self;
    fn haar(l: Self, h: Self) -> (Self, Self);
    fn haar_last(l: Self) -> Self;
    /// The pyramid's inverse row kernel (for windows that cover whole lines).
    fn rows(w: Wavelet, s: &mut [Self], d: &mut [Self], width: usize);
}

impl Sample for f32 {
    fn ops(w: Wavelet) -> &'static [Op] {
        match w {
            Wavelet::Haar => HAAR,
            Wavelet::Cdf53 => F53,
            Wavelet::Cdf97 => F97,
        }
    }
    fn unscale(x: f32, k: f32) -> f32 {
        x / k
    }
    fn update(x: f32, p: f32, q: f32, c: f32) -> f32 {
        x + c * (p + q)
    }
    fn predict(x: f32, p: f32, q: f32, c: f32) -> f32 {
        x + c * (p + q)
    }
    fn haar(l: f32, h: f32) -> (f32, f32) {
        ((l + h) * FRAC_1_SQRT_2, (l - h) * FRAC_1_SQRT_2)
    }
    fn haar_last(l: f32) -> f32 {
        l / SQRT_2
    }
    fn rows(w: Wavelet, s: &mut [f32], d: &mut [f32], width: usize) {
        pyramid::inv_rows_f32(w, s, d, width)
    }
}

impl Sample for i32 {
    fn ops(w: Wavelet) -> &'static [Op] {
        match w {
            Wavelet::Haar => HAAR,
            // Callers reject Cdf97 before evaluating.
            Wavelet::Cdf53 | Wavelet::Cdf97 => I53,
        }
    }
    fn unscale(x: i32, _k: f32) -> i32 {
        x
    }
    fn update(x: i32, p: i32, q: i32, _c: f32) -> i32 {
        x.wrapping_sub(p.wrapping_add(q).wrapping_add(2) >> 2)
    }
    fn predict(x: i32, p: i32, q: i32, _c: f32) -> i32 {
        x.wrapping_add(p.wrapping_add(q) >> 1)
    }
    fn haar(l: i32, h: i32) -> (i32, i32) {
        let y = l.wrapping_sub(h >> 1);
        (y.wrapping_add(h), y)
    }
    fn haar_last(l: i32) -> i32 {
        l
    }
    fn rows(w: Wavelet, s: &mut [i32], d: &mut [i32], width: usize) {
        pyramid::inv_rows_i32(w, s, d, width)
    }
}

/// Half-open index interval; empty when `lo >= hi`.
pub(super) type Span = (usize, usize);

fn hull(a: Span, b: Span) -> Span {
    if a.0 >= a.1 {
        b
    } else if b.0 >= b.1 {
        a
    } else {
        (a.0.min(b.0), a.1.max(b.1))
    }
}

fn clip(a: Span, n: usize) -> Span {
    (a.0.min(n), a.1.min(n))
}

pub(super) fn len(a: Span) -> usize {
    a.1.saturating_sub(a.0)
}

/// The window of one axis at one level: which low (`s`) and detail (`d`)
/// coefficients of the line of length `m` are read to produce samples `out`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Plan {
    pub(super) ns: usize,
    pub(super) nd: usize,
    pub(super) s: Span,
    pub(super) d: Span,
    pub(super) out: Span,
}

pub(super) fn plan(ops: &[Op], m: usize, out: Span) -> Plan {
    let (ns, nd) = (m.div_ceil(2), m / 2);
    // Final s_i is sample 2i, final d_i is sample 2i+1.
    let mut s = clip((out.0.div_ceil(2), out.1.div_ceil(2)), ns);
    let mut d = clip((out.0 / 2, out.1 / 2), nd);
    for op in ops.iter().rev() {
        match *op {
            Op::Predict(_) if len(d) > 0 => {
                s = hull(s, (d.0, (d.1).min(ns - 1) + 1));
            }
            Op::Update(_) if len(s) > 0 && nd > 0 => {
                d = hull(d, (s.0.saturating_sub(1), (s.1 - 1).min(nd - 1) + 1));
            }
            Op::Haar => {
                let u = hull(s, d);
                s = clip(u, ns);
                d = clip(u, nd);
            }
            _ => {}
        }
    }
    Plan { ns, nd, s, d, out }
}

/// [`rows_inverse`] for rows of width 1 (one line), without the row slicing.
fn line_inverse<T: Sample>(ops: &[Op], p: &Plan, line: &mut [T], out: &mut [T]) {
    let (sl, dl) = line.split_at_mut(len(p.s));
    let (s0, d0) = (p.s.0, p.d.0);
    let in_s = |i: usize| i >= p.s.0 && i < p.s.1;
    let in_d = |i: usize| i >= p.d.0 && i < p.d.1;
    for op in ops {
        match *op {
            Op::UnscaleS(k) => sl.iter_mut().for_each(|v| *v = T::unscale(*v, k)),
            Op::UnscaleD(k) => dl.iter_mut().for_each(|v| *v = T::unscale(*v, k)),
            Op::Predict(c) => {
                for i in p.d.0..p.d.1 {
                    let r = (i + 1).min(p.ns - 1);
                    if in_s(i) && in_s(r) {
                        dl[i - d0] = T::predict(dl[i - d0], sl[i - s0], sl[r - s0], c);
                    }
                }
            }
            Op::Update(c) => {
                for i in p.s.0..p.s.1 {
                    let l = i.saturating_sub(1);
                    let r = i.min(p.nd - 1);
                    if in_d(l) && in_d(r) {
                        sl[i - s0] = T::update(sl[i - s0], dl[l - d0], dl[r - d0], c);
                    }
                }
            }
            Op::Haar => {
                for i in p.s.0..p.s.1 {
                    if i < p.nd {
                        if in_d(i) {
                            let (a, b) = T::haar(sl[i - s0], dl[i - d0]);
                            sl[i - s0] = a;
                            dl[i - d0] = b;
                        }
                    } else {
                        sl[i - s0] = T::haar_last(sl[i - s0]);
                    }
                }
            }
        }
    }
    for (o, x) in out.iter_mut().zip(p.out.0..p.out.1) {
        *o = if x % 2 == 0 {
            sl[x / 2 - s0]
        } else {
            dl[x / 2 - d0]
        };
    }
}

/// Runs the inverse steps on one window block: `blk` holds the window's
/// rows `[s-part | d-part]` along the axis, each `w` wide (the inner
/// dimensions, transformed alongside); writes the rows of samples
/// `plan.out` to `out`.
fn rows_inverse<T: Sample>(wav: Wavelet, p: &Plan, blk: &mut [T], w: usize, out: &mut [T]) {
    let (sl, dl) = blk.split_at_mut(len(p.s) * w);
    let (s0, d0) = (p.s.0, p.d.0);
    let row = |i: usize| i * w..(i + 1) * w;
    if p.s == (0, p.ns) && p.d == (0, p.nd) {
        // The window is the whole line: the pyramid's own kernel.
        T::rows(wav, sl, dl, w);
    } else if w == 1 {
        return line_inverse(T::ops(wav), p, blk, out);
    } else {
        let in_s = |i: usize| i >= p.s.0 && i < p.s.1;
        let in_d = |i: usize| i >= p.d.0 && i < p.d.1;
        for op in T::ops(wav) {
            match *op {
                Op::UnscaleS(k) => sl.iter_mut().for_each(|v| *v = T::unscale(*v, k)),
                Op::UnscaleD(k) => dl.iter_mut().for_each(|v| *v = T::unscale(*v, k)),
                Op::Predict(c) => {
                    for i in p.d.0..p.d.1 {
                        let r = (i + 1).min(p.ns - 1);
                        if in_s(i) && in_s(r) {
                            let (a, b) = (&sl[row(i - s0)], &sl[row(r - s0)]);
                            for ((x, &u), &v) in dl[row(i - d0)].iter_mut().zip(a).zip(b) {
                                *x = T::predict(*x, u, v, c);
                            }
                        }
                    }
                }
                Op::Update(c) => {
                    for i in p.s.0..p.s.1 {
                        let l = i.saturating_sub(1);
                        let r = i.min(p.nd - 1);
                        if in_d(l) && in_d(r) {
                            let (a, b) = (&dl[row(l - d0)], &dl[row(r - d0)]);
                            for ((x, &u), &v) in sl[row(i - s0)].iter_mut().zip(a).zip(b) {
                                *x = T::update(*x, u, v, c);
                            }
                        }
                    }
                }
                Op::Haar => {
                    for i in p.s.0..p.s.1 {
                        if i < p.nd {
                            if in_d(i) {
                                let dr = &mut dl[row(i - d0)];
                                for (x, y) in sl[row(i - s0)].iter_mut().zip(dr.iter_mut()) {
                                    (*x, *y) = T::haar(*x, *y);
                                }
                            }
                        } else {
                            sl[row(i - s0)]
                                .iter_mut()
                                .for_each(|x| *x = T::haar_last(*x));
                        }
                    }
                }
            }
        }
    }
    for (o, x) in (p.out.0..p.out.1).enumerate() {
        let src = if x % 2 == 0 {
            &sl[row(x / 2 - s0)]
        } else {
            &dl[row(x / 2 - d0)]
        };
        out[row(o)].copy_from_slice(src);
    }
}

/// Scratch buffers of one evaluation, reused from level to level.
#[derive(Default)]
pub(super) struct Scratch<T> {
    block: Vec<T>,
    next: Vec<T>,
}

/// Applies [`rows_inverse`] along `axis` of the dense window `w` (dims
/// `wd`), shrinking that axis to `plan.out`; the result replaces `w`.
pub(super) fn axis_inverse<T: Sample>(
    wav: Wavelet,
    p: &Plan,
    w: &mut Vec<T>,
    wd: &mut [usize; 4],
    axis: usize,
    sc: &mut Scratch<T>,
) {
    let inner: usize = wd[axis + 1..].iter().product();
    let outer: usize = wd[..axis].iter().product();
    let (m, mo) = (wd[axis], len(p.out));
    sc.next.clear();
    sc.next.resize(outer * mo * inner, T::default());
    for (src, dst) in w
        .chunks_exact(m * inner)
        .zip(sc.next.chunks_exact_mut(mo * inner))
        .take(outer)
    {
        sc.block.clear();
        sc.block.extend_from_slice(src);
        rows_inverse(wav, p, &mut sc.block, inner, dst);
    }
    std::mem::swap(w, &mut sc.next);
    wd[axis] = mo;
}

/// Window index list of one axis: (index in the Mallat layout, index into
/// the coarser level's window when it is a low coefficient).
pub(super) type List = Vec<(usize, Option<usize>)>;

/// The window list of an axis with plan `p` (none: the axis has one sample).
pub(super) fn list(p: Option<&Plan>, out: &mut List) {
    out.clear();
    match p {
        Some(pl) => {
            out.extend((pl.s.0..pl.s.1).map(|i| (i, Some(i - pl.s.0))));
            out.extend((pl.d.0..pl.d.1).map(|i| (pl.ns + i, None)));
        }
        None => out.push((0, Some(0))),
    }
}

/// Where a local inverse reads its coefficients (the Mallat layout of the
/// whole transform; a missing one is 0): one at a time, or a run along
/// the last axis, which a decoder copies out of its code-blocks. Every
/// closure `Fn([usize; 4]) -> T` is one.
pub(crate) trait Coefs<T> {
    /// The coefficient at `p`.
    fn at(&self, p: [usize; 4]) -> T;
    /// `out[k] = at([p[0], p[1], p[2], p[3] + k])`.
    fn run(&self, p: [usize; 4], out: &mut [T]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.at([p[0], p[1], p[2], p[3] + k]);
        }
    }
}

impl<T, F: Fn([usize; 4]) -> T> Coefs<T> for F {
    fn at(&self, p: [usize; 4]) -> T {
        self(p)
    }
}

/// Fills the window `w` of one level in C order of `lists`: low entries
/// from the coarser level's window `r` (dims `rd`), the others from `coef`,
/// in runs of the last axis.
pub(super) fn fill<T: Copy + Default>(
    lists: &[List; 4],
    r: &[T],
    rd: [usize; 4],
    coef: &dyn Coefs<T>,
    w: &mut Vec<T>,
) {
    w.clear();
    // A [`list`] is a run of low entries, then a run of details, each with
    // consecutive indices: the last axis is read in those two runs.
    let l3 = &lists[3];
    let split = l3.iter().position(|e| e.1.is_none()).unwrap_or(l3.len());
    let runs = [(0, split), (split, l3.len() - split)];
    for &(g0, l0) in &lists[0] {
        for &(g1, l1) in &lists[1] {
            for &(g2, l2) in &lists[2] {
                let low = match (l0, l1, l2) {
                    (Some(a), Some(b), Some(c)) => Some(((a * rd[1] + b) * rd[2] + c) * rd[3]),
                    _ => None,
                };
                for &(a, n) in runs.iter().filter(|r| r.1 > 0) {
                    let (g3, l) = l3[a];
                    match (low, l) {
                        (Some(o), Some(d)) => w.extend_from_slice(&r[o + d..o + d + n]),
                        _ => {
                            let at = w.len();
                            w.resize(at + n, T::default());
                            coef.run([g0, g1, g2, g3], &mut w[at..]);
                        }
                    }
                }
            }
        }
    }
}

/// Values of the full inverse on the box `[lo, hi)`, in C order; the box
/// must be non-empty and inside `dims` (checked by the callers).
pub(super) fn eval_box<T: Sample>(
    dims: [usize; 4],
    wav: [Wavelet; 4],
    coef: &dyn Coefs<T>,
    lo: [usize; 4],
    hi: [usize; 4],
) -> Vec<T> {
    let nl = levels(dims);
    let mut target: [Span; 4] = std::array::from_fn(|k| (lo[k], hi[k]));
    let mut plans: Vec<[Option<Plan>; 4]> = Vec::with_capacity(nl);
    let mut m = dims;
    for _ in 1..=nl {
        let mut p = [None; 4];
        for k in 0..4 {
            if m[k] > 1 {
                let pl = plan(T::ops(wav[k]), m[k], target[k]);
                target[k] = pl.s;
                p[k] = Some(pl);
                m[k] = m[k].div_ceil(2);
            }
        }
        plans.push(p);
    }
    debug_assert_eq!(m, low_dims(dims, nl));
    // The coarsest low block is the single DC coefficient.
    let mut r = vec![coef.at([0; 4])];
    let mut rd = [1usize; 4];
    let mut w: Vec<T> = Vec::new();
    let mut sc = Scratch::default();
    // Window index lists per axis: (global index in the Mallat layout,
    // index into the coarser level's box when it is a low coefficient).
    let mut lists: [List; 4] = Default::default();
    for p in plans.iter().rev() {
        for (k, l) in lists.iter_mut().enumerate() {
            list(p[k].as_ref(), l);
        }
        let mut wd: [usize; 4] = std::array::from_fn(|k| lists[k].len());
        fill(&lists, &r, rd, coef, &mut w);
        for axis in (0..4).rev() {
            if let Some(pl) = &p[axis] {
                axis_inverse(wav[axis], pl, &mut w, &mut wd, axis, &mut sc);
            }
        }
        std::mem::swap(&mut r, &mut w);
        rd = wd;
    }
    r
}
