//! Figures for issue 6 (random access): open time, resident memory, point
//! queries per second on one thread and on every core from a warm cache.
//!
//! ```text
//! cargo run --release --example access_bench -- encode SPEC OUT.lfw [STEP]
//! cargo run --release --example access_bench -- query FILE.lfw [QUERIES] [CACHE_MIB]
//! ```
//!
//! `query` prints: open time and memory (RSS growth, peak `VmHWM`), a cold
//! pass, warm point queries per second on 1 thread (a `query` loop) and on
//! 2 threads (`query_batch` on a 2-thread pool), wall and per CPU-second,
//! the in-memory `Decoder` for comparison, and a cache-bound check: random
//! queries on 2 threads with a budget of a quarter of the resident total,
//! the most resident bytes seen against that budget. Streams with CDF axes
//! (which the mmap reader refuses) get the in-memory figures only.
use lfw::decode::Decoder;
use lfw::stream::lazy::{LazyOptions, DEFAULT_CACHE_BYTES};
use lfw::stream::mmap::MappedFile;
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

/// `VmHWM` (peak resident) and `VmRSS` of this process, KiB.
fn peak_kib() -> (u64, u64) {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let get = |k: &str| {
        s.lines()
            .find(|l| l.starts_with(k))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (get("VmHWM:"), get("VmRSS:"))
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
                    ..EncodeOptions::haar_tree()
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
            query(&a[1], n, cache)
        }
        _ => Err(Error::param(
            "usage: access_bench encode SPEC OUT.lfw [STEP] | query FILE.lfw [QUERIES] [CACHE_MIB]",
        )),
    }
}

fn random_indices(d: [usize; 4], n: usize, seed: u64) -> Vec<[usize; 4]> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            [0, 1, 2, 3].map(|k| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s % d[k] as u64) as usize
            })
        })
        .collect()
}

/// Queries per second, wall and per CPU-second: `f` on the calling thread
/// (`threads == 1`) or on a pool of `threads` (process CPU time).
fn rate(n: usize, threads: usize, f: impl FnOnce() -> Result<()> + Send) -> Result<(f64, f64)> {
    if threads == 1 {
        let (t, c) = (Instant::now(), thread_cpu());
        f()?;
        return Ok((
            n as f64 / t.elapsed().as_secs_f64() / 1e6,
            n as f64 / (thread_cpu() - c) / 1e6,
        ));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::param(e.to_string()))?;
    let (t, c) = (Instant::now(), process_cpu());
    pool.install(f)?;
    Ok((
        n as f64 / t.elapsed().as_secs_f64() / 1e6,
        n as f64 / (process_cpu() - c).max(1e-9) / 1e6,
    ))
}

