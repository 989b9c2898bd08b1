//! Image formation from a light field (paper eqs. 17-18): pinhole and finite-aperture cameras.
//!
//! ## Pixels and the image plane
//!
//! The image plane `Γ` is centred on the optical axis with square pixels of
//! pitch `p` ([`Frame::pixel_pitch`]). Pixel row `i` (0 = top) and column `j`
//! (0 = left) of a `W x H` image sit at the pixel centre
//!
//! ```text
//! x1 = s1 (i + 1/2 - H/2) p,    x2 = s2 (j + 1/2 - W/2) p
//! ```
//!
//! on `Γ`, so rows follow `x1` and columns `x2` (the axis convention of the
//! crate), with `s1 = s2 = -1` when [`Frame::flip`] is set and `+1`
//! otherwise. A camera's objective forms an inverted real image on `Γ`
//! (eq. 19: the rays of all pixels cross at the focal point), so reading
//! `Γ` as is would show the scene turned by 180 degrees; like a photograph,
//! the image is read rotated instead. [`Bench::frame`](crate::optics::Bench::frame)
//! sets `flip` exactly when the first lens or curved interface that a ray
//! from the image plane meets converges (the camera's objective); then a
//! pixel further down/right looks further down/right (`+e1`/`+e2`), as in
//! the views of a camera array. Optics placed beyond the objective (a ball
//! lens, a second lens) keep whatever inversion they add, as they would in
//! a photograph.

//! ## Sampling
//!
//! Geometry is folded into the composed map once per frame: per pixel the
//! fractional sample index is `c + i a + j b`, an affine function of the
//! pixel. A ray *hits* the field when every fractional index lies in
//! `[-1/2, N_k - 1/2)`, the cells of the samples; other rays get the
//! background value. [`Aa::None`] takes the nearest sample on all four axes;
//! [`Aa::Bilinear`] interpolates bilinearly on the sparse pair of axes (the
//! pair with fewer samples, `N1 N2` against `N3 N4`; directions on a tie, as in
//! the paper) and takes the nearest sample on the dense pair (paper 4.3),
//! clamping the bilinear neighbours at the border.
//!
//! ## Aperture (eq. 17)
//!
//! With `aperture = a > 0` every pixel integrates over the disk `|d| <= a`
//! of image-plane directions, `ω` uniform: `aperture_samples` rays on a
//! Vogel (golden-angle) spiral, `d_s = a sqrt((s + 1/2)/S) (cos φ_s,
//! sin φ_s)`, `φ_s = s · 137.5 degrees`, equal weights. The pixel value is
//! the mean over the rays that hit the field (background if none does).
//! The bundle from a pixel converges where the optics image that pixel, so
//! the scene plane conjugate to `Γ` stays sharp and others blur; with a
//! sensor at distance `s` before a lens `f` (`[transport s, lens f, ...]`)
//! that plane lies `s f / (s - f)` beyond the lens. `aperture = 0` (or one
//! sample) is the pinhole of eq. 18.

pub mod cache;

use crate::error::{Error, Result};
use crate::field::{Geometry, RaySource, Samples};
use crate::optics::RayOp;
use glam::DVec4;
use rayon::prelude::*;

/// Largest image side in pixels.
pub const MAX_IMAGE_SIDE: usize = 16384;
/// Largest number of pixels in one image.
pub const MAX_IMAGE_PIXELS: u64 = 1 << 26;
/// Largest number of rays per pixel for the aperture integral.
pub const MAX_APERTURE_SAMPLES: usize = 4096;

/// Interpolation of the light field (paper 4.3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Aa {
    /// Nearest sample on all four axes.
    #[default]
    None,
    /// Bilinear on the sparse pair of axes, nearest on the dense pair.
    Bilinear,
}

/// Which pair of axes has fewer samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Pair {
    /// `x1, x2` (camera arrays).
    Positions,
    /// `d1, d2` (the paper's 128^2 x 64^2 field).
    Directions,
}

/// Everything needed to render one image: the composed optics and the camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// The composed map `M`, image plane -> light field plane.
    pub op: RayOp,
    /// Image width in pixels (along x2).
    pub width: usize,
    /// Image height in pixels (along x1).
    pub height: usize,
    /// Pixel pitch on the image plane, world units.
    pub pixel_pitch: f64,
    /// Interpolation.
    pub aa: Aa,
    /// Aperture radius in image-plane slope units; 0 for a pinhole.
    pub aperture: f64,
    /// Rays per pixel when `aperture > 0`.
    pub aperture_samples: usize,
    /// Value of rays that miss the field, per channel (native range).
    pub background: [f32; 4],
    /// Replaces the source's geometry when set.
    pub geometry: Option<Geometry>,
    /// Read the image plane rotated by 180 degrees (see the module docs).
    pub flip: bool,
}

impl Frame {
    /// A pinhole, nearest-neighbour frame with a black background.
    pub fn new(op: RayOp, width: usize, height: usize, pixel_pitch: f64) -> Frame {
        Frame {
            op,
            width,
            height,
            pixel_pitch,
            aa: Aa::None,
            aperture: 0.0,
            aperture_samples: 1,
            background: [0.0; 4],
            geometry: None,
            flip: false,
        }
    }

    /// Checks sizes and that every number is finite.
    pub fn validate(&self) -> Result<()> {
        let positive = self.pixel_pitch > 0.0; // false for NaN too
        if self.width == 0 || self.height == 0 || !positive {
            return Err(Error::param(format!(
                "the image plane has zero size ({}x{} pixels, pitch {})",
                self.width, self.height, self.pixel_pitch
            )));
        }
        if !self.pixel_pitch.is_finite() {
            return Err(Error::param("pixel pitch must be finite"));
        }
        let n = self.width as u64 * self.height as u64;
        if self.width > MAX_IMAGE_SIDE || self.height > MAX_IMAGE_SIDE || n > MAX_IMAGE_PIXELS {
            return Err(Error::Limit {
                what: "image pixels",
                value: n,
                limit: MAX_IMAGE_PIXELS,
            });
        }
        if !self.op.is_finite() {
            return Err(Error::param("the optics matrix is not finite"));
        }
        if !(self.aperture.is_finite() && self.aperture >= 0.0) {
            return Err(Error::param("aperture must be finite and >= 0"));
        }
        if self.aperture_samples == 0 || self.aperture_samples > MAX_APERTURE_SAMPLES {
            return Err(Error::param(format!(
                "aperture samples must be 1..={MAX_APERTURE_SAMPLES}"
            )));
        }
        if self.background.iter().any(|b| !b.is_finite()) {
            return Err(Error::param("background must be finite"));
        }
        Ok(())
    }

