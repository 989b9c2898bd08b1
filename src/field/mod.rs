//! The 4D light field container and its geometry.
//!
//! See the crate docs for the axis order, memory layout, units and signs.
//! Importers and exporters live in the submodules.

use crate::error::{Error, Result};
use std::path::Path;

pub mod memory;
pub mod npy;
pub mod output;
pub mod views;

pub use npy::save as save_npy;
pub use output::check_output;
pub use views::{export_view, export_views};

/// Opens a light field from a spec string:
///
/// - a `.npy` file (see [`npy`]), recognised by its magic bytes;
/// - a folder of views `view_RR_CC.png`, `out_RR_CC_*.png` (Stanford) or
///   `input_CamNNN.png` (HCI, 9 x 9), see [`views`];
/// - `synth:SCENE[@N1,N2,N3,N4][:seed=S][:type=u8|u16|f32]`, a synthetic
///   scene (see [`crate::synth`]), e.g. `synth:planes@9,9,256,256` or
///   `synth:noise@4,4,8,8:seed=7:type=u16`.
///
/// Files and folders get [`Geometry::default_for`] their dims unless a
/// `.npy` has a geometry sidecar ([`npy::geometry_sidecar`]).
pub fn open(spec: &str) -> Result<LightField> {
    if let Some(rest) = spec.strip_prefix("synth:") {
        return open_synth(rest);
    }
    let path = Path::new(spec);
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_dir() {
        return views::read(path);
    }
    let mut magic = [0u8; 6];
    let n = {
        use std::io::Read;
        let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        f.read(&mut magic).map_err(|e| Error::io(path, e))?
    };
    if npy::is_npy(&magic[..n]) {
        return npy::read(path);
    }
    Err(Error::View {
        path: path.to_path_buf(),
        what: "not a light field: expected a .npy file, a folder of views, or synth:SCENE".into(),
    })
}

/// Parses `SCENE[@N1,N2,N3,N4][:seed=S][:type=T]` and generates the scene.
fn open_synth(rest: &str) -> Result<LightField> {
    let mut parts = rest.split(':');
    let head = parts.next().unwrap_or("");
    let (name, dims) = match head.split_once('@') {
        Some((n, d)) => (n, Some(parse_dims(d)?)),
        None => (head, None),
    };
    let mut seed = 0u64;
    let mut ty = SampleType::U8;
    for opt in parts {
        match opt.split_once('=') {
            Some(("seed", v)) => {
                seed = v
                    .parse()
                    .map_err(|_| Error::param(format!("bad seed '{v}' in synth:{rest}")))?
            }
            Some(("type", v)) => ty = parse_sample_type(v)?,
            _ => {
                return Err(Error::param(format!(
                    "unknown option '{opt}' in synth:{rest} (expected seed=S or type=u8|u16|f32)"
                )))
            }
        }
    }
    crate::synth::generate(name, dims, seed, ty, &|_| {})
}

/// Parses a sample type name: `u8`, `u16` or `f32`.
pub fn parse_sample_type(s: &str) -> Result<SampleType> {
    match s {
        "u8" => Ok(SampleType::U8),
        "u16" => Ok(SampleType::U16),
        "f32" => Ok(SampleType::F32),
        _ => Err(Error::param(format!(
            "sample type '{s}' must be u8, u16 or f32"
        ))),
    }
}

/// Parses `N1,N2,N3,N4` (each >= 1).
pub fn parse_dims(s: &str) -> Result<[usize; 4]> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    let bad = || {
        Error::param(format!(
            "dims '{s}' must be four positive integers N1,N2,N3,N4"
        ))
    };
    if v.len() != 4 {
        return Err(bad());
    }
    let mut d = [0usize; 4];
    for (k, x) in v.iter().enumerate() {
        d[k] = x.parse().map_err(|_| bad())?;
        if d[k] == 0 {
            return Err(bad());
        }
    }
    Ok(d)
}

/// Most samples (over all channels) a [`LightField`] may hold: 2^34 (64 GiB as f32).
/// Importers check this before allocating.
pub const MAX_SAMPLES: u64 = 1 << 34;

/// The numeric type of the stored samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleType {
    /// 8-bit unsigned, range 0..=255.
    U8,
    /// 16-bit unsigned, range 0..=65535.
    U16,
    /// 32-bit float, any finite value.
    F32,
}

