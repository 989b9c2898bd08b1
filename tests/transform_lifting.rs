//! CDF 5/3 and CDF 9/7: hand-computed lines, published filter taps,
//! vanishing moments, normalisation, and proptest perfect reconstruction of
//! random 4D sizes and per-axis wavelet mixes.

use lfw::transform::{
    forward_1d_f32, forward_1d_i32, forward_f32, forward_i32, inverse_1d_f32, inverse_1d_i32,
    inverse_f32, inverse_i32, Wavelet,
};
use proptest::prelude::*;

const R2: f64 = std::f64::consts::SQRT_2;

fn fwd(w: Wavelet, x: &[f32]) -> Vec<f32> {
    let mut v = x.to_vec();
    forward_1d_f32(w, &mut v, &mut Vec::new());
    v
}

fn inv(w: Wavelet, x: &[f32]) -> Vec<f32> {
    let mut v = x.to_vec();
    inverse_1d_f32(w, &mut v, &mut Vec::new());
    v
}

fn fwd_i(w: Wavelet, x: &[i32]) -> Vec<i32> {
    let mut v = x.to_vec();
    forward_1d_i32(w, &mut v, &mut Vec::new());
    v
}

fn assert_close(got: &[f32], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len());
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g as f64 - w).abs() <= tol,
            "index {i}: got {g}, want {w}\n{got:?}"
        );
    }
}

#[test]
fn reversible_53_hand_computed() {
    // x = 1 4 2 8 5, symmetric extension x[-1] = 4, x[5] = 8.
    // d0 = 4 - floor((1+2)/2) = 3, d1 = 8 - floor((2+5)/2) = 5;
    // s0 = 1 + floor((3+3+2)/4) = 3, s1 = 2 + floor((3+5+2)/4) = 4, s2 = 5 + floor((5+5+2)/4) = 8.
    assert_eq!(fwd_i(Wavelet::Cdf53, &[1, 4, 2, 8, 5]), [3, 4, 8, 3, 5]);
    // Even length: x[4] = x[2] = 2, so d1 = 8 - 2 = 6; s1 = 2 + floor((3+6+2)/4) = 4.
    assert_eq!(fwd_i(Wavelet::Cdf53, &[1, 4, 2, 8]), [3, 4, 3, 6]);
    // A linear ramp has zero detail.
    assert_eq!(fwd_i(Wavelet::Cdf53, &[1, 2, 3, 4, 5]), [1, 3, 5, 0, 0]);
    // Negative odd sums round toward -inf: d0 = 0 - floor(-7/2) = 4,
    // s0 = -2 + floor(10/4) = 0, s1 = -5 + 2 = -3.
    assert_eq!(fwd_i(Wavelet::Cdf53, &[-2, 0, -5]), [0, -3, 4]);
    // Length 2: d0 = 9 - 3 = 6, s0 = 3 + floor(14/4) = 6.
    assert_eq!(fwd_i(Wavelet::Cdf53, &[3, 9]), [6, 6]);
    assert_eq!(fwd_i(Wavelet::Cdf53, &[7]), [7]);
    for x in [
        vec![1, 4, 2, 8, 5],
        vec![1, 4, 2, 8],
        vec![-2, 0, -5],
        vec![3, 9],
    ] {
        let mut v = fwd_i(Wavelet::Cdf53, &x);
        inverse_1d_i32(Wavelet::Cdf53, &mut v, &mut Vec::new());
        assert_eq!(v, x);
    }
}

#[test]
fn float_53_hand_computed() {
    let kh = (23.0f64 / 32.0).sqrt();
    // Linear: zero detail, low band = the even samples times sqrt2.
    assert_close(
        &fwd(Wavelet::Cdf53, &[1.0, 2.0, 3.0, 4.0, 5.0]),
        &[R2, 3.0 * R2, 5.0 * R2, 0.0, 0.0],
        1e-5,
    );
    // d0 = 4 - (1+2)/2 = 2.5, d1 = 8 - 7/2 = 4.5; s0 = 1 + (2.5+2.5)/4 = 2.25,
    // s1 = 2 + 7/4 = 3.75, s2 = 5 + 9/4 = 7.25.
    assert_close(
        &fwd(Wavelet::Cdf53, &[1.0, 4.0, 2.0, 8.0, 5.0]),
        &[2.25 * R2, 3.75 * R2, 7.25 * R2, 2.5 * kh, 4.5 * kh],
        1e-5,
    );
}

