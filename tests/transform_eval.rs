//! Point and region evaluation from coefficients equals the full inverse.

use lfw::transform::{
    eval_point, eval_point_i32, eval_region, eval_region_i32, forward_f32, forward_i32,
    inverse_f32, inverse_i32, levels, split_axes, Wavelet,
};
use proptest::prelude::*;
use std::cell::Cell;

fn idx(dims: [usize; 4], p: [usize; 4]) -> usize {
    ((p[0] * dims[1] + p[1]) * dims[2] + p[2]) * dims[3] + p[3]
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

fn positions(dims: [usize; 4], seed: u64, count: usize) -> Vec<[usize; 4]> {
    let mut s = seed | 1;
    let mut next = |n: usize| {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s % n as u64) as usize
    };
    let mut v: Vec<[usize; 4]> = (0..count)
        .map(|_| [next(dims[0]), next(dims[1]), next(dims[2]), next(dims[3])])
        .collect();
    // Always include both corners (the boundary mirroring).
    v.push([0; 4]);
    v.push(dims.map(|n| n - 1));
    v
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn point_equals_full_inverse_f32(
        d in [1usize..=24, 1usize..=24, 1usize..=24, 1usize..=24],
        w in [wavelet(), wavelet(), wavelet(), wavelet()],
        seed in any::<u64>(),
    ) {
        let n: usize = d.iter().product();
        let x = samples(n, seed);
        let mut c = x.clone();
        forward_f32(&mut c, d, w).unwrap();
        let mut full = c.clone();
        inverse_f32(&mut full, d, w).unwrap();
        for p in positions(d, seed ^ 0x55, 12) {
            let v = eval_point(d, w, |i| c[idx(d, i)], p);
            let want = full[idx(d, p)];
            // Same arithmetic in the same order: bit-identical.
            prop_assert!(v.to_bits() == want.to_bits(), "dims {:?} {:?} at {:?}: {} vs {}", d, w, p, v, want);
            prop_assert!((v - x[idx(d, p)]).abs() < 0.03);
        }
    }

    #[test]
    fn point_equals_full_inverse_i32(
        d in [1usize..=24, 1usize..=24, 1usize..=24, 1usize..=24],
        w in [integer_wavelet(), integer_wavelet(), integer_wavelet(), integer_wavelet()],
        seed in any::<u64>(),
    ) {
        let n: usize = d.iter().product();
        let x: Vec<i32> = samples(n, seed).iter().map(|&v| v as i32 * 131 - 9000).collect();
        let mut c = x.clone();
        forward_i32(&mut c, d, w).unwrap();
        for p in positions(d, seed ^ 0xaa, 12) {
            let v = eval_point_i32(d, w, |i| c[idx(d, i)], p).unwrap();
            prop_assert_eq!(v, x[idx(d, p)], "dims {:?} {:?} at {:?}", d, w, p);
        }
    }
}

#[test]
fn region_equals_slice_of_full_inverse() {
    use Wavelet::*;
    let d = [5, 9, 17, 12];
    let n: usize = d.iter().product();
    for w in [[Haar; 4], [Cdf53, Haar, Cdf97, Cdf53], [Cdf97; 4]] {
        let x = samples(n, 3);
        let mut c = x.clone();
        forward_f32(&mut c, d, w).unwrap();
        let mut full = c.clone();
        inverse_f32(&mut full, d, w).unwrap();
        let (lo, hi) = ([1, 0, 3, 7], [4, 9, 17, 10]);
        let r = eval_region(d, w, |i| c[idx(d, i)], lo, hi).unwrap();
        let mut k = 0;
        for a in lo[0]..hi[0] {
            for b in lo[1]..hi[1] {
                for e in lo[2]..hi[2] {
                    for f in lo[3]..hi[3] {
                        assert_eq!(r[k].to_bits(), full[idx(d, [a, b, e, f])].to_bits());
                        k += 1;
                    }
                }
            }
        }
        assert_eq!(k, r.len());
    }
    let xi: Vec<i32> = samples(n, 4).iter().map(|&v| v as i32).collect();
    let mut ci = xi.clone();
    let w = [Cdf53, Haar, Cdf53, Cdf53];
    forward_i32(&mut ci, d, w).unwrap();
    let r = eval_region_i32(d, w, |i| ci[idx(d, i)], [0; 4], d).unwrap();
    assert_eq!(r, xi);
    let mut back = ci.clone();
    inverse_i32(&mut back, d, w).unwrap();
    assert_eq!(back, xi);
}

#[test]
fn haar_reads_a_single_chain() {
    // Power-of-two dims: every level pairs every split axis, so a query reads
    // the DC plus 2^a - 1 detail coefficients at each level splitting a axes.
    let d = [4, 8, 16, 2];
    let n: usize = d.iter().product();
    let mut c = samples(n, 9);
    forward_f32(&mut c, d, [Wavelet::Haar; 4]).unwrap();
    let want: usize = 1
        + (1..=levels(d))
            .map(|l| (1usize << split_axes(d, l).iter().filter(|&&s| s).count()) - 1)
            .sum::<usize>();
    assert_eq!(want, 1 + 15 + 7 + 3 + 1);
    for p in positions(d, 17, 20) {
        let reads = Cell::new(0usize);
        eval_point(
            d,
            [Wavelet::Haar; 4],
            |i| {
                reads.set(reads.get() + 1);
                c[idx(d, i)]
            },
            p,
        );
        assert_eq!(reads.get(), want, "at {p:?}");
    }
}

#[test]
fn biorthogonal_reads_only_a_local_window() {
    // Along one axis of 1024 samples a point needs a handful of
    // coefficients per level, not the line.
    let d = [1, 1, 1, 1024];
    let mut c = samples(1024, 5);
    forward_f32(&mut c, d, [Wavelet::Cdf97; 4]).unwrap();
    let reads = Cell::new(0usize);
    eval_point(
        d,
        [Wavelet::Cdf97; 4],
        |i| {
            reads.set(reads.get() + 1);
            c[i[3]]
        },
        [0, 0, 0, 517],
    );
    // 10 levels, at most 7 low + 8 detail coefficients each (9/7 synthesis supports).
    assert!(reads.get() <= 10 * 15, "{}", reads.get());
    assert!(reads.get() >= 10, "{}", reads.get());
}

#[test]
fn bad_queries_are_clean() {
    let d = [2, 2, 2, 2];
    assert!(eval_point(d, [Wavelet::Haar; 4], |_| 1.0, [2, 0, 0, 0]).is_nan());
    assert!(eval_point([0, 2, 2, 2], [Wavelet::Haar; 4], |_| 1.0, [0; 4]).is_nan());
    assert!(eval_point_i32(d, [Wavelet::Cdf97; 4], |_| 1, [0; 4]).is_err());
    assert!(eval_point_i32(d, [Wavelet::Haar; 4], |_| 1, [0, 0, 5, 0]).is_err());
    assert!(eval_region(d, [Wavelet::Haar; 4], |_| 1.0, [1; 4], [1, 2, 2, 2]).is_err());
    assert!(eval_region(d, [Wavelet::Haar; 4], |_| 1.0, [0; 4], [3, 2, 2, 2]).is_err());
    // A single sample is its own coefficient.
    assert_eq!(
        eval_point([1; 4], [Wavelet::Cdf97; 4], |_| 4.5, [0; 4]),
        4.5
    );
}
