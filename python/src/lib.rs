//! Python bindings for lfw: `import lfw`.
//!
//! The compiled module is `lfw._lfw`; the package `lfw` (python/lfw/)
//! re-exports it. Arrays are NumPy arrays of shape `(N1, N2, N3, N4, C)` in
//! C order, the library's own layout (crate docs of `lfw`), so a decode hands
//! its buffer to NumPy without a copy. Every call that encodes, decodes or
//! renders releases the GIL while it works, and calls the same library
//! functions as the `lfw` command line tool.
#![deny(unsafe_code)]

use lfw::decode::Decoder;
use lfw::field::{LightField, RaySource, SampleType, Samples};
use lfw::optics::{Bench, Element};
use lfw::render::{render_f32, render_u8, Aa, Frame};
use lfw::stream::{Coder, EncodeOptions, Header, Rate};
use lfw::transform::Wavelet;
use numpy::ndarray::{Array, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyIndexError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

create_exception!(
    _lfw,
    LfwError,
    PyException,
    "An error from lfw (bad input, a damaged stream, a bad bench): the message is the library's."
);

/// A library error as a Python [`LfwError`] with the same message.
fn err(e: lfw::Error) -> PyErr {
    LfwError::new_err(e.to_string())
}

/// A parameter error raised as [`LfwError`].
fn param(msg: impl Into<String>) -> PyErr {
    err(lfw::Error::param(msg))
}

/// A JSON value (from serde) as the matching Python object.
fn to_py(py: Python<'_>, v: &serde_json::Value) -> PyResult<PyObject> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None(),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any().unbind(),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any().unbind(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any().unbind(),
            _ => n
                .as_f64()
                .unwrap_or(f64::NAN)
                .into_pyobject(py)?
                .into_any()
                .unbind(),
        },
        // serde writes non-finite floats as strings ("inf") in lfw's reports.
        Value::String(s) => s.into_pyobject(py)?.into_any().unbind(),
        Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any().unbind()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, to_py(py, x)?)?;
            }
            d.into_any().unbind()
        }
    })
}

/// Anything serde can write, as a Python dict/list/number.
fn serde_to_py<T: serde::Serialize>(py: Python<'_>, v: &T) -> PyResult<PyObject> {
    let j = serde_json::to_value(v).map_err(|e| param(format!("serialising: {e}")))?;
    to_py(py, &j)
}

/// NumPy dtype name of a sample type.
fn dtype_name(t: SampleType) -> &'static str {
    match t {
        SampleType::U8 => "uint8",
        SampleType::U16 => "uint16",
        SampleType::F32 => "float32",
    }
}

/// Samples as a NumPy array of `shape`, moving the buffer (no copy).
fn samples_to_numpy(py: Python<'_>, s: Samples, shape: Vec<usize>) -> PyResult<PyObject> {
    fn arr<T: numpy::Element>(py: Python<'_>, v: Vec<T>, shape: Vec<usize>) -> PyResult<PyObject> {
        let a = Array::from_shape_vec(IxDyn(&shape), v)
            .map_err(|e| param(format!("array shape {shape:?}: {e}")))?;
        Ok(a.into_pyarray(py).into_any().unbind())
    }
    match s {
        Samples::U8(v) => arr(py, v, shape),
        Samples::U16(v) => arr(py, v, shape),
        Samples::F32(v) => arr(py, v, shape),
    }
}

/// A field as an array `(N1, N2, N3, N4, C)`.
fn field_to_numpy(py: Python<'_>, lf: LightField) -> PyResult<PyObject> {
    let d = lf.dims();
    let shape = vec![d[0], d[1], d[2], d[3], lf.channels()];
    samples_to_numpy(py, lf.into_samples(), shape)
}

/// The values of a NumPy array of `T` in C order (one copy).
fn array_values<T: numpy::Element + Copy>(a: &Bound<'_, PyArrayDyn<T>>) -> Vec<T> {
    let ro = a.readonly();
    match ro.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => ro.as_array().iter().copied().collect(),
    }
}

