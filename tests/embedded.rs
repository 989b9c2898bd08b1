//! Version 2 streams (formats/lfw.md §9): code-blocks in bit-planes,
//! layered by rate. Round trips, prefixes, rate targets and damage.

mod common;

use common::{field_u8, lfw_cli, mse};
use lfw::decode::{DecodeOptions, Decoder};
use lfw::field::{LightField, Samples};
use lfw::stream::{encode, Coder, EncodeOptions, Header, Limits, Rate};
use lfw::transform::Wavelet;

fn v2(rate: Rate, wavelets: [Wavelet; 2]) -> EncodeOptions {
    EncodeOptions {
        rate,
        wavelets,
        ..EncodeOptions::default()
    }
}

/// A field of slanted planes: views shifted by a fractional disparity, so
/// the encoder's disparity estimate turns compensation on.
fn shifted(dims: [usize; 4], c: usize) -> LightField {
    let n: usize = dims.iter().product();
    let mut v = Vec::with_capacity(n * c);
    for i in 0..n {
        let t3 = i % dims[3];
        let t2 = (i / dims[3]) % dims[2];
        let t1 = (i / (dims[3] * dims[2])) % dims[1];
        let t0 = i / (dims[3] * dims[2] * dims[1]);
        let y = t2 as f64 + 0.75 * t0 as f64;
        let x = t3 as f64 + 0.75 * t1 as f64;
        for ch in 0..c {
            let s = 128.0
                + 60.0 * (0.31 * x + ch as f64).sin() * (0.23 * y).cos()
                + 30.0 * (0.11 * (x + y)).sin();
            v.push(s.round().clamp(0.0, 255.0) as u8);
        }
    }
    LightField::new(dims, c, Samples::U8(v)).unwrap()
}

/// `common::field_u8` with every view's mean brought to the first view's
/// (its pattern's view term is an offset per view, which the encoder would
/// divide out as a gain, lfw §3.7), 3 channels.
fn noisy_views(dims: [usize; 4]) -> LightField {
    let lf = field_u8(dims, 3, 3);
    let Samples::U8(v) = lf.samples() else {
        unreachable!("u8 field")
    };
    let per = dims[2] * dims[3] * 3;
    let mean = |w: &[u8]| w.iter().map(|&x| x as f64).sum::<f64>() / w.len() as f64;
    let first = mean(&v[..per]);
    let out = v
        .chunks(per)
        .flat_map(|w| {
            let d = first - mean(w);
            w.iter()
                .map(move |&x| (x as f64 + d).round().clamp(0.0, 255.0) as u8)
        })
        .collect();
    LightField::new(dims, 3, Samples::U8(out)).unwrap()
}

#[test]
fn default_is_a_version_2_stream_of_the_best_mode() {
    let o = EncodeOptions::default();
    assert_eq!(o.coder, Coder::Embedded);
    assert_eq!(o.wavelets, [Wavelet::Cdf53, Wavelet::Cdf97]);
    let lf = field_u8([3, 4, 20, 24], 3, 1);
    let e = encode(&lf, &o).unwrap();
    let h = Header::parse(&e.bytes, &Limits::default()).unwrap();
    assert_eq!(h.version_major(), 2);
    assert_eq!(&e.bytes[8..10], &[2, 0]);
    assert!(h.embedded());
}

#[test]
fn lossless_is_bit_exact_for_every_reversible_setting() {
    for (dims, c) in [([3, 4, 20, 24], 3), ([1, 5, 9, 70], 1), ([6, 5, 32, 40], 3)] {
        for w in [
            [Wavelet::Haar; 2],
            [Wavelet::Cdf53; 2],
            [Wavelet::Haar, Wavelet::Cdf53],
        ] {
            for lf in [field_u8(dims, c, 7), shifted(dims, c)] {
                let e = encode(&lf, &v2(Rate::Lossless, w)).unwrap();
                let d = Decoder::new(&e.bytes).unwrap();
                assert!(d.usage().complete);
                let out = d.decode_field().unwrap();
                assert_eq!(out.samples(), lf.samples(), "dims {dims:?} wavelets {w:?}");
            }
        }
    }
    // u16 samples.
    let dims = [2, 3, 17, 19];
    let n: usize = dims.iter().product();
    let v: Vec<u16> = (0..n)
        .map(|i| ((i * 7919) % 65536) as u16 ^ (i as u16) << 3)
        .collect();
    let lf = LightField::new(dims, 1, Samples::U16(v)).unwrap();
    let e = encode(&lf, &v2(Rate::Lossless, [Wavelet::Cdf53; 2])).unwrap();
    let out = Decoder::new(&e.bytes).unwrap().decode_field().unwrap();
    assert_eq!(out.samples(), lf.samples());
}

