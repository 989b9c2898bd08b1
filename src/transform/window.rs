//! Local inverse of the disparity-compensated transform (lfw §3.6): the
//! values of a sample box from the coefficients whose synthesis reaches it.
//!
//! The plan is that of [`super::eval`] (walk the inverse lifting steps
//! backwards from the wanted samples, per axis and level), with one
//! addition: a compensated camera-axis step reads its neighbour views
//! shifted by up to `r` pixels (the largest disparity of the level plus
//! the Lanczos-3 taps), so each such step widens the pixel window the
//! step before must deliver by `r` on the pixel axis it shifts along.
//! The camera axes' own windows follow the plain lifting's, whose reads
//! and mirrors the compensated steps share.
//!
//! Evaluation runs from the coarsest level down, in exactly the order and
//! arithmetic of the full inverse (per level of the 4D pyramid of the
//! camera low block: pixel axes 3 and 2, then the compensated camera axes
//! 1 and 0; then, for the camera levels done on whole views, the 2D
//! pyramid of each detail view the window needs and the camera levels
//! coarse to fine, their low views from the level above), so the
//! result is bit-identical to [`super::inverse_f32_compensated`] /
//! [`super::inverse_i32_compensated`]. Window entries whose inputs lie
//! outside the window are stale; no wanted value depends on them.

#[cfg(test)]
use super::compensate::Side;
use super::compensate::{self, DisparityMap, Img, Shifts, Win};
use super::eval::{self, axis_inverse, len, list, plan, Plan, Scratch, Span};
use super::{levels, low_dims, Wavelet};

/// The sample types: the inverse kernels of both transforms.
pub(super) trait Sample: eval::Sample + compensate::Sample {}
impl<T: eval::Sample + compensate::Sample> Sample for T {}

fn expand(a: Span, e: usize, n: usize) -> Span {
    (a.0.saturating_sub(e), (a.1 + e).min(n))
}

/// One compensated camera axis at one level.
struct Cam {
    plan: Plan,
    sh: Shifts,
}

/// One level of the plan.
struct Level {
    /// Dims of the low block the level splits.
    m: [usize; 4],
    cam: [Option<Cam>; 2],
    /// Pixel-axis plans (4D pyramid only).
    pix: [Option<Plan>; 2],
    /// Pixel window (`d1`, `d2`) the camera steps run on.
    px_in: [Span; 2],
    /// Pixel window of the level's output.
    px_out: [Span; 2],
}

/// Plans the camera axes of one level whose output window is `target`;
/// widens `target`'s pixel spans for the shifted reads.
fn plan_camera<T: Sample>(
    m: [usize; 4],
    k: [usize; 2],
    scale: [f64; 2],
    wav: [Wavelet; 4],
    map: &DisparityMap,
    target: &mut [Span; 4],
) -> [Option<Cam>; 2] {
    let mut cam = [None, None];
    // Axis 0 is undone last, so its reads widen what axis 1 delivers.
    for axis in 0..2 {
        if m[axis] > 1 {
            let sh = Shifts::new(map, m, k, scale[axis], axis);
            let e = compensate::shifted_steps(wav[axis]) * sh.reach();
            let pl = plan(T::ops(wav[axis]), m[axis], target[axis]);
            target[axis] = pl.s;
            target[axis + 2] = expand(target[axis + 2], e, m[axis + 2]);
            cam[axis] = Some(Cam { plan: pl, sh });
        }
    }
    cam
}

