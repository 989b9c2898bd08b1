//! Disparity-compensated lifting along the camera axes (lfw §3.6).
//!
//! A camera array sees content that moves by a disparity of `δ` pixels per
//! view step. The plain lifting steps along `x1` / `x2` predict a view from
//! its neighbours *at the same pixel*, so every edge that moved leaves detail
//! coefficients. Here each lifting step reads its neighbour views *shifted
//! by the disparity* (the paper's transport of the sampling plane to the
//! scene's depth, but by a fraction of a pixel, which a permutation cannot
//! do). Lifting stays perfectly invertible whatever the shift operator is,
//! because every step only adds a function of the other band (Chang, Zhu
//! and Girod, *Light field compression using disparity-compensated lifting
//! and shape adaptation*, IEEE TIP 2006).
//!
//! Conventions. Disparity `δ_a` of camera axis `a` (0 = `x1`, 1 = `x2`) is
//! in pixels of pixel axis `a + 2` (`d1` or `d2`) per view step, positive
//! when content moves towards higher pixel indices as the view index grows:
//! view `v + 1` at pixel `p + δ` shows what view `v` shows at `p`. In the
//! low block of pyramid level `L` the views are `2^(L-1)` original steps
//! apart and the pixel axis has been halved once per earlier level in which
//! it split, so the level disparity is `δ_a 2^(L-1) / 2^(splits before L)`
//! (equal to `δ_a` while both axes split at every level).
//!
//! On the even views `s_i = view 2i` and odd views `d_i = view 2i+1` of a
//! line of views, with `S_t` the shift operator `(S_t x)[p] = x[p + t]`:
//!
//! * predict `d_i += a (S_{-δ} s_i + S_{+δ} s_{i+1})`; a missing `s_{i+1}`
//!   (the last odd view of an even count) reads `S_{-δ} s_i` instead;
//! * update `s_i += b (S_{-δ} d_{i-1} + S_{+δ} d_i)`; a missing `d_{-1}`
//!   reads `S_{+δ} d_0`, a missing `d_{nd}` reads `S_{-δ} d_{nd-1}`;
//!
//! (a lower view index reads at `p - δ`, a higher one at `p + δ`: with a
//! whole-pixel `δ` this is plain lifting along the sheared lines of views,
//! and the mirror images at the ends are those of the sheared line)
//!
//! which is the 5/3 or 9/7 lifting of [`super::lifting`] (same
//! coefficients, gains and symmetric extension) with the reads shifted.
//! `S_t` interpolates with the 6-tap Lanczos-3 kernel: with `p + t = q + f`
//! (`q` integer, `0 <= f < 1`), `(S_t x)[p] = Σ_{k=-2..=3} w_k x[clamp(q + k)]`
//! with `w_k = L3(f - k) / Σ_j L3(f - j)`, `L3(u) = sinc(u) sinc(u / 3)`,
//! indices clamped to the line. A whole-pixel `t` reads one sample.

use super::lifting::{
    CDF53_HIGH_GAIN, CDF53_LOW_GAIN, CDF53_PREDICT, CDF53_UPDATE, CDF97_ALPHA, CDF97_BETA,
    CDF97_DELTA, CDF97_GAMMA, CDF97_HIGH_GAIN, CDF97_LOW_GAIN,
};
use super::pyramid::{pixel_axes, with_low_block, Kernels};
use super::{levels, low_dims, Wavelet};
use rayon::prelude::*;

/// Interpolation taps of one shift `t`: `out[p] = Σ w[k] x[clamp(p + q + k - 2)]`.
/// Also the shift estimators' (super::shear), so both read the same way.
#[derive(Clone, Copy, Debug)]
pub(super) struct Taps {
    /// `floor(t)`.
    pub(super) q: i64,
    w: [f32; 6],
    /// Whole-pixel shift: only `w[2] = 1` is used.
    whole: bool,
}

fn lanczos3(u: f64) -> f64 {
    if u.abs() < 1e-12 {
        return 1.0;
    }
    if u.abs() >= 3.0 {
        return 0.0;
    }
    let p = std::f64::consts::PI * u;
    3.0 * p.sin() * (p / 3.0).sin() / (p * p)
}

impl Taps {
    /// Whether two blocks shift alike, so their runs can go as one.
    fn same(&self, o: &Taps) -> bool {
        self.q == o.q && self.whole == o.whole && self.w == o.w
    }

    /// `(offset from q, weight)` of every tap used.
    pub(super) fn offsets(&self) -> impl Iterator<Item = (i64, f32)> + '_ {
        let (lo, hi) = if self.whole { (2, 2) } else { (0, 5) };
        (lo..=hi).map(move |k| (k as i64 - 2, self.w[k]))
    }

    /// The least and the largest offset from `q` read.
    pub(super) fn span(&self) -> (i64, i64) {
        if self.whole {
            (0, 0)
        } else {
            (-2, 3)
        }
    }

    /// These taps times `f` (0, 1 or 2: one-sided prediction, see
    /// [`Side`]); exact in f32, and `self` itself for 1.
    fn scaled(self, f: f32) -> Taps {
        if f == 0.0 {
            // Reads one sample, weighted 0.
            return Taps {
                q: self.q,
                w: [0.0; 6],
                whole: true,
            };
        }
        Taps {
            w: self.w.map(|v| v * f),
            ..self
        }
    }

    pub(super) fn new(t: f64) -> Taps {
        let q = t.floor();
        let f = t - q;
        if f == 0.0 {
            let mut w = [0.0; 6];
            w[2] = 1.0;
            return Taps {
                q: q as i64,
                w,
                whole: true,
            };
        }
        let raw: [f64; 6] = std::array::from_fn(|k| lanczos3(f - (k as f64 - 2.0)));
        let sum: f64 = raw.iter().sum();
        Taps {
            q: q as i64,
            w: raw.map(|v| (v / sum) as f32),
            whole: false,
        }
    }
}

/// Shape of the views of one line: `h x w` pixels, shifts along rows
/// (`vertical`, pixel axis `d1`) or along columns (`d2`). A window of a
/// local inverse holds only rows `y0..y0 + h` and columns `x0..x0 + w` of
/// views of `fh x fw` pixels: reads clamp to the whole view first (the
/// transform's border rule), then into the window (values a wanted output
/// never depends on, see [`super::window`]).
#[derive(Clone, Copy)]
pub(super) struct Img {
    pub(super) h: usize,
    pub(super) w: usize,
    pub(super) vertical: bool,
    pub(super) y0: usize,
    pub(super) x0: usize,
    pub(super) fh: usize,
    pub(super) fw: usize,
}

impl Img {
    /// Whole views of `h x w`.
    fn whole(h: usize, w: usize, vertical: bool) -> Img {
        Img {
            h,
            w,
            vertical,
            y0: 0,
            x0: 0,
            fh: h,
            fw: w,
        }
    }
}