impl SampleType {
    /// The peak value used for PSNR: 255, 65535, or 1.0 for float data.
    pub fn peak(self) -> f64 {
        match self {
            SampleType::U8 => 255.0,
            SampleType::U16 => 65535.0,
            SampleType::F32 => 1.0,
        }
    }

    /// Bytes per stored sample.
    pub fn bytes(self) -> usize {
        match self {
            SampleType::U8 => 1,
            SampleType::U16 => 2,
            SampleType::F32 => 4,
        }
    }
}

/// The stored samples, in the layout described in the crate docs.
#[derive(Clone, Debug, PartialEq)]
pub enum Samples {
    /// 8-bit samples.
    U8(Vec<u8>),
    /// 16-bit samples.
    U16(Vec<u16>),
    /// Float samples.
    F32(Vec<f32>),
}

impl Samples {
    /// Number of stored values (4D samples times channels).
    pub fn len(&self) -> usize {
        match self {
            Samples::U8(v) => v.len(),
            Samples::U16(v) => v.len(),
            Samples::F32(v) => v.len(),
        }
    }

    /// True when no values are stored.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The sample type.
    pub fn sample_type(&self) -> SampleType {
        match self {
            Samples::U8(_) => SampleType::U8,
            Samples::U16(_) => SampleType::U16,
            Samples::F32(_) => SampleType::F32,
        }
    }

    /// Value `i` as f32 (exact for u8 and u16).
    #[inline]
    pub fn get(&self, i: usize) -> f32 {
        match self {
            Samples::U8(v) => v[i] as f32,
            Samples::U16(v) => v[i] as f32,
            Samples::F32(v) => v[i],
        }
    }

    /// Zero-filled samples of a type.
    pub fn zeros(ty: SampleType, len: usize) -> Self {
        match ty {
            SampleType::U8 => Samples::U8(vec![0; len]),
            SampleType::U16 => Samples::U16(vec![0; len]),
            SampleType::F32 => Samples::F32(vec![0.0; len]),
        }
    }

    /// Converts f32 values into a sample type, rounding and clamping to its range.
    pub fn from_f32(ty: SampleType, values: &[f32]) -> Self {
        match ty {
            SampleType::U8 => Samples::U8(
                values
                    .iter()
                    .map(|&v| v.round().clamp(0.0, 255.0) as u8)
                    .collect(),
            ),
            SampleType::U16 => Samples::U16(
                values
                    .iter()
                    .map(|&v| v.round().clamp(0.0, 65535.0) as u16)
                    .collect(),
            ),
            SampleType::F32 => Samples::F32(values.to_vec()),
        }
    }

    /// All values as f32.
    pub fn to_f32(&self) -> Vec<f32> {
        match self {
            Samples::U8(v) => v.iter().map(|&x| x as f32).collect(),
            Samples::U16(v) => v.iter().map(|&x| x as f32).collect(),
            Samples::F32(v) => v.clone(),
        }
    }
}

/// Where the samples sit in ray space (world units, see the crate docs).
///
/// `lo[k]` and `hi[k]` are the world coordinates of the centres of the first
/// and last sample on axis `k` (`x1, x2, d1, d2`). For an axis of length 1,
/// `lo == hi` is allowed and the single sample covers the whole axis.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Geometry {
    /// World coordinate of the first sample centre on each axis.
    pub lo: [f64; 4],
    /// World coordinate of the last sample centre on each axis.
    pub hi: [f64; 4],
}

impl Geometry {
    /// The default geometry for a field of the given dims: the sampling plane
    /// spans `[-1, 1]` on both axes (camera-grid spacing `2 / (N - 1)`), and
    /// directions span slopes `[-1, 1]` (a 90 degree field of view).
    /// Axes of length 1 sit at 0.
    pub fn default_for(dims: [usize; 4]) -> Self {
        let mut g = Geometry {
            lo: [-1.0; 4],
            hi: [1.0; 4],
        };
        for (k, &n) in dims.iter().enumerate() {
            if n <= 1 {
                g.lo[k] = 0.0;
                g.hi[k] = 0.0;
            }
        }
        g
    }