/// The plan of every level, finest first: the camera levels done on whole
/// views, then the 4D pyramid levels of the camera low block left.
fn plan_levels<T: Sample>(
    dims: [usize; 4],
    wav: [Wavelet; 4],
    map: &DisparityMap,
    target: &mut [Span; 4],
) -> (Vec<Level>, Vec<Level>) {
    let step = |l: usize| (1u64 << (l - 1)) as f64;
    let cam_dims = [dims[0], dims[1], 1, 1];
    let h = compensate::whole_view_levels(dims, map.camera_levels);
    let mut whole = Vec::new();
    for l in 1..=h {
        let c = low_dims(cam_dims, l - 1);
        let m = [c[0], c[1], dims[2], dims[3]];
        let px_out = [target[2], target[3]];
        let cam = plan_camera::<T>(m, [0, 0], [step(l); 2], wav, map, target);
        whole.push(Level {
            m,
            cam,
            pix: [None, None],
            px_in: [target[2], target[3]],
            px_out,
        });
    }
    let mut pyramid = Vec::new();
    if h > 0 && h == levels(cam_dims) {
        return (whole, pyramid);
    }
    let c = low_dims(cam_dims, h);
    let sub = [c[0], c[1], dims[2], dims[3]];
    for l in 1..=levels(sub) {
        let m = low_dims(sub, l - 1);
        let k = [2, 3].map(|a| compensate::splits_before(sub, l, a));
        let scale = k.map(|s| step(h + l) / (1u64 << s) as f64);
        let px_out = [target[2], target[3]];
        let cam = plan_camera::<T>(m, k, scale, wav, map, target);
        let px_in = [target[2], target[3]];
        let mut pix = [None, None];
        for a in 2..4 {
            if m[a] > 1 {
                let pl = plan(T::ops(wav[a]), m[a], target[a]);
                target[a] = pl.s;
                pix[a - 2] = Some(pl);
            }
        }
        pyramid.push(Level {
            m,
            cam,
            pix,
            px_in,
            px_out,
        });
    }
    (whole, pyramid)
}

/// Undoes camera axis `axis` of level `lv` (if it splits there) on the
/// window `w` (dims `wd`, pixel window `lv.px_in`), shrinking that axis to
/// the plan's output.
fn camera_inverse<T: Sample>(
    wav: Wavelet,
    lv: &Level,
    axis: usize,
    w: &mut Vec<T>,
    wd: &mut [usize; 4],
    next: &mut Vec<T>,
) {
    let Some(cam) = &lv.cam[axis] else {
        return;
    };
    let (px, full) = (lv.px_in, [lv.m[2], lv.m[3]]);
    let p = &cam.plan;
    let n = wd[2] * wd[3];
    let img = Img {
        h: wd[2],
        w: wd[3],
        vertical: axis == 0,
        y0: px[0].0,
        x0: px[1].0,
        fh: full[0],
        fw: full[1],
    };
    let win = Win {
        s: p.s,
        d: p.d,
        ns: p.ns,
        nd: p.nd,
    };
    let nsl = len(p.s);
    let nv = wd[axis];
    let (outer, inner) = if axis == 0 { (1, wd[1]) } else { (wd[0], 1) };
    let mo = len(p.out);
    next.clear();
    next.resize(outer * mo * inner * n, T::default());
    let mut line = vec![T::default(); nv * n];
    for o in 0..outer {
        for i in 0..inner {
            for v in 0..nv {
                let src = ((o * nv + v) * inner + i) * n;
                line[v * n..(v + 1) * n].copy_from_slice(&w[src..src + n]);
            }
            let (s, d) = line.split_at_mut(nsl * n);
            <T as compensate::Sample>::lift(wav, s, d, img, &cam.sh, false, &win);
            for (j, x) in (p.out.0..p.out.1).enumerate() {
                let from = if x % 2 == 0 {
                    x / 2 - p.s.0
                } else {
                    nsl + x / 2 - p.d.0
                };
                let dst = ((o * mo + j) * inner + i) * n;
                next[dst..dst + n].copy_from_slice(&line[from * n..(from + 1) * n]);
            }
        }
    }
    std::mem::swap(w, next);
    wd[axis] = mo;
}

/// Crops the pixel axes of `w` from the window `have` to `want`.
fn crop_pixels<T: Copy + Default>(
    w: &mut Vec<T>,
    wd: &mut [usize; 4],
    have: [Span; 2],
    want: [Span; 2],
    next: &mut Vec<T>,
) {
    if have == want {
        return;
    }
    let (h, wi) = (len(want[0]), len(want[1]));
    let (dy, dx) = (want[0].0 - have[0].0, want[1].0 - have[1].0);
    next.clear();
    for v in 0..wd[0] * wd[1] {
        let base = v * wd[2] * wd[3];
        for y in 0..h {
            let r = base + (y + dy) * wd[3] + dx;
            next.extend_from_slice(&w[r..r + wi]);
        }
    }
    std::mem::swap(w, next);
    wd[2] = h;
    wd[3] = wi;
}