    /// The image-plane directions integrated per pixel (eq. 17), empty for a pinhole.
    pub fn aperture_directions(&self) -> Vec<[f64; 2]> {
        if self.aperture == 0.0 || self.aperture_samples <= 1 {
            return Vec::new();
        }
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let n = self.aperture_samples as f64;
        (0..self.aperture_samples)
            .map(|s| {
                let r = self.aperture * ((s as f64 + 0.5) / n).sqrt();
                let (sn, cs) = (s as f64 * golden).sin_cos();
                [r * cs, r * sn]
            })
            .collect()
    }
}

/// What a render did.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RenderStats {
    /// Pixels in the image.
    pub pixels: u64,
    /// Pixels at least one of whose rays hit the field.
    pub hits: u64,
    /// Whether the image plane was read rotated by 180 degrees ([`Frame::flip`]).
    pub flipped: bool,
    /// The pair interpolated bilinearly under [`Aa::Bilinear`].
    pub sparse: Pair,
    /// Rays traced per pixel.
    pub rays_per_pixel: usize,
}

impl RenderStats {
    /// An error when no ray hit the field, naming the likely cause.
    pub fn require_hits(&self) -> Result<()> {
        if self.hits == 0 {
            return Err(Error::param(
                "no ray from the image plane hits the light field: the bench places the field \
                 out of view (check the transports, the camera height and the field placement)",
            ));
        }
        Ok(())
    }
}

/// Renders into `out`, `height` rows of `width * channels` u8 values
/// (rounded, clamped to 0..=255). Fast path for in-memory u8 fields.
pub fn render_u8(src: &dyn RaySource, frame: &Frame, out: &mut [u8]) -> Result<RenderStats> {
    render_into(src, frame, out)
}

/// Renders into `out`, `height` rows of `width * channels` f32 values in
/// the field's native range.
pub fn render_f32(src: &dyn RaySource, frame: &Frame, out: &mut [f32]) -> Result<RenderStats> {
    render_into(src, frame, out)
}

/// Where pixel `(i, j)` lands, ray-traced through the frame's optics: the
/// ray `(x1, x2, d1, d2)` on the light field plane for image-plane
/// direction `d` (the pinhole uses `d = 0`). The same pixel placement the
/// renderer uses, for tests and tools.
pub fn pixel_ray(frame: &Frame, i: usize, j: usize, d: [f64; 2]) -> DVec4 {
    let u = pixel_position(frame, flips(frame), i as f64, j as f64);
    frame.op.apply(DVec4::new(u[0], u[1], d[0], d[1]))
}

fn flips(frame: &Frame) -> [f64; 2] {
    if frame.flip {
        [-1.0; 2]
    } else {
        [1.0; 2]
    }
}

fn pixel_position(frame: &Frame, s: [f64; 2], i: f64, j: f64) -> [f64; 2] {
    let p = frame.pixel_pitch;
    [
        s[0] * (i + 0.5 - frame.height as f64 / 2.0) * p,
        s[1] * (j + 0.5 - frame.width as f64 / 2.0) * p,
    ]
}

/// The per-frame fold of optics and geometry into sample-index space.
struct Plan {
    c: [f64; 4],
    a: [f64; 4],
    b: [f64; 4],
    n: [f64; 4],
    last: [usize; 4],
    sparse: [usize; 2],
    taps: Vec<[f64; 4]>,
    aa: Aa,
}

impl Plan {
    fn new(dims: [usize; 4], geom: &Geometry, frame: &Frame) -> Plan {
        let mut inv = [0.0; 4];
        for (k, v) in inv.iter_mut().enumerate() {
            if dims[k] > 1 {
                *v = 1.0 / geom.spacing(dims, k);
            }
        }
        let lo = DVec4::from_array(geom.lo);
        let inv = DVec4::from_array(inv);
        let l = frame.op.lin;
        let s = flips(frame);
        let u0 = pixel_position(frame, s, 0.0, 0.0);
        let p = frame.pixel_pitch;
        let c = inv * (l * DVec4::new(u0[0], u0[1], 0.0, 0.0) + frame.op.off - lo);
        let a = inv * (l.col(0) * (s[0] * p));
        let b = inv * (l.col(1) * (s[1] * p));
        let taps = frame
            .aperture_directions()
            .iter()
            .map(|d| (inv * (l.col(2) * d[0] + l.col(3) * d[1])).to_array())
            .collect();
        let positions_sparse = dims[0] * dims[1] < dims[2] * dims[3];
        let sparse = if positions_sparse { [0, 1] } else { [2, 3] };
        Plan {
            c: c.to_array(),
            a: a.to_array(),
            b: b.to_array(),
            n: dims.map(|d| d as f64),
            last: dims.map(|d| d - 1),
            sparse,
            taps,
            aa: frame.aa,
        }
    }

    /// Nearest sample, or None when the ray misses (NaN misses too).
    #[inline(always)]
    fn nearest(&self, v: &[f64; 4]) -> Option<[usize; 4]> {
        let mut idx = [0usize; 4];
        for k in 0..4 {
            let t = v[k] + 0.5;
            if !(t >= 0.0 && t < self.n[k]) {
                return None;
            }
            // In [0, N): the signed conversion is exact and cheaper than to usize.
            idx[k] = t as i64 as usize;
        }
        Some(idx)
    }

