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
        if self.width == 0 || self.height == 0 || !(self.pixel_pitch > 0.0) {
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
    channels: usize,
}

impl Plan {
    fn new(dims: [usize; 4], geom: &Geometry, channels: usize, frame: &Frame) -> Plan {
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
            channels,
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
            idx[k] = t as usize;
        }
        Some(idx)
    }

    /// Bilinear on the sparse pair, nearest on the dense pair; adds the
    /// weighted values to `acc`. False when the ray misses.
    #[inline(always)]
    fn bilinear<F: Fetch>(&self, f: &F, v: &[f64; 4], acc: &mut [f32; 4]) -> bool {
        let mut idx = match self.nearest(v) {
            Some(i) => i,
            None => return false,
        };
        let mut k0 = [0usize; 2];
        let mut k1 = [0usize; 2];
        let mut w = [0f32; 2];
        for (m, &ax) in self.sparse.iter().enumerate() {
            let last = self.last[ax];
            let t = v[ax].clamp(0.0, last as f64);
            let lo = (t as usize).min(last.saturating_sub(1));
            k0[m] = lo;
            k1[m] = (lo + 1).min(last);
            w[m] = (t - lo as f64) as f32;
        }
        let mut val = [0f32; 4];
        let [p, q] = self.sparse;
        for (kp, kq, wt) in [
            (k0[0], k0[1], (1.0 - w[0]) * (1.0 - w[1])),
            (k1[0], k0[1], w[0] * (1.0 - w[1])),
            (k0[0], k1[1], (1.0 - w[0]) * w[1]),
            (k1[0], k1[1], w[0] * w[1]),
        ] {
            if wt == 0.0 {
                continue;
            }
            idx[p] = kp;
            idx[q] = kq;
            f.get_f32(idx, &mut val);
            for c in 0..self.channels {
                acc[c] += wt * val[c];
            }
        }
        true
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

    /// Renders row `i`; returns the number of pixels that hit.
    fn row<F: Fetch, O: Out>(&self, f: &F, i: usize, bg: &[O; 4], row: &mut [O]) -> u64 {
        let ch = self.channels;
        let fi = i as f64;
        let base = [
            self.c[0] + fi * self.a[0],
            self.c[1] + fi * self.a[1],
            self.c[2] + fi * self.a[2],
            self.c[3] + fi * self.a[3],
        ];
        let mut hits = 0u64;
        let pixels = row.chunks_exact_mut(ch).enumerate();
        match (self.taps.is_empty(), self.aa) {
            (true, Aa::None) => {
                for (j, px) in pixels {
                    match self.nearest(&self.at(&base, j as f64)) {
                        Some(idx) => {
                            O::nearest(f, idx, px);
                            hits += 1;
                        }
                        None => px.copy_from_slice(&bg[..ch]),
                    }
                }
            }
            (true, Aa::Bilinear) => {
                for (j, px) in pixels {
                    let mut acc = [0f32; 4];
                    if self.bilinear(f, &self.at(&base, j as f64), &mut acc) {
                        for (o, a) in px.iter_mut().zip(acc) {
                            *o = O::from_f32(a);
                        }
                        hits += 1;
                    } else {
                        px.copy_from_slice(&bg[..ch]);
                    }
                }
            }
            (false, aa) => {
                for (j, px) in pixels {
                    let v0 = self.at(&base, j as f64);
                    let mut acc = [0f32; 4];
                    let mut count = 0u32;
                    let mut val = [0f32; 4];
                    for t in &self.taps {
                        let v = [v0[0] + t[0], v0[1] + t[1], v0[2] + t[2], v0[3] + t[3]];
                        let hit = match aa {
                            Aa::None => match self.nearest(&v) {
                                Some(idx) => {
                                    f.get_f32(idx, &mut val);
                                    for c in 0..ch {
                                        acc[c] += val[c];
                                    }
                                    true
                                }
                                None => false,
                            },
                            Aa::Bilinear => self.bilinear(f, &v, &mut acc),
                        };
                        count += hit as u32;
                    }
                    if count > 0 {
                        let inv = 1.0 / count as f32;
                        for (o, a) in px.iter_mut().zip(acc) {
                            *o = O::from_f32(a * inv);
                        }
                        hits += 1;
                    } else {
                        px.copy_from_slice(&bg[..ch]);
                    }
                }
            }
        }
        hits
    }
}