/// The coefficients of camera-coefficient view `g` as a field of one view.
struct ViewCoefs<'a, T> {
    coef: &'a dyn eval::Coefs<T>,
    g: [usize; 2],
}

impl<T> eval::Coefs<T> for ViewCoefs<'_, T> {
    fn at(&self, p: [usize; 4]) -> T {
        self.coef.at([self.g[0], self.g[1], p[2], p[3]])
    }
    fn run(&self, p: [usize; 4], out: &mut [T]) {
        self.coef.run([self.g[0], self.g[1], p[2], p[3]], out)
    }
}

/// Values of [`super::inverse_f32_compensated`] (or the i32 form) on the
/// box `[lo, hi)`, in C order; the box must be non-empty and inside `dims`
/// and the map valid (checked by the callers).
pub(super) fn eval_box<T: Sample>(
    dims: [usize; 4],
    wav: [Wavelet; 4],
    map: &DisparityMap,
    coef: &dyn eval::Coefs<T>,
    lo: [usize; 4],
    hi: [usize; 4],
) -> Vec<T> {
    let mut target: [Span; 4] = std::array::from_fn(|k| (lo[k], hi[k]));
    let (whole, pyramid) = plan_levels::<T>(dims, wav, map, &mut target);
    let mut sc = Scratch::default();
    let mut next = Vec::new();
    let mut lists: [eval::List; 4] = Default::default();
    let mut w: Vec<T> = Vec::new();
    // The 4D pyramid of the camera low block (the whole plane in the 4D
    // order), coarsest level first; its coarsest low block is the single
    // DC coefficient.
    let mut r: Option<(Vec<T>, [usize; 4])> = None;
    if whole.is_empty() || !pyramid.is_empty() {
        let mut rv = vec![coef.at([0; 4])];
        let mut rd = [1usize; 4];
        for lv in pyramid.iter().rev() {
            list(lv.cam[0].as_ref().map(|c| &c.plan), &mut lists[0]);
            list(lv.cam[1].as_ref().map(|c| &c.plan), &mut lists[1]);
            list(lv.pix[0].as_ref(), &mut lists[2]);
            list(lv.pix[1].as_ref(), &mut lists[3]);
            let mut wd: [usize; 4] = std::array::from_fn(|k| lists[k].len());
            eval::fill(&lists, &rv, rd, coef, &mut w);
            for axis in [3, 2] {
                if let Some(pl) = &lv.pix[axis - 2] {
                    axis_inverse(wav[axis], pl, &mut w, &mut wd, axis, &mut sc);
                }
            }
            for axis in [1, 0] {
                camera_inverse(wav[axis], lv, axis, &mut w, &mut wd, &mut next);
            }
            crop_pixels(&mut w, &mut wd, lv.px_in, lv.px_out, &mut next);
            std::mem::swap(&mut rv, &mut w);
            rd = wd;
        }
        if whole.is_empty() {
            return rv;
        }
        r = Some((rv, rd));
    }
    // The camera levels on whole views, coarsest first: their low views
    // come from the level above (or the pyramid), the others from the 2D
    // pyramid of the camera-coefficient view.
    let view = |g0: usize, g1: usize, px: [Span; 2]| {
        let vd = [1, 1, dims[2], dims[3]];
        let c = ViewCoefs { coef, g: [g0, g1] };
        eval::eval_box::<T>(
            vd,
            wav,
            &c,
            [0, 0, px[0].0, px[1].0],
            [1, 1, px[0].1, px[1].1],
        )
    };
    for lv in whole.iter().rev() {
        list(lv.cam[0].as_ref().map(|c| &c.plan), &mut lists[0]);
        list(lv.cam[1].as_ref().map(|c| &c.plan), &mut lists[1]);
        let np = len(lv.px_in[0]) * len(lv.px_in[1]);
        let mut wd = [
            lists[0].len(),
            lists[1].len(),
            len(lv.px_in[0]),
            len(lv.px_in[1]),
        ];
        w.clear();
        for &(g0, l0) in &lists[0] {
            for &(g1, l1) in &lists[1] {
                match (&r, l0, l1) {
                    (Some((rv, rd)), Some(a), Some(b)) => {
                        let o = (a * rd[1] + b) * np;
                        w.extend_from_slice(&rv[o..o + np]);
                    }
                    _ => w.extend(view(g0, g1, lv.px_in)),
                }
            }
        }
        for axis in [1, 0] {
            camera_inverse(wav[axis], lv, axis, &mut w, &mut wd, &mut next);
        }
        crop_pixels(&mut w, &mut wd, lv.px_in, lv.px_out, &mut next);
        r = Some((std::mem::take(&mut w), wd));
    }
    r.map(|x| x.0).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::super::{
        eval_region_compensated, eval_region_compensated_i32, forward_f32_compensated,
        forward_i32_compensated, inverse_f32_compensated, inverse_i32_compensated,
    };
    use super::*;

    fn rng(seed: &mut u64) -> u64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *seed >> 33
    }

    fn unit(seed: &mut u64) -> f32 {
        (rng(seed) % 1_000_000) as f32 / 1e6 - 0.5
    }

    fn map_for(dims: [usize; 4], case: usize, seed: &mut u64) -> DisparityMap {
        // The 4D pyramid, one or two levels on whole views, camera first.
        let camera_levels = [0, 1, 2, 9][(case / 2) % 4];
        if case % 3 == 0 {
            let block = 1 + case % 5;
            let (rows, cols) = (dims[2].div_ceil(block), dims[3].div_ceil(block));
            DisparityMap {
                // Read warped at the deeper levels on half of them.
                warped: case % 4 >= 2,
                block,
                rows,
                cols,
                px: [0, 1].map(|_| (0..rows * cols).map(|_| unit(seed) * 9.0).collect()),
                camera_levels,
                // One-sided blocks on every other such case.
                sides: [0, 1].map(|_| {
                    (0..rows * cols)
                        .filter(|_| case % 2 == 0)
                        .map(|_| Side::from_code((rng(seed) % 3) as u8).unwrap_or_default())
                        .collect()
                }),
            }
        } else {
            // Whole-pixel and fractional single disparities.
            let d = if case % 3 == 1 {
                [(rng(seed) % 5) as f64 - 2.0, 1.0]
            } else {
                [unit(seed) as f64 * 7.0, unit(seed) as f64 * 7.0]
            };
            DisparityMap {
                camera_levels,
                ..DisparityMap::uniform(dims, d)
            }
        }
    }

    fn boxes(dims: [usize; 4], seed: &mut u64) -> Vec<([usize; 4], [usize; 4])> {
        let mut v = vec![([0; 4], dims)];
        for _ in 0..4 {
            let lo: [usize; 4] = std::array::from_fn(|k| (rng(seed) as usize) % dims[k]);
            let hi: [usize; 4] =
                std::array::from_fn(|k| lo[k] + 1 + (rng(seed) as usize) % (dims[k] - lo[k]));
            v.push((lo, hi));
        }
        // One view, whole.
        let c: [usize; 4] = std::array::from_fn(|k| (rng(seed) as usize) % dims[k]);
        v.push(([c[0], c[1], 0, 0], [c[0] + 1, c[1] + 1, dims[2], dims[3]]));
        v
    }

    fn crop<T: Copy>(x: &[T], dims: [usize; 4], lo: [usize; 4], hi: [usize; 4]) -> Vec<T> {
        let mut out = Vec::new();
        for a in lo[0]..hi[0] {
            for b in lo[1]..hi[1] {
                for c in lo[2]..hi[2] {
                    let r = ((a * dims[1] + b) * dims[2] + c) * dims[3];
                    out.extend_from_slice(&x[r + lo[3]..r + hi[3]]);
                }
            }
        }
        out
    }

    /// Every box of the local inverse equals the same crop of the full
    /// inverse, bit for bit, for both orders, maps and single disparities.
    #[test]
    fn regions_equal_the_full_inverse_bit_for_bit() {
        let mut seed = 11u64;
        for case in 0..36 {
            let dims: [usize; 4] = [
                1 + case % 6,
                1 + (case * 5) % 7,
                1 + (case * 7) % 19,
                1 + (case * 3) % 23,
            ];
            if dims[0] * dims[1] < 2 {
                continue;
            }
            let wav = if case % 2 == 0 {
                [
                    Wavelet::Cdf53,
                    Wavelet::Cdf53,
                    Wavelet::Cdf97,
                    Wavelet::Cdf97,
                ]
            } else {
                [
                    Wavelet::Cdf97,
                    Wavelet::Cdf53,
                    Wavelet::Cdf53,
                    Wavelet::Haar,
                ]
            };
            let map = map_for(dims, case, &mut seed);
            let n: usize = dims.iter().product();
            let mut x: Vec<f32> = (0..n).map(|_| unit(&mut seed) * 255.0).collect();
            forward_f32_compensated(&mut x, dims, wav, &map).unwrap();
            let coefs = x.clone();
            inverse_f32_compensated(&mut x, dims, wav, &map).unwrap();
            let st = crate::field::strides(dims, 1);
            let coef = |p: [usize; 4]| coefs[p[0] * st[0] + p[1] * st[1] + p[2] * st[2] + p[3]];
            for (lo, hi) in boxes(dims, &mut seed) {
                let got = eval_region_compensated(dims, wav, &map, coef, lo, hi).unwrap();
                let want = crop(&x, dims, lo, hi);
                let same = got
                    .iter()
                    .zip(&want)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(
                    same && got.len() == want.len(),
                    "case {case} dims {dims:?} box {lo:?}..{hi:?} camera levels {}",
                    map.camera_levels
                );
            }
            // Lossless: the reversible 5/3 on the camera axes.
            let p = if case % 4 < 2 {
                Wavelet::Cdf53
            } else {
                Wavelet::Haar
            };
            let wi = [Wavelet::Cdf53, Wavelet::Cdf53, p, Wavelet::Cdf53];
            let mut y: Vec<i32> = (0..n).map(|_| (rng(&mut seed) % 256) as i32).collect();
            forward_i32_compensated(&mut y, dims, wi, &map).unwrap();
            let ci = y.clone();
            inverse_i32_compensated(&mut y, dims, wi, &map).unwrap();
            let coef = |p: [usize; 4]| ci[p[0] * st[0] + p[1] * st[1] + p[2] * st[2] + p[3]];
            for (lo, hi) in boxes(dims, &mut seed) {
                let got = eval_region_compensated_i32(dims, wi, &map, coef, lo, hi).unwrap();
                assert_eq!(
                    got,
                    crop(&y, dims, lo, hi),
                    "case {case} i32 {lo:?}..{hi:?}"
                );
            }
        }
    }

    /// A box reads far fewer coefficients than the field holds.
    #[test]
    fn a_view_reads_a_fraction_of_the_coefficients() {
        let dims = [9, 9, 64, 64];
        let wav = [
            Wavelet::Cdf53,
            Wavelet::Cdf53,
            Wavelet::Cdf97,
            Wavelet::Cdf97,
        ];
        for camera_levels in [0, 1, 9] {
            let map = DisparityMap {
                camera_levels,
                ..DisparityMap::uniform(dims, [1.25, -0.5])
            };
            let reads = std::cell::Cell::new(0usize);
            let coef = |_: [usize; 4]| {
                reads.set(reads.get() + 1);
                0f32
            };
            eval_region_compensated(dims, wav, &map, coef, [4, 4, 0, 0], [5, 5, 64, 64]).unwrap();
            let n: usize = dims.iter().product();
            assert!(
                reads.get() < n / 3,
                "camera levels {camera_levels}: {} of {n}",
                reads.get()
            );
        }
    }
}
