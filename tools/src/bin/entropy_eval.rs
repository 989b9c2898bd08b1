//! entropy_eval: chunk payload coders compared on real coefficient trees.
//!
//! ```text
//! cargo run --release -p lfw-tools --bin entropy_eval -- DATASET... [--steps 32,128,512]
//! ```
//!
//! Encodes each dataset (anything `lfw::field::open` reads) with lfw at each
//! quantiser step, for Haar and for 5/3 x 9/7, plus lossless with Haar,
//! 5/3, and Haar on the camera axes x 5/3 on the pixel axes; decodes
//! every chunk's node records and codes them again chunk by chunk (coder
//! state reset per chunk) with zstd as the stream stores them (level 3),
//! zstd -19 of the same raw records, and the context-modelled range coder
//! (`lfw::stream::entropy`). Prints a markdown table: payload bytes of all
//! chunks, the bits per pixel (all views, RGB) of the range-coded stream,
//! the single-thread time to decode all payloads to records (zstd + raw
//! parse against the range decoder; best of 3), the slowest single chunk
//! for each (what a point query that misses the cache pays at most on top
//! of its chain), and for Haar streams the median time of a point query
//! from a cold cache through `LazyDecoder` (zstd stream against the same
//! settings written with `--coder range`; 64 random samples).

use lfw::stream::chunk::{decode_raw, encode_raw};
use lfw::stream::entropy::{decode_nodes, encode_nodes, ChunkShape};
use lfw::stream::lazy::LazyDecoder;
use lfw::stream::{reader, Coder, EncodeOptions, Limits, Rate};
use lfw::transform::Wavelet;
use std::time::Instant;

fn best_of_3(mut f: impl FnMut() -> usize) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        std::hint::black_box(f());
        best = best.min(t.elapsed().as_secs_f64());
    }
    best
}