/// At the same step, the full version 2 stream reconstructs the same
/// coefficients as the version 1 tree (same quantiser), in fewer bytes.
#[test]
fn full_stream_equals_the_tree_at_the_same_step_and_is_smaller() {
    // Fields whose views share their exposure: per-view gains (lfw §3.7,
    // version 2 only) would change the values.
    for lf in [noisy_views([4, 4, 32, 32]), shifted([5, 5, 40, 36], 3)] {
        for step in [2.0, 8.0] {
            let a = encode(
                &lf,
                &v2(Rate::Step(step), EncodeOptions::default().wavelets),
            )
            .unwrap();
            let b = encode(
                &lf,
                &EncodeOptions {
                    coder: Coder::Range,
                    ..v2(Rate::Step(step), EncodeOptions::default().wavelets)
                },
            )
            .unwrap();
            let ha = Decoder::new(&a.bytes).unwrap().header().clone();
            if ha.separable_weights {
                // Camera first in version 2 weights separably (lfw §3.6)
                // and version 1 does not: other steps per subband, so
                // compare rate and distortion instead of values.
                let psnr = |bytes: &[u8]| {
                    let f = Decoder::new(bytes).unwrap().decode_field().unwrap();
                    lfw::metrics::compare(&lf, &f).unwrap().psnr_yuv.unwrap()
                };
                let (pa, pb) = (psnr(&a.bytes), psnr(&b.bytes));
                assert!(
                    a.bytes.len() < b.bytes.len() && pa > pb - 1.0,
                    "step {step}: v2 {} bytes at {pa} dB, v1 {} at {pb}",
                    a.bytes.len(),
                    b.bytes.len()
                );
                continue;
            }
            let va = Decoder::new(&a.bytes).unwrap().decode_values().unwrap();
            let vb = Decoder::new(&b.bytes).unwrap().decode_values().unwrap();
            let max = va
                .iter()
                .zip(&vb)
                .map(|(x, y)| (x - y).abs())
                .fold(0f32, f32::max);
            assert!(max < 0.01, "step {step}: largest difference {max}");
            // On the shared light fields the block code is 8-18% smaller;
            // on a tiny noisy field, one block per channel, about even.
            assert!(
                a.bytes.len() * 100 < b.bytes.len() * 103,
                "step {step}: v2 {} bytes, v1 {}",
                a.bytes.len(),
                b.bytes.len()
            );
        }
    }
}

/// PSNR never falls as the prefix grows across layer ends, and every
/// prefix between them is no worse than the layer end before it.
#[test]
fn prefixes_improve_monotonically() {
    for lf in [field_u8([4, 5, 48, 40], 3, 11), shifted([5, 5, 40, 36], 3)] {
        let e = encode(&lf, &v2(Rate::Step(1.0), EncodeOptions::default().wavelets)).unwrap();
        let ends = &e.stats.layer_bytes;
        assert!(ends.len() >= 8, "{} layers", ends.len());
        assert_eq!(*ends.last().unwrap(), e.bytes.len() as u64);
        let err = |n: usize| {
            let d = Decoder::new(&e.bytes[..n]).unwrap();
            mse(&d.decode_values().unwrap(), &lf)
        };
        let mut last = f64::INFINITY;
        for &n in ends {
            let m = err(n as usize);
            assert!(
                m <= last * (1.0 + 1e-9),
                "mse {m} after {n} bytes, {last} before"
            );
            last = m;
        }
        // Cuts between layer ends: never worse than the previous end.
        for w in ends.windows(2).step_by(3) {
            let mid = ((w[0] + w[1]) / 2) as usize;
            assert!(err(mid) <= err(w[0] as usize) * (1.0 + 1e-9));
        }
    }
}