/// A NumPy array `(N1, N2, N3, N4)` or `(N1, N2, N3, N4, C)` of uint8,
/// uint16 or float32 as a light field (default geometry).
fn field_from_numpy(a: &Bound<'_, PyUntypedArray>) -> PyResult<LightField> {
    let shape = a.shape().to_vec();
    let (dims, channels) = match shape.len() {
        4 => ([shape[0], shape[1], shape[2], shape[3]], 1),
        5 => ([shape[0], shape[1], shape[2], shape[3]], shape[4]),
        n => {
            return Err(param(format!(
                "a light field array has shape (N1, N2, N3, N4) or (N1, N2, N3, N4, C), got {n} dimensions"
            )))
        }
    };
    let samples = if let Ok(x) = a.as_any().downcast::<PyArrayDyn<u8>>() {
        Samples::U8(array_values(x))
    } else if let Ok(x) = a.as_any().downcast::<PyArrayDyn<u16>>() {
        Samples::U16(array_values(x))
    } else if let Ok(x) = a.as_any().downcast::<PyArrayDyn<f32>>() {
        Samples::F32(array_values(x))
    } else {
        return Err(PyTypeError::new_err(format!(
            "light field samples must be uint8, uint16 or float32, got {} (use .astype)",
            a.dtype()
        )));
    };
    LightField::new(dims, channels, samples).map_err(err)
}

/// A field from an array, or from a spec string / path the CLI accepts
/// (`.npy`, a folder of views, `synth:SCENE[@N1,N2,N3,N4]`).
fn load_field(py: Python<'_>, source: &Bound<'_, PyAny>) -> PyResult<LightField> {
    if let Ok(a) = source.downcast::<PyUntypedArray>() {
        return field_from_numpy(a);
    }
    let spec = spec_string(source)?;
    py.allow_threads(|| lfw::field::open(&spec)).map_err(err)
}

/// A `str` or `os.PathLike` as a string.
fn spec_string(source: &Bound<'_, PyAny>) -> PyResult<String> {
    if let Ok(s) = source.extract::<String>() {
        return Ok(s);
    }
    let p: PathBuf = source.extract().map_err(|_| {
        PyTypeError::new_err(format!(
            "expected a NumPy array, a path or a spec string, got {}",
            source
                .get_type()
                .name()
                .map_or("?".into(), |n| n.to_string())
        ))
    })?;
    p.to_str()
        .map(str::to_owned)
        .ok_or_else(|| param(format!("path {} is not UTF-8", p.display())))
}

/// `haar`, `cdf53`, `cdf97` or a pair `x1x2,d1d2` (as `lfw encode --wavelet`).
fn parse_wavelets(s: &str) -> PyResult<[Wavelet; 2]> {
    let one = |w: &str| match w.trim() {
        "haar" => Ok(Wavelet::Haar),
        "cdf53" | "5/3" => Ok(Wavelet::Cdf53),
        "cdf97" | "9/7" => Ok(Wavelet::Cdf97),
        o => Err(param(format!("unknown wavelet '{o}' (haar, cdf53, cdf97)"))),
    };
    match s.split_once(',') {
        Some((a, b)) => Ok([one(a)?, one(b)?]),
        None => one(s).map(|w| [w, w]),
    }
}

/// `lfw.encode`: see python/lfw/__init__.pyi.
#[pyfunction]
#[pyo3(signature = (source, out=None, *, bpp=None, psnr=None, quality=None, step=None,
                    lossless=false, wavelet=None, coder=None, layers=1, disparity=None))]