/// `dst[x] += c * Σ_k w_k row[clamp(x + q + k - 2)]` for `x` in `x0..x1`,
/// `row` being columns `off..off + row.len()` of a line of `full` samples.
#[allow(clippy::too_many_arguments)]
fn add_row_shifted(
    dst: &mut [f32],
    row: &[f32],
    x0: usize,
    x1: usize,
    taps: &Taps,
    c: f32,
    off: usize,
    full: usize,
) {
    let last = row.len() as i64 - 1;
    let (off, flast) = (off as i64, full as i64 - 1);
    let at = |x: usize, k: i64| {
        ((off + x as i64 + taps.q + k - 2).clamp(0, flast) - off).clamp(0, last) as usize
    };
    if taps.whole {
        // w[2] is 1 but for a scaled (one-sided) read: c * 1 is c exactly.
        let c = c * taps.w[2];
        // Columns whose read `x + q` lies in the row need no clamp (the
        // row lies inside the full line): one slice loop that vectorises.
        let lo = (-taps.q).clamp(x0 as i64, x1 as i64) as usize;
        let hi = (last + 1 - taps.q).clamp(lo as i64, x1 as i64) as usize;
        for x in (x0..lo).chain(hi..x1) {
            dst[x] += c * row[at(x, 2)];
        }
        if hi > lo {
            let s = (lo as i64 + taps.q) as usize;
            for (o, &v) in dst[lo..hi].iter_mut().zip(&row[s..s + (hi - lo)]) {
                *o += c * v;
            }
        }
        return;
    }
    // Interior columns read no clamped index: a plain loop that vectorises.
    let lo = (2 - taps.q).clamp(x0 as i64, x1 as i64) as usize;
    let hi = (last - 2 - taps.q).clamp(lo as i64, x1 as i64) as usize;
    let edge = |x: usize| -> f32 {
        let mut acc = 0f32;
        for (k, &wk) in taps.w.iter().enumerate() {
            acc += wk * row[at(x, k as i64)];
        }
        acc
    };
    for x in (x0..lo).chain(hi..x1) {
        dst[x] += c * edge(x);
    }
    if hi > lo {
        let (base, n) = ((lo as i64 + taps.q - 2) as usize, hi - lo);
        let w = taps.w;
        // Six equal-length slices, one per tap: the loop runs across
        // outputs in vector lanes with each output's sum in tap order.
        let r: [&[f32]; 6] = std::array::from_fn(|k| &row[base + k..base + k + n]);
        let o = &mut dst[lo..hi];
        for j in 0..n {
            let acc = w[0] * r[0][j]
                + w[1] * r[1][j]
                + w[2] * r[2][j]
                + w[3] * r[3][j]
                + w[4] * r[4][j]
                + w[5] * r[5][j];
            o[j] += c * acc;
        }
    }
}

/// `out[j] += ck[0] r[0][j]; ...; out[j] += ck[5] r[5][j]` for every `j`:
/// the taps of a vertical shift, one pass over `out`, each output summed
/// in tap order as six separate passes would.
fn add_rows(out: &mut [f32], r: [&[f32]; 6], ck: [f32; 6]) {
    let n = out.len();
    let r: [&[f32]; 6] = r.map(|x| &x[..n]);
    for j in 0..n {
        let mut v = out[j];
        v += ck[0] * r[0][j];
        v += ck[1] * r[1][j];
        v += ck[2] * r[2][j];
        v += ck[3] * r[3][j];
        v += ck[4] * r[4][j];
        v += ck[5] * r[5][j];
        out[j] = v;
    }
}

/// `dst += c * S(src)` for one view (or its window), with the taps of
/// each pixel's block: `S_{+t}` when `right`, else `S_{-t}`, times the
/// block's factor for the lower (`higher == false`) or the higher
/// neighbour's role (see [`Side`]).
fn add_shifted(
    dst: &mut [f32],
    src: &[f32],
    img: Img,
    sh: &Shifts,
    (right, higher): (bool, bool),
    c: f32,
) {
    let (h, w) = (img.h, img.w);
    let taps = &sh.taps[usize::from(right)][usize::from(higher)];
    let (y0, x0w, fl) = (img.y0 as i64, img.x0, img.fh as i64 - 1);
    // Global rows clamp to the view, then into the window.
    let clamp = |r: i64| (r.clamp(0, fl) - y0).clamp(0, h as i64 - 1) as usize;
    let runs = &sh.runs[usize::from(right)][usize::from(higher)];
    for y in 0..h {
        let out = &mut dst[y * w..(y + 1) * w];
        let gy = y0 + y as i64;
        for &(ga, gb, cell) in &runs[sh.rows[img.y0 + y]] {
            let t = &taps[cell];
            // The run's columns inside the window, in window coordinates.
            let (x0, x1) = (ga.max(x0w), gb.min(x0w + w));
            if x0 >= x1 {
                continue;
            }
            let (x0, x1) = (x0 - x0w, x1 - x0w);
            if img.vertical {
                if t.whole {
                    let r = clamp(gy + t.q) * w;
                    let c = c * t.w[2];
                    for (o, &v) in out[x0..x1].iter_mut().zip(&src[r + x0..r + x1]) {
                        *o += c * v;
                    }
                    continue;
                }
                let rows: [&[f32]; 6] = std::array::from_fn(|k| {
                    let r = clamp(gy + t.q + k as i64 - 2) * w;
                    &src[r + x0..r + x1]
                });
                add_rows(&mut out[x0..x1], rows, t.w.map(|wk| c * wk));
            } else {
                let row = &src[y * w..(y + 1) * w];
                add_row_shifted(out, row, x0, x1, t, c, x0w, img.fw);
            }
        }
    }
}

/// View columns `x0..x1` that read with the taps of one cell: `(x0, x1,
/// cell)`.
type Run = (usize, usize, usize);

/// The shift operators of one camera axis at one level: `S_{-t}` (left
/// neighbour) and `S_{+t}` per cell (a disparity block, or a part of one
/// where the map is read warped), each times the factor of the cell's
/// block for the lower and the higher neighbour's role ([`Side`]), and
/// which cell each pixel of the level's views falls in.
pub(super) struct Shifts {
    /// Cell row (block row unless the map is read warped) of each view row.
    rows: Vec<usize>,
    /// `runs[right][higher][cell row]`: runs `(x0, x1, cell)` of view
    /// columns with the same taps (neighbouring cells with the same shift
    /// go as one run).
    runs: [[Vec<Vec<Run>>; 2]; 2],
    /// `taps[right][higher][cell]`.
    taps: [[Vec<Taps>; 2]; 2],
}

impl Shifts {
    /// The shifts of camera axis `axis` on views of `lo[2] x lo[3]` pixels
    /// whose pixel axes were halved `k` times; a disparity of the map is
    /// `scale` pixels of these views per view step of the level.
    pub(super) fn new(
        map: &DisparityMap,
        lo: [usize; 4],
        k: [usize; 2],
        scale: f64,
        axis: usize,
    ) -> Shifts {
        // Neighbours `step` view steps apart: the level-1 odd views the map
        // was measured on lie between, so a warped map is read there.
        let step = scale * (1u64 << k[axis]) as f64;
        let n = map.rows * map.cols;
        let warp = map.warped && step > 1.5 && n > 1 && map.px[axis].len() == n;
        let side = |b: usize| map.sides[axis].get(b).copied().unwrap_or(Side::Both);
        let (block, grid, src) = if warp {
            warp_sources(map, axis)
        } else {
            let own: Vec<usize> = (0..n).collect();
            (map.block, [map.rows, map.cols], [own.clone(), own])
        };
        let rows = (0..lo[2])
            .map(|y| ((y << k[0]) / block).min(grid[0] - 1))
            .collect();
        // Runs of view columns in one cell column (`(x0, x1, cell column)`).
        let mut cols: Vec<Run> = Vec::new();
        for x in 0..lo[3] {
            let bc = ((x << k[1]) / block).min(grid[1] - 1);
            match cols.last_mut() {
                Some(r) if r.2 == bc => r.1 = x + 1,
                _ => cols.push((x, x + 1, bc)),
            }
        }
        // The block each cell lies in (its side), and the one each read's
        // disparity comes from.
        let f = map.block / block;
        let own = |i: usize| -> usize {
            if warp {
                let (r, c) = (i / grid[1], i % grid[1]);
                (r / f).min(map.rows - 1) * map.cols + (c / f).min(map.cols - 1)
            } else {
                i
            }
        };
        let taps = [0usize, 1].map(|right| {
            let sign = if right == 1 { 1.0 } else { -1.0 };
            let per_block: Vec<Taps> = map.px[axis]
                .iter()
                .map(|&d| Taps::new(sign * d as f64 * scale))
                .collect();
            [false, true].map(|higher| {
                src[right]
                    .iter()
                    .enumerate()
                    .map(|(i, &b)| per_block[b].scaled(side(own(i)).factor(higher)))
                    .collect()
            })
        });
        let runs = std::array::from_fn(|r| {
            std::array::from_fn(|hi| {
                let t: &Vec<Taps> = &taps[r][hi];
                (0..grid[0])
                    .map(|row| {
                        let mut v: Vec<Run> = Vec::new();
                        for &(x0, x1, bc) in &cols {
                            let cell = row * grid[1] + bc;
                            match v.last_mut() {
                                Some(last) if last.1 == x0 && t[last.2].same(&t[cell]) => {
                                    last.1 = x1
                                }
                                _ => v.push((x0, x1, cell)),
                            }
                        }
                        v
                    })
                    .collect()
            })
        });
        Shifts { rows, runs, taps }
    }
}

