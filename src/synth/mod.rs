//! Synthetic light fields: scenes ray cast exactly, and hard cases for numerics.
//!
//! | scene | default dims | what |
//! |---|---|---|
//! | `planes` | 9, 9, 256, 256 | textured planes at depths 4, 7, 12 with occlusion edges, sky background ([`planes`]) |
//! | `paper` | 128, 128, 64, 64 | the paper's setup: 128^2 positions x 64^2 directions over 120 x 120 degrees ([`paper`], [`paper_geometry`]) |
//! | `constant` | 8, 8, 16, 16 | every sample `(0.2, 0.4, 0.8) * peak` |
//! | `impulse` | 8, 8, 16, 16 | zero except sample `(N1/2, N2/2, N3/2, N4/2)` (integer division), which is `peak` on every channel |
//! | `checker` | 8, 8, 16, 16 | `peak` where `i1 + i2 + i3 + i4` is odd, else 0: the Nyquist rate on every axis |
//! | `noise` | 8, 8, 16, 16 | independent uniform values from the seed ([`noise_value`]) |
//! | `ramp` | 8, 8, 16, 16 | `peak * mean_k(i_k / (N_k - 1))` over the axes with `N_k > 1`, rounded: 0 at the first corner, `peak` at the last |
//!
//! All scenes are RGB. `peak` is 255 (u8), 65535 (u16) or 1.0 (f32). Ray
//! cast scenes return radiance in `[0, 1]`, stored as `round(v * peak)`
//! for u8/u16 and as `v` for f32. The seed only affects `noise`.
//!
//! Ray casting follows the crate docs: sample `(i1, i2, i3, i4)` at world
//! coordinates `(x1, x2, d1, d2)` ([`Geometry::coord`]) is the radiance
//! arriving at `(x1, x2, 0)` along the ray through it with direction
//! `(d1, d2, 1)`, i.e. what a scene point at `(x1 + t d1, x2 + t d2, t)`
//! sends back to the sampling plane. One ray per sample, at the sample
//! centre, no antialiasing: each sample is exact for its ray.

mod objects;

pub use objects::{paper, planes, Object, Objects, Shape, Texture, SKY};

use crate::error::{Error, Result};
use crate::field::{checked_len, Geometry, LightField, SampleType, Samples};
use rayon::prelude::*;

/// A scene that can be ray cast: the radiance along any ray in the 3D
/// world frame of the crate docs.
pub trait Scene: Sync {
    /// Channels of the radiance (1..=4).
    fn channels(&self) -> usize;
    /// Writes the radiance, in `[0, 1]` per channel, arriving at `origin`
    /// along the line with direction `dir`: light leaving the first surface
    /// that the half-line `origin + t dir`, `t > 0`, hits. `dir` need not be
    /// normalised; `out` has at least `channels()` entries.
    fn radiance(&self, origin: [f64; 3], dir: [f64; 3], out: &mut [f32]);
}

/// Names accepted by [`by_name`] and `lfw synth`.
pub const SCENES: &[&str] = &[
    "planes", "paper", "constant", "impulse", "checker", "noise", "ramp",
];

/// The default dims of a scene (see the table in the module docs).
pub fn default_dims(name: &str) -> Option<[usize; 4]> {
    match name {
        "planes" => Some([9, 9, 256, 256]),
        "paper" => Some([128, 128, 64, 64]),
        "constant" | "impulse" | "checker" | "noise" | "ramp" => Some([8, 8, 16, 16]),
        _ => None,
    }
}

/// tan(60 degrees): the largest slope of the `paper` field.
pub const PAPER_MAX_SLOPE: f64 = 1.732_050_807_568_877_2;

/// The geometry of the `paper` field: the sampling plane is `[-1, 1]^2`
/// as in [`Geometry::default_for`], and the first and last direction
/// sample *centres* are at slopes `-tan 60` and `+tan 60`, so the outermost
/// samples look 60 degrees off the normal and together span 120 x 120
/// degrees (slopes are uniform, so angles are not).
pub fn paper_geometry(dims: [usize; 4]) -> Geometry {
    let mut g = Geometry::default_for(dims);
    for (k, &n) in dims.iter().enumerate().skip(2) {
        if n > 1 {
            g.lo[k] = -PAPER_MAX_SLOPE;
            g.hi[k] = PAPER_MAX_SLOPE;
        }
    }
    g
}