    /// The four neighbours on the sparse pair (nearest on the dense pair),
    /// or None when the ray misses.
    #[inline(always)]
    fn quad(&self, v: &[f64; 4]) -> Option<Quad> {
        let mut idx = self.nearest(v)?;
        let [p, q] = self.sparse;
        let split = |ax: usize| {
            let last = self.last[ax];
            let t = v[ax].clamp(0.0, last as f64);
            let lo = (t as i64 as usize).min(last.saturating_sub(1));
            (lo, (last > 0) as usize, ((t - lo as f64) * FIX_ONE) as u64)
        };
        let (p0, sp, wp) = split(p);
        let (q0, sq, wq) = split(q);
        idx[p] = p0;
        idx[q] = q0;
        Some(Quad {
            idx,
            axes: [p, q],
            step: [sp, sq],
            w: [wp, wq],
        })
    }

    /// Bilinear on the sparse pair, nearest on the dense pair; adds the
    /// weighted values to `acc`. False when the ray misses.
    #[inline(always)]
    fn bilinear<F: Fetch, const CH: usize>(
        &self,
        f: &F,
        v: &[f64; 4],
        acc: &mut [f32; CH],
    ) -> bool {
        match self.quad(v) {
            Some(quad) => {
                let val = f.quad::<CH>(&quad);
                for c in 0..CH {
                    acc[c] += val[c];
                }
                true
            }
            None => false,
        }
    }

    #[inline(always)]
    fn at(&self, base: &[f64; 4], j: f64) -> [f64; 4] {
        [
            base[0] + j * self.b[0],
            base[1] + j * self.b[1],
            base[2] + j * self.b[2],
            base[3] + j * self.b[3],
        ]
    }

    /// Where the pinhole row loop in fixed point starts: the pixels whose
    /// rays can hit form one interval of `j` (every index is affine in `j`).
    /// None when the row's numbers are too large for 32.32 fixed point (the
    /// f64 loop handles it).
    #[inline(always)]
    fn fixed(&self, base: &[f64; 4], w: usize) -> Option<Fixed> {
        let (mut lo, mut hi) = (0.0f64, w as f64);
        for ((&c, &b), &n) in base.iter().zip(&self.b).zip(&self.n) {
            let a = c + 0.5;
            if !(a.is_finite() && b.abs() <= (1 << 20) as f64) {
                return None;
            }
            // 0 <= a + j b < n
            if b == 0.0 {
                if !(a >= 0.0 && a < n) {
                    hi = lo;
                }
            } else {
                let (ja, jb) = (-a / b, (n - a) / b);
                lo = lo.max(ja.min(jb));
                hi = hi.min(ja.max(jb));
            }
        }
        // One pixel of slack on each side; the per-pixel test decides.
        let j0 = if hi > lo {
            (lo.floor() - 1.0).max(0.0) as usize
        } else {
            w
        };
        let j1 = if hi > lo {
            ((hi.ceil() + 1.0) as usize).min(w)
        } else {
            w
        };
        let mut fx = [0i64; 4];
        let mut st = [0i64; 4];
        for k in 0..4 {
            let v = base[k] + j0.min(w) as f64 * self.b[k];
            let small = v.abs() <= (1 << 28) as f64; // false for NaN
            if !small && j0 < j1 {
                return None;
            }
            fx[k] = (v * FIX_ONE) as i64;
            st[k] = (self.b[k] * FIX_ONE) as i64;
        }
        Some(Fixed { j0, j1, fx, st })
    }

    /// The part of a bilinear quad that the axes in `mask` give at the
    /// fixed-point numbers `fx` (indices and weights as the per-pixel
    /// loop computes them, 0 on the other axes), or None when one of them
    /// misses.
    #[inline]
    fn split_fixed(&self, fx: &[i64; 4], mask: [bool; 4]) -> Option<([usize; 4], [u64; 2])> {
        let mut idx = [0usize; 4];
        let mut w = [0u64; 2];
        for k in (0..4).filter(|&k| mask[k]) {
            let i = (fx[k] + FIX_HALF) >> FIX_BITS;
            if (i as u64) > self.last[k] as u64 {
                return None;
            }
            idx[k] = i as usize;
            if let Some(slot) = self.sparse.iter().position(|&a| a == k) {
                let last = self.last[k];
                let t = fx[k].clamp(0, (last as i64) << FIX_BITS);
                let lo = ((t >> FIX_BITS) as usize).min(last.saturating_sub(1));
                idx[k] = lo;
                w[slot] = (t - ((lo as i64) << FIX_BITS)) as u64;
            }
        }
        Some((idx, w))
    }

    /// The bilinear row loop in fixed point: outside `j0..j1` the
    /// background is written, inside each index advances by an integer add.
    /// Where every index is inside and neither sparse index needs its end
    /// clamp (an interval of the row, every index being affine in `j`), a
    /// run of pixels takes the short loop; elsewhere each pixel is checked
    /// and clamped. Both give the same bits.
    #[inline(always)]
    fn row_bilinear<F: Fetch, O: Out, const CH: usize, const SP: usize>(
        &self,
        f: &F,
        start: &Fixed,
        bg: &[O; CH],
        row: &mut [O],
    ) -> u64 {
        let (mut fx, st) = (start.fx, start.st);
        let mid = start.background_outside(bg, row);
        let (p, q) = (SP, SP + 1);
        let step = [(self.last[p] > 0) as usize, (self.last[q] > 0) as usize];
        // Per axis, the range of `fx` the short loop takes and what rounds
        // its index: nearest on the dense pair, floor on the sparse pair.
        let mut range = [(0i64, 0i64); 4];
        let mut round = [0i64; 4];
        for k in 0..4 {
            if k == p || k == q {
                let last = self.last[k] as i64;
                let hi = if last > 0 { last << FIX_BITS } else { FIX_HALF };
                range[k] = (0, hi);
            } else {
                range[k] = (
                    -FIX_HALF,
                    ((self.last[k] as i64 + 1) << FIX_BITS) - FIX_HALF,
                );
                round[k] = FIX_HALF;
            }
        }
        let mut hits = 0u64;
        let mut pixels = mid.chunks_exact_mut(CH);
        let mut left = pixels.len();
        while left > 0 {
            let run = short_run(&fx, &st, &range).min(left);
            if run > 0 {
                for px in pixels.by_ref().take(run) {
                    let idx: [usize; 4] =
                        std::array::from_fn(|k| ((fx[k] + round[k]) >> FIX_BITS) as usize);
                    let quad = Quad {
                        idx,
                        axes: [p, q],
                        step,
                        w: [(fx[p] & FIX_MASK) as u64, (fx[q] & FIX_MASK) as u64],
                    };
                    px.copy_from_slice(&O::bilinear::<F, CH>(f, &quad));
                    for k in 0..4 {
                        fx[k] += st[k];
                    }
                }
                hits += run as u64;
                left -= run;
                continue;
            }
            let Some(px) = pixels.next() else { break };
            left -= 1;
            match self.split_fixed(&fx, [true; 4]) {
                Some((idx, w)) => {
                    let quad = Quad {
                        idx,
                        axes: [p, q],
                        step,
                        w,
                    };
                    px.copy_from_slice(&O::bilinear::<F, CH>(f, &quad));
                    hits += 1;
                }
                None => px.copy_from_slice(bg),
            }
            for k in 0..4 {
                fx[k] += st[k];
            }
        }
        hits
    }

