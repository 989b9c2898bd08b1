//! View shear (lfw §3.5): estimation, exact round trips, queries.

use lfw::decode::Decoder;
use lfw::field::{LightField, Samples};
use lfw::stream::lazy::LazyDecoder;
use lfw::stream::{encode, EncodeOptions, Header, Limits, Rate};
use lfw::transform::shear::{estimate, Shear};
use lfw::transform::Wavelet;

/// xorshift bytes: a texture with detail at every pixel.
fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut x = seed | 1;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

/// Views of one textured plane at disparity `p` pixels per view step:
/// `L[i1, i2, y, x] = B[(y + p (i1 - N1/2)) mod H, (x + p (i2 - N2/2)) mod W]`.
fn plane_at_disparity(dims: [usize; 4], p: i64) -> (LightField, Vec<u8>) {
    let [n1, n2, h, w] = dims;
    let base = noise(h * w * 3, 7);
    let mut v = Vec::with_capacity(n1 * n2 * h * w * 3);
    for i1 in 0..n1 {
        for i2 in 0..n2 {
            for y in 0..h {
                for x in 0..w {
                    let yy = (y as i64 + p * (i1 as i64 - (n1 / 2) as i64)).rem_euclid(h as i64);
                    let xx = (x as i64 + p * (i2 as i64 - (n2 / 2) as i64)).rem_euclid(w as i64);
                    let o = (yy as usize * w + xx as usize) * 3;
                    v.extend_from_slice(&base[o..o + 3]);
                }
            }
        }
    }
    (LightField::new(dims, 3, Samples::U8(v)).unwrap(), base)
}

/// Options with the circular shear `shear` and no disparity-compensated
/// lifting (tests/disparity.rs covers that).
fn opts(rate: Rate, wavelets: [Wavelet; 2], shear: Option<[i8; 2]>) -> EncodeOptions {
    EncodeOptions {
        wavelets,
        rate,
        shear,
        disparity: Some([0.0, 0.0]),
        ..EncodeOptions::haar_tree()
    }
}

#[test]
fn estimate_finds_the_disparity_and_the_shear_aligns_every_view() {
    for p in [-3i64, -1, 2] {
        let dims = [5, 6, 40, 48];
        let (lf, base) = plane_at_disparity(dims, p);
        // Content moves by -p per view step, so shear -p aligns it.
        assert_eq!(estimate(&lf), [-p as i8; 2], "disparity {p}");
        let g = Shear::new(dims, [-p as i8; 2]).forward_field(&lf).unwrap();
        let Samples::U8(v) = g.samples() else {
            panic!()
        };
        for view in v.chunks(40 * 48 * 3) {
            assert_eq!(view, &base[..], "sheared views all equal the plane");
        }
    }
}

#[test]
fn no_disparity_keeps_no_shear() {
    let dims = [4, 4, 32, 32];
    let (lf, _) = plane_at_disparity(dims, 0);
    assert_eq!(estimate(&lf), [0, 0]);
    // Independent views (no common plane): no candidate beats 3%.
    let lf = LightField::new(dims, 3, Samples::U8(noise(4 * 4 * 32 * 32 * 3, 99))).unwrap();
    assert_eq!(estimate(&lf), [0, 0]);
}

#[test]
fn lossless_sheared_streams_are_bit_exact_for_every_reader() {
    let dims = [5, 4, 9, 7];
    let lf = LightField::new(dims, 3, Samples::U8(noise(5 * 4 * 9 * 7 * 3, 3))).unwrap();
    for w in [[Wavelet::Haar; 2], [Wavelet::Cdf53; 2]] {
        let enc = encode(&lf, &opts(Rate::Lossless, w, Some([2, -3]))).unwrap();
        let h = Header::parse(&enc.bytes, &Limits::default()).unwrap();
        assert_eq!(h.shear, [2, -3]);
        assert_eq!(h.version_minor, 1, "a sheared stream says it needs 1.1");
        let dec = Decoder::new(&enc.bytes).unwrap();
        let out = dec.decode_field().unwrap();
        assert_eq!(out.samples(), lf.samples(), "{w:?}");
        let lazy = (w[0] == Wavelet::Haar).then(|| LazyDecoder::new(&enc.bytes[..]).unwrap());
        let mut a = [0f32; 3];
        let mut b = [0f32; 3];
        for i1 in 0..dims[0] {
            for i2 in 0..dims[1] {
                for i3 in 0..dims[2] {
                    for i4 in 0..dims[3] {
                        let idx = [i1, i2, i3, i4];
                        dec.query(idx, &mut a).unwrap();
                        for (ch, &v) in a.iter().enumerate() {
                            assert_eq!(v, lf.get(idx, ch), "{w:?} {idx:?}");
                        }
                        if let Some(lazy) = &lazy {
                            lazy.query(idx, &mut b).unwrap();
                            assert_eq!(a, b, "lazy {idx:?}");
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn lossy_sheared_queries_equal_the_full_decode() {
    let dims = [5, 5, 24, 20];
    let (lf, _) = plane_at_disparity(dims, 2);
    for w in [[Wavelet::Haar; 2], [Wavelet::Cdf53, Wavelet::Cdf97]] {
        let enc = encode(&lf, &opts(Rate::Step(6.0), w, None)).unwrap();
        assert_eq!(
            Header::parse(&enc.bytes, &Limits::default()).unwrap().shear,
            [-2, -2]
        );
        let dec = Decoder::new(&enc.bytes).unwrap();
        let vals = dec.decode_values().unwrap();
        let mut a = [0f32; 3];
        for k in (0..vals.len() / 3).step_by(7) {
            let idx = [
                k / (5 * 24 * 20),
                (k / (24 * 20)) % 5,
                (k / 20) % 24,
                k % 20,
            ];
            dec.query(idx, &mut a).unwrap();
            for (ch, &v) in a.iter().enumerate() {
                assert!((v - vals[3 * k + ch]).abs() < 1e-3, "{w:?} {idx:?}");
            }
        }
        // The decode is close to the original in the original order.
        let out = dec.decode_field().unwrap();
        let m = lfw::metrics::compare(&lf, &out).unwrap();
        let y = m.psnr_y.unwrap();
        assert!(y > 35.0, "{w:?}: PSNR-Y {y} dB");
    }
}

#[test]
fn the_shear_pays_on_a_plane_at_a_disparity() {
    let dims = [5, 5, 32, 32];
    let (lf, _) = plane_at_disparity(dims, 1);
    let w = [Wavelet::Cdf53, Wavelet::Cdf97];
    let none = encode(&lf, &opts(Rate::Step(8.0), w, Some([0, 0]))).unwrap();
    let auto = encode(&lf, &opts(Rate::Step(8.0), w, None)).unwrap();
    assert_eq!(
        Header::parse(&none.bytes, &Limits::default())
            .unwrap()
            .version_minor,
        0,
        "an unsheared stream stays 1.0"
    );
    assert!(
        auto.bytes.len() * 2 < none.bytes.len(),
        "aligned views code in under half the bytes: {} vs {}",
        auto.bytes.len(),
        none.bytes.len()
    );
}
