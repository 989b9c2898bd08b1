//! Quality metrics: MSE, PSNR over RGB, PSNR-Y and PSNR-YUV (BT.601 full
//! range), max error, per view; and bits per sample.
//!
//! All errors are computed in f64 on the samples as f32 in their native
//! range (crate docs), with the peak of the sample type
//! ([`SampleType::peak`](crate::SampleType::peak): 255, 65535, or 1.0 for float). Every figure of
//! the whole field comes from one sum of squared errors over all its
//! samples, not from an average of per-view figures.
//!
//! - `mse` and `psnr_rgb` use every stored value (all channels; for RGBA
//!   that includes alpha): `psnr = 10 log10(peak^2 / mse)`.
//! - For 3 or 4 channels the first three are R, G, B and are converted to
//!   Y, Cb (U), Cr (V) with the BT.601 full-range (JFIF) matrix
//!   `Y = 0.299 R + 0.587 G + 0.114 B`,
//!   `U = -0.168736 R - 0.331264 G + 0.5 B`,
//!   `V = 0.5 R - 0.418688 G - 0.081312 B` (offsets cancel in the
//!   differences), without rounding; each plane's PSNR uses the same peak.
//!   `psnr_yuv = (6 psnr_y + psnr_u + psnr_v) / 8`, the weighting that JPEG
//!   Pleno reports. For one channel these are `None` (JSON `null`).
//! - A PSNR of identical data is infinite: it prints as `inf` in text and
//!   is the JSON *string* `"inf"` (a number otherwise), so it cannot be
//!   mistaken for a missing value (`null`).

use crate::error::{Error, Result};
use crate::field::{LightField, Samples};
use rayon::prelude::*;
use serde::{Serialize, Serializer};

/// BT.601 full-range RGB -> YCbCr rows (JFIF).
const YUV: [[f64; 3]; 3] = [
    [0.299, 0.587, 0.114],
    [-0.168736, -0.331264, 0.5],
    [0.5, -0.418688, -0.081312],
];

/// The figures for a whole field (and optionally per view).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Metrics {
    /// Peak value used for every PSNR.
    pub peak: f64,
    /// Mean squared error over all values (all channels).
    pub mse: f64,
    /// PSNR in dB from `mse`.
    #[serde(serialize_with = "ser_psnr")]
    pub psnr_rgb: f64,
    /// PSNR of luma Y in dB (3 or 4 channels only).
    #[serde(serialize_with = "ser_psnr_opt")]
    pub psnr_y: Option<f64>,
    /// PSNR of Cb in dB (3 or 4 channels only).
    #[serde(serialize_with = "ser_psnr_opt")]
    pub psnr_u: Option<f64>,
    /// PSNR of Cr in dB (3 or 4 channels only).
    #[serde(serialize_with = "ser_psnr_opt")]
    pub psnr_v: Option<f64>,
    /// `(6 psnr_y + psnr_u + psnr_v) / 8` in dB (3 or 4 channels only).
    #[serde(serialize_with = "ser_psnr_opt")]
    pub psnr_yuv: Option<f64>,
    /// Largest absolute difference of any value.
    pub max_abs_error: f64,
    /// Per view in row-major camera order (`x1` then `x2`), when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub views: Option<Vec<ViewMetrics>>,
}

/// The figures of one view.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ViewMetrics {
    /// Camera row.
    pub x1: usize,
    /// Camera column.
    pub x2: usize,
    /// Mean squared error over the view's values.
    pub mse: f64,
    /// PSNR in dB from `mse`.
    #[serde(serialize_with = "ser_psnr")]
    pub psnr_rgb: f64,
    /// PSNR of luma in dB (3 or 4 channels only).
    #[serde(serialize_with = "ser_psnr_opt")]
    pub psnr_y: Option<f64>,
    /// PSNR-YUV in dB (3 or 4 channels only).
    #[serde(serialize_with = "ser_psnr_opt")]
    pub psnr_yuv: Option<f64>,
    /// Largest absolute difference in the view.
    pub max_abs_error: f64,
}