    /// The nearest row loop in two passes over runs of pixels: the index
    /// arithmetic first, then the reads, so that many reads are in flight
    /// at once.
    #[inline(always)]
    fn row_nearest<F: Fetch, O: Out, const CH: usize>(
        &self,
        f: &F,
        start: &Fixed,
        bg: &[O; CH],
        row: &mut [O],
    ) -> u64 {
        let (mut fx, st) = (start.fx, start.st);
        let mid = start.background_outside(bg, row);
        let n = self.last.map(|l| l as u64 + 1);
        let mut hits = 0u64;
        let mut idxs = [[0usize; 4]; RUN];
        let mut inside = [false; RUN];
        for run in mid.chunks_mut(RUN * CH) {
            let m = run.len() / CH;
            for t in 0..m {
                let mut ok = true;
                for k in 0..4 {
                    let i = (fx[k] + FIX_HALF) >> FIX_BITS;
                    ok &= (i as u64) < n[k];
                    idxs[t][k] = i as usize;
                    fx[k] += st[k];
                }
                inside[t] = ok;
            }
            for (t, px) in run.chunks_exact_mut(CH).enumerate() {
                if inside[t] {
                    px.copy_from_slice(&O::nearest::<F, CH>(f, idxs[t]));
                    hits += 1;
                } else {
                    px.copy_from_slice(bg);
                }
            }
        }
        hits
    }

    /// A pinhole row in fixed point: nearest, or bilinear with the sparse
    /// pair as a constant (which keeps the index arrays in registers).
    #[inline(always)]
    fn row_pinhole<F: Fetch, O: Out, const CH: usize>(
        &self,
        f: &F,
        start: &Fixed,
        bg: &[O; CH],
        row: &mut [O],
    ) -> u64 {
        if self.aa == Aa::None {
            self.row_nearest::<F, O, CH>(f, start, bg, row)
        } else if self.sparse[0] == 0 {
            self.row_bilinear::<F, O, CH, 0>(f, start, bg, row)
        } else {
            self.row_bilinear::<F, O, CH, 2>(f, start, bg, row)
        }
    }

    /// The rays of pixel row `i` in sample-index units at `j = 0`.
    #[inline(always)]
    fn base(&self, i: usize) -> [f64; 4] {
        let fi = i as f64;
        std::array::from_fn(|k| self.c[k] + fi * self.a[k])
    }

    /// Renders row `i`; returns the number of pixels that hit.
    fn row<F: Fetch, O: Out, const CH: usize>(
        &self,
        f: &F,
        i: usize,
        bg: &[O; CH],
        row: &mut [O],
    ) -> u64 {
        let base = self.base(i);
        let w = row.len() / CH;
        if self.taps.is_empty() {
            if let Some(start) = self.fixed(&base, w) {
                return self.row_pinhole::<F, O, CH>(f, &start, bg, row);
            }
        }
        let mut hits = 0u64;
        let pixels = row.chunks_exact_mut(CH).enumerate();
        match (self.taps.is_empty(), self.aa) {
            (true, Aa::None) => {
                for (j, px) in pixels {
                    match self.nearest(&self.at(&base, j as f64)) {
                        Some(idx) => {
                            px.copy_from_slice(&O::nearest::<F, CH>(f, idx));
                            hits += 1;
                        }
                        None => px.copy_from_slice(bg),
                    }
                }
            }
            (true, Aa::Bilinear) => {
                for (j, px) in pixels {
                    match self.quad(&self.at(&base, j as f64)) {
                        Some(quad) => {
                            px.copy_from_slice(&O::bilinear::<F, CH>(f, &quad));
                            hits += 1;
                        }
                        None => px.copy_from_slice(bg),
                    }
                }
            }
            (false, aa) => {
                // Taps outer, pixels inner: for one tap neighbouring pixels
                // read neighbouring samples, which keeps the cache warm
                // (per pixel the taps spread over many views). The sum of
                // each pixel still runs over the taps in order.
                let mut acc = vec![[0f32; CH]; w];
                let mut count = vec![0u32; w];
                for t in &self.taps {
                    let bt = [
                        base[0] + t[0],
                        base[1] + t[1],
                        base[2] + t[2],
                        base[3] + t[3],
                    ];
                    for (j, (a, n)) in acc.iter_mut().zip(count.iter_mut()).enumerate() {
                        let v = self.at(&bt, j as f64);
                        let hit = match aa {
                            Aa::None => match self.nearest(&v) {
                                Some(idx) => {
                                    let val = f.get::<CH>(idx);
                                    for c in 0..CH {
                                        a[c] += val[c];
                                    }
                                    true
                                }
                                None => false,
                            },
                            Aa::Bilinear => self.bilinear(f, &v, a),
                        };
                        *n += hit as u32;
                    }
                }
                for ((px, a), &n) in row.chunks_exact_mut(CH).zip(&acc).zip(&count) {
                    if n > 0 {
                        let inv = 1.0 / n as f32;
                        for (o, &x) in px.iter_mut().zip(a) {
                            *o = O::from_f32(x * inv);
                        }
                        hits += 1;
                    } else {
                        px.copy_from_slice(bg);
                    }
                }
            }
        }
        hits
    }
}

