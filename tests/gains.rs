//! Per-view gains (lfw §3.7): a field whose views differ in exposure
//! (vignetting) is coded divided by its gains and multiplied back; a field
//! whose views agree gets none, and its stream is what it was.

mod common;

use lfw::decode::Decoder;
use lfw::field::{LightField, Samples};
use lfw::stream::header::{Header, GAIN_ONE};
use lfw::stream::Limits;
use lfw::stream::{encode, EncodeOptions, Rate};

/// Waves that slide one pixel per view step (common::waves_u8) and the
/// same field with view `(a, b)` darkened by `1 - amount r^2` (`r` its
/// distance from the grid centre over the corner's), as u8.
fn scenes(dims: [usize; 4], amount: f64) -> (LightField, LightField, Vec<f64>) {
    let w = common::Waves {
        seed: 5,
        mean: 130.0,
        a: 60.0,
        a_view: 1.0,
        // Whole periods per 32-px view: sliding leaves every mean alone.
        a_freq: std::f64::consts::TAU * 2.0 / 32.0,
        b: 45.0,
        b_view: 1.0,
        b_freq: std::f64::consts::TAU * 3.0 / 32.0,
        noise: 3,
    };
    let lf = common::waves_u8(dims, 3, &w);
    let Samples::U8(v) = lf.samples() else {
        panic!("u8 scene")
    };
    let (cr, cc) = ((dims[0] - 1) as f64 / 2.0, (dims[1] - 1) as f64 / 2.0);
    let per_view = dims[2] * dims[3] * lf.channels();
    let gains: Vec<f64> = (0..dims[0] * dims[1])
        .map(|k| {
            let (a, b) = ((k / dims[1]) as f64, (k % dims[1]) as f64);
            1.0 - amount * ((a - cr).powi(2) + (b - cc).powi(2)) / (cr * cr + cc * cc)
        })
        .collect();
    let dark: Vec<u8> = v
        .iter()
        .enumerate()
        .map(|(i, &x)| (x as f64 * gains[i / per_view]).round() as u8)
        .collect();
    let dark = LightField::new(dims, lf.channels(), Samples::U8(dark)).unwrap();
    (lf, dark, gains)
}

fn psnr(a: &LightField, b: &LightField) -> f64 {
    lfw::metrics::compare(a, b).unwrap().psnr_rgb
}

const DIMS: [usize; 4] = [5, 5, 32, 32];

/// The default stream of `lf` at 1 bpp and its header.
fn stream(lf: &LightField) -> (Vec<u8>, Header) {
    let opts = EncodeOptions {
        rate: Rate::Bpp(1.0),
        ..EncodeOptions::default()
    };
    let bytes = encode(lf, &opts).unwrap().bytes;
    let h = Header::parse(&bytes, &Limits::default()).unwrap();
    (bytes, h)
}

#[test]
fn vignetted_views_get_their_gains_and_decode_through_every_door() {
    let dims = DIMS;
    let (_, dark, truth) = scenes(dims, 0.35);
    let (bytes, h) = stream(&dark);
    assert_eq!(h.view_gains.len(), 25, "a gain per view");
    assert_eq!(bytes[35], 3, "mode byte 3 (lfw §3.7)");
    // The estimate is the views' mean over the brightest's: within 3% of
    // the gains that darkened them (their rounding to u8).
    let top = truth.iter().copied().fold(0.0, f64::max);
    for (k, (&g, &t)) in h.view_gains.iter().zip(&truth).enumerate() {
        let g = g as f64 / GAIN_ONE as f64;
        assert!((g - t / top).abs() < 0.03, "view {k}: gain {g} against {t}");
    }
    // Every door gives the same bits: whole decode, regions, point queries.
    let dec = Decoder::new(&bytes).unwrap();
    let whole = dec.decode_field().unwrap();
    let values = dec.decode_values().unwrap();
    assert!(psnr(&dark, &whole) > 30.0, "{} dB", psnr(&dark, &whole));
    let Samples::U8(w) = whole.samples() else {
        panic!("u8 decode")
    };
    let c = whole.channels();
    let (lo, hi) = ([1, 3, 4, 0], [4, 5, 20, 32]);
    let region = Decoder::new(&bytes).unwrap().decode_region(lo, hi).unwrap();
    let Samples::U8(r) = region.samples() else {
        panic!("u8 region")
    };
    let mut at = 0;
    for a in lo[0]..hi[0] {
        for b in lo[1]..hi[1] {
            for y in lo[2]..hi[2] {
                for x in lo[3]..hi[3] {
                    let o = (((a * dims[1] + b) * dims[2] + y) * dims[3] + x) * c;
                    assert_eq!(&r[at..at + c], &w[o..o + c], "region at {:?}", [a, b, y, x]);
                    at += c;
                }
            }
        }
    }
    let q = Decoder::new(&bytes).unwrap();
    let mut out = vec![0f32; c];
    for (k, i) in [[0, 0, 0, 0], [4, 4, 31, 31], [2, 1, 17, 5], [0, 4, 9, 30]]
        .into_iter()
        .enumerate()
    {
        q.query(i, &mut out).unwrap();
        let o = (((i[0] * dims[1] + i[1]) * dims[2] + i[2]) * dims[3] + i[3]) * c;
        for ch in 0..c {
            assert_eq!(out[ch].to_bits(), values[o + ch].to_bits(), "query {k}");
        }
    }
}

#[test]
fn the_decoder_multiplies_the_gains_back() {
    // The same stream read with its gain table stripped (what a reader that
    // ignored the table would show: the corner views too bright).
    let (_, dark, _) = scenes(DIMS, 0.35);
    let (bytes, h) = stream(&dark);
    let with = Decoder::new(&bytes).unwrap().decode_field().unwrap();
    let mut plain = h.clone();
    plain.view_gains.clear();
    plain.version_minor = plain.embedded_minor();
    let head = plain.to_bytes();
    let mut stripped = head.clone();
    stripped.extend_from_slice(&bytes[h.len..]);
    let without = Decoder::new(&stripped).unwrap().decode_field().unwrap();
    assert!(
        psnr(&dark, &with) > psnr(&dark, &without) + 3.0,
        "gains {} dB, ignored {} dB",
        psnr(&dark, &with),
        psnr(&dark, &without)
    );
}

#[test]
fn views_that_agree_get_no_gains() {
    let (lf, _, _) = scenes(DIMS, 0.0);
    let (bytes, h) = stream(&lf);
    assert!(h.view_gains.is_empty());
    assert_eq!(bytes[35], 2);
}

#[test]
fn bad_gain_tables_are_errors() {
    let (_, dark, _) = scenes(DIMS, 0.35);
    let (bytes, h) = stream(&dark);
    // A gain of 0, resealed: refused.
    let mut zero = bytes.clone();
    let at = h.len - 4 - 2;
    zero[at..at + 2].copy_from_slice(&0u16.to_le_bytes());
    common::reseal(&mut zero, h.len);
    assert!(Header::parse(&zero, &Limits::default()).is_err());
    // Mode byte 3 in a 2.4 stream: refused as a 2.4 reader would.
    let mut old = bytes.clone();
    old[10..12].copy_from_slice(&4u16.to_le_bytes());
    common::reseal(&mut old, h.len);
    assert!(Header::parse(&old, &Limits::default()).is_err());
    // A table shorter than the views: the header cannot hold it.
    let mut short = h.clone();
    short.view_gains.truncate(3);
    let mut s = short.to_bytes();
    s.extend_from_slice(&bytes[h.len..]);
    assert!(Header::parse(&s, &Limits::default()).is_err());
}
