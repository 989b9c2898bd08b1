//! Windowed access to a version 2 stream (the default): open, the first
//! point query, one view, a tile of every view and the whole field, side
//! by side in one run, each from a file freshly opened through
//! `lfw::open` (a memory map), with the code-blocks each decoded; then
//! warm point queries.
//!
//! ```text
//! cargo run --release --example window_bench -- FILE.lfw [QUERIES]
//! ```
use lfw::decode::Decoder;
use lfw::{Error, Result};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// The file opened through `lfw::open`, as the decoder of a version 2 stream.
fn open(path: &str) -> Result<Decoder> {
    match lfw::open(path)? {
        lfw::Opened::Decoder(d) => Ok(d),
        lfw::Opened::Chunks(_) => Err(Error::param("a version 1 stream: see access_bench")),
    }
}

/// Median of 3 wall times (ms) of `f` on a freshly opened file, and the
/// blocks it decoded.
fn timed(path: &str, f: impl Fn(&Decoder) -> Result<()>) -> Result<(f64, usize, usize)> {
    let mut t = Vec::new();
    let mut used = (0, 0);
    for _ in 0..3 {
        let dec = open(path)?;
        let s = Instant::now();
        f(&dec)?;
        t.push(s.elapsed().as_secs_f64() * 1e3);
        used = dec.blocks_decoded().unwrap_or((0, 0));
    }
    Ok((median(t), used.0, used.1))
}

fn main() -> Result<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let path = a
        .first()
        .ok_or_else(|| Error::param("usage: window_bench FILE.lfw [QUERIES]"))?;
    let n: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(2_000_000);
    let bytes = std::fs::metadata(path)
        .map_err(|e| Error::io(path, e))?
        .len();
    let mut t = Vec::new();
    for _ in 0..3 {
        let s = Instant::now();
        let d = open(path)?;
        t.push(s.elapsed().as_secs_f64() * 1e3);
        drop(d);
    }
    let open_ms = median(t);
    let dec = open(path)?;
    let h = dec.header().clone();
    let d = h.dims;
    if dec.blocks_decoded().is_none() {
        return Err(Error::param("a version 1 stream: see access_bench"));
    }
    println!(
        "{path}: {bytes} bytes, dims {:?} x {}, compensated {}; open (map + tables) {open_ms:.2} ms",
        d,
        h.channels,
        h.compensated()
    );
    let mid = [d[0] / 2, d[1] / 2, d[2] / 2, d[3] / 2];
    let mut o = vec![0f32; h.channels];
    let first = timed(path, |dec| dec.query(mid, &mut o.clone()))?;
    let view = timed(path, |dec| {
        dec.decode_region([mid[0], mid[1], 0, 0], [mid[0] + 1, mid[1] + 1, d[2], d[3]])
            .map(drop)
    })?;
    let sample = timed(path, |dec| {
        let lo = mid;
        dec.decode_region(lo, lo.map(|v| v + 1)).map(drop)
    })?;
    let side = 64.min(d[2]).min(d[3]);
    let tile = timed(path, |dec| {
        dec.decode_region(
            [0, 0, mid[2], mid[3]],
            [
                d[0],
                d[1],
                (mid[2] + side).min(d[2]),
                (mid[3] + side).min(d[3]),
            ],
        )
        .map(drop)
    })?;
    let whole = timed(path, |dec| dec.decode_values().map(drop))?;
    // The local inverse alone: the same view again, its blocks decoded.
    let again = timed(path, |dec| {
        let v = |d: &Decoder| {
            d.decode_region(
                [mid[0], mid[1], 0, 0],
                [
                    mid[0] + 1,
                    mid[1] + 1,
                    d.header().dims[2],
                    d.header().dims[3],
                ],
            )
        };
        v(dec)?;
        let t = Instant::now();
        v(dec)?;
        eprintln!(
            "  (one view with its blocks already decoded: {:.1} ms)",
            t.elapsed().as_secs_f64() * 1e3
        );
        Ok(())
    })?;
    let _ = again;
    let row = |name: &str, r: (f64, usize, usize)| {
        println!(
            "{name:<28} {:>9.1} ms  {:>6.3} of the whole decode  blocks {} of {}",
            r.0,
            r.0 / whole.0,
            r.1,
            r.2
        )
    };
    row("first point query", first);
    row("one sample as a region", sample);
    row("one view (centre)", view);
    row(&format!("{side} x {side} px of every view"), tile);
    row("whole field", whole);
    // Warm queries: random over the field, and coherent along a view row.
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
    let t = Instant::now();
    for &i in &idx {
        dec.query(i, &mut o)?;
    }
    let cold = t.elapsed().as_secs_f64();
    let t = Instant::now();
    for &i in &idx {
        dec.query(i, &mut o)?;
    }
    let warm = n as f64 / t.elapsed().as_secs_f64() / 1e6;
    let row_q: Vec<[usize; 4]> = (0..n)
        .map(|j| [mid[0], mid[1], (j / d[3]) % d[2], j % d[3]])
        .collect();
    let t = Instant::now();
    for &i in &row_q {
        dec.query(i, &mut o)?;
    }
    let coherent = n as f64 / t.elapsed().as_secs_f64() / 1e6;
    println!(
        "{n} random queries, first pass {cold:.2} s; warm: random {warm:.2} M/s, along view rows {coherent:.2} M/s (1 thread)"
    );
    Ok(())
}