/// Responses of the float kernel to unit impulses at each position of a
/// long line: column `p` is the transform of the impulse at `p`.
fn impulse_response(w: Wavelet, n: usize, p: usize) -> Vec<f32> {
    let mut x = vec![0.0f32; n];
    x[p] = 1.0;
    fwd(w, &x)
}

#[test]
fn analysis_filters_match_published_taps() {
    let n = 64;
    let ns = n / 2;
    // CDF 5/3 (LeGall) analysis low-pass [-1/8, 1/4, 3/4, 1/4, -1/8], high-pass [-1/2, 1, -1/2].
    let low53 = [-0.125, 0.25, 0.75, 0.25, -0.125];
    // CDF 9/7 analysis low-pass (Daubechies 1992, Table 8.3 / JPEG 2000 Table F.4 normalised to unit DC gain).
    let low97 = [
        0.026_748_757_411,
        -0.016_864_118_443,
        -0.078_223_266_529,
        0.266_864_118_443,
        0.602_949_018_236,
        0.266_864_118_443,
        -0.078_223_266_529,
        -0.016_864_118_443,
        0.026_748_757_411,
    ];
    let high97 = [
        0.091_271_763_114,
        -0.057_543_526_229,
        -0.591_271_763_114,
        1.115_087_052_457,
        -0.591_271_763_114,
        -0.057_543_526_229,
        0.091_271_763_114,
    ];
    for (w, low, high) in [
        (Wavelet::Cdf53, &low53[..], &[-0.5, 1.0, -0.5][..]),
        (Wavelet::Cdf97, &low97[..], &high97[..]),
    ] {
        // Low coefficient j = 16 (centre 2j = 32): the response to x[32 + t] is low[c + t] * sqrt2.
        let c = low.len() / 2;
        for (t, &h) in low.iter().enumerate() {
            let y = impulse_response(w, n, 32 + t - c);
            assert!(
                (y[16] as f64 - h * R2).abs() < 1e-5,
                "{w:?} low tap {t}: {} vs {}",
                y[16],
                h * R2
            );
        }
        // High coefficient j = 16 (centre 2j+1 = 33): proportional to the taps.
        let c = high.len() / 2;
        let centre = impulse_response(w, n, 33)[ns + 16] as f64;
        for (t, &g) in high.iter().enumerate() {
            let y = impulse_response(w, n, 33 + t - c);
            let ratio = y[ns + 16] as f64 / centre;
            assert!((ratio - g / high[c]).abs() < 1e-5, "{w:?} high tap {t}");
        }
    }
}

#[test]
fn cdf97_kills_cubics_and_53_kills_lines() {
    let n = 40;
    let cubic: Vec<f32> = (0..n)
        .map(|i| {
            let t = i as f32 / 10.0 - 2.0;
            t * t * t - 2.0 * t * t + t + 3.0
        })
        .collect();
    let y = fwd(Wavelet::Cdf97, &cubic);
    // Interior details only (the symmetric extension breaks the cubic near the ends).
    for d in &y[n / 2 + 3..n - 3] {
        assert!(d.abs() < 1e-4, "{d}");
    }
    let line: Vec<f32> = (0..n).map(|i| 0.5 * i as f32 - 3.0).collect();
    let y = fwd(Wavelet::Cdf53, &line);
    for d in &y[n / 2..n - 1] {
        assert!(d.abs() < 1e-5, "{d}");
    }
}

