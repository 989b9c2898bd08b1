//! The optical bench file: a camera, sampling options, the light field's
//! placement and an ordered list of elements, in TOML.
//!
//! ```toml
//! # The paper's perspective camera (eq. 19): M = T_v H_f, v = (0, 0, t).
//! [camera]
//! pixels = [512, 512]   # width, height
//! height = 1.0          # world extent of the image plane along x1 (rows)
//!
//! [sampling]            # optional
//! aa = "bilinear"       # "none" | "bilinear"
//! aperture = 0.0        # radius, in image-plane slope units (eq. 17)
//! aperture_samples = 32
//! background = [0, 0, 0]
//!
//! [field]               # optional: overrides the light field's geometry
//! lo = [-1, -1, -1, -1]
//! hi = [1, 1, 1, 1]
//!
//! [[element]]           # the first element a ray from the image plane meets
//! type = "lens"
//! f = 1.0
//!
//! [[element]]
//! type = "transport"
//! v = [0, 0, 3.0]
//! ```
//!
//! Pixels are square: the pitch is `height / pixels[1]`, and the image plane
//! is centred on the optical axis. Every number is checked when the file is
//! read: NaN and infinities (which TOML allows) are rejected there.

use crate::error::{Error, Result};
use crate::field::Geometry;
use crate::optics::ops::{compose, Element};
use crate::render::{Aa, Frame, MAX_APERTURE_SAMPLES, MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE};
use std::path::Path;

/// An optical bench, as read from a bench file.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bench {
    /// The image plane.
    pub camera: CameraSpec,
    /// Sampling options (defaults: nearest neighbour, pinhole, black background).
    #[serde(default)]
    pub sampling: SamplingSpec,
    /// Replaces the light field's own geometry when given.
    #[serde(default)]
    pub field: Option<FieldPlacement>,
    /// The elements, in the order a ray traced from the image plane meets them.
    #[serde(default, rename = "element")]
    pub elements: Vec<Element>,
}

/// The image plane: its size in pixels and in world units.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Width (columns, along x2) and height (rows, along x1) in pixels.
    #[serde(deserialize_with = "exact")]
    pub pixels: [usize; 2],
    /// World extent of the image plane along x1; pixels are square.
    pub height: f64,
}

/// Antialiasing and aperture options.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplingSpec {
    /// Interpolation (paper 4.3).
    pub aa: Aa,
    /// Aperture radius in image-plane slope units (eq. 17); 0 is the pinhole of eq. 18.
    pub aperture: f64,
    /// Rays per pixel when `aperture > 0`.
    pub aperture_samples: usize,
    /// Value of rays that miss the field, per channel, in the field's native range.
    pub background: Vec<f32>,
}

impl Default for SamplingSpec {
    fn default() -> Self {
        SamplingSpec {
            aa: Aa::None,
            aperture: 0.0,
            aperture_samples: 32,
            background: vec![0.0],
        }
    }
}

/// Where the light field's samples sit in ray space (see [`Geometry`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldPlacement {
    /// World coordinate of the first sample centre on `x1, x2, d1, d2`.
    #[serde(deserialize_with = "exact")]
    pub lo: [f64; 4],
    /// World coordinate of the last sample centre on `x1, x2, d1, d2`.
    #[serde(deserialize_with = "exact")]
    pub hi: [f64; 4],
}

/// An array of exactly `N` values (serde's own arrays ignore extra ones
/// in TOML: `pixels = [8, 8, 8]` would read as `[8, 8]`).
fn exact<'de, D, T, const N: usize>(d: D) -> std::result::Result<[T; N], D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::Deserialize<'de>,
{
    let v: Vec<T> = serde::Deserialize::deserialize(d)?;
    let n = v.len();
    v.try_into().map_err(|_| {
        serde::de::Error::invalid_length(n, &format!("an array of {N} values").as_str())
    })
}

/// A TOML error as one line: the message, and the line and column where
/// the parser stopped (the error's own text spans several lines).
fn toml_error(text: &str, e: &toml::de::Error) -> Error {
    let at = e
        .span()
        .and_then(|s| text.get(..s.start))
        .map(|before| {
            let line = before.matches('\n').count() + 1;
            let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            format!(" line {line}, column {col}:")
        })
        .unwrap_or_else(|| ":".into());
    let msg = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
    Error::param(format!("bench file{at} {msg}"))
}

fn check_finite(what: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::param(format!(
            "bench: {what} is {v}, must be finite"
        )))
    }
}