/// Issue 14's promise on a synthetic field: a prefix of a high-rate
/// stream decodes close to a fresh encode of its size (the fresh file
/// picks its own step, map and order for that rate; the prefix cannot),
/// also where the cut falls one byte before a layer's end, inside the
/// layer's only packet: the prefix keeps the units that lie whole before
/// the cut.
#[test]
fn prefixes_are_close_to_fresh_encodes_of_their_size() {
    let dims = [5, 5, 96, 96];
    let lf = shifted(dims, 3);
    let samples = dims.iter().product::<usize>() as f64;
    let wavelets = EncodeOptions::default().wavelets;
    let e = encode(&lf, &v2(Rate::Bpp(2.0), wavelets)).unwrap();
    let full = &e.bytes;
    let ends = &e.stats.layer_bytes;
    let mut cuts: Vec<usize> = [0.05, 0.1, 0.2, 0.5]
        .iter()
        .map(|f| (full.len() as f64 * f) as usize)
        .collect();
    // One byte short of the first layer end past 2% of the stream.
    let end = ends
        .iter()
        .find(|&&x| x as f64 > 0.02 * full.len() as f64)
        .unwrap();
    cuts.push(*end as usize - 1);
    for n in cuts {
        let prefix = Decoder::new(&full[..n]).unwrap();
        let prefix_mse = mse(&prefix.decode_values().unwrap(), &lf);
        let fresh = encode(&lf, &v2(Rate::Bpp(8.0 * n as f64 / samples), wavelets)).unwrap();
        assert!(fresh.bytes.len() <= n, "{} > {n}", fresh.bytes.len());
        let fresh_mse = mse(
            &Decoder::new(&fresh.bytes).unwrap().decode_values().unwrap(),
            &lf,
        );
        let gap = 10.0 * (fresh_mse / prefix_mse).log10();
        assert!(
            gap > -0.5,
            "a prefix of {n} bytes is {gap:.2} dB below a fresh file of its size"
        );
    }
}

/// A lossless stream's prefixes are lossy approximations that improve.
#[test]
fn lossless_prefixes_are_approximations() {
    let lf = shifted([4, 4, 32, 32], 3);
    let e = encode(&lf, &v2(Rate::Lossless, [Wavelet::Cdf53; 2])).unwrap();
    let ends = &e.stats.layer_bytes;
    let m: Vec<f64> = [ends.len() / 4, ends.len() / 2, ends.len() - 2]
        .iter()
        .map(|&k| {
            let d = Decoder::new(&e.bytes[..ends[k] as usize]).unwrap();
            mse(&d.decode_values().unwrap(), &lf)
        })
        .collect();
    assert!(m[0] > m[1] && m[1] > m[2] && m[2] > 0.0, "{m:?}");
}

/// `--bpp` cuts one code at the budget: within 1% below it once the field
/// has enough blocks that one more pass is a small step.
#[test]
fn bpp_targets_are_met_within_one_percent() {
    let dims = [5, 5, 96, 96];
    let lf = shifted(dims, 3);
    let n = dims.iter().product::<usize>() as f64;
    for bpp in [0.05, 0.3, 1.0, 2.5] {
        let e = encode(&lf, &v2(Rate::Bpp(bpp), EncodeOptions::default().wavelets)).unwrap();
        let got = 8.0 * e.bytes.len() as f64 / n;
        assert!(
            got <= bpp * 1.0 + 1e-9 && got >= bpp * 0.99,
            "target {bpp}, got {got}"
        );
    }
}

/// Every byte prefix opens (or says the header is short), never panics,
/// and uses no more than it was given.
#[test]
fn every_byte_truncation_decodes_or_errors_cleanly() {
    let lf = field_u8([2, 3, 12, 10], 3, 5);
    for rate in [Rate::Step(4.0), Rate::Lossless] {
        let w = if rate == Rate::Lossless {
            [Wavelet::Cdf53; 2]
        } else {
            EncodeOptions::default().wavelets
        };
        let e = encode(&lf, &v2(rate, w)).unwrap();
        let hl = Header::parse(&e.bytes, &Limits::default()).unwrap().len;
        for n in 0..=e.bytes.len() {
            match Decoder::new(&e.bytes[..n]) {
                Ok(d) => {
                    assert!(n >= hl);
                    assert!(d.usage().bytes <= n as u64);
                    assert_eq!(d.usage().complete, n == e.bytes.len());
                    let v = d.decode_values().unwrap();
                    assert!(v.iter().all(|x| x.is_finite()));
                }
                Err(err) => {
                    assert!(n < hl, "prefix of {n} bytes: {err}");
                    assert!(matches!(err, lfw::Error::Truncated { .. }), "{err}");
                }
            }
        }
    }
}

