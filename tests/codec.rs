//! End-to-end tests of the codec: encode -> bytes -> Decoder.

mod common;

use common::mse;
use lfw::decode::{DecodeOptions, Decoder};
use lfw::field::{LightField, Samples};
use lfw::stream::{encode, EncodeOptions, Rate};
use lfw::Error;

/// Synthetic scenes computed here from their definitions.
fn scene(name: &str, dims: [usize; 4], c: usize, peak: f64) -> Vec<f64> {
    let n: usize = dims.iter().product();
    let mut rng = common::Rng(0x9e37_79b9_7f4a_7c15);
    let mut v = Vec::with_capacity(n * c);
    for i in 0..n {
        let t = lfw_unravel(i, dims);
        for ch in 0..c {
            let x = match name {
                "constant" => 0.3 + 0.1 * ch as f64,
                "impulse" => {
                    if t == [dims[0] / 2, dims[1] / 2, dims[2] / 2, dims[3] / 2] {
                        1.0
                    } else {
                        0.0
                    }
                }
                "checker" => ((t[0] + t[1] + t[2] + t[3] + ch) % 2) as f64,
                "noise" => (rng.next() % 1000) as f64 / 999.0,
                "ramp" => {
                    (t[0] + 2 * t[1] + 3 * t[2] + 4 * t[3]) as f64
                        / (dims[0] + 2 * dims[1] + 3 * dims[2] + 4 * dims[3]) as f64
                }
                "smooth" => {
                    0.5 + 0.4
                        * ((t[2] as f64 * 0.3 + ch as f64).sin()
                            * (t[3] as f64 * 0.2 + t[0] as f64 * 0.1).cos())
                }
                _ => unreachable!(),
            };
            v.push(x * peak);
        }
    }
    v
}

fn lfw_unravel(mut i: usize, d: [usize; 4]) -> [usize; 4] {
    let t3 = i % d[3];
    i /= d[3];
    let t2 = i % d[2];
    i /= d[2];
    [i / d[1], i % d[1], t2, t3]
}

fn field_u8(name: &str, dims: [usize; 4], c: usize) -> LightField {
    let v = scene(name, dims, c, 255.0);
    LightField::new(
        dims,
        c,
        Samples::U8(v.iter().map(|x| x.round() as u8).collect()),
    )
    .unwrap()
}

fn field_u16(name: &str, dims: [usize; 4], c: usize) -> LightField {
    let v = scene(name, dims, c, 65535.0);
    LightField::new(
        dims,
        c,
        Samples::U16(v.iter().map(|x| x.round() as u16).collect()),
    )
    .unwrap()
}

fn opts(rate: Rate) -> EncodeOptions {
    EncodeOptions {
        rate,
        // Small chunks, so that streams here have many.
        chunk_nodes: 7,
        ..EncodeOptions::haar_tree()
    }
}

const SCENES: [&str; 6] = ["constant", "impulse", "checker", "noise", "ramp", "smooth"];

#[test]
fn lossless_round_trip_is_bit_exact() {
    let cases: Vec<(LightField, &str)> = SCENES
        .iter()
        .map(|s| (field_u8(s, [4, 5, 6, 7], 3), *s))
        .chain([
            (field_u8("noise", [3, 5, 7, 11], 3), "odd rgb"),
            (field_u8("smooth", [3, 5, 7, 11], 1), "odd grey"),
            (field_u8("noise", [1, 9, 1, 13], 3), "1xNx1xN"),
            (field_u8("ramp", [1, 1, 1, 1], 3), "single sample"),
            (field_u8("noise", [2, 3, 4, 5], 2), "two channels"),
            (field_u8("noise", [2, 3, 4, 5], 4), "rgba"),
            (field_u16("noise", [3, 4, 5, 6], 3), "16-bit noise"),
            (field_u16("smooth", [5, 3, 8, 9], 1), "16-bit smooth"),
        ])
        .collect();
    for (lf, what) in cases {
        let enc = encode(&lf, &opts(Rate::Lossless)).unwrap();
        let dec = Decoder::new(&enc.bytes).unwrap();
        assert!(dec.usage().complete, "{what}");
        let back = dec.decode_field().unwrap();
        assert_eq!(back.samples(), lf.samples(), "{what}: full decode");
        // Point queries are bit-exact too.
        let mut out = [0f32; 4];
        let d = lf.dims();
        let mut rng = common::Rng(7);
        for _ in 0..200 {
            let i = [0, 1, 2, 3].map(|k| rng.below(d[k]));
            dec.query(i, &mut out).unwrap();
            for (ch, &o) in out.iter().enumerate().take(lf.channels()) {
                assert_eq!(o, lf.get(i, ch), "{what}: query {i:?} ch {ch}");
            }
        }
    }
}