/// The warped reading of `map` along camera axis `axis` at a level whose
/// neighbours are two or more view steps apart (lfw §3.6, minor version 4):
/// the map holds the disparity of what each block of a first-level odd
/// view shows, but such a level predicts views between those. A point at
/// `p` in its view lies at `p - δ` in the odd view below and at `p + δ` in
/// the one above, so the read towards the lower neighbour takes the
/// disparity of the block at `p - δ(p)`, the read towards the higher one
/// that at `p + δ(p)`, on cells of a quarter block (of a half or the
/// whole block where a quarter is not a whole number of pixels of at
/// least 2), both at the cell's centre. Returns the cell side, the cell
/// grid and, per read (lower, higher), the block whose disparity each
/// cell takes.
fn warp_sources(map: &DisparityMap, axis: usize) -> (usize, [usize; 2], [Vec<usize>; 2]) {
    // Cells per block side: the most of 4, 2, 1 that divides the side
    // and leaves cells of 2 px or more.
    let f = [4, 2, 1]
        .into_iter()
        .find(|&f| map.block % f == 0 && map.block / f >= 2)
        .unwrap_or(1);
    let cell = map.block / f;
    let grid = [map.rows * f, map.cols * f];
    let bs = map.block as f64;
    let block_at = |y: f64, x: f64| -> usize {
        let r = ((y / bs).floor().max(0.0) as usize).min(map.rows - 1);
        let c = ((x / bs).floor().max(0.0) as usize).min(map.cols - 1);
        r * map.cols + c
    };
    let src = [-1.0f64, 1.0].map(|sign| {
        (0..grid[0] * grid[1])
            .map(|i| {
                let y = ((i / grid[1]) as f64 + 0.5) * cell as f64;
                let x = ((i % grid[1]) as f64 + 0.5) * cell as f64;
                let d = sign * map.px[axis][block_at(y, x)] as f64;
                if axis == 0 {
                    block_at(y + d, x)
                } else {
                    block_at(y, x + d)
                }
            })
            .collect()
    });
    (cell, grid, src)
}

impl Shifts {
    /// The farthest a shifted read reaches from its pixel, in pixels.
    pub(super) fn reach(&self) -> usize {
        self.taps
            .iter()
            .flatten()
            .flatten()
            .map(|t| {
                let (a, b) = t.span();
                (t.q + a).unsigned_abs().max((t.q + b).unsigned_abs()) as usize
            })
            .max()
            .unwrap_or(0)
    }
}

/// Levels before `level` at which axis `axis` split.
pub(super) fn splits_before(dims: [usize; 4], level: usize, axis: usize) -> usize {
    (1..level)
        .filter(|&l| low_dims(dims, l - 1)[axis] > 1)
        .count()
}

/// The disparity of the compensated lifting: per camera axis, pixels per
/// view step on a grid of square blocks of the full-resolution view
/// (lfw §3.6). One block covering the view is a global disparity.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct DisparityMap {
    /// Block side in pixels of `d1` and `d2` at full resolution.
    pub block: usize,
    /// Block rows, `ceil(N3 / block)`.
    pub rows: usize,
    /// Block columns, `ceil(N4 / block)`.
    pub cols: usize,
    /// Disparity of camera axis `x1` (a shift along `d1`) and `x2` (along
    /// `d2`) per block, row-major, pixels per view step.
    pub px: [Vec<f32>; 2],
    /// Order of the decomposition: how many camera levels are done first,
    /// on whole views (the 2D pixel pyramid of each of their detail views
    /// follows), before the 4D pyramid takes the camera low block that is
    /// left (lfw §3.6). 0 is the 4D pyramid (camera and pixel axes split
    /// level by level); the camera grid's level count or more is camera
    /// first (every camera level on whole views, then the 2D pixel pyramid
    /// of each view); in between is the hybrid order. Same per-axis Mallat
    /// layout of the coefficients in every order.
    pub camera_levels: usize,
    /// Which neighbours predict each block, per camera axis (row-major like
    /// `px`); empty for both neighbours everywhere.
    pub sides: [Vec<Side>; 2],
    /// Whether levels whose neighbours are two or more view steps apart
    /// read the map warped to the views they predict (lfw §3.6, version
    /// 2.4 streams with a map; `warp_sources`).
    pub warped: bool,
}

/// Which neighbour views a block's predict step reads (lfw §3.6): both, or
/// one alone where the other sees something else (an occlusion). A
/// one-sided block reads its one neighbour with twice the weight, and the
/// update step gives each neighbour the same factor of the detail it
/// predicted (the lifting's adjoint): a Haar pair on the connected views.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Side {
    /// Both neighbours, weight 1 each (the plain lifting).
    #[default]
    Both,
    /// The lower view index only.
    Lower,
    /// The higher view index only.
    Higher,
}

impl Side {
    /// The factor of the higher (`higher`) or lower neighbour's read.
    fn factor(self, higher: bool) -> f32 {
        match (self, higher) {
            (Side::Both, _) => 1.0,
            (Side::Lower, false) | (Side::Higher, true) => 2.0,
            _ => 0.0,
        }
    }

    /// The stored code (lfw §3.6): 0 both, 1 lower, 2 higher.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The side of a stored code.
    pub fn from_code(c: u8) -> Option<Side> {
        [Side::Both, Side::Lower, Side::Higher]
            .get(c as usize)
            .copied()
    }
}

impl DisparityMap {
    /// One disparity `d` for the whole view of a field of `dims`.
    pub fn uniform(dims: [usize; 4], d: [f64; 2]) -> DisparityMap {
        DisparityMap {
            warped: false,
            block: dims[2].max(dims[3]).max(1),
            rows: 1,
            cols: 1,
            px: [vec![d[0] as f32], vec![d[1] as f32]],
            camera_levels: 0,
            sides: [Vec::new(), Vec::new()],
        }
    }