impl Bench {
    /// Parses and validates a bench from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Bench> {
        let bench: Bench = toml::from_str(text).map_err(|e| toml_error(text, &e))?;
        bench.validate()?;
        Ok(bench)
    }

    /// Reads, parses and validates a bench file.
    pub fn from_path(path: &Path) -> Result<Bench> {
        use std::io::Read;
        const MAX: u64 = 1 << 20;
        let too_big = |value| Error::Limit {
            what: "bench file bytes",
            value,
            limit: MAX,
        };
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if meta.is_dir() {
            return Err(Error::param(format!(
                "{}: is a folder, not a bench file",
                path.display()
            )));
        }
        if meta.len() > MAX {
            return Err(too_big(meta.len()));
        }
        // Read at most one byte past the cap: a device or a pipe
        // (`/dev/zero`) reports length 0 and never ends.
        let mut raw = Vec::new();
        std::fs::File::open(path)
            .and_then(|f| f.take(MAX + 1).read_to_end(&mut raw))
            .map_err(|e| Error::io(path, e))?;
        if raw.len() as u64 > MAX {
            return Err(too_big(raw.len() as u64));
        }
        let text = String::from_utf8(raw).map_err(|e| {
            Error::param(format!(
                "{}: bench file is not UTF-8 text (byte {})",
                path.display(),
                e.utf8_error().valid_up_to()
            ))
        })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            Error::Param(m) => Error::param(format!("{}: {m}", path.display())),
            e => e,
        })
    }

    /// Checks every number (finite, in range) and every element.
    pub fn validate(&self) -> Result<()> {
        let [w, h] = self.camera.pixels;
        check_finite("camera.height", self.camera.height)?;
        if w == 0 || h == 0 || self.camera.height <= 0.0 {
            return Err(Error::param(format!(
                "bench: the image plane has zero size ({w}x{h} pixels, height {})",
                self.camera.height
            )));
        }
        if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE || (w as u64) * (h as u64) > MAX_IMAGE_PIXELS {
            return Err(Error::Limit {
                what: "image pixels",
                value: (w as u64) * (h as u64),
                limit: MAX_IMAGE_PIXELS,
            });
        }
        let s = &self.sampling;
        check_finite("sampling.aperture", s.aperture)?;
        if s.aperture < 0.0 {
            return Err(Error::param("bench: sampling.aperture must be >= 0"));
        }
        if s.aperture_samples == 0 || s.aperture_samples > MAX_APERTURE_SAMPLES {
            return Err(Error::param(format!(
                "bench: sampling.aperture_samples must be 1..={MAX_APERTURE_SAMPLES}"
            )));
        }
        if s.background.is_empty() || s.background.len() > 4 {
            return Err(Error::param(
                "bench: sampling.background needs 1 to 4 values",
            ));
        }
        for &b in &s.background {
            check_finite("sampling.background", b as f64)?;
        }
        if let Some(p) = &self.field {
            for k in 0..4 {
                check_finite("field.lo", p.lo[k])?;
                check_finite("field.hi", p.hi[k])?;
            }
        }
        for (i, e) in self.elements.iter().enumerate() {
            e.op()
                .map_err(|err| Error::param(format!("bench: element {i} ({}): {err}", e.kind())))?;
        }
        compose(&self.elements)?;
        Ok(())
    }

    /// Composes the elements (once) into the frame to render.
    pub fn frame(&self) -> Result<Frame> {
        self.validate()?;
        let [w, h] = self.camera.pixels;
        let mut background = [0.0f32; 4];
        for (c, b) in background.iter_mut().enumerate() {
            // One value applies to every channel.
            *b = *self
                .sampling
                .background
                .get(c)
                .or(self.sampling.background.last())
                .unwrap_or(&0.0);
        }
        Ok(Frame {
            op: compose(&self.elements)?,
            width: w,
            height: h,
            pixel_pitch: self.camera.height / h as f64,
            aa: self.sampling.aa,
            aperture: self.sampling.aperture,
            aperture_samples: self.sampling.aperture_samples,
            background,
            geometry: self.field.map(|p| Geometry { lo: p.lo, hi: p.hi }),
            flip: self.objective_converges(),
        })
    }

    /// True when the first lens or curved interface met from the image plane
    /// converges: the camera forms an inverted real image, and renders are
    /// read rotated by 180 degrees to be upright ([`Frame::flip`]).
    pub fn objective_converges(&self) -> bool {
        for e in &self.elements {
            match *e {
                Element::Lens { f } => return f > 0.0,
                Element::Curved { n1, n2, r } if n1 != n2 => return (n2 - n1) / r > 0.0,
                _ => {}
            }
        }
        false
    }

    /// The same bench with one element parameter changed (for sweeps):
    /// `element` is the 0-based index in the file, `name` as in
    /// [`Element::set_param`].
    pub fn with_param(&self, element: usize, name: &str, value: f64) -> Result<Bench> {
        let mut b = self.clone();
        let n = b.elements.len();
        b.elements
            .get_mut(element)
            .ok_or_else(|| Error::param(format!("bench has {n} elements, no element {element}")))?
            .set_param(name, value)?;
        b.validate()?;
        Ok(b)
    }

    /// The same bench focused on the plane `depth` world units beyond the
    /// light field plane (the scene side, `z > 0` in the world frame of the
    /// crate docs; `f64::INFINITY` focuses at infinity, which for a camera
    /// array is disparity 0; see [`depth_of_disparity`]).
    ///
    /// The first element must be a transport, the image plane's distance `s`
    /// to the rest of the optics (as in `formats/benches/refocus.toml`); its
    /// `v3` is set so that the plane at `depth` is conjugate to the image
    /// plane: with `[[A, B], [C, D]]` the map of the remaining elements on
    /// one axis pair `(x, d)`, every ray from an image point meets again at
    /// `depth` when `A s + B + depth (C s + D) = 0`. Focus only shows with an
    /// aperture (`sampling.aperture > 0`); a pinhole image is sharp at
    /// every depth.
    pub fn with_focus_depth(&self, depth: f64) -> Result<Bench> {
        if depth.is_nan() {
            return Err(Error::param("focus depth is NaN"));
        }
        let first_is_transport = matches!(self.elements.first(), Some(Element::Transport { .. }));
        if !first_is_transport {
            return Err(Error::param(
                "to refocus, the bench's first element must be a transport (the image plane's \
                 distance to the optics), as in formats/benches/refocus.toml",
            ));
        }
        let rest = compose(&self.elements[1..])?.lin;
        // Rows of x_k and d_k, columns of x_k and d_k (glam: col(j)[i]).
        let solve = |x: usize, d: usize| -> Result<f64> {
            let (a, b) = (rest.col(x)[x], rest.col(d)[x]);
            let (c, dd) = (rest.col(x)[d], rest.col(d)[d]);
            let (num, den) = if depth.is_infinite() {
                (-dd, c)
            } else {
                (-(b + depth * dd), a + depth * c)
            };
            let s = num / den;
            if den == 0.0 || !s.is_finite() {
                return Err(Error::param(format!(
                    "the bench cannot focus on depth {depth}: no image plane distance makes it sharp"
                )));
            }
            Ok(s)
        };
        let (s1, s2) = (solve(0, 2)?, solve(1, 3)?);
        if (s1 - s2).abs() > 1e-9 * s1.abs().max(s2.abs()).max(1.0) {
            return Err(Error::param(format!(
                "the bench focuses its two axes at different distances ({s1} and {s2}): refocus it by hand"
            )));
        }
        if s1 <= 0.0 {
            return Err(Error::param(format!(
                "focusing on depth {depth} would put the image plane at distance {s1} (it must be > 0)"
            )));
        }
        self.with_param(0, "v3", s1)
    }

    /// The same bench with another image size in pixels. The world height of
    /// the image plane is kept; pixels stay square, so its world width
    /// follows the new aspect ratio.
    pub fn with_pixels(&self, width: usize, height: usize) -> Result<Bench> {
        let mut b = self.clone();
        b.camera.pixels = [width, height];
        b.validate()?;
        Ok(b)
    }
}