/// Squared Frobenius norm of the inverse BT.601 YCbCr matrix of lfw §3.2
/// (colour 3: `R = Y + 1.402 Cr`, `G = Y - 0.344136 Cb - 0.714136 Cr`,
/// `B = Y + 1.772 Cb`): an error `e` of the coded `(Y, Cb, Cr)` is an RGB
/// error of squared norm at most this times `|e|^2`.
const YCC_INV_F2: f64 =
    3.0 + 1.402 * 1.402 + 0.344136 * 0.344136 + 0.714136 * 0.714136 + 1.772 * 1.772;

/// Bound on the RGB MSE of a lossy Haar stream of a 3-channel field: every
/// coefficient of channel `c` is off by less than its step `Δ_c / w` (lfw
/// §3.3, `w >= w_min`), Haar synthesis functions are orthogonal with norm
/// at most 1, so channel `c` has MSE below `(Δ_c / w_min)^2`, and the
/// inverse colour adds at most the factor [`YCC_INV_F2`] (the RGB MSE
/// averages 3 channels).
fn haar_mse_bound(enc: &lfw::stream::Encoded, dims: [usize; 4]) -> f64 {
    let w = lfw::quant::subband_weights(dims, [lfw::transform::Wavelet::Haar; 2]);
    let w_min = w[1..].iter().flatten().fold(1f32, |a, &b| a.min(b)) as f64;
    let sum: f64 = enc
        .stats
        .steps
        .iter()
        .map(|&d| (d as f64 / w_min).powi(2))
        .sum();
    YCC_INV_F2 * sum / 3.0
}

/// The coefficient errors bound the sample errors ([`haar_mse_bound`]);
/// clamping to the sample range only brings values closer to the (in-range)
/// original.
#[test]
fn lossy_error_is_bounded_by_the_step() {
    for name in ["noise", "smooth", "checker"] {
        for dims in [[4, 5, 6, 7], [3, 5, 7, 11], [2, 4, 8, 8]] {
            let lf = field_u8(name, dims, 3);
            for step in [0.5f32, 2.0, 9.0, 40.0] {
                let enc = encode(&lf, &opts(Rate::Step(step))).unwrap();
                assert_eq!(enc.stats.steps[0], step);
                let dec = Decoder::new(&enc.bytes).unwrap();
                let v = dec.decode_values().unwrap();
                let m = mse(&v, &lf);
                let bound = haar_mse_bound(&enc, dims);
                assert!(
                    m < bound,
                    "{name} {dims:?} step {step}: mse {m} bound {bound}"
                );
                // The rounded field adds at most the rounding error 0.5 per sample.
                let f = dec.decode_field().unwrap();
                let mr = mse(&f.samples().to_f32(), &lf);
                assert!(mr.sqrt() < m.sqrt() + 0.5 + 1e-9, "{name} rounded mse {mr}");
            }
        }
    }
}

#[test]
fn finer_steps_give_smaller_errors_and_bigger_streams() {
    let lf = field_u8("smooth", [6, 6, 10, 10], 3);
    let mut last = (0usize, f64::INFINITY);
    for step in [64.0f32, 16.0, 4.0, 1.0] {
        let enc = encode(&lf, &opts(Rate::Step(step))).unwrap();
        let v = Decoder::new(&enc.bytes).unwrap().decode_values().unwrap();
        let m = mse(&v, &lf);
        assert!(enc.bytes.len() > last.0 && m < last.1, "step {step}");
        last = (enc.bytes.len(), m);
    }
}

