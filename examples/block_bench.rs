//! Speed of the version 2 block decoder (lfw §9.4) alone: every code-block
//! of a stream entropy-decoded and dequantised into coefficient planes, on
//! the current rayon pool (`RAYON_NUM_THREADS=1` for one thread), without
//! the inverse transform.
//!
//! ```sh
//! cargo run --release --example block_bench -- FILE.lfw [RUNS]
//! ```
//!
//! Prints the median and best of RUNS (default 5) and the stream's
//! megabytes per second.

use lfw::stream::{embedded, Header, Limits, Mode};
use std::time::Instant;

fn main() -> lfw::Result<()> {
    let mut args = std::env::args().skip(1);
    let path = args.next().unwrap_or_else(|| {
        eprintln!("usage: block_bench FILE.lfw [RUNS]");
        std::process::exit(2)
    });
    let runs: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(5);
    let bytes = std::fs::read(&path)?;
    let limits = Limits::default();
    let header = Header::parse(&bytes, &limits)?;
    let index = embedded::scan(&bytes, &header, &limits, false)?;
    let mut times = Vec::with_capacity(runs);
    let mut checksum = 0f64;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        if header.mode == Mode::Lossless {
            let p = embedded::decode_planes_i32(&bytes, &header, &index)?;
            times.push(t.elapsed().as_secs_f64());
            checksum = p.iter().map(|&v| f64::from(v).abs()).sum();
        } else {
            let p = embedded::decode_planes_f32(&bytes, &header, &index)?;
            times.push(t.elapsed().as_secs_f64());
            checksum = p.iter().map(|&v| f64::from(v).abs()).sum();
        }
    }
    times.sort_by(f64::total_cmp);
    let med = times[times.len() / 2];
    println!(
        "{path}: {} bytes, threads {}, blocks decoded in median {:.3} s, best {:.3} s ({:.2} MB/s of stream), sum |c| {checksum:.6e}",
        bytes.len(),
        rayon::current_num_threads(),
        med,
        times[0],
        bytes.len() as f64 / med / 1e6,
    );
    Ok(())
}