/// Reads samples by index; monomorphised per storage and channel count so
/// the inner loop has no dynamic dispatch for in-memory fields.
trait Fetch: Sync {
    fn get<const CH: usize>(&self, idx: [usize; 4]) -> [f32; CH];
    /// The samples, strides and first offset of a field of bytes in memory.
    fn bytes(&self) -> Option<(&[u8], [usize; 4], usize)> {
        None
    }
    fn get_u8<const CH: usize>(&self, idx: [usize; 4]) -> [u8; CH] {
        self.get::<CH>(idx).map(to_u8)
    }
    /// The bilinear mix of a quad, in f32.
    #[inline(always)]
    fn quad<const CH: usize>(&self, q: &Quad) -> [f32; CH] {
        let [a, b] = q.axes;
        let mut idx = q.idx;
        let v00 = self.get::<CH>(idx);
        idx[a] += q.step[0];
        let v10 = self.get::<CH>(idx);
        idx[b] += q.step[1];
        let v11 = self.get::<CH>(idx);
        idx[a] = q.idx[a];
        let v01 = self.get::<CH>(idx);
        let [wa, wb] = q.w.map(|w| w as f32 * (1.0 / FIX_ONE as f32));
        let mut out = [0f32; CH];
        for c in 0..CH {
            let lo = v00[c] + wa * (v10[c] - v00[c]);
            let hi = v01[c] + wa * (v11[c] - v01[c]);
            out[c] = lo + wb * (hi - lo);
        }
        out
    }
    /// The bilinear mix of a quad, rounded to u8.
    #[inline(always)]
    fn quad_u8<const CH: usize>(&self, q: &Quad) -> [u8; CH] {
        self.quad::<CH>(q).map(to_u8)
    }
}

/// Two neighbours on each axis of the sparse pair: `idx` holds the lower
/// ones, `step` is 1 (or 0 on an axis of one sample), `w` the weights of
/// the upper ones in units of 2^-32.
struct Quad {
    idx: [usize; 4],
    axes: [usize; 2],
    step: [usize; 2],
    w: [u64; 2],
}

/// Where a fixed-point row starts: pixels `j0..j1` may hit, each index
/// `k` is `fx[k]` at `j0` and advances by `st[k]` per pixel (32.32).
#[derive(Clone, Copy)]
struct Fixed {
    j0: usize,
    j1: usize,
    fx: [i64; 4],
    st: [i64; 4],
}

impl Fixed {
    /// Writes the background outside `j0..j1` of `row`; returns the rest.
    #[inline(always)]
    fn background_outside<'r, O: Copy, const CH: usize>(
        &self,
        bg: &[O; CH],
        row: &'r mut [O],
    ) -> &'r mut [O] {
        let (head, rest) = row.split_at_mut(self.j0 * CH);
        let (mid, tail) = rest.split_at_mut((self.j1.max(self.j0) - self.j0) * CH);
        for px in head.chunks_exact_mut(CH).chain(tail.chunks_exact_mut(CH)) {
            px.copy_from_slice(bg);
        }
        mid
    }

    /// Equal for two rows whose nearest-sample indices are equal at every
    /// pixel: the same interval, and per axis the same start where the
    /// index moves along the row or the same index where it does not.
    fn nearest_key(&self) -> [i64; 6] {
        let mut key = [self.j0 as i64, self.j1 as i64, 0, 0, 0, 0];
        for k in 0..4 {
            key[2 + k] = if self.st[k] == 0 {
                (self.fx[k] + FIX_HALF) >> FIX_BITS
            } else {
                self.fx[k]
            };
        }
        key
    }
}

/// A bilinear pinhole frame of a field of bytes rendered to bytes, whose
/// every index moves along rows or along columns, never both (a level
/// camera, as every bench in formats/benches is): each pixel's quad is a
/// row's part plus a column's part, the column parts computed once per
/// frame, so a pixel costs one add before its reads.
struct Separable {
    /// The start every nonempty row shares (its column axes' numbers).
    start: Fixed,
    /// Per pixel of `start.j0..start.j1`: the column axes' part of the
    /// quad as a sample offset and weights in units of 2^-WBITS, or None
    /// where a column axis misses.
    cols: Vec<Option<(usize, [u32; 2])>>,
}

impl Separable {
    fn new(plan: &Plan, frame: &Frame, strides: [usize; 4]) -> Option<Separable> {
        if !(plan.taps.is_empty() && plan.aa == Aa::Bilinear) {
            return None;
        }
        if (0..4).any(|k| plan.a[k] != 0.0 && plan.b[k] != 0.0) {
            return None;
        }
        let start = (0..frame.height)
            .filter_map(|i| plan.fixed(&plan.base(i), frame.width))
            .find(|s| s.j0 < s.j1)?;
        let moving: [bool; 4] = std::array::from_fn(|k| start.st[k] != 0);
        let cols = (start.j0..start.j1)
            .map(|j| {
                let t = (j - start.j0) as i64;
                let fx: [i64; 4] = std::array::from_fn(|k| start.fx[k] + t * start.st[k]);
                plan.split_fixed(&fx, moving)
                    .map(|(idx, w)| (offset(&idx, &strides), w.map(weight12)))
            })
            .collect();
        Some(Separable { start, cols })
    }