fn ser_psnr<S: Serializer>(v: &f64, s: S) -> std::result::Result<S::Ok, S::Error> {
    if v.is_infinite() && *v > 0.0 {
        s.serialize_str("inf")
    } else {
        s.serialize_f64(*v)
    }
}

fn ser_psnr_opt<S: Serializer>(v: &Option<f64>, s: S) -> std::result::Result<S::Ok, S::Error> {
    match v {
        Some(v) => ser_psnr(v, s),
        None => s.serialize_none(),
    }
}

/// PSNR in dB of a mean squared error: `10 log10(peak^2 / mse)`, infinite for 0.
pub fn psnr(mse: f64, peak: f64) -> f64 {
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (peak * peak / mse).log10()
    }
}

/// Bits per 4D sample: `8 * bytes / (N1 * N2 * N3 * N4)` (crate docs).
pub fn bpp(bytes: u64, dims: [usize; 4]) -> f64 {
    8.0 * bytes as f64 / dims.iter().map(|&d| d as f64).product::<f64>()
}

/// Sums of squared errors (all values, Y, U, V) and the max error.
#[derive(Clone, Copy, Default)]
struct Acc {
    sse: f64,
    yuv: [f64; 3],
    max: f64,
}

impl Acc {
    fn add(mut self, o: Acc) -> Acc {
        self.sse += o.sse;
        for k in 0..3 {
            self.yuv[k] += o.yuv[k];
        }
        self.max = self.max.max(o.max);
        self
    }
}

fn view_acc(a: &Samples, b: &Samples, range: std::ops::Range<usize>, channels: usize) -> Acc {
    match (a, b) {
        (Samples::U8(a), Samples::U8(b)) => acc(&a[range.clone()], &b[range], channels),
        (Samples::U16(a), Samples::U16(b)) => acc(&a[range.clone()], &b[range], channels),
        (Samples::F32(a), Samples::F32(b)) => acc(&a[range.clone()], &b[range], channels),
        // compare_with checks the types first.
        _ => Acc::default(),
    }
}

fn acc<T: Copy + Into<f64>>(a: &[T], b: &[T], channels: usize) -> Acc {
    let mut acc = Acc::default();
    for (pa, pb) in a.chunks_exact(channels).zip(b.chunks_exact(channels)) {
        let mut px = [0f64; 4];
        for (k, (&x, &y)) in pa.iter().zip(pb).enumerate() {
            let d = x.into() - y.into();
            acc.sse += d * d;
            acc.max = acc.max.max(d.abs());
            px[k] = d;
        }
        if channels >= 3 {
            for (k, row) in YUV.iter().enumerate() {
                let e = row[0] * px[0] + row[1] * px[1] + row[2] * px[2];
                acc.yuv[k] += e * e;
            }
        }
    }
    acc
}

/// Compares `a` (the reference) with `b` over the whole field.
pub fn compare(a: &LightField, b: &LightField) -> Result<Metrics> {
    compare_with(a, b, false)
}