    /// Checks that every coordinate is finite and that each axis with more
    /// than one sample has `lo != hi`.
    pub fn validate(&self, dims: [usize; 4]) -> Result<()> {
        for (k, &n) in dims.iter().enumerate() {
            if !self.lo[k].is_finite() || !self.hi[k].is_finite() {
                return Err(Error::param(format!("geometry of axis {k} is not finite")));
            }
            if n > 1 && self.lo[k] == self.hi[k] {
                return Err(Error::param(format!(
                    "geometry of axis {k} has zero extent but {n} samples"
                )));
            }
        }
        Ok(())
    }

    /// World units per sample step on axis `k` (0 for an axis of length 1).
    #[inline]
    pub fn spacing(&self, dims: [usize; 4], k: usize) -> f64 {
        if dims[k] <= 1 {
            0.0
        } else {
            (self.hi[k] - self.lo[k]) / (dims[k] - 1) as f64
        }
    }

    /// World coordinate of (possibly fractional) sample index `i` on axis `k`.
    #[inline]
    pub fn coord(&self, dims: [usize; 4], k: usize, i: f64) -> f64 {
        self.lo[k] + i * self.spacing(dims, k)
    }

    /// Fractional sample index of world coordinate `w` on axis `k`
    /// (0 for an axis of length 1).
    #[inline]
    pub fn index(&self, dims: [usize; 4], k: usize, w: f64) -> f64 {
        if dims[k] <= 1 {
            0.0
        } else {
            (w - self.lo[k]) / self.spacing(dims, k)
        }
    }
}

/// Anything that can answer "what are the channel values of the sample at
/// integer index `(i1, i2, i3, i4)`": a raw [`LightField`], or a decoder
/// over a `.lfw` stream. The renderer reads light fields only through this.
pub trait RaySource: Sync {
    /// Samples per axis `[N1, N2, N3, N4]`.
    fn dims(&self) -> [usize; 4];
    /// Channels per sample (1, 3 or 4).
    fn channels(&self) -> usize;
    /// Where the samples sit in ray space.
    fn geometry(&self) -> Geometry;
    /// Writes the `channels()` values of sample `idx` into `out` as f32.
    /// `idx` must be in range (callers clamp or skip out-of-range rays).
    fn sample(&self, idx: [usize; 4], out: &mut [f32]);
    /// The in-memory field behind this source, if it is one; lets the
    /// renderer read samples straight from memory (a fast path).
    fn as_light_field(&self) -> Option<&LightField> {
        None
    }
    /// The in-memory samples behind this source and the index of their
    /// first sample, when they are a box of the source's field (a
    /// [`Window`]); the renderer reads them straight from memory.
    fn as_offset_field(&self) -> Option<(&LightField, [usize; 4])> {
        self.as_light_field().map(|f| (f, [0; 4]))
    }
    /// Whether [`windowed`](Self::windowed) may build a cheaper source for
    /// part of the field (a stream decoded in part); the renderer finds a
    /// frame's footprint only for such sources.
    fn wants_footprint(&self) -> bool {
        false
    }
    /// A source that answers the samples of the box `lo..hi` (the
    /// footprint of a frame) exactly as this one does, when building it is
    /// cheaper than sampling this one; `None` to sample this one.
    fn windowed(&self, lo: [usize; 4], hi: [usize; 4]) -> Option<Box<dyn RaySource + '_>> {
        let _ = (lo, hi);
        None
    }
}

/// A field standing for a box `lo..` of a larger one of `dims` with
/// geometry `geometry`: what [`RaySource::windowed`] returns for a
/// decoded region. Indices outside the box read its nearest sample.
#[derive(Debug)]
pub struct Window<'a> {
    /// First sample of the box in the larger field.
    pub lo: [usize; 4],
    /// The samples of the box.
    pub field: std::borrow::Cow<'a, LightField>,
    /// Dims of the larger field.
    pub dims: [usize; 4],
    /// Geometry of the larger field.
    pub geometry: Geometry,
}

