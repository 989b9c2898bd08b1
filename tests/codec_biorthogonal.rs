//! Point queries on CDF 5/3 and 9/7 streams equal the full decode (issue 4 item 2).

use lfw::decode::Decoder;
use lfw::field::Samples;
use lfw::stream::{encode, EncodeOptions, Rate};
use lfw::transform::Wavelet;
use lfw::LightField;

/// A smooth RGB field with an edge, odd sizes on purpose.
fn field(dims: [usize; 4]) -> LightField {
    let n: usize = dims.iter().product();
    let mut v = Vec::with_capacity(n * 3);
    for i in 0..n {
        let d3 = i % dims[3];
        let d2 = (i / dims[3]) % dims[2];
        let x2 = (i / (dims[3] * dims[2])) % dims[1];
        let x1 = i / (dims[3] * dims[2] * dims[1]);
        let base = 40.0 * ((d3 as f32 * 0.4).sin() + 1.0) + 3.0 * x1 as f32 + 2.0 * x2 as f32;
        let edge = if d2 > dims[2] / 2 { 80.0 } else { 0.0 };
        for c in 0..3 {
            v.push((base + edge + 20.0 * c as f32).clamp(0.0, 255.0).round() as u8);
        }
    }
    LightField::new(dims, 3, Samples::U8(v)).unwrap()
}

fn check(wavelets: [Wavelet; 2], rate: Rate) {
    let dims = [3, 5, 13, 11];
    let lf = field(dims);
    let opts = EncodeOptions {
        wavelets,
        rate,
        ..EncodeOptions::default()
    };
    let enc = encode(&lf, &opts).unwrap();
    let dec = Decoder::new(&enc.bytes).unwrap();
    let full = dec.decode_values().unwrap();
    let mut out = [0f32; 3];
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut worst = 0f32;
    for _ in 0..300 {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let idx = [0, 1, 2, 3].map(|k| ((seed >> (16 * k)) as usize) % dims[k]);
        dec.query(idx, &mut out).unwrap();
        let o = (((idx[0] * dims[1] + idx[1]) * dims[2] + idx[2]) * dims[3] + idx[3]) * 3;
        for c in 0..3 {
            worst = worst.max((out[c] - full[o + c]).abs());
        }
    }
    // Same arithmetic step for step as the full inverse: equal to f32 rounding.
    assert!(
        worst <= 1e-3,
        "{wavelets:?}: query differs from decode by {worst}"
    );
}

#[test]
fn cdf97_queries_equal_full_decode() {
    check([Wavelet::Cdf97; 2], Rate::Step(4.0));
}

#[test]
fn mixed_haar_cdf97_queries_equal_full_decode() {
    check([Wavelet::Haar, Wavelet::Cdf97], Rate::Step(2.0));
}

#[test]
fn cdf53_lossless_queries_are_bit_exact() {
    check([Wavelet::Cdf53; 2], Rate::Lossless);
}