#[allow(clippy::too_many_arguments)]
fn encode(
    py: Python<'_>,
    source: &Bound<'_, PyAny>,
    out: Option<PathBuf>,
    bpp: Option<f64>,
    psnr: Option<f64>,
    quality: Option<u8>,
    step: Option<f32>,
    lossless: bool,
    wavelet: Option<String>,
    coder: Option<String>,
    layers: usize,
    disparity: Option<(f64, f64)>,
) -> PyResult<PyObject> {
    let set = [
        bpp.is_some(),
        psnr.is_some(),
        quality.is_some(),
        step.is_some(),
        lossless,
    ];
    if set.iter().filter(|&&b| b).count() > 1 {
        return Err(param(
            "give at most one of bpp, psnr, quality, step and lossless",
        ));
    }
    let rate = match (bpp, psnr, quality, step) {
        _ if lossless => Rate::Lossless,
        (Some(b), ..) => Rate::Bpp(b),
        (_, Some(p), ..) => Rate::Psnr(p),
        (_, _, Some(q), _) => Rate::Quality(q),
        (.., Some(s)) => Rate::Step(s),
        _ => Rate::Quality(75),
    };
    let defaults = EncodeOptions::default();
    let wavelets = match (&wavelet, lossless) {
        (Some(w), _) => parse_wavelets(w)?,
        (None, true) => [Wavelet::Cdf53; 2],
        (None, false) => defaults.wavelets,
    };
    let coder = match coder.as_deref() {
        None => defaults.coder,
        Some("embedded") => Coder::Embedded,
        Some("range") => Coder::Range,
        Some("zstd") => Coder::Zstd,
        Some(o) => {
            return Err(param(format!(
                "unknown coder '{o}' (embedded, range, zstd)"
            )))
        }
    };
    let opts = EncodeOptions {
        wavelets,
        rate,
        coder,
        layers,
        disparity: disparity.map(|(a, b)| [a, b]),
        ..defaults
    };
    let field = load_field(py, source)?;
    // Lossless without a wavelet: the data picks the pixel-axis one, as
    // `lfw encode --lossless` does.
    let pick = lossless && wavelet.is_none();
    let enc = py
        .allow_threads(|| {
            if pick {
                lfw::stream::encode_lossless(&field, &opts)
            } else {
                lfw::stream::encode(&field, &opts)
            }
        })
        .map_err(err)?;
    match out {
        None => Ok(PyBytes::new(py, &enc.bytes).into_any().unbind()),
        Some(path) => {
            py.allow_threads(|| std::fs::write(&path, &enc.bytes))
                .map_err(|e| err(lfw::Error::io(&path, e)))?;
            serde_to_py(py, &enc.stats)
        }
    }
}

/// An opened `.lfw` stream, or a prefix of one.
#[pyclass(module = "lfw", frozen)]
struct Stream {
    /// The bytes the stream was opened from (shared by its prefixes).
    bytes: Arc<Vec<u8>>,
    /// How many of them this object decodes.
    len: usize,
    decoder: Decoder,
    /// The whole field, decoded on the first render or sample of a stream
    /// whose per-ray queries are slow (CDF axes), as `lfw render` does.
    field: OnceLock<LightField>,
}

/// A version 1 Haar stream: per-ray queries walk one chain (lfw §6.2), so
/// renders sample the decoder; others render from a whole decode (the
/// choice of `lfw render`, src/cli/progressive.rs `Opened`).
fn is_haar(h: &Header) -> bool {
    h.wavelets == [Wavelet::Haar; 2] && !h.embedded()
}

impl Stream {
    fn from_bytes(py: Python<'_>, bytes: Arc<Vec<u8>>, len: usize) -> PyResult<Stream> {
        let b = Arc::clone(&bytes);
        let decoder = py.allow_threads(|| Decoder::new(&b[..len])).map_err(err)?;
        Ok(Stream {
            bytes,
            len,
            decoder,
            field: OnceLock::new(),
        })
    }

    /// Calls `f` with the fastest random-access source over the stream.
    fn with_rays<R>(&self, f: impl FnOnce(&dyn RaySource) -> lfw::Result<R>) -> lfw::Result<R> {
        if is_haar(self.decoder.header()) {
            return f(&self.decoder);
        }
        if self.field.get().is_none() {
            let lf = self.decoder.decode_field()?;
            let _ = self.field.set(lf);
        }
        match self.field.get() {
            Some(lf) => f(lf),
            None => Err(lfw::Error::param("the decoded field is missing")),
        }
    }

    fn sample_type(&self) -> SampleType {
        self.decoder.header().sample_type
    }
}

#[pymethods]
impl Stream {
    /// `(N1, N2, N3, N4, C)`.
    #[getter]
    fn shape(&self) -> (usize, usize, usize, usize, usize) {
        let h = self.decoder.header();
        let d = h.dims;
        (d[0], d[1], d[2], d[3], h.channels)
    }

