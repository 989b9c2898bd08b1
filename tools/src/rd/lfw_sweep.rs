//! The lfw side of the rate-distortion sweep, through the library API:
//! `lfw::stream::encode`, `lfw::decode::Decoder::decode_field`,
//! `lfw::metrics::compare`.
//!
//! Each lossy series runs a sweep of quantiser steps. Beside each stream as
//! the library writes it (zstd node payloads, lfw §4.2), a `+rc` point gives
//! the same stream with every chunk payload re-coded by the context-modelled
//! range coder (`lfw::stream::entropy::encode_nodes`, state reset per chunk):
//! the bytes are exact (chunk headers unchanged, every payload checked to
//! decode back to the same records), the PSNR is that of the zstd stream
//! (identical records), and the decode time adds the difference between the
//! single-thread times to decode all payloads with the range decoder and
//! with zstd (an upper bound where the library decodes chunks in parallel).

use super::common::{quality, Point, Res, Views};
use lfw::field::{LightField, Samples};
use lfw::stream::entropy::{decode_nodes, encode_nodes, ChunkShape};
use lfw::stream::{reader, EncodeOptions, Limits, Rate};
use lfw::transform::Wavelet;
use std::time::Instant;

/// The lossy series: name, wavelets on the axis pairs `[x1x2, d1d2]`, and
/// quantiser steps, coarse to fine (about 0.002 to 2 bpp on the shared fields).
const SERIES: [(&str, [Wavelet; 2], &[f32]); 2] = [
    (
        "lfw-53x97",
        [Wavelet::Cdf53, Wavelet::Cdf97],
        &[1024.0, 512.0, 256.0, 128.0, 64.0, 32.0, 16.0, 8.0, 4.0],
    ),
    (
        "lfw-haar",
        [Wavelet::Haar, Wavelet::Haar],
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
    for (name, wavelets, steps) in SERIES {
        let steps: &[f32] = if quick { &[64.0] } else { steps };
        for &step in steps {
            let opts = EncodeOptions {
                wavelets,
                rate: Rate::Step(step),
                ..EncodeOptions::default()
            };
            let pts = one(views, &field, name, &format!("step={step}"), &opts)?;
            let done = pts[0].bpp > MAX_BPP;
            out.extend(pts);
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
    out.extend(one(views, &field, "lfw-53", "lossless", &opts)?);
    Ok(out)
}

/// One setting: the stream as written, and the same stream with range-coded payloads.
fn one(
    views: &Views,
    field: &LightField,
    name: &str,
    setting: &str,
    opts: &EncodeOptions,
) -> Res<Vec<Point>> {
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
    let (rc_delta, t_zstd, t_rc) = recode(&enc.bytes)?;
    let mut rc = p.clone();
    rc.codec = format!("{name}+rc");
    rc.bytes = (p.bytes as i64 + rc_delta) as u64;
    rc.bpp = 8.0 * rc.bytes as f64 / views.pixels() as f64;
    rc.dec_s = p.dec_s + t_rc - t_zstd;
    eprintln!(
        "  {:<20} {:<10} {:>7.4} bpp  PSNR-YUV {:>7.3} dB  (+rc {:.4} bpp)",
        p.codec, p.setting, p.bpp, p.psnr_yuv, rc.bpp
    );
    Ok(vec![p, rc])
}

/// Re-codes every chunk payload of `bytes` with the range coder. Returns the
/// change in bytes, and the single-thread seconds to decode all payloads with
/// zstd (plus parsing the raw records) and with the range decoder.
fn recode(bytes: &[u8]) -> Res<(i64, f64, f64)> {
    let idx = reader::scan(bytes, &Limits::default(), false).map_err(|e| e.to_string())?;
    let header = &idx.header;
    let layout = header.layout();
    let mut coded = Vec::with_capacity(idx.chunks.len());
    let mut delta = 0i64;
    let t = Instant::now();
    let mut all = Vec::with_capacity(idx.chunks.len());
    for info in &idx.chunks {
        all.push(reader::decode_chunk(bytes, header, info).map_err(|e| e.to_string())?);
    }
    let t_zstd = t.elapsed().as_secs_f64();
    for (info, nodes) in idx.chunks.iter().zip(&all) {
        let shape = ChunkShape {
            level: info.header.level,
            channels: header.channels,
            split: layout.split_mask(info.header.level),
            root: info.header.first_node == 0,
        };
        let rc = encode_nodes(&shape, nodes).map_err(|e| e.to_string())?;
        delta += rc.len() as i64 - info.header.payload_len as i64;
        coded.push((shape, nodes.masks.len(), rc));
    }
    let t = Instant::now();
    let mut back = Vec::with_capacity(coded.len());
    for (shape, n, rc) in &coded {
        back.push(decode_nodes(rc, shape, *n, 0).map_err(|e| e.to_string())?);
    }
    let t_rc = t.elapsed().as_secs_f64();
    if back != all {
        return Err("range-coded payloads do not decode to the same records".into());
    }
    Ok((delta, t_zstd, t_rc))
}