#[test]
fn point_query_equals_full_decode() {
    for (lf, step) in [
        (field_u8("smooth", [5, 6, 9, 8], 3), 3.0f32),
        (field_u8("noise", [3, 5, 7, 11], 1), 20.0),
        (field_u16("smooth", [4, 4, 6, 6], 3), 100.0),
        (field_u8("checker", [1, 8, 1, 16], 3), 0.7),
    ] {
        let enc = encode(&lf, &opts(Rate::Step(step))).unwrap();
        let dec = Decoder::new(&enc.bytes).unwrap();
        let full = dec.decode_values().unwrap();
        let d = lf.dims();
        let c = lf.channels();
        let mut rng = common::Rng(99);
        let mut out = [0f32; 4];
        let idx: Vec<[usize; 4]> = (0..300)
            .map(|_| [0, 1, 2, 3].map(|k| rng.below(d[k])))
            .collect();
        let mut batch = vec![0f32; idx.len() * c];
        dec.query_batch(&idx, &mut batch).unwrap();
        let tol = 1e-5 * lf.sample_type().peak() as f32;
        for (j, &i) in idx.iter().enumerate() {
            dec.query(i, &mut out).unwrap();
            let o = ((((i[0] * d[1] + i[1]) * d[2] + i[2]) * d[3]) + i[3]) * c;
            for ch in 0..c {
                assert!(
                    (out[ch] - full[o + ch]).abs() <= tol,
                    "{i:?} {ch}: {} vs {}",
                    out[ch],
                    full[o + ch]
                );
                assert_eq!(out[ch], batch[j * c + ch]);
            }
        }
        // A region is the same values, rounded.
        let (lo, hi) = ([0, 1, 2, 3].map(|k| d[k] / 3), [0, 1, 2, 3].map(|k| d[k]));
        let reg = dec.decode_region(lo, hi).unwrap();
        let f = dec.decode_field().unwrap();
        let mut rng = common::Rng(5);
        for _ in 0..100 {
            let r = [0, 1, 2, 3].map(|k| rng.below(hi[k] - lo[k]));
            let g = [0, 1, 2, 3].map(|k| lo[k] + r[k]);
            for ch in 0..c {
                assert!((reg.get(r, ch) - f.get(g, ch)).abs() <= 1.0, "region {g:?}");
            }
        }
        assert!(dec.query([d[0], 0, 0, 0], &mut out).is_err());
    }
}

#[test]
fn every_prefix_decodes_and_quality_grows_at_level_boundaries() {
    let lf = field_u8("smooth", [4, 4, 8, 8], 3);
    let enc = encode(&lf, &opts(Rate::Step(2.0))).unwrap();
    let bytes = &enc.bytes;
    let full = Decoder::new(bytes).unwrap();
    let header_len = full.header().len;
    let mut boundaries = Vec::new();
    let mut last_chunks = 0;
    let mut last_level = usize::MAX;
    for len in 0..=bytes.len() {
        match Decoder::new(&bytes[..len]) {
            Err(Error::Truncated { .. }) => assert!(len < header_len, "prefix {len}"),
            Err(e) => panic!("prefix {len}: {e}"),
            Ok(d) => {
                assert!(len >= header_len);
                let u = d.usage();
                assert!(u.bytes <= len as u64);
                assert_eq!(u.complete, len == bytes.len());
                if u.chunks != last_chunks {
                    last_chunks = u.chunks;
                    // A new level has started: the previous one is complete.
                    if u.levels_complete != last_level {
                        last_level = u.levels_complete;
                        boundaries.push(mse(&d.decode_values().unwrap(), &lf));
                    }
                }
            }
        }
    }
    assert!(boundaries.len() >= 3, "{boundaries:?}");
    for w in boundaries.windows(2) {
        assert!(w[1] <= w[0] + 1e-9, "mse grew: {boundaries:?}");
    }
    assert!(*boundaries.last().unwrap() < haar_mse_bound(&enc, lf.dims()));
}

