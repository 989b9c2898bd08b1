//! Version 2 streams (formats/lfw.md §9) with damage: a few valid small
//! streams, then edits driven by the input (bit flips, zeroed runs,
//! deleted and inserted bytes, a cut), decoded strict and salvaging with
//! tight limits. Errors are fine; panics, hangs and values that are not
//! finite are not. Exercises the block table, the layer tables, packet
//! CRCs and the salvage accounting of `stream::embedded`.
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
        let enc = |lf: &LightField, rate, wavelets| {
            encode(
                lf,
                &EncodeOptions {
                    rate,
                    wavelets,
                    ..EncodeOptions::default()
                },
            )
            .expect("encodes")
            .bytes
        };
        vec![
            enc(
                &field([2, 3, 12, 10], 3),
                Rate::Step(3.0),
                EncodeOptions::default().wavelets,
            ),
            enc(&field([3, 2, 9, 7], 1), Rate::Lossless, [Wavelet::Cdf53; 2]),
            enc(&field([1, 1, 1, 1], 4), Rate::Step(1.0), [Wavelet::Haar; 2]),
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
            }
        }
    }
}
