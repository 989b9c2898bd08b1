//! The lfw side of the rate-distortion sweep, through the library API:
//! `lfw::stream::encode`, `lfw::decode::Decoder::decode_field`,
//! `lfw::metrics::compare`.
//!
//! Each lossy series runs a sweep of quantiser steps with the library's
//! default lossy settings (range-coded payloads, lfw §4.2a); one `-zstd`
//! series writes the same streams with zstd payloads for comparison.

use super::common::{quality, Point, Res, Views};
use lfw::field::{LightField, Samples};
use lfw::stream::{Coder, EncodeOptions, Rate};
use lfw::transform::Wavelet;
use std::time::Instant;

/// A lossy series: name, wavelets on the axis pairs `[x1x2, d1d2]`, payload
/// coder, disparity-compensated lifting (`None` = the encoder's estimate,
/// `Some([0, 0])` = off, so a whole-pixel shear), and quantiser steps, coarse
/// to fine (about 0.003 to 1 bpp on the shared fields).
type Series = (
    &'static str,
    [Wavelet; 2],
    Coder,
    Option<[f64; 2]>,
    &'static [f32],
);

/// Steps of the full sweeps.
const STEPS: &[f32] = &[512.0, 256.0, 128.0, 64.0, 32.0, 16.0, 8.0, 4.0, 2.0, 1.0];

/// The lossy series.
const SERIES: [Series; 5] = [
    (
        "lfw-97x97",
        [Wavelet::Cdf97, Wavelet::Cdf97],
        Coder::Range,
        None,
        STEPS,
    ),
    (
        "lfw-53x97",
        [Wavelet::Cdf53, Wavelet::Cdf97],
        Coder::Range,
        None,
        STEPS,
    ),
    (
        "lfw-53x97-shear",
        [Wavelet::Cdf53, Wavelet::Cdf97],
        Coder::Range,
        Some([0.0, 0.0]),
        STEPS,
    ),
    (
        "lfw-53x97-zstd",
        [Wavelet::Cdf53, Wavelet::Cdf97],
        Coder::Zstd,
        None,
        STEPS,
    ),
    (
        "lfw-haar",
        [Wavelet::Haar, Wavelet::Haar],
        Coder::Range,
        None,
        &[512.0, 128.0, 32.0, 8.0],
    ),
];

/// A series stops once a point exceeds this rate (finer steps cost the most
/// time and lie beyond the range compared).
const MAX_BPP: f64 = 1.0;

/// Encodes and decodes `views` with lfw at a sweep of settings.
pub fn run(views: &Views, quick: bool) -> Res<Vec<Point>> {
    let field = LightField::new(
        [views.rows, views.cols, views.h, views.w],
        3,
        Samples::U8(views.rgb.clone()),
    )
    .map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for (name, wavelets, coder, disparity, steps) in SERIES {
        let steps: &[f32] = if quick { &[64.0] } else { steps };
        for &step in steps {
            let opts = EncodeOptions {
                wavelets,
                rate: Rate::Step(step),
                coder,
                disparity,
                ..EncodeOptions::default()
            };
            let p = one(views, &field, name, &format!("step={step}"), &opts)?;
            let done = p.bpp > MAX_BPP;
            out.push(p);
            if done {
                break;
            }
        }
    }
    // Lossless: 5/3 with the reversible colour transform (the codec picks it).
    let opts = EncodeOptions {
        wavelets: [Wavelet::Cdf53; 2],
        rate: Rate::Lossless,
        ..EncodeOptions::default()
    };
    out.push(one(views, &field, "lfw-53", "lossless", &opts)?);
    Ok(out)
}

/// One setting: encode, decode, measure.
fn one(
    views: &Views,
    field: &LightField,
    name: &str,
    setting: &str,
    opts: &EncodeOptions,
) -> Res<Point> {
    let t = Instant::now();
    let enc = lfw::stream::encode(field, opts).map_err(|e| format!("{name} {setting}: {e}"))?;
    let enc_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let decoded = lfw::decode::Decoder::new(&enc.bytes)
        .and_then(|d| d.decode_field())
        .map_err(|e| format!("{name} {setting}: decode: {e}"))?;
    let dec_s = t.elapsed().as_secs_f64();
    let m = lfw::metrics::compare(field, &decoded).map_err(|e| e.to_string())?;
    let Samples::U8(dec) = decoded.samples() else {
        return Err(format!("{name} {setting}: decoded samples are not u8"));
    };
    // The tool's own metric code must agree with the library's.
    let q = quality(&views.rgb, dec)?;
    let lib_yuv = m.psnr_yuv.unwrap_or(f64::NAN);
    if !(q.psnr_yuv == lib_yuv || (q.psnr_yuv - lib_yuv).abs() < 1e-6) {
        return Err(format!(
            "{name} {setting}: PSNR-YUV {} (tool) != {lib_yuv} (lfw::metrics)",
            q.psnr_yuv
        ));
    }
    let mut p = Point::measure(
        views,
        name,
        setting,
        enc.bytes.len() as u64,
        dec,
        enc_s,
        dec_s,
    )?;
    p.psnr_rgb = m.psnr_rgb;
    eprintln!(
        "  {:<20} {:<10} {:>7.4} bpp  PSNR-YUV {:>7.3} dB",
        p.codec, p.setting, p.bpp, p.psnr_yuv
    );
    Ok(p)
}
