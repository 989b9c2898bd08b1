//! entropy_eval: chunk payload coders compared on real coefficient trees.
//!
//! ```text
//! cargo run --release -p lfw-tools --bin entropy_eval -- DATASET... [--steps 32,128,512]
//! ```
//!
//! Encodes each dataset (anything `lfw::field::open` reads) with lfw at each
//! quantiser step, for Haar and for 5/3 x 9/7, plus Haar lossless; decodes
//! every chunk's node records and codes them again chunk by chunk (coder
//! state reset per chunk) with zstd as the stream stores them (level 3),
//! zstd -19 of the same raw records, and the context-modelled range coder
//! (`lfw::stream::entropy`). Prints a markdown table: payload bytes of all
//! chunks, and the single-thread time to decode all payloads to records
//! (zstd + raw parse against the range decoder; best of 3).

use lfw::stream::chunk::{decode_raw, encode_raw};
use lfw::stream::entropy::{decode_nodes, encode_nodes, ChunkShape};
use lfw::stream::{reader, EncodeOptions, Limits, Rate};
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
    println!("| dataset | wavelets | setting | bpp (zstd stream) | chunks | nodes | values | zstd-3 payloads | zstd-19 | range coder | rc / zstd-3 | decode zstd-3 + parse ms | decode rc ms | rc M values/s |");
    println!("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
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
            println!(
                "| {name} | {wn} | {label} | {:.4} | {} | {nodes} | {values} | {z3} | {z19} | {rc} | {:.3} | {:.1} | {:.1} | {:.1} |",
                enc.stats.bpp,
                idx.chunks.len(),
                rc as f64 / z3 as f64,
                t_z * 1e3,
                t_rc * 1e3,
                values as f64 / t_rc / 1e6
            );
        }
    }
}
