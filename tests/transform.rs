//! The 4D pyramid and the Haar kernels: hand-computed cases, perfect
//! reconstruction, orthonormality, and agreement with a plain strided
//! reference pyramid written here.

use lfw::transform::{
    forward_1d_f32, forward_1d_i32, forward_f32, forward_i32, inverse_1d_f32, inverse_1d_i32,
    inverse_f32, inverse_i32, levels, low_dims, split_axes, Wavelet,
};
use std::f32::consts::SQRT_2;

const H: Wavelet = Wavelet::Haar;

/// Deterministic pseudo-random numbers (xorshift64*).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn f32(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32 * 255.0
    }
    fn i32(&mut self, range: i32) -> i32 {
        ((self.next() % (2 * range as u64 + 1)) as i64 - range as i64) as i32
    }
}

fn random_f32(n: usize, seed: u64) -> Vec<f32> {
    let mut r = Rng(seed | 1);
    (0..n).map(|_| r.f32()).collect()
}

fn random_i32(n: usize, range: i32, seed: u64) -> Vec<i32> {
    let mut r = Rng(seed | 1);
    (0..n).map(|_| r.i32(range)).collect()
}

fn close(a: &[f32], b: &[f32], tol: f32) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

fn max_err(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn haar_1d_hand_computed() {
    let r = std::f32::consts::FRAC_1_SQRT_2;
    let mut x = vec![1.0f32, 2.0, 3.0, 4.0, 5.0];
    let mut tmp = Vec::new();
    forward_1d_f32(H, &mut x, &mut tmp);
    // pairs (1,2), (3,4); 5 carried as 5*sqrt2.
    let want = [3.0 * r, 7.0 * r, 5.0 * SQRT_2, -r, -r];
    assert!(close(&x, &want, 1e-6), "{x:?}");
    inverse_1d_f32(H, &mut x, &mut tmp);
    assert!(close(&x, &[1.0, 2.0, 3.0, 4.0, 5.0], 1e-6), "{x:?}");

    let mut y = vec![1i32, 4, 2, 8, 5];
    let mut t = Vec::new();
    forward_1d_i32(H, &mut y, &mut t);
    // (1,4): h = -3, l = floor(5/2) = 2; (2,8): h = -6, l = 5; 5 carried.
    assert_eq!(y, [2, 5, 5, -3, -6]);
    inverse_1d_i32(H, &mut y, &mut t);
    assert_eq!(y, [1, 4, 2, 8, 5]);

    // Negative odd sums round down.
    let mut z = vec![-3i32, 0];
    forward_1d_i32(H, &mut z, &mut t);
    assert_eq!(z, [-2, -3]);

    for n in 0..2 {
        let mut one = vec![7.5f32; n];
        forward_1d_f32(H, &mut one, &mut tmp);
        assert_eq!(one, vec![7.5f32; n]);
    }
}

#[test]
fn pyramid_hand_computed_2x2() {
    let (a, b, c, d) = (1.0f32, 2.0, 4.0, 9.0);
    // dims [1, 2, 1, 2]: x2 = row, d2 = column.
    let mut v = vec![a, b, c, d];
    forward_f32(&mut v, [1, 2, 1, 2], [H; 4]).unwrap();
    let want = [
        (a + b + c + d) / 2.0,
        (a - b + c - d) / 2.0,
        (a + b - c - d) / 2.0,
        (a - b - c + d) / 2.0,
    ];
    assert!(close(&v, &want, 1e-6), "{v:?}");
}

#[test]
fn pyramid_hand_computed_odd_line() {
    // [1, 2, 3]: level 1 -> [3/sqrt2, 3*sqrt2 | -1/sqrt2]; level 2 on the
    // low pair -> [(3/sqrt2 + 3 sqrt2)/sqrt2, (3/sqrt2 - 3 sqrt2)/sqrt2] = [4.5, -1.5].
    let mut v = vec![1.0f32, 2.0, 3.0];
    forward_f32(&mut v, [3, 1, 1, 1], [H; 4]).unwrap();
    assert!(
        close(&v, &[4.5, -1.5, -std::f32::consts::FRAC_1_SQRT_2], 1e-6),
        "{v:?}"
    );
    // Same along the last axis.
    let mut v = vec![1.0f32, 2.0, 3.0];
    forward_f32(&mut v, [1, 1, 1, 3], [H; 4]).unwrap();
    assert!(
        close(&v, &[4.5, -1.5, -std::f32::consts::FRAC_1_SQRT_2], 1e-6),
        "{v:?}"
    );
    // S-transform: (1,2) -> l = 1, h = -1; 3 carried; (1,3) -> l = 2, h = -2.
    let mut w = vec![1i32, 2, 3];
    forward_i32(&mut w, [1, 3, 1, 1], [H; 4]).unwrap();
    assert_eq!(w, [2, -2, -1]);
}

#[test]
fn constant_field_goes_to_one_coefficient() {
    // The carry keeps the low band at the scale of its neighbours, so every
    // detail of a constant field is 0 and each of the 2+3+3+4 = 12 splits
    // multiplies the DC by sqrt2: DC = c * 2^6.
    let dims = [3, 5, 7, 11];
    let n: usize = dims.iter().product();
    let mut v = vec![2.0f32; n];
    forward_f32(&mut v, dims, [H; 4]).unwrap();
    assert!((v[0] - 128.0).abs() < 1e-3, "dc {}", v[0]);
    assert!(v[1..].iter().all(|x| x.abs() < 1e-3));
    let mut w = vec![-5i32; n];
    forward_i32(&mut w, dims, [H; 4]).unwrap();
    assert_eq!(w[0], -5);
    assert!(w[1..].iter().all(|&x| x == 0));
}

#[test]
fn energy_preserved_for_even_sizes() {
    for dims in [[4, 8, 2, 16], [2, 2, 32, 64], [16, 1, 1, 8]] {
        let n: usize = dims.iter().product();
        let x = random_f32(n, 7);
        let mut v = x.clone();
        forward_f32(&mut v, dims, [H; 4]).unwrap();
        let e0: f64 = x.iter().map(|&a| (a as f64).powi(2)).sum();
        let e1: f64 = v.iter().map(|&a| (a as f64).powi(2)).sum();
        assert!((e0 - e1).abs() < 1e-5 * e0, "{dims:?}: {e0} vs {e1}");
    }
}

#[test]
fn perfect_reconstruction_all_sizes() {
    let sizes = [
        [1, 1, 1, 1],
        [1, 7, 1, 6],
        [1, 33, 1, 2],
        [2, 1, 1, 1],
        [3, 5, 7, 11],
        [9, 9, 64, 64],
        [9, 9, 512, 512],
    ];
    for dims in sizes {
        let n: usize = dims.iter().product();
        let x = random_f32(n, n as u64);
        let mut v = x.clone();
        forward_f32(&mut v, dims, [H; 4]).unwrap();
        assert!(
            max_err(&x, &v) > 1e-3 || n == 1,
            "{dims:?}: transform did nothing"
        );
        inverse_f32(&mut v, dims, [H; 4]).unwrap();
        let e = max_err(&x, &v);
        assert!(e < 1e-3, "{dims:?}: max error {e}");

        let xi = random_i32(n, 1 << 17, n as u64 + 1);
        let mut w = xi.clone();
        forward_i32(&mut w, dims, [H; 4]).unwrap();
        inverse_i32(&mut w, dims, [H; 4]).unwrap();
        assert!(w == xi, "{dims:?}: S-transform not lossless");
    }
}

#[test]
fn integer_forms_are_bijections_even_when_wrapping() {
    let dims = [3, 4, 5, 6];
    let n: usize = dims.iter().product();
    let mut x = random_i32(n, i32::MAX, 3);
    x[0] = i32::MAX;
    x[1] = i32::MIN;
    for wav in [Wavelet::Haar, Wavelet::Cdf53] {
        let mut w = x.clone();
        forward_i32(&mut w, dims, [wav; 4]).unwrap();
        inverse_i32(&mut w, dims, [wav; 4]).unwrap();
        assert!(w == x, "{wav:?}");
    }
}

/// Plain pyramid: strided gather of every line, 1D kernel, scatter.
fn reference_forward(data: &mut [f32], dims: [usize; 4], wav: [Wavelet; 4], inverse: bool) {
    let st = [dims[1] * dims[2] * dims[3], dims[2] * dims[3], dims[3], 1];
    let mut tmp = Vec::new();
    let mut line = Vec::new();
    let lv: Vec<usize> = if inverse {
        (1..=levels(dims)).rev().collect()
    } else {
        (1..=levels(dims)).collect()
    };
    for level in lv {
        let lo = low_dims(dims, level - 1);
        let split = split_axes(dims, level);
        let axes: Vec<usize> = if inverse {
            vec![3, 2, 1, 0]
        } else {
            vec![0, 1, 2, 3]
        };
        for k in axes {
            if !split[k] {
                continue;
            }
            let mut ext = lo;
            ext[k] = 1;
            for a in 0..ext[0] {
                for b in 0..ext[1] {
                    for c in 0..ext[2] {
                        for d in 0..ext[3] {
                            let base = a * st[0] + b * st[1] + c * st[2] + d * st[3];
                            line.clear();
                            line.extend((0..lo[k]).map(|i| data[base + i * st[k]]));
                            if inverse {
                                inverse_1d_f32(wav[k], &mut line, &mut tmp);
                            } else {
                                forward_1d_f32(wav[k], &mut line, &mut tmp);
                            }
                            for (i, &v) in line.iter().enumerate() {
                                data[base + i * st[k]] = v;
                            }
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn tiled_pyramid_equals_plain_strided_pyramid() {
    use Wavelet::*;
    let cases = [
        ([3, 5, 7, 11], [Haar, Cdf53, Cdf97, Haar]),
        ([9, 9, 64, 64], [Haar, Haar, Haar, Haar]),
        ([9, 9, 64, 64], [Cdf53, Haar, Cdf97, Cdf97]),
        ([2, 700, 3, 5], [Cdf97, Cdf53, Haar, Cdf53]),
        ([1, 5, 1, 4097], [Haar, Cdf97, Haar, Cdf53]),
        ([37, 3, 300, 1], [Cdf97, Cdf97, Cdf97, Cdf97]),
        // A (d1, d2) plane too large to do both pixel axes in one visit.
        ([1, 2, 513, 515], [Haar, Cdf53, Cdf97, Cdf53]),
        // Few outer blocks and long columns: the column-strip path.
        ([3, 3000, 2, 7], [Cdf53, Cdf97, Haar, Cdf97]),
        // Many x1 slabs: axes 1-3 slab by slab, with a length-1 axis 1.
        ([40, 1, 6, 7], [Cdf97, Haar, Cdf53, Cdf97]),
        ([16, 3, 1, 9], [Haar, Cdf97, Cdf97, Cdf53]),
    ];
    for (dims, wav) in cases {
        let n: usize = dims.iter().product();
        let x = random_f32(n, 11);
        let mut a = x.clone();
        let mut b = x.clone();
        forward_f32(&mut a, dims, wav).unwrap();
        reference_forward(&mut b, dims, wav, false);
        assert!(
            a == b,
            "{dims:?} {wav:?}: forward differs, max {}",
            max_err(&a, &b)
        );
        inverse_f32(&mut a, dims, wav).unwrap();
        reference_forward(&mut b, dims, wav, true);
        assert!(
            a == b,
            "{dims:?} {wav:?}: inverse differs, max {}",
            max_err(&a, &b)
        );
        assert!(max_err(&a, &x) < 1e-3);
    }
}