    /// Checks the grid against `dims` and the values against [`super::MAX_DISPARITY`].
    pub fn validate(&self, dims: [usize; 4]) -> crate::Result<()> {
        let ok = self.block >= 1
            && self.rows == dims[2].div_ceil(self.block)
            && self.cols == dims[3].div_ceil(self.block)
            && self.px.iter().all(|v| v.len() == self.rows * self.cols)
            && self
                .sides
                .iter()
                .all(|v| v.is_empty() || v.len() == self.rows * self.cols);
        if !ok {
            return Err(crate::Error::param(format!(
                "disparity grid {}x{} of {} px blocks does not fit views of {}x{}",
                self.rows, self.cols, self.block, dims[2], dims[3]
            )));
        }
        if self
            .px
            .iter()
            .flatten()
            .any(|d| !d.is_finite() || d.abs() as f64 > super::MAX_DISPARITY)
        {
            return Err(crate::Error::param(format!(
                "a disparity is not finite or exceeds {} px per view step",
                super::MAX_DISPARITY
            )));
        }
        Ok(())
    }

    /// Whether every block has disparity 0 on both axes (plain lifting).
    pub fn is_zero(&self) -> bool {
        self.px.iter().flatten().all(|&d| d == 0.0)
    }
}

/// The views a line's lifting steps hold: even views `s.0..s.1` and odd
/// views `d.0..d.1` of a line of `ns` even and `nd` odd views (all of
/// them in the transform; a window of them in a local inverse, where a
/// step is applied to a view only when every view it reads is held).
#[derive(Clone, Copy, Debug)]
pub(super) struct Win {
    pub(super) s: (usize, usize),
    pub(super) d: (usize, usize),
    pub(super) ns: usize,
    pub(super) nd: usize,
}

impl Win {
    /// The whole line.
    fn whole(ns: usize, nd: usize) -> Win {
        Win {
            s: (0, ns),
            d: (0, nd),
            ns,
            nd,
        }
    }

    /// The views the predict step of `d_i` reads: `(s index, right)`,
    /// mirrored at the end of the line; None when one is not held.
    fn predict_reads(&self, i: usize) -> Option<[(usize, bool); 2]> {
        let r = if i + 1 < self.ns {
            [(i, false), (i + 1, true)]
        } else {
            [(i, false), (i, false)]
        };
        r.iter()
            .all(|&(j, _)| j >= self.s.0 && j < self.s.1)
            .then_some(r)
    }

    /// The views the update step of `s_i` reads: `(d index, right)`.
    fn update_reads(&self, i: usize) -> Option<[(usize, bool); 2]> {
        let r = match (i.checked_sub(1), i < self.nd) {
            (Some(p), true) => [(p, false), (i, true)],
            (None, _) => [(0, true), (0, true)],
            (Some(p), false) => [(p, false), (p, false)],
        };
        r.iter()
            .all(|&(j, _)| j >= self.d.0 && j < self.d.1)
            .then_some(r)
    }
}

/// `d_i += a (S_{-δ} s_i + S_{+δ} s_{i+1})`.
fn predict(s: &[f32], d: &mut [f32], img: Img, sh: &Shifts, a: f32, win: &Win) {
    let n = img.h * img.w;
    for i in win.d.0..win.d.1 {
        let Some(reads) = win.predict_reads(i) else {
            continue;
        };
        let di = &mut d[(i - win.d.0) * n..(i - win.d.0 + 1) * n];
        // Read 1 stands for the higher neighbour (mirrored or not).
        for (role, (j, right)) in reads.into_iter().enumerate() {
            let sj = &s[(j - win.s.0) * n..(j - win.s.0 + 1) * n];
            add_shifted(di, sj, img, sh, (right, role == 1), a);
        }
    }
}

/// `s_i += b (S_{-δ} d_{i-1} + S_{+δ} d_i)`.
fn update(s: &mut [f32], d: &[f32], img: Img, sh: &Shifts, b: f32, win: &Win) {
    let n = img.h * img.w;
    if win.nd == 0 {
        return;
    }
    for i in win.s.0..win.s.1 {
        let Some(reads) = win.update_reads(i) else {
            continue;
        };
        let si = &mut s[(i - win.s.0) * n..(i - win.s.0 + 1) * n];
        // Read 0 (d_{i-1}) saw s_i as its higher neighbour, read 1 (d_i)
        // as its lower one: each takes that role's factor.
        for (role, (j, right)) in reads.into_iter().enumerate() {
            let dj = &d[(j - win.d.0) * n..(j - win.d.0 + 1) * n];
            add_shifted(si, dj, img, sh, (right, role == 0), b);
        }
    }
}

fn scale(x: &mut [f32], k: f32) {
    x.iter_mut().for_each(|v| *v *= k);
}

/// The lifting steps `(predict coefficient, update coefficient)` and gains.
fn steps(wav: Wavelet) -> (&'static [(f32, f32)], f32, f32) {
    match wav {
        Wavelet::Cdf97 => (
            &[(CDF97_ALPHA, CDF97_BETA), (CDF97_GAMMA, CDF97_DELTA)],
            CDF97_LOW_GAIN,
            CDF97_HIGH_GAIN,
        ),
        // Haar is refused by the callers; 5/3 is the fallback.
        _ => (
            &[(CDF53_PREDICT, CDF53_UPDATE)],
            CDF53_LOW_GAIN,
            CDF53_HIGH_GAIN,
        ),
    }
}

/// Lifting steps that read shifted views, per camera-axis pass.
pub(super) fn shifted_steps(wav: Wavelet) -> usize {
    2 * steps(wav).0.len()
}

fn lift(wav: Wavelet, s: &mut [f32], d: &mut [f32], img: Img, sh: &Shifts, fwd: bool, win: &Win) {
    if win.nd == 0 {
        return;
    }
    let (st, lg, hg) = steps(wav);
    if fwd {
        for &(a, b) in st {
            predict(s, d, img, sh, a, win);
            update(s, d, img, sh, b, win);
        }
        scale(s, lg);
        scale(d, hg);
    } else {
        scale(s, 1.0 / lg);
        scale(d, 1.0 / hg);
        for &(a, b) in st.iter().rev() {
            update(s, d, img, sh, -b, win);
            predict(s, d, img, sh, -a, win);
        }
    }
}

/// The sample types of the compensated transform: float lifting (lossy)
/// or the reversible integer 5/3 (lossless).
pub(super) trait Sample: Copy + Default + Send + Sync {
    /// One compensated lifting of even views `s` and odd views `d` (the
    /// views `win` holds).
    fn lift(
        wav: Wavelet,
        s: &mut [Self],
        d: &mut [Self],
        img: Img,
        sh: &Shifts,
        fwd: bool,
        win: &Win,
    );
}

impl Sample for f32 {
    fn lift(
        wav: Wavelet,
        s: &mut [f32],
        d: &mut [f32],
        img: Img,
        sh: &Shifts,
        fwd: bool,
        win: &Win,
    ) {
        lift(wav, s, d, img, sh, fwd, win)
    }
}

impl Sample for i32 {
    /// The reversible 5/3 with shifted reads (lfw §3.6): predict
    /// `d_i -= floor((S_{-t} s_i + S_{+t} s_{i+1}) / 2)`, update
    /// `s_i += floor((S_{-t} d_{i-1} + S_{+t} d_i + 2) / 4)`, the shifted
    /// values summed in f32 from the integers. Each step adds a function of
    /// the other band only, computed the same way both ways, so the inverse
    /// is exact; with a whole-pixel `t` it is JPEG 2000's 5/3 along the
    /// sheared lines of views.
    fn lift(
        _wav: Wavelet,
        s: &mut [i32],
        d: &mut [i32],
        img: Img,
        sh: &Shifts,
        fwd: bool,
        win: &Win,
    ) {
        if win.nd == 0 {
            return;
        }
        if fwd {
            predict_i32(s, d, img, sh, false, win);
            update_i32(s, d, img, sh, false, win);
        } else {
            update_i32(s, d, img, sh, true, win);
            predict_i32(s, d, img, sh, true, win);
        }
    }
}

