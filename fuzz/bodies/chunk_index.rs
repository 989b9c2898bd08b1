//! The chunk index and the salvage resync of version 1 streams (lfw §4,
//! §6.3): a few valid small streams (a Haar tree of several chunks, a
//! zstd-coded one, a quality-layered one), then edits driven by the input
//! (bit flips, zeroed runs, deleted and inserted runs, a copy of one region
//! over another, a second stream appended, a cut). `reader::scan` strict and
//! salvaging, then the salvaging decoder, with tight limits. Errors are
//! fine; panics, hangs, chunks outside the bytes or overlapping, and an
//! account of more chunks than there are, are not.
//!
//! Shared by the fuzz target and `tests/fuzz_regressions.rs`.
use lfw::decode::{DecodeOptions, Decoder};
use lfw::field::{LightField, Samples};
use lfw::stream::{encode, reader, Coder, EncodeOptions, Limits, Rate};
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
        let enc = |lf: &LightField, opts: EncodeOptions| encode(lf, &opts).expect("encodes").bytes;
        vec![
            enc(
                &field([2, 2, 8, 8], 3),
                EncodeOptions {
                    rate: Rate::Quality(60),
                    chunk_nodes: 3,
                    ..EncodeOptions::haar_tree()
                },
            ),
            enc(
                &field([2, 3, 6, 5], 1),
                EncodeOptions {
                    rate: Rate::Lossless,
                    chunk_nodes: 4,
                    coder: Coder::Zstd,
                    ..EncodeOptions::haar_tree()
                },
            ),
            enc(
                &field([2, 2, 4, 8], 1),
                EncodeOptions {
                    rate: Rate::Step(2.0),
                    layers: 3,
                    chunk_nodes: 4,
                    ..EncodeOptions::haar_tree()
                },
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
        let n = op[3] as usize;
        match op[0] % 7 {
            0 => b[at] ^= 1 << (n % 8),
            1 => {
                let end = (at + n).min(b.len());
                b[at..end].iter_mut().for_each(|x| *x = 0);
            }
            2 => {
                let end = (at + 1 + n % 32).min(b.len());
                b.drain(at..end);
            }
            3 => {
                let ins = vec![n as u8; 1 + n % 32];
                b.splice(at..at, ins);
            }
            4 => {
                // A region copied over another: a chunk header where a
                // payload was, a duplicated chunk.
                let from = (n * 7) % b.len();
                let len = (1 + n).min(b.len() - from).min(b.len() - at);
                let src = b[from..from + len].to_vec();
                b[at..at + len].copy_from_slice(&src);
            }
            5 => {
                let other = &all[n % all.len()];
                b.extend_from_slice(other);
            }
            _ => b.truncate(at),
        }
    }
    let limits = Limits::tight();
    for salvage in [false, true] {
        let Ok(index) = reader::scan(&b, &limits, salvage) else {
            continue;
        };
        // Strict: chunks one after the other. Salvage may find a chunk
        // header inside the payload of the chunk before (the resync starts
        // there, lfw §6.4; that chunk then fails its CRC): offsets increase.
        let (mut start, mut end) = (0u64, index.header.len as u64);
        for c in &index.chunks {
            if salvage {
                assert!(c.offset > start, "chunks go backwards");
            } else {
                assert!(c.offset == end, "chunks not one after the other");
            }
            (start, end) = (c.offset, c.end());
            assert!(end <= b.len() as u64, "a chunk past the bytes");
        }
        assert_eq!(index.bytes_used, end);
        assert!(index.chunks.len() as u64 <= index.header.total_chunks);
    }
    let opts = DecodeOptions {
        limits,
        salvage: true,
    };
    let Ok(dec) = Decoder::with_options(&b, opts) else {
        return;
    };
    let u = dec.usage();
    assert!(u.bytes <= b.len() as u64);
    assert!(u.nodes <= dec.header().total_nodes);
    let h = dec.header();
    let n = h.dims.iter().product::<usize>() * h.channels;
    if n <= 1 << 16 {
        if let Ok(v) = dec.decode_values() {
            assert_eq!(v.len(), n);
            assert!(v.iter().all(|x| x.is_finite()));
        }
    }
}