/// Median microseconds of a point query at 64 random samples, cache cleared before each.
fn cold_query_us(bytes: &[u8], dims: [usize; 4], ch: usize) -> f64 {
    let Ok(lazy) = LazyDecoder::new(bytes) else {
        return f64::NAN;
    };
    let mut s = 0x2545_F491_4F6C_DD1Du64;
    let mut out = vec![0f32; ch];
    let mut times = Vec::new();
    for _ in 0..64 {
        let mut idx = [0usize; 4];
        for (i, d) in idx.iter_mut().zip(dims) {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            *i = (s % d as u64) as usize;
        }
        lazy.clear_cache();
        let t = Instant::now();
        lazy.query(idx, &mut out).expect("query");
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

fn main() {
    let mut sets = Vec::new();
    let mut steps: Vec<f32> = vec![32.0, 128.0, 512.0];
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--steps" {
            let list = args.next().unwrap_or_default();
            steps = list.split(',').filter_map(|s| s.parse().ok()).collect();
        } else {
            sets.push(a);
        }
    }
    if sets.is_empty() || steps.is_empty() {
        eprintln!("usage: entropy_eval DATASET... [--steps 32,128,512]");
        std::process::exit(2);
    }
    println!("| dataset | wavelets | setting | bpp (zstd stream) | bpp (rc stream) | chunks | nodes | values | zstd-3 payloads | zstd-19 | range coder | rc / zstd-3 | decode zstd-3 + parse ms | decode rc ms | rc M values/s | slowest chunk zstd / rc ms | cold query zstd / rc us |");
    println!("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for set in &sets {
        let field = match lfw::field::open(set) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("{set}: {e}");
                std::process::exit(2);
            }
        };
        let name = std::path::Path::new(set)
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut runs: Vec<(&str, [Wavelet; 2], Rate)> = Vec::new();
        for (wn, w) in [
            ("Haar", [Wavelet::Haar; 2]),
            ("5/3 x 9/7", [Wavelet::Cdf53, Wavelet::Cdf97]),
        ] {
            for &s in &steps {
                runs.push((wn, w, Rate::Step(s)));
            }
        }
        runs.push(("Haar", [Wavelet::Haar; 2], Rate::Lossless));
        runs.push(("5/3", [Wavelet::Cdf53; 2], Rate::Lossless));
        runs.push((
            "Haar x 5/3",
            [Wavelet::Haar, Wavelet::Cdf53],
            Rate::Lossless,
        ));
        for (wn, wavelets, rate) in runs {
            let opts = EncodeOptions {
                wavelets,
                rate,
                ..EncodeOptions::default()
            };
            let label = match rate {
                Rate::Step(s) => format!("step={s}"),
                _ => "lossless".into(),
            };
            let enc = match lfw::stream::encode(&field, &opts) {
                Ok(e) => e,
                Err(e) => {
                    eprintln!("{name} {wn} {label}: {e}");
                    continue;
                }
            };
            let bytes = &enc.bytes;
            let Ok(idx) = reader::scan(bytes, &Limits::default(), false) else {
                eprintln!("{name} {wn} {label}: scan failed");
                continue;
            };
            let header = &idx.header;
            let layout = header.layout();
            let ch = header.channels;
            let (mut z3, mut z19, mut rc) = (0usize, 0usize, 0usize);
            let mut chunks = Vec::new();
            let (mut nodes, mut values) = (0usize, 0usize);
            for info in &idx.chunks {
                let c = reader::decode_chunk(bytes, header, info).expect("a fresh stream decodes");
                let shape = ChunkShape {
                    level: info.header.level,
                    channels: ch,
                    split: layout.split_mask(info.header.level),
                    root: info.header.first_node == 0,
                };
                let mut raw = Vec::new();
                encode_raw(shape.level, &c, &mut raw);
                z3 += info.header.payload_len as usize;
                z19 += zstd::bulk::compress(&raw, 19).expect("zstd").len();
                let coded =
                    encode_nodes(&shape, &c).expect("records from the codec are consistent");
                assert_eq!(
                    decode_nodes(&coded, &shape, c.masks.len(), 0).expect("decodes"),
                    c
                );
                rc += coded.len();
                nodes += c.masks.len();
                values += c.vals.len();
                chunks.push((
                    shape,
                    c.masks.len(),
                    raw.len(),
                    bytes[info.payload_range()].to_vec(),
                    coded,
                ));
            }
            let t_z = best_of_3(|| {
                let mut k = 0;
                for (s, n, rl, z, _) in &chunks {
                    let raw = zstd::bulk::decompress(z, *rl).expect("zstd");
                    k += decode_raw(&raw, s.level, *n, s.channels, s.split, s.root, 0)
                        .expect("raw")
                        .vals
                        .len();
                }
                k
            });
            let t_rc = best_of_3(|| {
                let mut k = 0;
                for (s, n, _, _, coded) in &chunks {
                    k += decode_nodes(coded, s, *n, 0).expect("rc").vals.len();
                }
                k
            });
            let (mut slow_z, mut slow_rc) = (0f64, 0f64);
            for (s, n, rl, z, coded) in &chunks {
                slow_z = slow_z.max(best_of_3(|| {
                    let raw = zstd::bulk::decompress(z, *rl).expect("zstd");
                    decode_raw(&raw, s.level, *n, s.channels, s.split, s.root, 0)
                        .expect("raw")
                        .vals
                        .len()
                }));
                slow_rc = slow_rc.max(best_of_3(|| {
                    decode_nodes(coded, s, *n, 0).expect("rc").vals.len()
                }));
            }
            let dims = header.dims;
            let pixels = (dims.iter().product::<usize>()) as f64;
            let rc_bytes = bytes.len() - z3 + rc;
            let cold = if wavelets == [Wavelet::Haar; 2] {
                let ropts = EncodeOptions {
                    coder: Coder::Range,
                    ..opts.clone()
                };
                let renc = lfw::stream::encode(&field, &ropts).expect("encodes");
                assert_eq!(
                    renc.bytes.len(),
                    rc_bytes,
                    "range stream = re-coded payloads"
                );
                format!(
                    "{:.0} / {:.0}",
                    cold_query_us(bytes, dims, ch),
                    cold_query_us(&renc.bytes, dims, ch)
                )
            } else {
                "-".into()
            };
            println!(
                "| {name} | {wn} | {label} | {:.4} | {:.4} | {} | {nodes} | {values} | {z3} | {z19} | {rc} | {:.3} | {:.1} | {:.1} | {:.1} | {:.2} / {:.2} | {cold} |",
                bytes.len() as f64 * 8.0 / pixels,
                rc_bytes as f64 * 8.0 / pixels,
                idx.chunks.len(),
                rc as f64 / z3 as f64,
                t_z * 1e3,
                t_rc * 1e3,
                values as f64 / t_rc / 1e6,
                slow_z * 1e3,
                slow_rc * 1e3
            );
        }
    }
}