impl RaySource for Window<'_> {
    fn dims(&self) -> [usize; 4] {
        self.dims
    }
    fn channels(&self) -> usize {
        self.field.channels()
    }
    fn geometry(&self) -> Geometry {
        self.geometry
    }
    fn sample(&self, idx: [usize; 4], out: &mut [f32]) {
        let d = self.field.dims();
        let i = [0, 1, 2, 3].map(|k| idx[k].saturating_sub(self.lo[k]).min(d[k] - 1));
        self.field.sample(i, out);
    }
    fn as_light_field(&self) -> Option<&LightField> {
        (self.lo == [0; 4] && self.field.dims() == self.dims).then_some(&*self.field)
    }
    fn as_offset_field(&self) -> Option<(&LightField, [usize; 4])> {
        Some((&self.field, self.lo))
    }
}

/// A light field `L(x1, x2, d1, d2)` with `C` channels, held in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct LightField {
    dims: [usize; 4],
    channels: usize,
    samples: Samples,
    /// Placement of the samples in ray space.
    pub geometry: Geometry,
}

impl LightField {
    /// Builds a field from its samples, checking sizes: every axis >= 1,
    /// channels in 1..=4, `samples.len() == N1*N2*N3*N4*C`, and no NaN or
    /// infinite float samples.
    pub fn new(dims: [usize; 4], channels: usize, samples: Samples) -> Result<Self> {
        let n = checked_len(dims, channels)?;
        if samples.len() as u64 != n {
            return Err(Error::param(format!(
                "{} samples given, dims {:?} x {} channels need {}",
                samples.len(),
                dims,
                channels,
                n
            )));
        }
        if let Samples::F32(v) = &samples {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::param(format!(
                    "sample value {} at index {i} is not finite",
                    v[i]
                )));
            }
        }
        Ok(LightField {
            dims,
            channels,
            samples,
            geometry: Geometry::default_for(dims),
        })
    }

    /// A zero-filled field.
    pub fn zeros(dims: [usize; 4], channels: usize, ty: SampleType) -> Result<Self> {
        let n = checked_len(dims, channels)? as usize;
        const WHAT: &str = "bytes of a light field (memory budget)";
        let samples = match ty {
            SampleType::U8 => Samples::U8(memory::try_vec(WHAT, n, 0)?),
            SampleType::U16 => Samples::U16(memory::try_vec(WHAT, n, 0)?),
            SampleType::F32 => Samples::F32(memory::try_vec(WHAT, n, 0.0)?),
        };
        Self::new(dims, channels, samples)
    }

    /// The same field with another geometry (validated).
    pub fn with_geometry(mut self, geometry: Geometry) -> Result<Self> {
        geometry.validate(self.dims)?;
        self.geometry = geometry;
        Ok(self)
    }

    /// Samples per axis `[N1, N2, N3, N4]`.
    pub fn dims(&self) -> [usize; 4] {
        self.dims
    }

    /// Channels per sample.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The stored sample type.
    pub fn sample_type(&self) -> SampleType {
        self.samples.sample_type()
    }

    /// Number of 4D samples (`N1*N2*N3*N4`, channels not counted).
    pub fn num_rays(&self) -> usize {
        self.dims.iter().product()
    }

    /// The stored samples.
    pub fn samples(&self) -> &Samples {
        &self.samples
    }

    /// The stored samples, mutable (the length cannot change).
    pub fn samples_mut(&mut self) -> &mut Samples {
        &mut self.samples
    }

    /// Takes the samples out.
    pub fn into_samples(self) -> Samples {
        self.samples
    }

    /// Strides in values (not bytes) of the axes `x1, x2, d1, d2`.
    #[inline]
    pub fn strides(&self) -> [usize; 4] {
        strides(self.dims, self.channels)
    }

    /// Offset of the first channel of sample `idx` in [`samples`](Self::samples).
    #[inline]
    pub fn offset(&self, idx: [usize; 4]) -> usize {
        let s = self.strides();
        idx[0] * s[0] + idx[1] * s[1] + idx[2] * s[2] + idx[3] * s[3]
    }

    /// Value of channel `c` at `idx` as f32.
    #[inline]
    pub fn get(&self, idx: [usize; 4], c: usize) -> f32 {
        self.samples.get(self.offset(idx) + c)
    }
}