/// `x.floor() as i32` without the library call that baseline x86-64 makes
/// of `floor`: truncate, then step down below a negative fraction. Same
/// value for every `x`, NaN and out-of-range ones included (saturating).
fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    i.saturating_sub((x < i as f32) as i32)
}

/// `d_i -/+= floor((S_{-t} s_i + S_{+t} s_{i+1}) / 2)`.
fn predict_i32(s: &[i32], d: &mut [i32], img: Img, sh: &Shifts, undo: bool, win: &Win) {
    let n = img.h * img.w;
    let sf: Vec<f32> = s.iter().map(|&v| v as f32).collect();
    let mut pred = vec![0f32; n];
    for i in win.d.0..win.d.1 {
        let Some(reads) = win.predict_reads(i) else {
            continue;
        };
        pred.fill(0.0);
        for (role, (j, right)) in reads.into_iter().enumerate() {
            let sj = &sf[(j - win.s.0) * n..(j - win.s.0 + 1) * n];
            add_shifted(&mut pred, sj, img, sh, (right, role == 1), 1.0);
        }
        let di = &mut d[(i - win.d.0) * n..(i - win.d.0 + 1) * n];
        for (x, &p) in di.iter_mut().zip(&pred) {
            let t = floor_i32(p * 0.5);
            *x = if undo {
                x.wrapping_add(t)
            } else {
                x.wrapping_sub(t)
            };
        }
    }
}

/// `s_i +/-= floor((S_{-t} d_{i-1} + S_{+t} d_i + 2) / 4)`.
fn update_i32(s: &mut [i32], d: &[i32], img: Img, sh: &Shifts, undo: bool, win: &Win) {
    let n = img.h * img.w;
    if win.nd == 0 {
        return;
    }
    let df: Vec<f32> = d.iter().map(|&v| v as f32).collect();
    let mut u = vec![0f32; n];
    for i in win.s.0..win.s.1 {
        let Some(reads) = win.update_reads(i) else {
            continue;
        };
        u.fill(0.0);
        for (role, (j, right)) in reads.into_iter().enumerate() {
            let dj = &df[(j - win.d.0) * n..(j - win.d.0 + 1) * n];
            add_shifted(&mut u, dj, img, sh, (right, role == 0), 1.0);
        }
        let si = &mut s[(i - win.s.0) * n..(i - win.s.0 + 1) * n];
        for (x, &v) in si.iter_mut().zip(&u) {
            let t = floor_i32((v + 2.0) * 0.25);
            *x = if undo {
                x.wrapping_sub(t)
            } else {
                x.wrapping_add(t)
            };
        }
    }
}

/// One compensated camera-axis pass over the compact low block `blk` of
/// dims `lo`, along axis `axis` (0 or 1), forward or inverse.
fn camera_pass<T: Sample>(
    blk: &mut [T],
    lo: [usize; 4],
    axis: usize,
    wav: Wavelet,
    sh: &Shifts,
    fwd: bool,
) {
    let n = lo[2] * lo[3];
    let nv = lo[axis];
    if nv < 2 || n == 0 {
        return;
    }
    let img = Img::whole(lo[2], lo[3], axis == 0);
    let ns = nv.div_ceil(2);
    // One line of views: gather (evens first when forward), lift, scatter.
    let gather_slot = |v: usize| -> usize {
        if fwd {
            if v % 2 == 0 {
                v / 2
            } else {
                ns + v / 2
            }
        } else {
            v
        }
    };
    let lift = |line: &mut [T]| {
        let (s, d) = line.split_at_mut(ns * n);
        T::lift(wav, s, d, img, sh, fwd, &Win::whole(ns, nv / 2));
    };
    let slot_of = |v: usize| -> usize {
        // Where line slot `v` goes back: forward keeps the Mallat order,
        // inverse re-interleaves.
        if fwd {
            v
        } else if v < ns {
            2 * v
        } else {
            2 * (v - ns) + 1
        }
    };
    // The views of one line: contiguous per x1 slab along axis 1; along
    // axis 0 they interleave with x2 (view `v` of line `i2` is chunk
    // `v * lo[1] + i2`), so each line's views are collected first. Each
    // task lifts its lines in one buffer of its own and writes them back.
    let mut lines: Vec<Vec<&mut [T]>> = Vec::new();
    if axis == 1 {
        lines.extend(
            blk.chunks_mut(nv * n)
                .map(|slab| slab.chunks_mut(n).collect()),
        );
    } else {
        let b = lo[1];
        lines.extend((0..b).map(|_| Vec::with_capacity(nv)));
        for (c, view) in blk.chunks_mut(n).enumerate() {
            lines[c % b].push(view);
        }
    }
    lines.par_iter_mut().for_each_init(Vec::new, |line, views| {
        line.resize(nv * n, T::default());
        for (v, view) in views.iter().enumerate() {
            let slot = gather_slot(v);
            line[slot * n..(slot + 1) * n].copy_from_slice(view);
        }
        lift(line);
        for (v, out) in line.chunks_exact(n).enumerate() {
            views[slot_of(v)].copy_from_slice(out);
        }
    });
}

/// Forward (`fwd`) or inverse compensated camera axes 0 and 1 on the
/// compact block `blk` of dims `lo`, whose pixel axes were halved `k`
/// times; `scale[a]` turns a disparity of axis `a` into pixels of the block.
fn camera_axes<T: Sample>(
    blk: &mut [T],
    lo: [usize; 4],
    k: [usize; 2],
    scale: [f64; 2],
    wav: [Wavelet; 2],
    map: &DisparityMap,
    fwd: bool,
) {
    let order: [usize; 2] = if fwd { [0, 1] } else { [1, 0] };
    for axis in order {
        if lo[axis] > 1 {
            let sh = Shifts::new(map, lo, k, scale[axis], axis);
            camera_pass(blk, lo, axis, wav[axis], &sh, fwd);
        }
    }
}

/// One pass of the compensated transform, forward in this order.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Pass {
    /// Camera axes 0 and 1 on the low block `lo`, whose pixel axes were
    /// halved `k` times; `scale` per camera axis (see [`camera_axes`]).
    Camera {
        lo: [usize; 4],
        k: [usize; 2],
        scale: [f64; 2],
    },
    /// The pixel axes of one 4D-pyramid level on the low block `lo`.
    Pixels { lo: [usize; 4] },
    /// The whole 2D pixel pyramid of every view outside the camera low
    /// block `[0, low[0]) x [0, low[1])`.
    Views { low: [usize; 2] },
}

/// The camera levels of `dims` done on whole views in the order
/// `camera_levels` ([`DisparityMap::camera_levels`]): at most the camera
/// grid's level count.
pub(crate) fn whole_view_levels(dims: [usize; 4], camera_levels: usize) -> usize {
    camera_levels.min(levels([dims[0], dims[1], 1, 1]))
}

