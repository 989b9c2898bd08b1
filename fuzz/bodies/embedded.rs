//! Version 2 streams (formats/lfw.md §9) with damage: a few valid small
//! streams, then edits driven by the input (bit flips, zeroed runs,
//! deleted and inserted bytes, a cut), decoded strict and salvaging with
//! tight limits. Errors are fine; panics, hangs and values that are not
//! finite are not. Exercises the block table, the layer tables, packet
//! CRCs and the salvage accounting of `stream::embedded`, and the random
//! access paths (`BlockReader`, the local inverse, the query tiles): a
//! region and point queries must equal the whole decode bit for bit.
//!
//! Shared by the fuzz target and `tests/fuzz_regressions.rs`.
use lfw::decode::{DecodeOptions, Decoder};
use lfw::field::{LightField, Samples};
use lfw::stream::{encode, EncodeOptions, Limits, Rate};
use lfw::transform::Wavelet;
use std::sync::OnceLock;

fn streams() -> &'static [Vec<u8>] {
    static S: OnceLock<Vec<Vec<u8>>> = OnceLock::new();
    S.get_or_init(|| {
        let field = |dims: [usize; 4], c: usize| {
            let n = dims.iter().product::<usize>() * c;
            let v: Vec<u8> = (0..n)
                .map(|j| ((j * 37 + (j / 7) * 11) % 251) as u8)
                .collect();
            LightField::new(dims, c, Samples::U8(v)).expect("valid field")
        };
        let enc_d = |lf: &LightField, rate, wavelets, disparity| {
            encode(
                lf,
                &EncodeOptions {
                    rate,
                    wavelets,
                    disparity,
                    ..EncodeOptions::default()
                },
            )
            .expect("encodes")
            .bytes
        };
        let enc = |lf: &LightField, rate, wavelets| enc_d(lf, rate, wavelets, None);
        vec![
            enc(
                &field([2, 3, 12, 10], 3),
                Rate::Step(3.0),
                EncodeOptions::default().wavelets,
            ),
            enc(&field([3, 2, 9, 7], 1), Rate::Lossless, [Wavelet::Cdf53; 2]),
            enc(&field([1, 1, 1, 1], 4), Rate::Step(1.0), [Wavelet::Haar; 2]),
            enc_d(
                &field([3, 4, 11, 13], 3),
                Rate::Step(2.0),
                EncodeOptions::default().wavelets,
                Some([0.625, -1.5]),
            ),
        ]
    })
}

/// The target: any input may fail; none may panic.
pub fn run(data: &[u8]) {
    let Some((&pick, ops)) = data.split_first() else {
        return;
    };
    let all = streams();
    let mut b = all[pick as usize % all.len()].clone();
    for op in ops.chunks_exact(4).take(8) {
        if b.is_empty() {
            break;
        }
        let at = u16::from_le_bytes([op[1], op[2]]) as usize % b.len();
        match op[0] % 5 {
            0 => b[at] ^= 1 << (op[3] % 8),
            1 => {
                let end = (at + op[3] as usize).min(b.len());
                b[at..end].iter_mut().for_each(|x| *x = 0);
            }
            2 => {
                let end = (at + 1 + op[3] as usize % 16).min(b.len());
                b.drain(at..end);
            }
            3 => b.insert(at, op[3]),
            _ => b.truncate(at),
        }
    }
    for salvage in [false, true] {
        let opts = DecodeOptions {
            limits: Limits::tight(),
            salvage,
        };
        let Ok(dec) = Decoder::with_options(&b, opts) else {
            continue;
        };
        assert!(dec.usage().bytes <= b.len() as u64);
        let h = dec.header();
        let n = h.dims.iter().product::<usize>() * h.channels;
        if n <= 1 << 16 {
            if let Ok(v) = dec.decode_values() {
                assert_eq!(v.len(), n);
                assert!(v.iter().all(|x| x.is_finite()));
                same_as_whole(&b, opts, pick, &v);
            }
        }
    }
}

/// A box picked by `seed`, decoded alone, and point queries, through a
/// fresh decoder: the same values as the whole decode `whole`.
fn same_as_whole(b: &[u8], opts: DecodeOptions, seed: u8, whole: &[f32]) {
    let Ok(dec) = Decoder::with_options(b, opts) else {
        return;
    };
    let (d, c) = (dec.header().dims, dec.header().channels);
    let mut s = u64::from(seed) + 1;
    let mut next = |n: usize| {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 33) as usize % n
    };
    let lo: [usize; 4] = std::array::from_fn(|k| next(d[k]));
    let hi: [usize; 4] = std::array::from_fn(|k| lo[k] + 1 + next(d[k] - lo[k]));
    let at = |i: [usize; 4]| (((i[0] * d[1] + i[1]) * d[2] + i[2]) * d[3] + i[3]) * c;
    if let Ok(r) = dec.decode_region(lo, hi) {
        let rd: [usize; 4] = std::array::from_fn(|k| hi[k] - lo[k]);
        let vals = r.samples().to_f32();
        for (j, v) in vals.chunks(c).enumerate() {
            let i = [
                lo[0] + j / (rd[1] * rd[2] * rd[3]),
                lo[1] + (j / (rd[2] * rd[3])) % rd[1],
                lo[2] + (j / rd[3]) % rd[2],
                lo[3] + j % rd[3],
            ];
            let w = &whole[at(i)..at(i) + c];
            // The region is in the sample type: compare after the same rounding.
            let round = LightField::new(
                [1, 1, 1, 1],
                c,
                lfw::field::Samples::from_f32(r.sample_type(), w),
            )
            .map(|f| f.samples().to_f32());
            if let Ok(w) = round {
                assert!(
                    v.iter().zip(&w).all(|(a, b)| a.to_bits() == b.to_bits()),
                    "region {lo:?}..{hi:?} differs at {i:?}"
                );
            }
        }
    }
    let mut out = vec![0f32; c];
    for _ in 0..4 {
        let i: [usize; 4] = std::array::from_fn(|k| next(d[k]));
        if dec.query(i, &mut out).is_ok() {
            let w = &whole[at(i)..at(i) + c];
            assert!(
                out.iter().zip(w).all(|(a, b)| a.to_bits() == b.to_bits()),
                "query {i:?} differs"
            );
        }
    }
}