/// Every single-bit flip is caught by a checksum in strict mode; salvage
/// decodes every one without a panic.
#[test]
fn every_bit_flip_is_detected_and_salvage_survives() {
    let lf = field_u8([2, 3, 12, 10], 3, 9);
    let e = encode(&lf, &v2(Rate::Step(3.0), EncodeOptions::default().wavelets)).unwrap();
    let salvage = DecodeOptions {
        salvage: true,
        ..DecodeOptions::default()
    };
    for i in 0..e.bytes.len() {
        for bit in [0, 3, 7] {
            let mut b = e.bytes.clone();
            b[i] ^= 1 << bit;
            assert!(
                Decoder::new(&b).is_err(),
                "flip of bit {bit} at byte {i} of {} went unnoticed",
                b.len()
            );
            if let Ok(d) = Decoder::with_options(&b, salvage) {
                assert!(!d.usage().complete || d.usage().lost_chunks.is_empty());
                let _ = d.decode_values().unwrap();
            }
        }
    }
}

/// Point queries, regions and the CLI give the same values as the whole decode.
#[test]
fn every_door_gives_the_same_values() {
    let lf = shifted([3, 4, 20, 24], 3);
    let e = encode(&lf, &v2(Rate::Step(2.0), EncodeOptions::default().wavelets)).unwrap();
    let head = Header::parse(&e.bytes, &Limits::default()).unwrap().len;
    for cut in [(e.bytes.len() / 5).max(head + 64), e.bytes.len()] {
        let d = Decoder::new(&e.bytes[..cut]).unwrap();
        let all = d.decode_values().unwrap();
        let c = 3;
        let st = lfw::field::strides(lf.dims(), c);
        let mut out = [0f32; 3];
        for idx in [[0, 0, 0, 0], [2, 3, 19, 23], [1, 2, 7, 11]] {
            d.query(idx, &mut out).unwrap();
            let o = idx[0] * st[0] + idx[1] * st[1] + idx[2] * st[2] + idx[3] * c;
            assert_eq!(&out[..], &all[o..o + c]);
        }
        let r = d.decode_region([1, 1, 5, 6], [3, 3, 15, 20]).unwrap();
        let rv = r.samples().to_f32();
        let mut k = 0;
        for i0 in 1..3 {
            for i1 in 1..3 {
                for i2 in 5..15 {
                    for i3 in 6..20 {
                        let o = i0 * st[0] + i1 * st[1] + i2 * st[2] + i3 * c;
                        for ch in 0..c {
                            assert_eq!(rv[k], all[o + ch].round(), "region sample");
                            k += 1;
                        }
                    }
                }
            }
        }
        // The CLI's decode of the same prefix writes the same samples.
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("s.lfw"), &e.bytes).unwrap();
        let nb = cut.to_string();
        let o = lfw_cli(
            dir.path(),
            &["decode", "s.lfw", "-o", "s.npy", "--bytes", &nb],
            None,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let f = lfw::field::open(dir.path().join("s.npy").to_str().unwrap()).unwrap();
        assert_eq!(f.samples(), d.decode_field().unwrap().samples());
    }
}

/// Version 1 streams still open, and decode to what a version 2 stream
/// of the same Haar transform and step does.
#[test]
fn version_1_streams_still_decode() {
    let lf = noisy_views([3, 3, 16, 16]);
    let e = encode(
        &lf,
        &EncodeOptions {
            rate: Rate::Step(3.0),
            ..EncodeOptions::haar_tree()
        },
    )
    .unwrap();
    assert_eq!(&e.bytes[8..10], &[1, 0]);
    let a = Decoder::new(&e.bytes).unwrap().decode_values().unwrap();
    let f = encode(&lf, &v2(Rate::Step(3.0), [Wavelet::Haar; 2])).unwrap();
    let b = Decoder::new(&f.bytes).unwrap().decode_values().unwrap();
    let max = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(max < 0.01, "{max}");
}

/// Mean absolute error of `v` against `lf` over the pixels within 4 of a
/// view's top or left edge, and over the rest.
fn border_and_interior(v: &[f32], lf: &LightField) -> (f64, f64) {
    let d = lf.dims();
    let c = lf.channels();
    let (mut eb, mut nb, mut ei, mut ni) = (0f64, 0usize, 0f64, 0usize);
    for (i, &x) in v.iter().enumerate() {
        let p = i / c;
        let (d2, d1) = (p % d[3], (p / d[3]) % d[2]);
        let e = (x as f64 - lf.samples().get(i) as f64).abs();
        if d1 < 4 || d2 < 4 {
            eb += e;
            nb += 1;
        } else {
            ei += e;
            ni += 1;
        }
    }
    (eb / nb as f64, ei / ni as f64)
}