/// The passes of the compensated transform (lfw §3.6), forward in this
/// order. First `h` camera levels on whole views at full resolution,
/// disparities scaled by `2^(L-1)` (a shift is still a shift of the
/// samples there; halved views differ by aliasing as well), then the 2D
/// pixel pyramid of every view outside the camera low block. Then the 4D
/// pyramid on that block: per level `L'` the camera axes on the level's
/// (halved) views, disparities scaled by `2^(h+L'-1) / 2^(splits of the
/// pixel axis before L')`, then the pixel axes. `h = 0` is the 4D pyramid;
/// `h` = the camera levels is camera first (the low block is one view, and
/// its 2D pyramid is the last pass).
fn passes(dims: [usize; 4], camera_levels: usize) -> Vec<Pass> {
    let step = |l: usize| (1u64 << (l - 1)) as f64;
    let cam = [dims[0], dims[1], 1, 1];
    let h = whole_view_levels(dims, camera_levels);
    let mut p: Vec<Pass> = (1..=h)
        .map(|l| {
            let c = low_dims(cam, l - 1);
            Pass::Camera {
                lo: [c[0], c[1], dims[2], dims[3]],
                k: [0, 0],
                scale: [step(l); 2],
            }
        })
        .collect();
    if h > 0 && h == levels(cam) {
        p.push(Pass::Views { low: [0, 0] });
        return p;
    }
    let c = low_dims(cam, h);
    if h > 0 {
        p.push(Pass::Views { low: [c[0], c[1]] });
    }
    let sub = [c[0], c[1], dims[2], dims[3]];
    p.extend((1..=levels(sub)).flat_map(|l| {
        let lo = low_dims(sub, l - 1);
        let k = [2, 3].map(|a| splits_before(sub, l, a));
        let scale = k.map(|s| step(h + l) / (1u64 << s) as f64);
        [Pass::Camera { lo, k, scale }, Pass::Pixels { lo }]
    }));
    p
}

/// The compensated transform of one channel plane (lfw §3.6), forward or
/// inverse, in the map's [`DisparityMap::camera_levels`] order.
fn transform<T: Sample, K: Kernels<T = T>>(
    data: &mut [T],
    dims: [usize; 4],
    wav: [Wavelet; 4],
    map: &DisparityMap,
    kern: &K,
    fwd: bool,
) {
    let mut work = Vec::new();
    let mut passes = passes(dims, map.camera_levels);
    if !fwd {
        passes.reverse();
    }
    for pass in passes {
        run_pass(data, dims, wav, map, kern, fwd, pass, &mut work);
    }
}

/// One pass of [`transform`].
#[allow(clippy::too_many_arguments)]
fn run_pass<T: Sample, K: Kernels<T = T>>(
    data: &mut [T],
    dims: [usize; 4],
    wav: [Wavelet; 4],
    map: &DisparityMap,
    kern: &K,
    fwd: bool,
    pass: Pass,
    work: &mut Vec<T>,
) {
    match pass {
        Pass::Camera { lo, k, scale } => with_low_block(data, dims, lo, work, |blk| {
            camera_axes(blk, lo, k, scale, [wav[0], wav[1]], map, fwd)
        }),
        Pass::Pixels { lo } => with_low_block(data, dims, lo, work, |blk| {
            pixel_axes(blk, lo, [wav[2], wav[3]], fwd, kern)
        }),
        Pass::Views { low } => {
            let view = [1, 1, dims[2], dims[3]];
            let n2 = dims[1];
            data.par_chunks_mut(dims[2] * dims[3])
                .enumerate()
                .for_each(|(i, v)| {
                    if i / n2 < low[0] && i % n2 < low[1] {
                        return;
                    }
                    if fwd {
                        super::pyramid::forward(v, view, wav, kern)
                    } else {
                        super::pyramid::inverse(v, view, wav, kern)
                    }
                });
        }
    }
}

/// The forward transform of `data` in every order with camera levels on
/// whole views, `h = 1, 2, ...` up to camera first, handed to `each(h,
/// coefficients)`; bit-identical to [`forward`] with `camera_levels = h`.
/// Incremental: order `h` adds one camera level on whole views to the
/// state of order `h - 1` and shares its detail views' 2D pyramids, so all
/// orders cost little more than one transform.
pub(super) fn forward_orders<K: Kernels<T = f32>>(
    data: &[f32],
    dims: [usize; 4],
    wav: [Wavelet; 4],
    map: &DisparityMap,
    kern: &K,
    each: &mut dyn FnMut(usize, &[f32]) -> crate::Result<()>,
) -> crate::Result<()> {
    let cam = [dims[0], dims[1], 1, 1];
    let lc = levels(cam);
    let n = dims[2] * dims[3];
    let mut work = Vec::new();
    // The plane after the camera levels on whole views so far.
    let mut state = data.to_vec();
    let mut prev: Vec<f32> = Vec::new();
    for h in 1..=lc {
        let whole = passes(dims, h);
        // Pass h - 1 is this order's last camera level on whole views.
        run_pass(
            &mut state,
            dims,
            wav,
            map,
            kern,
            true,
            whole[h - 1],
            &mut work,
        );
        // Order h - 1's plane differs from this order's only in the
        // views of the camera low block before this level: start from it.
        let c = low_dims(cam, h - 1);
        let fresh = prev.is_empty();
        let mut out = if fresh {
            state.clone()
        } else {
            std::mem::take(&mut prev)
        };
        let ch = if h == lc {
            [0, 0]
        } else {
            [low_dims(cam, h)[0], low_dims(cam, h)[1]]
        };
        let view = [1, 1, dims[2], dims[3]];
        out.par_chunks_mut(n).enumerate().for_each(|(i, v)| {
            let (i0, i1) = (i / dims[1], i % dims[1]);
            // A detail view of an earlier level stays as order h - 1 has it.
            if i0 < c[0] && i1 < c[1] {
                if !fresh {
                    v.copy_from_slice(&state[i * n..(i + 1) * n]);
                }
                if !(i0 < ch[0] && i1 < ch[1]) {
                    super::pyramid::forward(v, view, wav, kern);
                }
            }
        });
        // The 4D pyramid of the camera low block.
        for &pass in &whole[h + 1..] {
            run_pass(&mut out, dims, wav, map, kern, true, pass, &mut work);
        }
        each(h, &out)?;
        prev = out;
    }
    Ok(())
}

/// The forward transform of one channel plane with compensated camera axes.
pub(super) fn forward<T: Sample, K: Kernels<T = T>>(
    data: &mut [T],
    dims: [usize; 4],
    wav: [Wavelet; 4],
    map: &DisparityMap,
    kern: &K,
) {
    transform(data, dims, wav, map, kern, true)
}

/// Inverse of [`forward`].
pub(super) fn inverse<T: Sample, K: Kernels<T = T>>(
    data: &mut [T],
    dims: [usize; 4],
    wav: [Wavelet; 4],
    map: &DisparityMap,
    kern: &K,
) {
    transform(data, dims, wav, map, kern, false)
}

#[cfg(test)]
mod tests {
    use super::super::{forward_f32, forward_f32_compensated, inverse_f32_compensated};
    use super::*;

