//! Times the 4D pyramid: `cargo run --release --example transform_bench [-- DIMS [REPS]]`.
//!
//! `-- DIMS REPS MIX` runs only wavelet mix MIX (0 Haar, 1 5/3, 2 9/7, 3 Haar x + 9/7 d).
//! DIMS is `N1,N2,N3,N4` (default: the paper scene 128,128,64,64 and the
//! HCI grid 9,9,512,512). Prints ms per channel plane for forward and
//! inverse, for each wavelet and the float and integer paths, as best wall
//! time and best CPU time (all threads) over REPS runs (default 3).

use lfw::transform::{forward_f32, forward_i32, inverse_f32, inverse_i32, Wavelet};
use std::time::Instant;

/// CPU time of this process (all threads) in seconds, from
/// `/proc/self/task/*/schedstat` (Linux; 0 elsewhere). On a shared machine
/// this is a steadier figure than wall time.
fn cpu_s() -> f64 {
    let mut t = 0u64;
    if let Ok(rd) = std::fs::read_dir("/proc/self/task") {
        for e in rd.flatten() {
            if let Ok(s) = std::fs::read_to_string(e.path().join("schedstat")) {
                t += s
                    .split_whitespace()
                    .next()
                    .and_then(|v| v.parse::<u64>().ok())
                    .unwrap_or(0);
            }
        }
    }
    t as f64 * 1e-9
}

/// Runs `f` `reps` times; best wall and best CPU seconds.
fn time(reps: usize, mut f: impl FnMut() -> lfw::Result<()>) -> lfw::Result<(f64, f64)> {
    let (mut w, mut c) = (f64::MAX, f64::MAX);
    for _ in 0..reps {
        let (t, c0) = (Instant::now(), cpu_s());
        f()?;
        w = w.min(t.elapsed().as_secs_f64());
        c = c.min(cpu_s() - c0);
    }
    Ok((w, c))
}

fn main() -> lfw::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dims_list: Vec<[usize; 4]> = match args.first() {
        Some(s) => {
            let v: Vec<usize> = s.split(',').filter_map(|t| t.parse().ok()).collect();
            if v.len() != 4 {
                return Err(lfw::Error::param("DIMS must be N1,N2,N3,N4"));
            }
            vec![[v[0], v[1], v[2], v[3]]]
        }
        None => vec![[128, 128, 64, 64], [9, 9, 512, 512]],
    };
    let reps: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(3);
    println!("threads: {}", rayon::current_num_threads());
    for dims in dims_list {
        let n: usize = dims.iter().product();
        let mut x: Vec<f32> = (0..n)
            .map(|i| ((i as u64).wrapping_mul(2_654_435_761) % 256) as f32)
            .collect();
        let mut xi: Vec<i32> = x.iter().map(|&v| v as i32).collect();
        // Memory-bandwidth reference: one plain copy of the plane.
        let mut y = vec![0f32; n];
        let (tc, cc) = time(reps, || {
            y.copy_from_slice(&x);
            Ok(())
        })?;
        println!(
            "{dims:?} memcpy of one plane: {:.1} ms (cpu {:.1} ms; y[n/2] = {})",
            tc * 1e3,
            cc * 1e3,
            y[n / 2]
        );
        use Wavelet::*;
        let mixes = [
            [Haar; 4],
            [Cdf53; 4],
            [Cdf97; 4],
            [Haar, Haar, Cdf97, Cdf97],
        ];
        // Optional third argument: only the mix with this index.
        let only: Option<usize> = args.get(2).and_then(|s| s.parse().ok());
        for (mi, wav) in mixes.into_iter().enumerate() {
            if only.is_some_and(|o| o != mi) {
                continue;
            }
            let f = time(reps, || forward_f32(&mut x, dims, wav))?;
            let i = time(reps, || inverse_f32(&mut x, dims, wav))?;
            report(dims, "f32", wav, f, i);
            if wav.contains(&Cdf97) {
                continue;
            }
            let f = time(reps, || forward_i32(&mut xi, dims, wav))?;
            let i = time(reps, || inverse_i32(&mut xi, dims, wav))?;
            report(dims, "i32", wav, f, i);
        }
    }
    Ok(())
}

fn report(dims: [usize; 4], ty: &str, wav: [Wavelet; 4], f: (f64, f64), i: (f64, f64)) {
    println!(
        "{dims:?} {ty} {wav:?}: forward {:.1} ms (cpu {:.1} ms), inverse {:.1} ms (cpu {:.1} ms)",
        f.0 * 1e3,
        f.1 * 1e3,
        i.0 * 1e3,
        i.1 * 1e3
    );
}