impl RaySource for LightField {
    fn dims(&self) -> [usize; 4] {
        self.dims
    }
    fn channels(&self) -> usize {
        self.channels
    }
    fn geometry(&self) -> Geometry {
        self.geometry
    }
    fn as_light_field(&self) -> Option<&LightField> {
        Some(self)
    }
    #[inline]
    fn sample(&self, idx: [usize; 4], out: &mut [f32]) {
        let o = self.offset(idx);
        match &self.samples {
            Samples::U8(v) => {
                for (c, x) in out.iter_mut().enumerate().take(self.channels) {
                    *x = v[o + c] as f32;
                }
            }
            Samples::U16(v) => {
                for (c, x) in out.iter_mut().enumerate().take(self.channels) {
                    *x = v[o + c] as f32;
                }
            }
            Samples::F32(v) => out[..self.channels].copy_from_slice(&v[o..o + self.channels]),
        }
    }
}

/// Strides in values of the axes `x1, x2, d1, d2` for C-order `(x1, x2, d1, d2, c)`.
#[inline]
pub fn strides(dims: [usize; 4], channels: usize) -> [usize; 4] {
    let s3 = channels;
    let s2 = s3 * dims[3];
    let s1 = s2 * dims[2];
    let s0 = s1 * dims[1];
    [s0, s1, s2, s3]
}

/// `N1*N2*N3*N4*C`, checked: every axis >= 1, channels 1..=4, total <= [`MAX_SAMPLES`].
pub fn checked_len(dims: [usize; 4], channels: usize) -> Result<u64> {
    if !(1..=4).contains(&channels) {
        return Err(Error::param(format!(
            "channels must be 1..=4, got {channels}"
        )));
    }
    if let Some(k) = dims.iter().position(|&d| d == 0) {
        return Err(Error::param(format!("axis {k} has zero samples")));
    }
    // In u128, saturating: the message gives the true count when it fits
    // in u64 (u64::MAX, shown as an overflow, when it does not).
    let n = dims
        .iter()
        .fold(channels as u128, |n, &d| n.saturating_mul(d as u128));
    if n > MAX_SAMPLES as u128 {
        return Err(Error::Limit {
            what: "samples in a light field",
            value: u64::try_from(n).unwrap_or(u64::MAX),
            limit: MAX_SAMPLES,
        });
    }
    Ok(n as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::identity_op)] // the index formula is spelled out on purpose
    fn layout_is_c_order_with_interleaved_channels() {
        let dims = [2, 3, 4, 5];
        let n = 2 * 3 * 4 * 5 * 3;
        let lf =
            LightField::new(dims, 3, Samples::F32((0..n).map(|i| i as f32).collect())).unwrap();
        // Independent C-order index of (1,2,3,4,c=2).
        let expect = ((((1 * 3 + 2) * 4 + 3) * 5 + 4) * 3 + 2) as f32;
        assert_eq!(lf.get([1, 2, 3, 4], 2), expect);
        let mut out = [0.0; 3];
        lf.sample([1, 2, 3, 4], &mut out);
        assert_eq!(out[2], expect);
    }

    #[test]
    fn bad_sizes_are_errors() {
        assert!(LightField::zeros([0, 1, 1, 1], 1, SampleType::U8).is_err());
        assert!(LightField::zeros([1, 1, 1, 1], 5, SampleType::U8).is_err());
        assert!(LightField::zeros([1 << 20, 1 << 20, 1 << 20, 1], 1, SampleType::U8).is_err());
        assert!(LightField::new([2, 1, 1, 1], 1, Samples::U8(vec![0])).is_err());
        assert!(LightField::new([1, 1, 1, 1], 1, Samples::F32(vec![f32::NAN])).is_err());
    }

    #[test]
    fn geometry_maps_first_and_last_sample_centres() {
        let dims = [9, 9, 512, 512];
        let g = Geometry::default_for(dims);
        assert_eq!(g.coord(dims, 0, 0.0), -1.0);
        assert_eq!(g.coord(dims, 0, 8.0), 1.0);
        assert!((g.index(dims, 2, 0.0) - 255.5).abs() < 1e-12);
        let g1 = Geometry::default_for([1, 4, 4, 4]);
        assert_eq!(g1.index([1, 4, 4, 4], 0, 123.0), 0.0);
        assert!(g1.validate([1, 4, 4, 4]).is_ok());
    }
}