/// Generates the named scene ([`SCENES`]) as u8 RGB, at `dims` or the
/// scene's [`default_dims`]. The geometry is [`Geometry::default_for`]
/// the dims, except for `paper` ([`paper_geometry`]).
pub fn by_name(name: &str, dims: Option<[usize; 4]>, seed: u64) -> Result<LightField> {
    generate(name, dims, seed, SampleType::U8, &|_| {})
}

/// [`by_name`] with a sample type, calling `tick(n)` as `n` more views are done.
pub fn generate(
    name: &str,
    dims: Option<[usize; 4]>,
    seed: u64,
    ty: SampleType,
    tick: &(dyn Fn(u64) + Sync),
) -> Result<LightField> {
    let Some(default) = default_dims(name) else {
        return Err(Error::param(format!(
            "unknown scene '{name}' (known: {})",
            SCENES.join(", ")
        )));
    };
    let dims = dims.unwrap_or(default);
    let n = checked_len(dims, 3)?;
    crate::field::memory::check(
        "bytes of the synthetic field (memory budget)",
        crate::field::memory::bytes_of::<u8>(n).and_then(|b| b.checked_mul(ty.bytes() as u64)),
    )?;
    let kind: Kind<'_, dyn Scene> = match name {
        "planes" => {
            let g = Geometry::default_for(dims);
            return sample_field_as(&planes(), dims, g, ty, tick);
        }
        "paper" => {
            return sample_field_as(&paper(), dims, paper_geometry(dims), ty, tick);
        }
        "constant" => Kind::Constant,
        "impulse" => Kind::Impulse,
        "checker" => Kind::Checker,
        "noise" => Kind::Noise(seed),
        _ => Kind::Ramp,
    };
    build(&kind, dims, 3, ty, tick)?.with_geometry(Geometry::default_for(dims))
}

/// Ray casts `scene` at every sample of a field with `dims` placed by
/// `geometry` (u8 samples). See the module docs for the ray of a sample.
pub fn sample_field(
    scene: &(impl Scene + ?Sized),
    dims: [usize; 4],
    geometry: Geometry,
) -> Result<LightField> {
    sample_field_as(scene, dims, geometry, SampleType::U8, &|_| {})
}

/// [`sample_field`] with a sample type and a progress callback (views done).
pub fn sample_field_as(
    scene: &(impl Scene + ?Sized),
    dims: [usize; 4],
    geometry: Geometry,
    ty: SampleType,
    tick: &(dyn Fn(u64) + Sync),
) -> Result<LightField> {
    geometry.validate(dims)?;
    let c = scene.channels();
    build(&Kind::Cast(scene, geometry), dims, c, ty, tick)?.with_geometry(geometry)
}

/// What to put in each sample.
enum Kind<'a, S: ?Sized> {
    Cast(&'a S, Geometry),
    Constant,
    Impulse,
    Checker,
    Noise(u64),
    Ramp,
}

/// The golden-ratio increment of splitmix64.
const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// The splitmix64 output function (Steele, Lea & Flood 2014).
#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The 64 random bits of value `i` (flat index in the layout of the crate
/// docs, channels included) of the `noise` scene: the `i`-th output
/// (0-based) of splitmix64 started at state `seed`. Stored as the top 8
/// bits (u8), the top 16 bits (u16), or the top 24 bits / 2^24 (f32).
pub fn noise_value(seed: u64, i: u64) -> u64 {
    mix(seed.wrapping_add(i.wrapping_add(1).wrapping_mul(GOLDEN)))
}

/// Conversion of scene values into a stored sample type.
trait Store: Copy + Default + Send + Sync {
    fn unit(v: f32) -> Self;
    fn bits(x: u64) -> Self;
    fn wrap(v: Vec<Self>) -> Samples;
}

impl Store for u8 {
    #[inline]
    fn unit(v: f32) -> Self {
        // Round half up (the same as round() for v >= 0), clamped by `as`;
        // avoids a libm call per sample.
        (v * 255.0 + 0.5) as u8
    }
    #[inline]
    fn bits(x: u64) -> Self {
        (x >> 56) as u8
    }
    fn wrap(v: Vec<Self>) -> Samples {
        Samples::U8(v)
    }
}

impl Store for u16 {
    #[inline]
    fn unit(v: f32) -> Self {
        (v as f64 * 65535.0 + 0.5) as u16
    }
    #[inline]
    fn bits(x: u64) -> Self {
        (x >> 48) as u16
    }
    fn wrap(v: Vec<Self>) -> Samples {
        Samples::U16(v)
    }
}