    /// Renders a row from the table when its start matches the shared one
    /// (same interval and column numbers); None otherwise, or when a read
    /// would leave `data` (the caller's per-pixel loop then decides).
    #[allow(clippy::too_many_arguments)]
    fn row<const CH: usize>(
        &self,
        plan: &Plan,
        (data, strides, base): (&[u8], [usize; 4], usize),
        start: &Fixed,
        bg: &[u8; CH],
        row: &mut [u8],
        cache: &mut Mixed,
    ) -> Option<u64> {
        let s = &self.start;
        let same = start.j0 == s.j0
            && start.j1 == s.j1
            && start.st == s.st
            && (0..4).all(|k| s.st[k] == 0 || start.fx[k] == s.fx[k]);
        if !same {
            return None;
        }
        let mid = start.background_outside(bg, row);
        let still: [bool; 4] = std::array::from_fn(|k| s.st[k] == 0);
        let Some((ridx, rw)) = plan.split_fixed(&start.fx, still) else {
            for px in mid.chunks_exact_mut(CH) {
                px.copy_from_slice(bg);
            }
            return Some(0);
        };
        let [p, q] = plan.sparse;
        let (da, db) = (
            (plan.last[p] > 0) as usize * strides[p],
            (plan.last[q] > 0) as usize * strides[q],
        );
        // Exact where the sum lands in `data`; `get` rejects the rest.
        let ro = offset(&ridx, &strides).wrapping_sub(base);
        let rw = rw.map(weight12);
        let mut hits = 0u64;
        if s.st[p] == 0 {
            // The first sparse axis keeps its weight along the row: mix
            // along the second one first, per column, and keep that for
            // the next rows that read the same samples (a frame that
            // samples the rows more finely than the field does); the same
            // integers in the other order.
            let key = (ro, rw[1]);
            if cache.key != Some(key) {
                cache.key = None;
                cache.a.clear();
                cache.b.clear();
                for col in &self.cols {
                    let Some((co, cw)) = col else {
                        cache.a.extend([0; CH]);
                        cache.b.extend([0; CH]);
                        continue;
                    };
                    let o = ro.wrapping_add(*co);
                    let d = data.get(o..o.wrapping_add(da + db + CH))?;
                    let wb = rw[1] + cw[1];
                    for c in 0..CH {
                        cache.a.push(lerp12(d[c] as u32, d[db + c] as u32, wb));
                        cache
                            .b
                            .push(lerp12(d[da + c] as u32, d[da + db + c] as u32, wb));
                    }
                }
                cache.key = Some(key);
            }
            let halves = cache.a.chunks_exact(CH).zip(cache.b.chunks_exact(CH));
            for ((px, col), (a, b)) in mid.chunks_exact_mut(CH).zip(&self.cols).zip(halves) {
                if col.is_some() {
                    for c in 0..CH {
                        px[c] = (lerp12(a[c], b[c], rw[0]).wrapping_add(1 << (2 * WBITS - 1))
                            >> (2 * WBITS)) as u8;
                    }
                    hits += 1;
                } else {
                    px.copy_from_slice(bg);
                }
            }
            return Some(hits);
        }
        for (px, col) in mid.chunks_exact_mut(CH).zip(&self.cols) {
            match col {
                Some((co, cw)) => {
                    let o = ro.wrapping_add(*co);
                    let d = data.get(o..o.wrapping_add(da + db + CH))?;
                    px.copy_from_slice(&mix_u8::<CH>(d, da, db, rw[0] + cw[0], rw[1] + cw[1]));
                    hits += 1;
                }
                None => px.copy_from_slice(bg),
            }
        }
        Some(hits)
    }
}

/// A row of [`Separable`] mixed along the second sparse axis: per column
/// and channel the lower (`a`) and upper (`b`) neighbours on the first,
/// in units of 2^-WBITS, for the row part `key` (offset, weight).
#[derive(Default)]
struct Mixed {
    key: Option<(usize, u32)>,
    a: Vec<u32>,
    b: Vec<u32>,
}

/// `a (1 - w) + b w` in units of 2^-WBITS as `a 2^W + (b - a) w`: one
/// product instead of two, the same integer (the wrapping terms sum to
/// it, which is below 2^32 for bytes mixed twice).
#[inline(always)]
fn lerp12(a: u32, b: u32, w: u32) -> u32 {
    (a << WBITS).wrapping_add(b.wrapping_sub(a).wrapping_mul(w))
}

/// Fixed-point index arithmetic of the fast row loop: 32 fractional bits.
const FIX_BITS: u32 = 32;
const FIX_ONE: f64 = (1u64 << FIX_BITS) as f64;
const FIX_HALF: i64 = 1 << (FIX_BITS - 1);
const FIX_MASK: i64 = (1 << FIX_BITS) - 1;

/// How many pixels from here keep every `fx[k]` in `range[k]` (the lower
/// end included, the upper excluded) as it advances by `st[k]`: 0 when
/// one is outside now.
#[inline]
fn short_run(fx: &[i64; 4], st: &[i64; 4], range: &[(i64, i64); 4]) -> usize {
    let mut run = usize::MAX;
    for k in 0..4 {
        let (lo, hi) = range[k];
        if fx[k] < lo || fx[k] >= hi {
            return 0;
        }
        // The last t with lo <= fx + t st < hi, then one more for t = 0.
        let t = match st[k].cmp(&0) {
            std::cmp::Ordering::Greater => (hi - 1 - fx[k]) / st[k],
            std::cmp::Ordering::Less => (fx[k] - lo) / -st[k],
            std::cmp::Ordering::Equal => continue,
        };
        run = run.min(t as usize + 1);
    }
    run
}

/// Pixels per run of the nearest row loop's two passes.
const RUN: usize = 64;

/// Bits of the fixed-point weights of the u8 fast path: 255 * 4096^2 fits in u32.
const WBITS: u32 = 12;

/// The sample offset of an index.
#[inline(always)]
fn offset(idx: &[usize; 4], strides: &[usize; 4]) -> usize {
    idx[0] * strides[0] + idx[1] * strides[1] + idx[2] * strides[2] + idx[3] * strides[3]
}

/// A 32-bit fixed-point weight rounded to `WBITS` bits (0 ..= 2^WBITS).
#[inline(always)]
fn weight12(w: u64) -> u32 {
    let round = 1u64 << (FIX_BITS - WBITS - 1);
    ((w + round) >> (FIX_BITS - WBITS)) as u32
}

/// The bilinear mix in fixed point of the quad at `d` (corners at 0, `da`,
/// `db`, `da + db`; `d` holds at least `da + db + CH` bytes), weights in
/// units of 2^-WBITS: an error below 0.07 grey levels before rounding.
#[inline(always)]
fn mix_u8<const CH: usize>(d: &[u8], da: usize, db: usize, wa: u32, wb: u32) -> [u8; CH] {
    let (s00, s10, s01, s11) = (
        &d[..CH],
        &d[da..da + CH],
        &d[db..db + CH],
        &d[da + db..da + db + CH],
    );
    let mut out = [0u8; CH];
    for c in 0..CH {
        let lo = lerp12(s00[c] as u32, s10[c] as u32, wa);
        let hi = lerp12(s01[c] as u32, s11[c] as u32, wa);
        out[c] = (lerp12(lo, hi, wb).wrapping_add(1 << (2 * WBITS - 1)) >> (2 * WBITS)) as u8;
    }
    out
}