/// The depth, in world units beyond the light field plane, of the content
/// that moves `disparity` pixels per view step (the convention of the README
/// and lfw §3.6: view `v + 1` at pixel `p + disparity` shows what view `v`
/// shows at `p`), measured on the `x1, d1` axes of a field of `dims` with
/// `geometry`. A point at depth `z` is seen from position `x` along slope
/// `(P - x) / z`, so one view step `Δx` moves it by `-Δx / (z Δd)` pixels of
/// slope spacing `Δd`: `z = -Δx / (disparity Δd)`. Content at finite depth in
/// front of a camera array has negative disparity; 0 is infinity
/// (`f64::INFINITY`); positive disparities are virtual depths behind the
/// plane (`z < 0`). For [`Bench::with_focus_depth`].
pub fn depth_of_disparity(geometry: &Geometry, dims: [usize; 4], disparity: f64) -> Result<f64> {
    if !disparity.is_finite() {
        return Err(Error::param(format!("disparity {disparity} is not finite")));
    }
    let (dx, dd) = (geometry.spacing(dims, 0), geometry.spacing(dims, 2));
    if dx == 0.0 || dd == 0.0 {
        return Err(Error::param(format!(
            "a field of {}x{} views of {} rows has no disparity along x1",
            dims[0], dims[1], dims[2]
        )));
    }
    if disparity == 0.0 {
        return Ok(f64::INFINITY);
    }
    Ok(-dx / (disparity * dd))
}