impl Store for f32 {
    #[inline]
    fn unit(v: f32) -> Self {
        v
    }
    #[inline]
    fn bits(x: u64) -> Self {
        (x >> 40) as f32 / (1u64 << 24) as f32
    }
    fn wrap(v: Vec<Self>) -> Samples {
        Samples::F32(v)
    }
}

fn build<S: Scene + ?Sized>(
    kind: &Kind<'_, S>,
    dims: [usize; 4],
    channels: usize,
    ty: SampleType,
    tick: &(dyn Fn(u64) + Sync),
) -> Result<LightField> {
    let samples = match ty {
        SampleType::U8 => u8::wrap(fill(kind, dims, channels, tick)?),
        SampleType::U16 => u16::wrap(fill(kind, dims, channels, tick)?),
        SampleType::F32 => f32::wrap(fill(kind, dims, channels, tick)?),
    };
    LightField::new(dims, channels, samples)
}

/// Fills all samples, one view (fixed `x1, x2`) per rayon task.
fn fill<T: Store, S: Scene + ?Sized>(
    kind: &Kind<'_, S>,
    dims: [usize; 4],
    channels: usize,
    tick: &(dyn Fn(u64) + Sync),
) -> Result<Vec<T>> {
    let n = checked_len(dims, channels)?;
    let n = usize::try_from(n).map_err(|_| Error::param("field too large for this machine"))?;
    let [n1, n2, n3, n4] = dims;
    let view_len = n3 * n4 * channels;
    let mut v = crate::field::memory::try_vec(
        "bytes of the synthetic field (memory budget)",
        n,
        T::default(),
    )?;
    let centre = [n1 / 2, n2 / 2, n3 / 2, n4 / 2];
    let ramp_axes = dims.iter().filter(|&&d| d > 1).count().max(1) as f64;
    let frac = |i: usize, k: usize| {
        if dims[k] > 1 {
            i as f64 / (dims[k] - 1) as f64
        } else {
            0.0
        }
    };
    v.par_chunks_mut(view_len)
        .enumerate()
        .for_each(|(view, out)| {
            let (i1, i2) = (view / n2, view % n2);
            match kind {
                Kind::Cast(scene, g) => {
                    let x1 = g.coord(dims, 0, i1 as f64);
                    let x2 = g.coord(dims, 1, i2 as f64);
                    let mut buf = [0f32; 4];
                    for (i3, row) in out.chunks_exact_mut(n4 * channels).enumerate() {
                        let d1 = g.coord(dims, 2, i3 as f64);
                        for (i4, px) in row.chunks_exact_mut(channels).enumerate() {
                            let d2 = g.coord(dims, 3, i4 as f64);
                            scene.radiance([x1, x2, 0.0], [d1, d2, 1.0], &mut buf);
                            for (o, &b) in px.iter_mut().zip(&buf) {
                                *o = T::unit(b);
                            }
                        }
                    }
                }
                Kind::Constant => {
                    const C: [f32; 4] = [0.2, 0.4, 0.8, 1.0];
                    for px in out.chunks_exact_mut(channels) {
                        for (o, &c) in px.iter_mut().zip(&C) {
                            *o = T::unit(c);
                        }
                    }
                }
                Kind::Impulse => {
                    if [i1, i2] == [centre[0], centre[1]] {
                        let at = (centre[2] * n4 + centre[3]) * channels;
                        for o in &mut out[at..at + channels] {
                            *o = T::unit(1.0);
                        }
                    }
                }
                Kind::Checker => {
                    for (j, px) in out.chunks_exact_mut(channels).enumerate() {
                        let (i3, i4) = (j / n4, j % n4);
                        let odd = (i1 + i2 + i3 + i4) % 2 == 1;
                        px.fill(T::unit(if odd { 1.0 } else { 0.0 }));
                    }
                }
                Kind::Noise(seed) => {
                    let base = (view * view_len) as u64;
                    for (j, o) in out.iter_mut().enumerate() {
                        *o = T::bits(noise_value(*seed, base + j as u64));
                    }
                }
                Kind::Ramp => {
                    let f12 = frac(i1, 0) + frac(i2, 1);
                    for (j, px) in out.chunks_exact_mut(channels).enumerate() {
                        let (i3, i4) = (j / n4, j % n4);
                        let f = (f12 + frac(i3, 2) + frac(i4, 3)) / ramp_axes;
                        px.fill(T::unit(f as f32));
                    }
                }
            }
            tick(1);
        });
    Ok(v)
}