/// Prefixes have no band along the views' edges (issue 14): the error
/// within 4 pixels of the top and left edges is no larger than inside, for
/// the default and for Haar streams (whose view shear wraps the views).
#[test]
fn prefixes_have_no_border_band() {
    let dims = [5, 5, 64, 64];
    let lf = shifted(dims, 3);
    for w in [EncodeOptions::default().wavelets, [Wavelet::Haar; 2]] {
        let e = encode(&lf, &v2(Rate::Step(1.0), w)).unwrap();
        let h = Header::parse(&e.bytes, &Limits::default()).unwrap();
        if w[0] == Wavelet::Haar {
            assert_ne!(h.shear, [0, 0], "the Haar stream wraps its views");
        }
        for f in [0.1, 0.25] {
            let n = (e.bytes.len() as f64 * f) as usize;
            let d = Decoder::new(&e.bytes[..n]).unwrap();
            let (b, i) = border_and_interior(&d.decode_values().unwrap(), &lf);
            assert!(
                b <= 1.3 * i + 0.5,
                "{w:?} {f}: border {b:.2}, interior {i:.2}"
            );
        }
    }
}

/// The same on hci-antinous, where issue 14 saw the band (a 10% prefix of a
/// Haar stream at 0.5 bpp); skipped without the shared data.
#[test]
fn real_prefixes_have_no_border_band() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/hci-antinous");
    let Ok(lf) = lfw::field::open(path) else {
        eprintln!("skipping real_prefixes_have_no_border_band: {path} is absent");
        return;
    };
    for w in [EncodeOptions::default().wavelets, [Wavelet::Haar; 2]] {
        let e = encode(&lf, &v2(Rate::Bpp(0.5), w)).unwrap();
        let n = e.bytes.len() / 10;
        let d = Decoder::new(&e.bytes[..n]).unwrap();
        let (b, i) = border_and_interior(&d.decode_values().unwrap(), &lf);
        eprintln!("{w:?}: border {b:.2}, interior {i:.2}");
        assert!(b <= 1.3 * i + 0.5, "{w:?}: border {b:.2}, interior {i:.2}");
    }
}

/// The lossless stream sizes of `lf` with each of `encode_lossless`'s
/// pixel wavelets, each coded whole.
fn whole_lossless_sizes(lf: &LightField) -> Vec<usize> {
    lfw::stream::writer::LOSSLESS_PIXEL_WAVELETS
        .iter()
        .map(|&p| {
            let o = EncodeOptions {
                rate: Rate::Lossless,
                wavelets: [Wavelet::Cdf53, p],
                ..EncodeOptions::default()
            };
            encode(lf, &o).unwrap().bytes.len()
        })
        .collect()
}

/// `encode_lossless` keeps the smaller of its pixel-wavelet trials, and it
/// decodes bit for bit.
#[test]
fn lossless_pick_is_the_smaller_trial_and_exact() {
    let lf = shifted([3, 4, 20, 24], 3);
    let opts = EncodeOptions::default();
    let picked = lfw::stream::encode_lossless(&lf, &opts).unwrap();
    let sizes = whole_lossless_sizes(&lf);
    assert_eq!(
        picked.bytes.len(),
        *sizes.iter().min().unwrap(),
        "{sizes:?}"
    );
    assert_eq!(picked.stats.trials, sizes.len());
    let back = Decoder::new(&picked.bytes).unwrap().decode_field().unwrap();
    assert_eq!(back.samples(), lf.samples());
}

/// On views large enough for `encode_lossless` to try both pixel
/// wavelets on their middle first, a clear winner there is the only one
/// coded in full, and it is the smaller of the two whole encodes.
#[test]
fn lossless_crop_codes_only_a_clear_winner() {
    let lf = shifted([2, 3, 256, 256], 1);
    let picked = lfw::stream::encode_lossless(&lf, &EncodeOptions::default()).unwrap();
    let sizes = whole_lossless_sizes(&lf);
    let (lo, hi) = (*sizes.iter().min().unwrap(), *sizes.iter().max().unwrap());
    assert!(hi as f64 > 1.05 * lo as f64, "not a clear case: {sizes:?}");
    assert_eq!(picked.bytes.len(), lo, "{sizes:?}");
    assert_eq!(picked.stats.trials, 1);
    let back = Decoder::new(&picked.bytes).unwrap().decode_field().unwrap();
    assert_eq!(back.samples(), lf.samples());
}
