//! Figures for issue 6 (random access): open time, resident memory, point
//! queries per second on one thread and on every core from a warm cache.
//!
//! ```text
//! cargo run --release --example access_bench -- encode SPEC OUT.lfw [STEP]
//! cargo run --release --example access_bench -- query FILE.lfw [QUERIES] [CACHE_MIB]
//! ```
use lfw::stream::lazy::{LazyOptions, DEFAULT_CACHE_BYTES};
use lfw::stream::{encode, mmap, EncodeOptions, Rate};
use lfw::{Error, Result};
use std::time::Instant;

fn rss_kib() -> (u64, u64) {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let get = |k: &str| {
        s.lines()
            .find(|l| l.starts_with(k))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (get("RssAnon:"), get("RssFile:"))
}

/// CPU seconds of the calling thread (`/proc/thread-self/schedstat`, ns on CPU).
fn thread_cpu() -> f64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap_or_default();
    s.split_whitespace()
        .next()
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(0.0)
        * 1e-9
}

/// CPU seconds of the whole process, all threads (`/proc/self/stat`, clock ticks of 10 ms).
fn process_cpu() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = s.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<f64> = rest
        .split_whitespace()
        .filter_map(|v| v.parse().ok())
        .collect();
    // Fields 14 and 15 (utime, stime) are the 12th and 13th after the name.
    f.get(10)
        .zip(f.get(11))
        .map_or(0.0, |(u, s)| (u + s) / 100.0)
}

fn main() -> Result<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    match a.first().map(String::as_str) {
        Some("encode") if a.len() >= 3 => {
            let t = Instant::now();
            let lf = lfw::field::open(&a[1])?;
            println!(
                "generated {} ({} MB raw) in {:.1} s",
                a[1],
                lf.samples().len() * lf.sample_type().bytes() / 1_000_000,
                t.elapsed().as_secs_f64()
            );
            let step: f32 = a
                .get(3)
                .map_or(Ok(4.0), |s| s.parse())
                .map_err(|_| Error::param("STEP"))?;
            let t = Instant::now();
            let enc = encode(
                &lf,
                &EncodeOptions {
                    rate: Rate::Step(step),
                    ..EncodeOptions::default()
                },
            )?;
            println!(
                "encoded in {:.1} s: {} bytes, {} chunks, {:.3} bpp",
                t.elapsed().as_secs_f64(),
                enc.stats.bytes,
                enc.stats.chunks,
                enc.stats.bpp
            );
            std::fs::write(&a[2], &enc.bytes).map_err(|e| Error::io(&a[2], e))
        }
        Some("query") if a.len() >= 2 => {
            let n: usize = a
                .get(2)
                .map_or(Ok(2_000_000), |s| s.parse())
                .map_err(|_| Error::param("QUERIES"))?;
            let cache = a
                .get(3)
                .map_or(Ok(DEFAULT_CACHE_BYTES), |s| {
                    s.parse::<usize>().map(|m| m << 20)
                })
                .map_err(|_| Error::param("CACHE_MIB"))?;
            let before = rss_kib();
            let t = Instant::now();
            let dec = mmap::open_with(
                a[1].as_ref(),
                LazyOptions {
                    cache_bytes: cache,
                    ..LazyOptions::default()
                },
            )?;
            let open_ms = t.elapsed().as_secs_f64() * 1e3;
            let after = rss_kib();
            let h = dec.header().clone();
            println!(
                "{}: {} bytes, dims {:?} x {}, {} chunks; open {open_ms:.2} ms; RSS anon +{} KiB, file +{} KiB",
                a[1],
                dec.source().len(),
                h.dims,
                h.channels,
                dec.index().chunks.len(),
                after.0.saturating_sub(before.0),
                after.1.saturating_sub(before.1)
            );
            let d = h.dims;
            let mut s = 0x2545_f491_4f6c_dd1du64;
            let idx: Vec<[usize; 4]> = (0..n)
                .map(|_| {
                    [0, 1, 2, 3].map(|k| {
                        s ^= s << 13;
                        s ^= s >> 7;
                        s ^= s << 17;
                        (s % d[k] as u64) as usize
                    })
                })
                .collect();
            // HOT=K: repeat the first K indices (a small working set: compute cost without memory misses).
            let idx: Vec<[usize; 4]> = match std::env::var("HOT")
                .ok()
                .and_then(|v| v.parse::<usize>().ok())
            {
                Some(k) if k > 0 => (0..n).map(|i| idx[i % k]).collect(),
                _ => idx,
            };
            let mut out = vec![0f32; n * h.channels];
            let t = Instant::now();
            dec.query_batch(&idx, &mut out)?;
            println!(
                "cold pass ({} threads): {:.2} s, {} chunks decoded, resident {:.1} MiB of {} MiB",
                rayon::current_num_threads(),
                t.elapsed().as_secs_f64(),
                dec.chunks_decoded(),
                dec.resident_bytes() as f64 / 1048576.0,
                cache >> 20
            );
            let mut o = [0f32; 4];
            let (t, c) = (Instant::now(), thread_cpu());
            for &i in &idx {
                dec.query(i, &mut o)?;
            }
            let one = n as f64 / t.elapsed().as_secs_f64();
            let one_cpu = n as f64 / (thread_cpu() - c);
            let (t, c) = (Instant::now(), process_cpu());
            dec.query_batch(&idx, &mut out)?;
            let all = n as f64 / t.elapsed().as_secs_f64();
            let all_cpu = n as f64 / (process_cpu() - c);
            let r = rss_kib();
            let mem = lfw::decode::Decoder::new(dec.source())?;
            let (t, c) = (Instant::now(), thread_cpu());
            for &i in &idx {
                mem.query(i, &mut o)?;
            }
            let inmem = n as f64 / t.elapsed().as_secs_f64();
            let inmem_cpu = n as f64 / (thread_cpu() - c);
            println!(
                "warm: 1 thread {:.2} M queries/s wall ({:.2} M per CPU-second); {} threads {:.2} M/s wall ({:.2} M per CPU-second); in-memory Decoder 1 thread {:.2} M/s wall ({:.2} M per CPU-second)\nchunks decoded {}; resident {:.1} MiB; before the in-memory decoder RSS anon {} MiB, file {} MiB",
                one / 1e6,
                one_cpu / 1e6,
                rayon::current_num_threads(),
                all / 1e6,
                all_cpu / 1e6,
                inmem / 1e6,
                inmem_cpu / 1e6,
                dec.chunks_decoded(),
                dec.resident_bytes() as f64 / 1048576.0,
                r.0 >> 10,
                r.1 >> 10
            );
            Ok(())
        }
        _ => Err(Error::param(
            "usage: access_bench encode SPEC OUT.lfw [STEP] | query FILE.lfw [QUERIES] [CACHE_MIB]",
        )),
    }
}