    /// NumPy dtype name of the samples (`uint8`, `uint16`, `float32`).
    #[getter]
    fn dtype(&self) -> &'static str {
        dtype_name(self.sample_type())
    }

    /// The stream header as a dict (formats/lfw.md §3).
    #[getter]
    fn header(&self, py: Python<'_>) -> PyResult<PyObject> {
        serde_to_py(py, self.decoder.header())
    }

    /// What the decoder used: bytes, chunks, nodes, whether complete.
    #[getter]
    fn usage(&self, py: Python<'_>) -> PyResult<PyObject> {
        serde_to_py(py, self.decoder.usage())
    }

    /// Bytes this object was opened on (the prefix length).
    #[getter]
    fn nbytes(&self) -> usize {
        self.len
    }

    /// The stream bytes this object decodes.
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.bytes[..self.len])
    }

    /// The whole field, `(N1, N2, N3, N4, C)` in the original dtype.
    fn decode(&self, py: Python<'_>) -> PyResult<PyObject> {
        let lf = match self.field.get() {
            Some(lf) => lf.clone(),
            None => py
                .allow_threads(|| self.decoder.decode_field())
                .map_err(err)?,
        };
        field_to_numpy(py, lf)
    }

    /// The box `lo..hi` (half-open per axis, 4 indices each) as an array.
    fn region(&self, py: Python<'_>, lo: [usize; 4], hi: [usize; 4]) -> PyResult<PyObject> {
        let h = self.decoder.header();
        let region_ok = h.wavelets == [Wavelet::Haar; 2] || h.compensated() || h.embedded();
        let lf = py
            .allow_threads(|| {
                if region_ok {
                    return self.decoder.decode_region(lo, hi);
                }
                // Version 1 CDF streams: crop a whole decode.
                let d = h.dims;
                if (0..4).any(|k| lo[k] >= hi[k] || hi[k] > d[k]) {
                    return Err(lfw::Error::param(format!(
                        "bad region {lo:?}..{hi:?} for dims {d:?}"
                    )));
                }
                self.with_rays(|src| crop(src, h.sample_type, lo, hi))
            })
            .map_err(err)?;
        field_to_numpy(py, lf)
    }

    /// Point queries: `idx` is an `(N, 4)` integer array of sample indices;
    /// returns `(N, C)` values in the stream's dtype (as `decode()` would).
    fn sample(&self, py: Python<'_>, idx: &Bound<'_, PyAny>) -> PyResult<PyObject> {
        let np = py.import("numpy")?;
        let a = np.call_method1("ascontiguousarray", (idx, "int64"))?;
        let a = a.downcast::<PyArrayDyn<i64>>()?;
        let shape = a.shape().to_vec();
        if shape.len() != 2 || shape[1] != 4 {
            return Err(PyValueError::new_err(format!(
                "sample() takes an (N, 4) array of indices, got shape {shape:?}"
            )));
        }
        let flat = array_values(a);
        let h = self.decoder.header();
        let (d, c) = (h.dims, h.channels);
        let mut idx = Vec::with_capacity(shape[0]);
        for (n, q) in flat.chunks_exact(4).enumerate() {
            let mut i = [0usize; 4];
            for k in 0..4 {
                if q[k] < 0 || q[k] as u64 >= d[k] as u64 {
                    return Err(PyIndexError::new_err(format!(
                        "index {n}: {q:?} is outside the dims {d:?}"
                    )));
                }
                i[k] = q[k] as usize;
            }
            idx.push(i);
        }
        let ty = self.sample_type();
        // The source renders use: the decoder's queries for a Haar stream,
        // else the whole decode (made once, kept), so that the values equal
        // decode()'s exactly.
        let samples = py
            .allow_threads(|| {
                let mut out = vec![0f32; idx.len() * c];
                self.with_rays(|src| {
                    for (o, &i) in out.chunks_mut(c).zip(&idx) {
                        src.sample(i, o);
                    }
                    Ok(())
                })?;
                Ok(Samples::from_f32(ty, &out))
            })
            .map_err(err)?;
        samples_to_numpy(py, samples, vec![idx.len(), c])
    }

    /// A new stream object decoding only the first `nbytes` bytes.
    fn prefix(&self, py: Python<'_>, nbytes: usize) -> PyResult<Stream> {
        if nbytes > self.len {
            return Err(param(format!(
                "prefix of {nbytes} bytes is longer than the {} bytes opened",
                self.len
            )));
        }
        Stream::from_bytes(py, Arc::clone(&self.bytes), nbytes)
    }

    fn __len__(&self) -> usize {
        self.len
    }

    fn __repr__(&self) -> String {
        let s = self.shape();
        format!(
            "lfw.Stream(shape={s:?}, dtype={}, nbytes={}, used={})",
            self.dtype(),
            self.len,
            self.decoder.usage().bytes
        )
    }
}