/// Reads samples by index; monomorphised per storage so the inner loop has
/// no dynamic dispatch for in-memory fields.
trait Fetch: Sync {
    fn get_f32(&self, idx: [usize; 4], out: &mut [f32; 4]);
    fn get_u8(&self, idx: [usize; 4], out: &mut [u8]) {
        let mut v = [0f32; 4];
        self.get_f32(idx, &mut v);
        for (o, x) in out.iter_mut().zip(v) {
            *o = to_u8(x);
        }
    }
}

#[inline(always)]
fn to_u8(x: f32) -> u8 {
    x.round().clamp(0.0, 255.0) as u8
}

struct SliceFetch<'a, T> {
    data: &'a [T],
    strides: [usize; 4],
    channels: usize,
}

impl<T> SliceFetch<'_, T> {
    #[inline(always)]
    fn offset(&self, idx: [usize; 4]) -> usize {
        idx[0] * self.strides[0]
            + idx[1] * self.strides[1]
            + idx[2] * self.strides[2]
            + idx[3] * self.strides[3]
    }
}

macro_rules! slice_fetch {
    ($t:ty) => {
        impl Fetch for SliceFetch<'_, $t> {
            #[inline(always)]
            fn get_f32(&self, idx: [usize; 4], out: &mut [f32; 4]) {
                let o = self.offset(idx);
                for (x, &s) in out.iter_mut().zip(&self.data[o..o + self.channels]) {
                    *x = s as f32;
                }
            }
        }
    };
}
slice_fetch!(u16);
slice_fetch!(f32);

impl Fetch for SliceFetch<'_, u8> {
    #[inline(always)]
    fn get_f32(&self, idx: [usize; 4], out: &mut [f32; 4]) {
        let o = self.offset(idx);
        for (x, &s) in out.iter_mut().zip(&self.data[o..o + self.channels]) {
            *x = s as f32;
        }
    }
    #[inline(always)]
    fn get_u8(&self, idx: [usize; 4], out: &mut [u8]) {
        let o = self.offset(idx);
        out.copy_from_slice(&self.data[o..o + self.channels]);
    }
}

struct DynFetch<'a>(&'a dyn RaySource, usize);

impl Fetch for DynFetch<'_> {
    #[inline]
    fn get_f32(&self, idx: [usize; 4], out: &mut [f32; 4]) {
        self.0.sample(idx, &mut out[..self.1]);
    }
}

/// An output pixel value type.
trait Out: Copy + Send + Sync + 'static {
    fn from_f32(x: f32) -> Self;
    fn nearest<F: Fetch>(f: &F, idx: [usize; 4], out: &mut [Self]);
}

impl Out for u8 {
    #[inline(always)]
    fn from_f32(x: f32) -> Self {
        to_u8(x)
    }
    #[inline(always)]
    fn nearest<F: Fetch>(f: &F, idx: [usize; 4], out: &mut [Self]) {
        f.get_u8(idx, out);
    }
}

impl Out for f32 {
    #[inline(always)]
    fn from_f32(x: f32) -> Self {
        x
    }
    #[inline(always)]
    fn nearest<F: Fetch>(f: &F, idx: [usize; 4], out: &mut [Self]) {
        let mut v = [0f32; 4];
        f.get_f32(idx, &mut v);
        out.copy_from_slice(&v[..out.len()]);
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
    let plan = Plan::new(dims, &geom, ch, frame);
    let bg = frame.background.map(O::from_f32);
    let hits = match src.as_light_field() {
        Some(lf) if lf.dims() == dims && lf.channels() == ch => {
            let strides = lf.strides();
            match lf.samples() {
                Samples::U8(data) => run(
                    &plan,
                    &SliceFetch {
                        data,
                        strides,
                        channels: ch,
                    },
                    &bg,
                    out,
                    row_len,
                ),
                Samples::U16(data) => run(
                    &plan,
                    &SliceFetch {
                        data,
                        strides,
                        channels: ch,
                    },
                    &bg,
                    out,
                    row_len,
                ),
                Samples::F32(data) => run(
                    &plan,
                    &SliceFetch {
                        data,
                        strides,
                        channels: ch,
                    },
                    &bg,
                    out,
                    row_len,
                ),
            }
        }
        _ => run(&plan, &DynFetch(src, ch), &bg, out, row_len),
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

fn run<F: Fetch, O: Out>(plan: &Plan, f: &F, bg: &[O; 4], out: &mut [O], row_len: usize) -> u64 {
    out.par_chunks_mut(row_len)
        .enumerate()
        .map(|(i, row)| plan.row(f, i, bg, row))
        .sum()
}