    fn rng(seed: &mut u64) -> f32 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
    }

    fn random_sides(n: usize, seed: &mut u64) -> Vec<Side> {
        (0..n)
            .map(|_| Side::from_code(((rng(seed) + 0.5) * 2.999) as u8).unwrap_or_default())
            .collect()
    }

    #[test]
    fn floor_i32_is_floor_for_every_kind_of_value() {
        let mut seed = 3u64;
        let mut xs: Vec<f32> = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            -1.5,
            2.5,
            -2.0,
            1e-30,
            -1e-30,
            8388607.5,
            -8388607.5,
            16777217.0,
            2147483520.0,
            2147483648.0,
            -2147483648.0,
            -2147483904.0,
            3e9,
            -3e9,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        xs.extend((0..100_000).map(|_| rng(&mut seed) * 4096.0));
        for x in xs {
            assert_eq!(floor_i32(x), x.floor() as i32, "x = {x:e}");
        }
    }

    #[test]
    fn perfect_reconstruction_any_dims_and_disparity() {
        let mut seed = 7u64;
        for case in 0..40 {
            let dims: [usize; 4] = [
                1 + case % 7,
                1 + (case * 5) % 6,
                1 + (case * 3) % 13,
                1 + (case * 7) % 17,
            ];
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
                    Wavelet::Cdf97,
                    Wavelet::Cdf53,
                    Wavelet::Haar,
                ]
            };
            let delta = [rng(&mut seed) as f64 * 6.0, rng(&mut seed) as f64 * 6.0];
            let map = if case % 3 == 0 && dims[2] >= 4 && dims[3] >= 4 {
                // A block map of random disparities.
                let block = 4usize;
                let (rows, cols) = (dims[2].div_ceil(block), dims[3].div_ceil(block));
                DisparityMap {
                    warped: case % 2 == 1,
                    block,
                    rows,
                    cols,
                    px: [0, 1].map(|_| (0..rows * cols).map(|_| rng(&mut seed) * 8.0).collect()),
                    camera_levels: case % 4,
                    sides: [0, 1].map(|_| random_sides(rows * cols, &mut seed)),
                }
            } else {
                DisparityMap {
                    camera_levels: [0, 9, 1, 2][case % 4],
                    ..DisparityMap::uniform(dims, delta)
                }
            };
            let n: usize = dims.iter().product();
            let orig: Vec<f32> = (0..n).map(|_| rng(&mut seed) * 255.0).collect();
            let mut x = orig.clone();
            forward_f32_compensated(&mut x, dims, wav, &map).unwrap();
            inverse_f32_compensated(&mut x, dims, wav, &map).unwrap();
            let err = orig
                .iter()
                .zip(&x)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            // 1e-4 of the 255 range.
            assert!(
                err < 0.0255,
                "dims {dims:?} delta {delta:?}: max error {err}"
            );
        }
    }

    /// The incremental sweep over the orders gives each order's own
    /// transform, bit for bit, and hands over every order once.
    #[test]
    fn order_sweep_equals_each_order() {
        use super::super::forward_f32_compensated_orders;
        let mut seed = 3u64;
        let cases: [[usize; 4]; 4] = [[9, 9, 20, 24], [5, 3, 16, 12], [2, 7, 8, 8], [4, 1, 12, 10]];
        for dims in cases {
            let wav = [
                Wavelet::Cdf53,
                Wavelet::Cdf53,
                Wavelet::Cdf97,
                Wavelet::Cdf97,
            ];
            let block = 4usize;
            let (rows, cols) = (dims[2].div_ceil(block), dims[3].div_ceil(block));
            let map = DisparityMap {
                warped: false,
                block,
                rows,
                cols,
                px: [0, 1].map(|_| (0..rows * cols).map(|_| rng(&mut seed) * 4.0).collect()),
                camera_levels: 0,
                sides: [0, 1].map(|_| random_sides(rows * cols, &mut seed)),
            };
            let n: usize = dims.iter().product();
            let orig: Vec<f32> = (0..n).map(|_| rng(&mut seed) * 255.0).collect();
            let mut seen = Vec::new();
            forward_f32_compensated_orders(&orig, dims, wav, &map, |h, got| {
                let mut want = orig.clone();
                let m = DisparityMap {
                    camera_levels: h,
                    ..map.clone()
                };
                forward_f32_compensated(&mut want, dims, wav, &m).unwrap();
                assert!(
                    want.iter()
                        .zip(got)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "dims {dims:?}, {h} camera levels"
                );
                seen.push(h);
                Ok(())
            })
            .unwrap();
            let lc = levels([dims[0], dims[1], 1, 1]);
            assert_eq!(seen, (1..=lc).collect::<Vec<_>>(), "dims {dims:?}");
        }
    }

    #[test]
    fn integer_form_is_bit_exact() {
        use super::super::{forward_i32_compensated, inverse_i32_compensated};
        let mut seed = 5u64;
        for case in 0..30 {
            let dims: [usize; 4] = [
                1 + case % 6,
                1 + (case * 5) % 7,
                4 + (case * 3) % 11,
                4 + (case * 7) % 13,
            ];
            let pix = if case % 2 == 0 {
                Wavelet::Cdf53
            } else {
                Wavelet::Haar
            };
            let wav = [Wavelet::Cdf53, Wavelet::Cdf53, pix, pix];
            let block = 4usize;
            let (rows, cols) = (dims[2].div_ceil(block), dims[3].div_ceil(block));
            let map = DisparityMap {
                warped: false,
                block,
                rows,
                cols,
                // Eighths of a pixel, as streams hold them.
                px: [0, 1].map(|_| {
                    (0..rows * cols)
                        .map(|_| (rng(&mut seed) * 64.0).round() / 8.0)
                        .collect()
                }),
                camera_levels: case % 3,
                sides: [0, 1].map(|_| {
                    if case % 2 == 0 {
                        random_sides(rows * cols, &mut seed)
                    } else {
                        Vec::new()
                    }
                }),
            };
            let n: usize = dims.iter().product();
            let orig: Vec<i32> = (0..n).map(|_| (rng(&mut seed) * 65535.0) as i32).collect();
            let mut x = orig.clone();
            forward_i32_compensated(&mut x, dims, wav, &map).unwrap();
            if dims[0] > 1 && n > 16 {
                assert_ne!(x, orig, "dims {dims:?}: the transform did something");
            }
            inverse_i32_compensated(&mut x, dims, wav, &map).unwrap();
            assert_eq!(x, orig, "dims {dims:?} map {map:?}");
        }
        let mut x = vec![0i32; 16];
        let w97 = [Wavelet::Cdf97; 4];
        let m = DisparityMap::uniform([1, 2, 2, 4], [0.5, 0.5]);
        assert!(forward_i32_compensated(&mut x, [1, 2, 2, 4], w97, &m).is_err());
    }

    #[test]
    fn zero_disparity_is_the_plain_pyramid() {
        let dims = [5, 4, 9, 12];
        let wav = [
            Wavelet::Cdf53,
            Wavelet::Cdf97,
            Wavelet::Cdf97,
            Wavelet::Cdf97,
        ];
        let mut seed = 3u64;
        let n: usize = dims.iter().product();
        let orig: Vec<f32> = (0..n).map(|_| rng(&mut seed) * 255.0).collect();
        let (mut a, mut b) = (orig.clone(), orig);
        forward_f32(&mut a, dims, wav).unwrap();
        forward_f32_compensated(&mut b, dims, wav, &DisparityMap::uniform(dims, [0.0; 2])).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-3, "{x} vs {y}");
        }
    }

    /// Views of a smooth pattern translated by exactly `δ` pixels per view
    /// step (plain geometry, sampled analytically): compensated lifting
    /// leaves almost no energy in the camera-axis details, the plain one a lot.
    #[test]
    fn translated_views_leave_no_camera_detail() {
        let dims = [6, 7, 32, 40];
        let delta = [0.7, -1.35];
        let pattern = |y: f64, x: f64| {
            100.0 * (0.31 * y).sin() * (0.23 * x).cos() + 60.0 * (0.17 * (x + y)).sin()
        };
        let mut f = vec![0f32; dims.iter().product()];
        for i1 in 0..dims[0] {
            for i2 in 0..dims[1] {
                for y in 0..dims[2] {
                    for x in 0..dims[3] {
                        // View (i1, i2) at pixel p + δ i shows what view 0 shows at p.
                        let v = pattern(
                            y as f64 - delta[0] * i1 as f64,
                            x as f64 - delta[1] * i2 as f64,
                        );
                        f[((i1 * dims[1] + i2) * dims[2] + y) * dims[3] + x] = v as f32;
                    }
                }
            }
        }
        let wav = [
            Wavelet::Cdf53,
            Wavelet::Cdf53,
            Wavelet::Cdf97,
            Wavelet::Cdf97,
        ];
        // Energy of the level-1 camera-axis detail views, away from the view
        // borders (where content enters the view and cannot be predicted).
        let detail = |x: &[f32]| -> f64 {
            let ns = [dims[0].div_ceil(2), dims[1].div_ceil(2)];
            let mut e = 0f64;
            for i1 in 0..dims[0] {
                for i2 in 0..dims[1] {
                    if i1 < ns[0] && i2 < ns[1] {
                        continue;
                    }
                    // Level-1 pixel bands: the low quarter holds the coarse image.
                    for y in 3..dims[2] / 2 - 3 {
                        for xx in 3..dims[3] / 2 - 3 {
                            let v = x[((i1 * dims[1] + i2) * dims[2] + y) * dims[3] + xx];
                            e += (v as f64).powi(2);
                        }
                    }
                }
            }
            e
        };
        let mut first = f.clone();
        let map = DisparityMap {
            camera_levels: 9,
            ..DisparityMap::uniform(dims, delta)
        };
        forward_f32_compensated(&mut first, dims, wav, &map).unwrap();
        let (mut plain, mut comp) = (f.clone(), f);
        forward_f32(&mut plain, dims, wav).unwrap();
        forward_f32_compensated(&mut comp, dims, wav, &DisparityMap::uniform(dims, delta)).unwrap();
        let (ep, ec) = (detail(&plain), detail(&comp));
        assert!(
            ec < ep / 100.0,
            "compensated detail energy {ec} vs plain {ep}"
        );
    }

    /// The compensated synthesis keeps the plain one's noise gain: a
    /// quantiser step costs the same error (a lifting step that read its
    /// neighbours on the wrong side doubled it for 5/3 and quintupled it for 9/7).
    #[test]
    fn synthesis_noise_gain_matches_the_plain_pyramid() {
        use super::super::{inverse_f32, inverse_f32_compensated};
        let dims = [8, 9, 48, 40];
        let n: usize = dims.iter().product();
        let mut seed = 11u64;
        let noise: Vec<f32> = (0..n).map(|_| rng(&mut seed)).collect();
        let power = |x: &[f32]| x.iter().map(|v| (*v as f64).powi(2)).sum::<f64>();
        for cam in [Wavelet::Cdf53, Wavelet::Cdf97] {
            let w = [cam, cam, Wavelet::Cdf97, Wavelet::Cdf97];
            let mut plain = noise.clone();
            inverse_f32(&mut plain, dims, w).unwrap();
            for d in [[1.0f64, -1.0], [0.625, 0.375], [-2.5, 1.75]] {
                for camera_levels in [0, 1, 9] {
                    // Levels on whole views shift by up to 8 steps of
                    // disparity at full resolution (and the hybrid's 4D
                    // levels by twice the pyramid's): 20 px on these 40-px
                    // views would be mostly clamped border, not what the
                    // test is about.
                    if camera_levels > 0 && d[0].abs() > 2.0 {
                        continue;
                    }
                    let map = DisparityMap {
                        camera_levels,
                        ..DisparityMap::uniform(dims, d)
                    };
                    let mut x = noise.clone();
                    inverse_f32_compensated(&mut x, dims, w, &map).unwrap();
                    // Against the same order without disparity (the plain
                    // pyramid for the 4D order).
                    let mut same = noise.clone();
                    let still = DisparityMap {
                        camera_levels,
                        ..DisparityMap::uniform(dims, [0.0, 0.0])
                    };
                    inverse_f32_compensated(&mut same, dims, w, &still).unwrap();
                    let ratio = power(&x) / power(&same);
                    assert!(
                        (0.93..1.08).contains(&ratio),
                        "{cam:?} {d:?} camera levels {camera_levels}: gain ratio {ratio}"
                    );
                }
            }
        }
    }

    #[test]
    fn refuses_haar_camera_axes_and_absurd_disparity() {
        let mut x = vec![0f32; 2 * 2 * 4 * 4];
        let d = [2, 2, 4, 4];
        let u = |v: [f64; 2]| DisparityMap::uniform(d, v);
        assert!(forward_f32_compensated(&mut x, d, [Wavelet::Haar; 4], &u([0.5, 0.5])).is_err());
        let w = [Wavelet::Cdf53; 4];
        assert!(forward_f32_compensated(&mut x, d, w, &u([f64::NAN, 0.0])).is_err());
        assert!(forward_f32_compensated(&mut x, d, w, &u([0.0, 1e9])).is_err());
        assert!(forward_f32_compensated(&mut x, d, w, &u([0.5, -0.25])).is_ok());
        // A grid that does not fit the views.
        let mut bad = u([0.5, 0.5]);
        bad.rows = 2;
        assert!(forward_f32_compensated(&mut x, d, w, &bad).is_err());
    }

    #[test]
    fn level_disparity_scales_with_the_pyramid() {
        let scales = |dims, camera_levels| -> Vec<[f64; 2]> {
            passes(dims, camera_levels)
                .into_iter()
                .filter_map(|p| match p {
                    Pass::Camera { scale, .. } => Some(scale),
                    _ => None,
                })
                .collect()
        };
        // Both axes split at every level: the disparity stays constant in
        // the level's pixels (views 2^(L-1) apart, pixels halved L-1 times).
        let s = scales([9, 9, 512, 512], 0);
        assert_eq!(s.len(), 9);
        assert!(s.iter().all(|&v| v == [1.0, 1.0]), "{s:?}");
        // A pixel axis of length 2 splits once: at level 3 the views are 4
        // steps apart and the pixels 2 apart.
        assert_eq!(scales([8, 8, 2, 2], 0)[2], [2.0, 2.0]);
        // Camera first: full-resolution pixels, views 1, 2, 4, 8 apart.
        assert_eq!(
            scales([9, 9, 512, 512], 4),
            vec![[1.0; 2], [2.0; 2], [4.0; 2], [8.0; 2]]
        );
        assert_eq!(scales([9, 9, 512, 512], 9), scales([9, 9, 512, 512], 4));
        assert_eq!(
            passes([9, 9, 512, 512], 4).last(),
            Some(&Pass::Views { low: [0, 0] })
        );
        // Hybrid: one level on whole views (1 step), then the 4D pyramid of
        // the 5 x 5 low block, whose views are 2, 4, 8 steps apart at
        // pixels halved 0, 1, 2 times: 2 pixels at every level.
        let s = scales([9, 9, 512, 512], 1);
        assert_eq!(s[0], [1.0; 2]);
        assert_eq!(s.len(), 10);
        assert!(s[1..].iter().all(|&v| v == [2.0, 2.0]), "{s:?}");
        assert!(passes([9, 9, 512, 512], 1).contains(&Pass::Views { low: [5, 5] }));
    }
}