/// The box `lo..hi` of a source as a field, rounded to `ty`.
fn crop(
    src: &dyn RaySource,
    ty: SampleType,
    lo: [usize; 4],
    hi: [usize; 4],
) -> lfw::Result<LightField> {
    let c = src.channels();
    let rd = [0, 1, 2, 3].map(|k| hi[k] - lo[k]);
    let mut out = vec![0f32; rd.iter().product::<usize>() * c];
    let mut o = out.chunks_mut(c);
    for i0 in lo[0]..hi[0] {
        for i1 in lo[1]..hi[1] {
            for i2 in lo[2]..hi[2] {
                for i3 in lo[3]..hi[3] {
                    if let Some(px) = o.next() {
                        src.sample([i0, i1, i2, i3], px);
                    }
                }
            }
        }
    }
    LightField::new(rd, c, Samples::from_f32(ty, &out))
}

/// `lfw.load`: a light field as an array `(N1, N2, N3, N4, C)` from a
/// `.npy` file, a folder of views or `synth:SCENE[@N1,N2,N3,N4]`.
#[pyfunction]
fn load(py: Python<'_>, source: &Bound<'_, PyAny>) -> PyResult<PyObject> {
    let lf = load_field(py, source)?;
    field_to_numpy(py, lf)
}

/// `lfw.open`: a stream from a path or from bytes.
#[pyfunction]
fn open(py: Python<'_>, source: &Bound<'_, PyAny>) -> PyResult<Stream> {
    let bytes: Vec<u8> = if let Ok(b) = source.downcast::<PyBytes>() {
        b.as_bytes().to_vec()
    } else if let (false, Ok(v)) = (
        source.extract::<String>().is_ok(),
        source.extract::<Vec<u8>>(),
    ) {
        v
    } else {
        let path: PathBuf = source
            .extract()
            .map_err(|_| PyTypeError::new_err("lfw.open takes a path or the stream's bytes"))?;
        py.allow_threads(|| std::fs::read(&path).map_err(|e| lfw::Error::io(&path, e)))
            .map_err(err)?
    };
    let len = bytes.len();
    Stream::from_bytes(py, Arc::new(bytes), len)
}

/// A bench from a path to a TOML file or from TOML text.
fn load_bench(bench: &Bound<'_, PyAny>) -> PyResult<Bench> {
    let text = spec_string(bench)?;
    let path = std::path::Path::new(&text);
    if !text.contains('\n') && path.is_file() {
        Bench::from_path(path).map_err(err)
    } else if text.contains('[') || text.contains('=') {
        Bench::from_toml_str(&text).map_err(err)
    } else {
        Err(err(lfw::Error::param(format!(
            "bench {text}: no such file (give a path to a TOML file or the TOML text)"
        ))))
    }
}

/// The bench with `focus_depth` / `focus_disparity` applied, as `lfw
/// render --focus-depth / --focus-disparity` does.
fn focus(
    bench: Bench,
    disparity: Option<f64>,
    depth: Option<f64>,
    src: &dyn RaySource,
) -> lfw::Result<Bench> {
    let z =
        match (disparity, depth) {
            (None, None) => return Ok(bench),
            (Some(_), Some(_)) => {
                return Err(lfw::Error::param(
                    "give focus_disparity or focus_depth, not both",
                ))
            }
            (Some(d), None) => {
                let g = bench
                    .field
                    .map_or_else(|| src.geometry(), |p| lfw::Geometry { lo: p.lo, hi: p.hi });
                lfw::optics::depth_of_disparity(&g, src.dims(), d)?
            }
            (None, Some(0.0)) => return Err(lfw::Error::param(
                "focus_depth 0 is the light field plane itself: every disparity is infinite there",
            )),
            (None, Some(z)) => z,
        };
    let b = bench.with_focus_depth(z)?;
    debug_assert!(matches!(b.elements[0], Element::Transport { .. }));
    Ok(b)
}