#[inline(always)]
fn to_u8(x: f32) -> u8 {
    // Truncating +0.5 rounds half up on [0, 255] without a libm call; NaN -> 0.
    (x.clamp(0.0, 255.0) + 0.5) as u8
}

struct SliceFetch<'a, T> {
    data: &'a [T],
    strides: [usize; 4],
    /// Offset of the data's first sample (a window of a larger field).
    base: usize,
}

impl<T: Copy + Default> SliceFetch<'_, T> {
    #[inline(always)]
    fn read<const CH: usize>(&self, idx: [usize; 4]) -> [T; CH] {
        let o = offset(&idx, &self.strides) - self.base;
        let mut v = [T::default(); CH];
        v.copy_from_slice(&self.data[o..o + CH]);
        v
    }
}

impl Fetch for SliceFetch<'_, u8> {
    #[inline(always)]
    fn get<const CH: usize>(&self, idx: [usize; 4]) -> [f32; CH] {
        self.read::<CH>(idx).map(f32::from)
    }
    #[inline(always)]
    fn get_u8<const CH: usize>(&self, idx: [usize; 4]) -> [u8; CH] {
        self.read::<CH>(idx)
    }
    /// Fixed-point bilinear for u8 fields rendered to u8: weights in units
    /// of 2^-12 (an error below 0.07 grey levels before rounding), one
    /// bounds check for the four reads.
    #[inline(always)]
    fn quad_u8<const CH: usize>(&self, q: &Quad) -> [u8; CH] {
        let s = &self.strides;
        let o = offset(&q.idx, s) - self.base;
        let da = q.step[0] * s[q.axes[0]];
        let db = q.step[1] * s[q.axes[1]];
        let d = &self.data[o..o + da + db + CH];
        mix_u8::<CH>(d, da, db, weight12(q.w[0]), weight12(q.w[1]))
    }
    #[inline(always)]
    fn bytes(&self) -> Option<(&[u8], [usize; 4], usize)> {
        Some((self.data, self.strides, self.base))
    }
}

impl Fetch for SliceFetch<'_, u16> {
    #[inline(always)]
    fn get<const CH: usize>(&self, idx: [usize; 4]) -> [f32; CH] {
        self.read::<CH>(idx).map(f32::from)
    }
}

impl Fetch for SliceFetch<'_, f32> {
    #[inline(always)]
    fn get<const CH: usize>(&self, idx: [usize; 4]) -> [f32; CH] {
        self.read::<CH>(idx)
    }
}

struct DynFetch<'a>(&'a dyn RaySource);

impl Fetch for DynFetch<'_> {
    #[inline]
    fn get<const CH: usize>(&self, idx: [usize; 4]) -> [f32; CH] {
        let mut v = [0f32; CH];
        self.0.sample(idx, &mut v);
        v
    }
}

/// An output pixel value type.
trait Out: Copy + Default + Send + Sync + 'static {
    fn from_f32(x: f32) -> Self;
    /// The pixels as bytes, where they are bytes.
    fn as_u8(px: &mut [Self]) -> Option<&mut [u8]> {
        let _ = px;
        None
    }
    fn nearest<F: Fetch, const CH: usize>(f: &F, idx: [usize; 4]) -> [Self; CH];
    fn bilinear<F: Fetch, const CH: usize>(f: &F, q: &Quad) -> [Self; CH];
}

impl Out for u8 {
    #[inline(always)]
    fn from_f32(x: f32) -> Self {
        to_u8(x)
    }
    fn as_u8(px: &mut [Self]) -> Option<&mut [u8]> {
        Some(px)
    }
    #[inline(always)]
    fn nearest<F: Fetch, const CH: usize>(f: &F, idx: [usize; 4]) -> [Self; CH] {
        f.get_u8::<CH>(idx)
    }
    #[inline(always)]
    fn bilinear<F: Fetch, const CH: usize>(f: &F, q: &Quad) -> [Self; CH] {
        f.quad_u8::<CH>(q)
    }
}

impl Out for f32 {
    #[inline(always)]
    fn from_f32(x: f32) -> Self {
        x
    }
    #[inline(always)]
    fn nearest<F: Fetch, const CH: usize>(f: &F, idx: [usize; 4]) -> [Self; CH] {
        f.get::<CH>(idx)
    }
    #[inline(always)]
    fn bilinear<F: Fetch, const CH: usize>(f: &F, q: &Quad) -> [Self; CH] {
        f.quad::<CH>(q)
    }
}

