//! The 4D wavelet pyramid alone: forward then inverse is the identity,
//! bit-exact on i32 (Haar/S-transform and 5/3), within a relative tolerance
//! on f32 (any mix of Haar, 5/3, 9/7), for arbitrary small dims.
//!
//! Shared by the fuzz target and `tests/fuzz_regressions.rs`.
use lfw::transform::{forward_f32, forward_i32, inverse_f32, inverse_i32, Wavelet};

fn wavelet(b: u8) -> Wavelet {
    match b % 3 {
        0 => Wavelet::Haar,
        1 => Wavelet::Cdf53,
        _ => Wavelet::Cdf97,
    }
}

/// The target: any input may fail; none may panic.
pub fn run(data: &[u8]) {
    if data.len() < 9 {
        return;
    }
    let dims = [0, 1, 2, 3].map(|k| 1 + (data[k] % 12) as usize);
    let w = [4, 5, 6, 7].map(|k| wavelet(data[k]));
    let body = &data[8..];
    let n: usize = dims.iter().product();
    // i32: 24-bit signed samples, far from wrapping.
    let orig: Vec<i32> = (0..n)
        .map(|i| {
            let b = |j: usize| body[(3 * i + j) % body.len()] as i32;
            ((b(0) | b(1) << 8 | b(2) << 16) << 8) >> 8
        })
        .collect();
    let wi = w.map(|x| {
        if x == Wavelet::Cdf97 {
            Wavelet::Cdf53
        } else {
            x
        }
    });
    let mut v = orig.clone();
    forward_i32(&mut v, dims, wi).unwrap();
    inverse_i32(&mut v, dims, wi).unwrap();
    assert_eq!(v, orig, "i32 identity, dims {dims:?}, wavelets {wi:?}");
    // 9/7 is rejected by the integer transform, not a panic.
    assert!(forward_i32(&mut v, dims, [Wavelet::Cdf97; 4]).is_err());
    // f32: values in [-1, 1]; error relative to the largest magnitude.
    let origf: Vec<f32> = orig.iter().map(|&x| x as f32 / (1 << 23) as f32).collect();
    let mut f = origf.clone();
    forward_f32(&mut f, dims, w).unwrap();
    assert!(f.iter().all(|x| x.is_finite()));
    inverse_f32(&mut f, dims, w).unwrap();
    let peak = origf.iter().fold(0f32, |m, x| m.max(x.abs())).max(1e-3);
    for (i, (a, b)) in f.iter().zip(&origf).enumerate() {
        assert!(
            (a - b).abs() <= 1e-4 * peak,
            "f32 identity at {i}: {a} vs {b}, dims {dims:?}, wavelets {w:?}"
        );
    }
    // A wrong length is an error.
    assert!(forward_f32(&mut f[..n - 1], dims, w).is_err() || n == 0);
}