#[test]
fn damaged_chunks_are_detected_and_salvaged() {
    let lf = field_u8("smooth", [4, 4, 8, 8], 3);
    let enc = encode(&lf, &opts(Rate::Step(2.0))).unwrap();
    let good = Decoder::new(&enc.bytes).unwrap();
    let good_v = good.decode_values().unwrap();
    let header_len = good.header().len;
    // Flip one bit in the payload of the last chunk.
    let mut bad = enc.bytes.clone();
    let at = bad.len() - 3;
    bad[at] ^= 0x10;
    match Decoder::new(&bad) {
        Err(Error::Checksum { chunk, offset }) => {
            assert!(offset as usize <= at && chunk > 0);
        }
        other => panic!("expected a checksum error, got {other:?}"),
    }
    let salv = Decoder::with_options(
        &bad,
        DecodeOptions {
            salvage: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(salv.usage().lost_chunks.len(), 1);
    let sv = salv.decode_values().unwrap();
    // Only the samples under the lost leaves differ.
    let differ = sv.iter().zip(&good_v).filter(|(a, b)| a != b).count();
    assert!(
        differ > 0 && differ < sv.len() / 4,
        "{differ} of {}",
        sv.len()
    );
    // A bit flipped in the header is a format error, in a chunk header a checksum error.
    let mut h = enc.bytes.clone();
    h[20] ^= 1;
    assert!(matches!(Decoder::new(&h), Err(Error::Format { .. })));
    let mut ch = enc.bytes.clone();
    ch[header_len + 9] ^= 1;
    assert!(
        matches!(Decoder::new(&ch), Err(Error::Checksum { offset, .. }) if offset as usize == header_len)
    );
    assert!(Decoder::with_options(
        &ch,
        DecodeOptions {
            salvage: true,
            ..Default::default()
        }
    )
    .is_ok());
}

#[test]
fn short_and_hostile_inputs_are_clean_errors() {
    let lf = field_u8("noise", [2, 3, 4, 5], 3);
    let enc = encode(&lf, &opts(Rate::Step(1.0))).unwrap();
    for len in 0..20 {
        assert!(matches!(
            Decoder::new(&enc.bytes[..len]),
            Err(Error::Truncated { .. })
        ));
    }
    assert!(matches!(
        Decoder::new(b"not an lfw stream at all, clearly not"),
        Err(Error::Format { .. })
    ));
    // A header claiming 2^60 samples (with a valid CRC) is refused before allocating.
    let mut h = enc.bytes[..144].to_vec();
    for k in 0..4 {
        h[16 + 4 * k..20 + 4 * k].copy_from_slice(&(1u32 << 15).to_le_bytes());
    }
    common::reseal(&mut h, 144);
    assert!(matches!(
        Decoder::new(&h),
        Err(Error::Format { .. } | Error::Limit { .. })
    ));
}

/// The range coder (header coder 1, lfw §4.2) codes the same node records
/// as zstd: every reader decodes both streams to the same samples, and
/// only the payload bytes differ.
#[test]
fn range_coded_streams_decode_like_zstd_ones() {
    use lfw::stream::incremental::IncrementalDecoder;
    use lfw::stream::lazy::LazyDecoder;
    use lfw::stream::{Coder, Limits};
    let cases = [
        (field_u8("smooth", [4, 5, 6, 7], 3), Rate::Step(4.0)),
        (field_u8("noise", [3, 5, 7, 11], 3), Rate::Step(20.0)),
        (field_u8("checker", [4, 4, 4, 4], 1), Rate::Lossless),
        (field_u16("noise", [3, 4, 5, 6], 3), Rate::Lossless),
        (field_u8("ramp", [1, 1, 1, 1], 3), Rate::Lossless),
    ];
    for (k, (lf, rate)) in cases.iter().enumerate() {
        let z = encode(
            lf,
            &EncodeOptions {
                coder: Coder::Zstd,
                ..opts(*rate)
            },
        )
        .unwrap();
        let r = encode(
            lf,
            &EncodeOptions {
                coder: Coder::Range,
                ..opts(*rate)
            },
        )
        .unwrap();
        // Header byte 38 is the coder id (lfw §4.1).
        assert_eq!((z.bytes[38], r.bytes[38]), (0, 1), "case {k}");
        assert_eq!(z.stats.chunks, r.stats.chunks, "case {k}");
        assert_eq!(z.stats.coefficients, r.stats.coefficients, "case {k}");
        assert_ne!(z.bytes, r.bytes, "case {k}");
        let want = Decoder::new(&z.bytes).unwrap().decode_field().unwrap();
        let dec = Decoder::new(&r.bytes).unwrap();
        assert!(dec.usage().complete, "case {k}");
        assert_eq!(dec.header().coder, Coder::Range, "case {k}");
        let got = dec.decode_field().unwrap();
        assert_eq!(got.samples(), want.samples(), "case {k}: Decoder");
        if *rate == Rate::Lossless {
            assert_eq!(got.samples(), lf.samples(), "case {k}: lossless");
        }
        // The lazy and incremental readers go through the same chunk decode.
        let lazy = LazyDecoder::new(&r.bytes[..]).unwrap();
        let d = lf.dims();
        let c = lf.channels();
        let (mut a, mut b) = (vec![0f32; c], vec![0f32; c]);
        for idx in [[0, 0, 0, 0], [d[0] - 1, d[1] - 1, d[2] - 1, d[3] - 1]] {
            lazy.query(idx, &mut a).unwrap();
            dec.query(idx, &mut b).unwrap();
            assert_eq!(a, b, "case {k}: lazy query at {idx:?}");
        }
        let mut inc = IncrementalDecoder::new(Limits::default());
        for part in r.bytes.chunks(13) {
            inc.feed(part).unwrap();
        }
        assert!(inc.is_complete(), "case {k}");
        let field = inc.view().unwrap().decode_field().unwrap();
        assert_eq!(field.samples(), want.samples(), "case {k}: incremental");
    }
}

/// A prefix of a range-coded stream decodes like the same prefix (in
/// chunks) of the zstd stream; a damaged range payload is caught by its CRC.
#[test]
fn range_coded_prefixes_and_damage() {
    use lfw::stream::Coder;
    let lf = field_u8("smooth", [4, 4, 8, 8], 3);
    let z = encode(&lf, &opts(Rate::Step(2.0))).unwrap();
    let r = encode(
        &lf,
        &EncodeOptions {
            coder: Coder::Range,
            ..opts(Rate::Step(2.0))
        },
    )
    .unwrap();
    let zi = lfw::stream::reader::scan(&z.bytes, &Default::default(), false).unwrap();
    let ri = lfw::stream::reader::scan(&r.bytes, &Default::default(), false).unwrap();
    assert_eq!(zi.chunks.len(), ri.chunks.len());
    assert!(ri.chunks.len() > 3, "want several chunks");
    for k in [1, ri.chunks.len() / 2, ri.chunks.len() - 1] {
        let end = |ix: &lfw::stream::StreamIndex| {
            let c = &ix.chunks[k - 1];
            c.payload_range().end
        };
        let a = Decoder::new(&z.bytes[..end(&zi)])
            .unwrap()
            .decode_field()
            .unwrap();
        let b = Decoder::new(&r.bytes[..end(&ri)])
            .unwrap()
            .decode_field()
            .unwrap();
        assert_eq!(a.samples(), b.samples(), "prefix of {k} chunks");
    }
    let mut bad = r.bytes.clone();
    let at = ri.chunks[1].payload_range().start;
    bad[at] ^= 0x5a;
    match Decoder::new(&bad).and_then(|d| d.decode_field()) {
        Err(Error::Checksum { .. }) => {}
        other => panic!("expected a checksum error, got {other:?}"),
    }
}