fn render_into<O: Out>(src: &dyn RaySource, frame: &Frame, out: &mut [O]) -> Result<RenderStats> {
    frame.validate()?;
    let dims = src.dims();
    let ch = src.channels();
    if !(1..=4).contains(&ch) || dims.contains(&0) {
        return Err(Error::param(format!(
            "source has dims {dims:?} and {ch} channels"
        )));
    }
    let geom = frame.geometry.unwrap_or_else(|| src.geometry());
    geom.validate(dims)?;
    let row_len = frame.width * ch;
    if out.len() != row_len * frame.height {
        return Err(Error::param(format!(
            "output buffer holds {} values, a {}x{}x{ch} image needs {}",
            out.len(),
            frame.width,
            frame.height,
            row_len * frame.height
        )));
    }
    let plan = Plan::new(dims, &geom, frame);
    // A stream decoded in part: decode the frame's footprint first.
    let window = if src.as_light_field().is_none() && src.wants_footprint() {
        footprint(&plan, frame).and_then(|(lo, hi)| src.windowed(lo, hi))
    } else {
        None
    };
    let src: &dyn RaySource = window.as_deref().unwrap_or(src);
    // A window read straight from memory only when it is this frame's
    // footprint: every index the plan reads lies inside it.
    let hits = match src.as_offset_field() {
        Some((lf, lo))
            if (lo == [0; 4] || window.is_some())
                && (0..4).all(|k| lo[k] + lf.dims()[k] <= dims[k])
                && lf.channels() == ch =>
        {
            let strides = lf.strides();
            let base = (0..4).map(|k| lo[k] * strides[k]).sum();
            match lf.samples() {
                Samples::U8(data) => by_channels(
                    &plan,
                    &SliceFetch {
                        data,
                        strides,
                        base,
                    },
                    frame,
                    ch,
                    out,
                ),
                Samples::U16(data) => by_channels(
                    &plan,
                    &SliceFetch {
                        data,
                        strides,
                        base,
                    },
                    frame,
                    ch,
                    out,
                ),
                Samples::F32(data) => by_channels(
                    &plan,
                    &SliceFetch {
                        data,
                        strides,
                        base,
                    },
                    frame,
                    ch,
                    out,
                ),
            }
        }
        _ => by_channels(&plan, &DynFetch(src), frame, ch, out),
    };
    Ok(RenderStats {
        pixels: frame.width as u64 * frame.height as u64,
        hits,
        flipped: frame.flip,
        sparse: if plan.sparse[0] == 0 {
            Pair::Positions
        } else {
            Pair::Directions
        },
        rays_per_pixel: plan.taps.len().max(1),
    })
}

/// Records the box of the samples fetched (one instance per row, so the
/// relaxed loads and stores are never raced).
struct Bounds {
    lo: [std::sync::atomic::AtomicUsize; 4],
    hi: [std::sync::atomic::AtomicUsize; 4],
}

impl Fetch for Bounds {
    #[inline]
    fn get<const CH: usize>(&self, idx: [usize; 4]) -> [f32; CH] {
        use std::sync::atomic::Ordering::Relaxed;
        for (k, &i) in idx.iter().enumerate() {
            if i < self.lo[k].load(Relaxed) {
                self.lo[k].store(i, Relaxed);
            }
            if i >= self.hi[k].load(Relaxed) {
                self.hi[k].store(i + 1, Relaxed);
            }
        }
        [0.0; CH]
    }
}

/// The box `lo..hi` of the samples a frame reads (`None` when it reads none).
fn footprint(plan: &Plan, frame: &Frame) -> Option<([usize; 4], [usize; 4])> {
    use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
    let rows: Vec<([usize; 4], [usize; 4])> = (0..frame.height)
        .into_par_iter()
        .map(|i| {
            let b = Bounds {
                lo: std::array::from_fn(|_| AtomicUsize::new(usize::MAX)),
                hi: std::array::from_fn(|_| AtomicUsize::new(0)),
            };
            let mut row = vec![0f32; frame.width];
            plan.row::<Bounds, f32, 1>(&b, i, &[0.0], &mut row);
            (b.lo.map(|a| a.load(Relaxed)), b.hi.map(|a| a.load(Relaxed)))
        })
        .collect();
    let mut lo = [usize::MAX; 4];
    let mut hi = [0usize; 4];
    for (l, h) in rows {
        for k in 0..4 {
            lo[k] = lo[k].min(l[k]);
            hi[k] = hi[k].max(h[k]);
        }
    }
    (0..4).all(|k| lo[k] < hi[k]).then_some((lo, hi))
}

fn by_channels<F: Fetch, O: Out>(
    plan: &Plan,
    f: &F,
    frame: &Frame,
    ch: usize,
    out: &mut [O],
) -> u64 {
    match ch {
        1 => run::<F, O, 1>(plan, f, frame, out),
        2 => run::<F, O, 2>(plan, f, frame, out),
        3 => run::<F, O, 3>(plan, f, frame, out),
        _ => run::<F, O, 4>(plan, f, frame, out),
    }
}

fn run<F: Fetch, O: Out, const CH: usize>(plan: &Plan, f: &F, frame: &Frame, out: &mut [O]) -> u64 {
    let mut bg = [O::default(); CH];
    for (b, &v) in bg.iter_mut().zip(&frame.background) {
        *b = O::from_f32(v);
    }
    let row_len = frame.width * CH;
    // Bytes in and out: the bilinear table path where the frame allows it.
    let bytes = f
        .bytes()
        .filter(|_| O::as_u8(&mut [O::default()]).is_some());
    let sep = bytes.and_then(|b| Separable::new(plan, frame, b.1));
    let bg8: [u8; CH] = std::array::from_fn(|c| O::as_u8(&mut [bg[c]]).map_or(0, |b| b[0]));
    // Nearest pinhole rows often repeat (the frame samples an axis more
    // finely than the field does): a row whose indices equal the previous
    // row's at every pixel is a copy of it.
    out.par_chunks_mut(BAND * row_len)
        .enumerate()
        .map(|(b, band)| {
            let mut hits = 0;
            let mut prev: Option<([i64; 6], u64)> = None;
            let mut mixed = Mixed::default();
            for r in 0..band.len() / row_len {
                let start = if plan.taps.is_empty() {
                    plan.fixed(&plan.base(b * BAND + r), frame.width)
                } else {
                    None
                };
                let key = start
                    .filter(|_| plan.aa == Aa::None)
                    .map(|s| s.nearest_key());
                let (done, row) = band.split_at_mut(r * row_len);
                let row = &mut row[..row_len];
                let h = match (prev, start) {
                    (Some((k, h)), Some(_)) if Some(k) == key => {
                        row.copy_from_slice(&done[(r - 1) * row_len..]);
                        h
                    }
                    (_, Some(s)) => sep
                        .as_ref()
                        .zip(bytes)
                        .zip(O::as_u8(row))
                        .and_then(|((t, b), row)| t.row::<CH>(plan, b, &s, &bg8, row, &mut mixed))
                        .unwrap_or_else(|| plan.row_pinhole::<F, O, CH>(f, &s, &bg, row)),
                    (_, None) => plan.row::<F, O, CH>(f, b * BAND + r, &bg, row),
                };
                prev = key.map(|k| (k, h));
                hits += h;
            }
            hits
        })
        .sum()
}

/// Rows per task of the renderer (nearest rows repeat within a band).
const BAND: usize = 16;