/// What `render` draws from.
enum Source {
    Field(LightField),
    Stream(Py<Stream>),
}

/// `lfw.render`: see python/lfw/__init__.pyi.
#[pyfunction]
#[pyo3(signature = (source, bench, *, size=None, aa=None, aperture=None,
                    aperture_samples=None, focus_disparity=None, focus_depth=None))]
#[allow(clippy::too_many_arguments)]
fn render(
    py: Python<'_>,
    source: &Bound<'_, PyAny>,
    bench: &Bound<'_, PyAny>,
    size: Option<(usize, usize)>,
    aa: Option<String>,
    aperture: Option<f64>,
    aperture_samples: Option<usize>,
    focus_disparity: Option<f64>,
    focus_depth: Option<f64>,
) -> PyResult<PyObject> {
    let mut b = load_bench(bench)?;
    if let Some((w, h)) = size {
        b = b.with_pixels(w, h).map_err(err)?;
    }
    if let Some(a) = aa.as_deref() {
        b.sampling.aa = match a {
            "none" => Aa::None,
            "bilinear" => Aa::Bilinear,
            o => return Err(param(format!("unknown aa '{o}' (none, bilinear)"))),
        };
    }
    if let Some(a) = aperture {
        b.sampling.aperture = a;
    }
    if let Some(n) = aperture_samples {
        b.sampling.aperture_samples = n;
    }
    b.validate().map_err(err)?;
    // A stream (object, bytes or a .lfw path) or a field (array or spec).
    let src = if let Ok(s) = source.downcast::<Stream>() {
        Source::Stream(s.clone().unbind())
    } else if source.downcast::<PyBytes>().is_ok() {
        Source::Stream(Py::new(py, open(py, source)?)?)
    } else if let Ok(s) = spec_string(source) {
        if s.ends_with(".lfw") {
            Source::Stream(Py::new(py, open(py, source)?)?)
        } else {
            Source::Field(load_field(py, source)?)
        }
    } else {
        Source::Field(load_field(py, source)?)
    };
    let run = |rays: &dyn RaySource, ty: SampleType| -> lfw::Result<(Samples, Frame)> {
        let b = focus(b.clone(), focus_disparity, focus_depth, rays)?;
        let fr = b.frame()?;
        let n = fr.width * fr.height * rays.channels();
        let (samples, st) = if ty == SampleType::U8 {
            let mut out = vec![0u8; n];
            let st = render_u8(rays, &fr, &mut out)?;
            (Samples::U8(out), st)
        } else {
            let mut out = vec![0f32; n];
            let st = render_f32(rays, &fr, &mut out)?;
            (Samples::F32(out), st)
        };
        st.require_hits()?;
        Ok((samples, fr))
    };
    let (samples, fr, c) = match &src {
        Source::Field(lf) => {
            let (s, fr) = py
                .allow_threads(|| run(lf, lf.sample_type()))
                .map_err(err)?;
            (s, fr, lf.channels())
        }
        Source::Stream(s) => {
            let s = s.get();
            let (r, fr) = py
                .allow_threads(|| s.with_rays(|rays| run(rays, s.sample_type())))
                .map_err(err)?;
            (r, fr, s.decoder.header().channels)
        }
    };
    samples_to_numpy(py, samples, vec![fr.height, fr.width, c])
}

/// The compiled part of the `lfw` package.
#[pymodule]
fn _lfw(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("LfwError", m.py().get_type::<LfwError>())?;
    m.add_class::<Stream>()?;
    m.add_function(wrap_pyfunction!(encode, m)?)?;
    m.add_function(wrap_pyfunction!(open, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