fn query(path: &str, n: usize, cache: usize) -> Result<()> {
    let before = rss_kib();
    let t = Instant::now();
    let opened = mmap::open_with(
        path.as_ref(),
        LazyOptions {
            cache_bytes: cache,
            ..LazyOptions::default()
        },
    );
    let open_ms = t.elapsed().as_secs_f64() * 1e3;
    let dec = match opened {
        Ok(d) => d,
        Err(Error::Param(m)) => {
            println!("{path}: mmap reader: {m}; the in-memory Decoder only");
            return in_memory_only(path, n);
        }
        Err(e) => return Err(e),
    };
    let after = rss_kib();
    let h = dec.header().clone();
    println!(
        "{path}: {} bytes, dims {:?} x {}, wavelets {:?}, {} chunks; open {open_ms:.2} ms; RSS anon +{} KiB, file +{} KiB",
        dec.source().len(),
        h.dims,
        h.channels,
        h.wavelets,
        dec.index().chunks.len(),
        after.0.saturating_sub(before.0),
        after.1.saturating_sub(before.1)
    );
    let idx = random_indices(h.dims, n, 0x2545_f491_4f6c_dd1d);
    // HOT=K: repeat the first K indices (a small working set: compute cost without memory misses).
    let idx: Vec<[usize; 4]> = match std::env::var("HOT")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        Some(k) if k > 0 => (0..n).map(|i| idx[i % k]).collect(),
        _ => idx,
    };
    let c = h.channels;
    let mut out = vec![0f32; n * c];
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
    let one = rate(n, 1, || {
        let mut o = [0f32; 4];
        idx.iter().try_for_each(|&i| dec.query(i, &mut o))
    })?;
    let two = rate(n, 2, || dec.query_batch(&idx, &mut out))?;
    let (hwm, rss) = peak_kib();
    println!(
        "warm mmap reader: 1 thread {:.2} M queries/s wall ({:.2} M per CPU-second); 2 threads {:.2} M/s wall ({:.2} M per CPU-second)",
        one.0, one.1, two.0, two.1
    );
    println!(
        "  chunks decoded {}; resident {:.1} MiB; process VmRSS {} MiB, peak VmHWM {} MiB",
        dec.chunks_decoded(),
        dec.resident_bytes() as f64 / 1048576.0,
        rss >> 10,
        hwm >> 10
    );
    let total = dec.resident_bytes();
    let mem = Decoder::new(dec.source())?;
    let m1 = rate(n, 1, || {
        let mut o = [0f32; 4];
        idx.iter().try_for_each(|&i| mem.query(i, &mut o))
    })?;
    let m2 = rate(n, 2, || mem.query_batch(&idx, &mut out))?;
    println!(
        "in-memory Decoder ({} MiB decoded): 1 thread {:.2} M/s wall ({:.2} M per CPU-second); 2 threads {:.2} M/s wall ({:.2} M per CPU-second)",
        mem.memory_bytes() >> 20,
        m1.0,
        m1.1,
        m2.0,
        m2.1
    );
    drop(mem);
    // The cache bound: a budget of a quarter of what the warm pass kept.
    let budget = (total / 4).max(1 << 16);
    let small = mmap::open_with(
        path.as_ref(),
        LazyOptions {
            cache_bytes: budget,
            ..LazyOptions::default()
        },
    )?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .map_err(|e| Error::param(e.to_string()))?;
    let mut most = 0usize;
    let t = Instant::now();
    let m = n.min(20_000);
    for part in idx[..m].chunks(4096) {
        pool.install(|| small.query_batch(part, &mut out[..part.len() * c]))?;
        most = most.max(small.resident_bytes());
    }
    println!(
        "cache bound: budget {:.2} MiB, most resident between batches {:.2} MiB ({}), {} chunk decodes for {m} queries on 2 threads, {:.2} M/s wall",
        budget as f64 / 1048576.0,
        most as f64 / 1048576.0,
        if most <= budget { "within" } else { "OVER" },
        small.chunks_decoded(),
        m as f64 / t.elapsed().as_secs_f64() / 1e6
    );
    Ok(())
}

/// Point queries through the in-memory decoder (streams with CDF axes).
fn in_memory_only(path: &str, n: usize) -> Result<()> {
    let map = MappedFile::open(path.as_ref())?;
    let t = Instant::now();
    let mem = Decoder::new(&map)?;
    let h = mem.header().clone();
    let idx = random_indices(h.dims, n, 0x2545_f491_4f6c_dd1d);
    let mut o = [0f32; 4];
    // The first query places the coefficient planes (the whole field).
    mem.query(idx[0], &mut o)?;
    println!(
        "{path}: dims {:?} x {}, wavelets {:?}; open + first query {:.2} s",
        h.dims,
        h.channels,
        h.wavelets,
        t.elapsed().as_secs_f64()
    );
    let mut out = vec![0f32; n * h.channels];
    let m1 = rate(n, 1, || idx.iter().try_for_each(|&i| mem.query(i, &mut o)))?;
    let m2 = rate(n, 2, || mem.query_batch(&idx, &mut out))?;
    let (hwm, rss) = peak_kib();
    println!(
        "in-memory Decoder: 1 thread {:.3} M/s wall ({:.3} M per CPU-second); 2 threads {:.3} M/s wall ({:.3} M per CPU-second); VmRSS {} MiB, peak VmHWM {} MiB",
        m1.0,
        m1.1,
        m2.0,
        m2.1,
        rss >> 10,
        hwm >> 10
    );
    Ok(())
}