#[test]
fn normalisation_dc_gain_and_unit_synthesis_norm() {
    for w in [Wavelet::Haar, Wavelet::Cdf53, Wavelet::Cdf97] {
        for n in [31usize, 32] {
            let ns = n.div_ceil(2);
            // DC gain sqrt2, no detail, at every position including the boundary.
            let y = fwd(w, &vec![3.0; n]);
            for (i, v) in y.iter().enumerate() {
                let want = if i < ns { 3.0 * R2 } else { 0.0 };
                assert!((*v as f64 - want).abs() < 1e-4, "{w:?} n={n} i={i}: {v}");
            }
            // One interior detail coefficient synthesises a unit-norm function.
            let mut c = vec![0.0f32; n];
            c[ns + n / 4] = 1.0;
            let x = inv(w, &c);
            let norm: f64 = x.iter().map(|&v| (v as f64).powi(2)).sum::<f64>().sqrt();
            assert!((norm - 1.0).abs() < 1e-5, "{w:?} n={n}: high norm {norm}");
            // A low coefficient synthesises a function of norm close to 1.
            let mut c = vec![0.0f32; n];
            c[n / 4] = 1.0;
            let x = inv(w, &c);
            let norm: f64 = x.iter().map(|&v| (v as f64).powi(2)).sum::<f64>().sqrt();
            assert!(
                (0.85..=1.01).contains(&norm),
                "{w:?} n={n}: low norm {norm}"
            );
        }
    }
}

#[test]
fn short_lines_round_trip() {
    for w in [Wavelet::Haar, Wavelet::Cdf53, Wavelet::Cdf97] {
        for n in 1..=12 {
            let x: Vec<f32> = (0..n).map(|i| ((i * 37 + 11) % 17) as f32 - 8.0).collect();
            let y = fwd(w, &x);
            let z = inv(w, &y);
            assert_close(&z, &x.iter().map(|&v| v as f64).collect::<Vec<_>>(), 1e-4);
            if w != Wavelet::Cdf97 {
                let xi: Vec<i32> = x.iter().map(|&v| v as i32 * 1000).collect();
                let mut yi = fwd_i(w, &xi);
                inverse_1d_i32(w, &mut yi, &mut Vec::new());
                assert_eq!(yi, xi, "{w:?} n={n}");
            }
        }
    }
}

fn wavelet() -> impl Strategy<Value = Wavelet> {
    prop_oneof![
        Just(Wavelet::Haar),
        Just(Wavelet::Cdf53),
        Just(Wavelet::Cdf97)
    ]
}

fn integer_wavelet() -> impl Strategy<Value = Wavelet> {
    prop_oneof![Just(Wavelet::Haar), Just(Wavelet::Cdf53)]
}

/// Dims with every axis in 1..=40 and at most `cap` samples (larger draws
/// are shrunk axis by axis, so every length still occurs on every axis).
fn dims(cap: usize) -> impl Strategy<Value = [usize; 4]> {
    [1usize..=40, 1usize..=40, 1usize..=40, 1usize..=40].prop_map(move |mut d| {
        let mut k = 0;
        while d.iter().product::<usize>() > cap {
            // Shrink the axis after the one we keep, round robin.
            let j = (k % 3) + 1;
            d[(j + k / 3) % 4] = d[(j + k / 3) % 4].div_ceil(2);
            k += 1;
        }
        d
    })
}

fn samples(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % 256) as f32
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn float_pyramid_reconstructs(d in dims(200_000), w in [wavelet(), wavelet(), wavelet(), wavelet()], seed in any::<u64>()) {
        let n: usize = d.iter().product();
        let x = samples(n, seed);
        let mut v = x.clone();
        forward_f32(&mut v, d, w).unwrap();
        inverse_f32(&mut v, d, w).unwrap();
        let err = x.iter().zip(&v).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        // 1e-4 of the 0..255 range.
        prop_assert!(err <= 255.0 * 1e-4, "dims {:?} {:?}: max error {}", d, w, err);
    }

    #[test]
    fn integer_pyramid_is_lossless(d in dims(200_000), w in [integer_wavelet(), integer_wavelet(), integer_wavelet(), integer_wavelet()], seed in any::<u64>()) {
        let n: usize = d.iter().product();
        let x: Vec<i32> = samples(n, seed).iter().map(|&v| v as i32 * 257 - 32768).collect();
        let mut v = x.clone();
        forward_i32(&mut v, d, w).unwrap();
        inverse_i32(&mut v, d, w).unwrap();
        prop_assert!(v == x, "dims {:?} {:?}", d, w);
    }

    #[test]
    fn lines_of_every_length_reconstruct(n in 1usize..=40, w in wavelet(), seed in any::<u64>()) {
        let x = samples(n, seed);
        let z = inv(w, &fwd(w, &x));
        for (a, b) in x.iter().zip(&z) {
            prop_assert!((a - b).abs() <= 255.0 * 1e-5);
        }
    }
}