/// [`compare`], with per-view figures in [`Metrics::views`] when `per_view`.
pub fn compare_with(a: &LightField, b: &LightField, per_view: bool) -> Result<Metrics> {
    if a.dims() != b.dims() || a.channels() != b.channels() {
        return Err(Error::param(format!(
            "cannot compare a {:?} x {} field with a {:?} x {} field",
            a.dims(),
            a.channels(),
            b.dims(),
            b.channels()
        )));
    }
    if a.sample_type() != b.sample_type() {
        return Err(Error::param(format!(
            "cannot compare {:?} samples with {:?} samples (their peaks differ)",
            a.sample_type(),
            b.sample_type()
        )));
    }
    let peak = a.sample_type().peak();
    let d = a.dims();
    let c = a.channels();
    let view_len = d[2] * d[3] * c;
    let accs: Vec<Acc> = (0..d[0] * d[1])
        .into_par_iter()
        .map(|v| {
            view_acc(
                a.samples(),
                b.samples(),
                v * view_len..(v + 1) * view_len,
                c,
            )
        })
        .collect();
    let total = accs.iter().fold(Acc::default(), |s, &x| s.add(x));
    let pixels = |views: usize| (views * d[2] * d[3]) as f64;
    let figures = |acc: &Acc, views: usize| {
        let n = pixels(views);
        let mse = acc.sse / (n * c as f64);
        let yuv = (c >= 3).then(|| acc.yuv.map(|s| psnr(s / n, peak)));
        (mse, yuv)
    };
    let (mse, yuv) = figures(&total, accs.len());
    let combine = |p: [f64; 3]| (6.0 * p[0] + p[1] + p[2]) / 8.0;
    let views = per_view.then(|| {
        accs.iter()
            .enumerate()
            .map(|(v, acc)| {
                let (mse, yuv) = figures(acc, 1);
                ViewMetrics {
                    x1: v / d[1],
                    x2: v % d[1],
                    mse,
                    psnr_rgb: psnr(mse, peak),
                    psnr_y: yuv.map(|p| p[0]),
                    psnr_yuv: yuv.map(combine),
                    max_abs_error: acc.max,
                }
            })
            .collect()
    });
    Ok(Metrics {
        peak,
        mse,
        psnr_rgb: psnr(mse, peak),
        psnr_y: yuv.map(|p| p[0]),
        psnr_u: yuv.map(|p| p[1]),
        psnr_v: yuv.map(|p| p[2]),
        psnr_yuv: yuv.map(combine),
        max_abs_error: total.max,
        views,
    })
}

/// Summary of one field: size, type and per-channel range and mean.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Stats {
    /// Samples per axis `[N1, N2, N3, N4]`.
    pub dims: [usize; 4],
    /// Channels per sample.
    pub channels: usize,
    /// Stored sample type.
    pub sample_type: crate::field::SampleType,
    /// Bytes of the samples in memory (and of a `.npy` file's data).
    pub bytes: u64,
    /// Smallest value per channel.
    pub min: Vec<f64>,
    /// Largest value per channel.
    pub max: Vec<f64>,
    /// Mean value per channel.
    pub mean: Vec<f64>,
}

/// Computes [`Stats`] of a field (views in parallel).
pub fn stats(field: &LightField) -> Stats {
    let d = field.dims();
    let c = field.channels();
    let view_len = d[2] * d[3] * c;
    let s = field.samples();
    let per_view: Vec<[[f64; 3]; 4]> = (0..d[0] * d[1])
        .into_par_iter()
        .map(|v| {
            let r = v * view_len..(v + 1) * view_len;
            match s {
                Samples::U8(x) => view_stats(&x[r], c),
                Samples::U16(x) => view_stats(&x[r], c),
                Samples::F32(x) => view_stats(&x[r], c),
            }
        })
        .collect();
    let mut min = vec![f64::INFINITY; c];
    let mut max = vec![f64::NEG_INFINITY; c];
    let mut sum = vec![0.0; c];
    for m in &per_view {
        for k in 0..c {
            min[k] = min[k].min(m[k][0]);
            max[k] = max[k].max(m[k][1]);
            sum[k] += m[k][2];
        }
    }
    let n = field.num_rays() as f64;
    Stats {
        dims: d,
        channels: c,
        sample_type: field.sample_type(),
        bytes: (s.len() * field.sample_type().bytes()) as u64,
        min,
        max,
        mean: sum.iter().map(|x| x / n).collect(),
    }
}

/// Per channel `[min, max, sum]` of one view.
fn view_stats<T: Copy + Into<f64>>(v: &[T], channels: usize) -> [[f64; 3]; 4] {
    let mut m = [[f64::INFINITY, f64::NEG_INFINITY, 0.0]; 4];
    for px in v.chunks_exact(channels) {
        for (k, &x) in px.iter().enumerate() {
            let x: f64 = x.into();
            m[k][0] = m[k][0].min(x);
            m[k][1] = m[k][1].max(x);
            m[k][2] += x;
        }
    }
    m
}
