//! Times the 4D pyramid: `cargo run --release --example transform_bench [-- DIMS [REPS]]`.
//!
//! `-- DIMS REPS MIX` runs only wavelet mix MIX (0 Haar, 1 5/3, 2 9/7, 3 Haar x + 9/7 d).
//! `-- compensated [REPS]` times the disparity-compensated pyramid
//! (5/3 camera axes, 9/7 pixel axes) of one 9,9,512,512 plane with a map
//! of 8 px blocks holding fractional disparities, both orders, float and
//! integer (5/3 pixel axes), as ms per plane.
//! `-- eval [DIMS]` times single-thread point queries ([`eval_point`]) instead.
//! `-- compaction [VIEW_DIR]` measures energy compaction of every pair of
//! wavelets (camera axes x1,x2; pixel axes d1,d2) on the luma of a view
//! folder (default `../shared/data/lytro-flowers1`): PSNR of the
//! reconstruction from the largest 0.5%, 2% and 8% of the coefficients,
//! and the share of coefficients above 2 and 8.
//! DIMS is `N1,N2,N3,N4` (default: the paper scene 128,128,64,64 and the
//! HCI grid 9,9,512,512). Prints ms per channel plane for forward and
//! inverse, for each wavelet and the float and integer paths, as best wall
//! time and best CPU time (all threads) over REPS runs (default 3).

use lfw::transform::{
    eval_point, eval_point_i32, eval_region, forward_f32, forward_i32, inverse_f32, inverse_i32,
    Wavelet,
};
use std::cell::Cell;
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
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("eval") {
        args.remove(0);
        return eval_bench(&args);
    }
    if args.first().map(String::as_str) == Some("compaction") {
        args.remove(0);
        return compaction(&args);
    }
    if args.first().map(String::as_str) == Some("compensated") {
        args.remove(0);
        return compensated(&args);
    }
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

/// Point-query cost: coefficients read and time per query, single thread,
/// over random positions of a random coefficient plane.
fn eval_bench(args: &[String]) -> lfw::Result<()> {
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
    use Wavelet::*;
    for dims in dims_list {
        let n: usize = dims.iter().product();
        let c: Vec<f32> = (0..n)
            .map(|i| ((i as u64).wrapping_mul(2_654_435_761) % 256) as f32)
            .collect();
        let ci: Vec<i32> = c.iter().map(|&v| v as i32).collect();
        let at = |p: [usize; 4]| ((p[0] * dims[1] + p[1]) * dims[2] + p[2]) * dims[3] + p[3];
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = move |m: usize| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % m as u64) as usize
        };
        for (wav, queries) in [
            ([Haar; 4], 20_000),
            ([Cdf53; 4], 2_000),
            ([Haar, Haar, Cdf97, Cdf97], 500),
            ([Cdf53, Cdf53, Cdf97, Cdf97], 200),
            ([Cdf97; 4], 50),
        ] {
            let pos: Vec<[usize; 4]> = (0..queries)
                .map(|_| [rnd(dims[0]), rnd(dims[1]), rnd(dims[2]), rnd(dims[3])])
                .collect();
            let reads = Cell::new(0usize);
            let (t, c0) = (Instant::now(), cpu_s());
            let mut sum = 0.0f64;
            for &p in &pos {
                sum += eval_point(
                    dims,
                    wav,
                    |i| {
                        reads.set(reads.get() + 1);
                        c[at(i)]
                    },
                    p,
                ) as f64;
            }
            let dt = t.elapsed().as_secs_f64() / queries as f64;
            let dc = (cpu_s() - c0) / queries as f64;
            println!(
                "{dims:?} f32 {wav:?}: {:.0} coefficients/query, {:.2} us/query (cpu {:.2} us; {queries} queries, checksum {sum:.0})",
                reads.get() as f64 / queries as f64,
                dt * 1e6,
                dc * 1e6
            );
            // One whole view (fixed x1, x2) through eval_region.
            let (x1, x2) = (dims[0] / 2, dims[1] / 2);
            let reads = Cell::new(0usize);
            let (t, c0) = (Instant::now(), cpu_s());
            let view = eval_region(
                dims,
                wav,
                |i| {
                    reads.set(reads.get() + 1);
                    c[at(i)]
                },
                [x1, x2, 0, 0],
                [x1 + 1, x2 + 1, dims[2], dims[3]],
            )?;
            println!(
                "{dims:?} f32 {wav:?}: view ({x1}, {x2}) by eval_region: {:.1} ms (cpu {:.1} ms), {} coefficients read for {} samples",
                t.elapsed().as_secs_f64() * 1e3,
                (cpu_s() - c0) * 1e3,
                reads.get(),
                view.len()
            );
            if wav.contains(&Cdf97) {
                continue;
            }
            let (t, c0) = (Instant::now(), cpu_s());
            let mut sum = 0i64;
            for &p in &pos {
                sum += eval_point_i32(dims, wav, |i| ci[at(i)], p)? as i64;
            }
            let dt = t.elapsed().as_secs_f64() / queries as f64;
            let dc = (cpu_s() - c0) / queries as f64;
            println!(
                "{dims:?} i32 {wav:?}: {:.2} us/query (cpu {:.2} us; checksum {sum})",
                dt * 1e6,
                dc * 1e6
            );
        }
    }
    Ok(())
}

/// Loads a `view_RR_CC.png` folder as one plane, dims `[rows, cols,
/// height, width]`: luma (BT.601 weights), or the green channel when
/// `green` (an integer plane for the lossless figures).
fn load_plane(dir: &std::path::Path, green: bool) -> lfw::Result<(Vec<f32>, [usize; 4])> {
    let mut views = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| lfw::Error::io(dir, e))? {
        let e = e?;
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(rc) = name
            .strip_prefix("view_")
            .and_then(|s| s.strip_suffix(".png"))
        {
            let mut it = rc.split('_').filter_map(|t| t.parse::<usize>().ok());
            if let (Some(r), Some(c)) = (it.next(), it.next()) {
                views.push((r, c, e.path()));
            }
        }
    }
    let rows = views.iter().map(|v| v.0 + 1).max().unwrap_or(0);
    let cols = views.iter().map(|v| v.1 + 1).max().unwrap_or(0);
    if views.len() != rows * cols || views.is_empty() {
        return Err(lfw::Error::param(format!(
            "{}: incomplete view grid",
            dir.display()
        )));
    }
    let mut dims = [rows, cols, 0, 0];
    let mut data = Vec::new();
    views.sort();
    for (_, _, path) in views {
        let img = image::open(&path)
            .map_err(|e| lfw::Error::View {
                path: path.clone(),
                what: e.to_string(),
            })?
            .to_rgb8();
        let (w, h) = (img.width() as usize, img.height() as usize);
        if dims[2] == 0 {
            dims[2] = h;
            dims[3] = w;
            data.reserve(rows * cols * w * h);
        } else if [h, w] != [dims[2], dims[3]] {
            return Err(lfw::Error::View {
                path,
                what: "view size differs".into(),
            });
        }
        data.extend(img.pixels().map(|p| {
            if green {
                p[1] as f32
            } else {
                0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32
            }
        }));
    }
    Ok((data, dims))
}

fn compaction(args: &[String]) -> lfw::Result<()> {
    let dir = match args.first() {
        Some(d) => std::path::PathBuf::from(d),
        None => {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/lytro-flowers1")
        }
    };
    if !dir.is_dir() {
        eprintln!(
            "{} not found: skipping the compaction measurement",
            dir.display()
        );
        return Ok(());
    }
    let (y, dims) = load_plane(&dir, false)?;
    let n = y.len();
    println!("{}: luma, dims {dims:?}", dir.display());
    println!("| x1,x2 | d1,d2 | PSNR top 0.5% | PSNR top 2% | PSNR top 8% | |c|>2 | |c|>8 |");
    println!("|---|---|---|---|---|---|---|");
    use Wavelet::*;
    for xw in [Haar, Cdf53, Cdf97] {
        for dw in [Haar, Cdf53, Cdf97] {
            let wav = [xw, xw, dw, dw];
            let mut c = y.clone();
            forward_f32(&mut c, dims, wav)?;
            let mut mags: Vec<f32> = c.iter().map(|v| v.abs()).collect();
            let mut psnr = Vec::new();
            for frac in [0.005, 0.02, 0.08] {
                let k = ((n as f64 * frac) as usize).max(1);
                let (_, t, _) = mags.select_nth_unstable_by(n - k, |a, b| a.total_cmp(b));
                let t = *t;
                let mut kept: Vec<f32> = c
                    .iter()
                    .map(|&v| if v.abs() >= t { v } else { 0.0 })
                    .collect();
                inverse_f32(&mut kept, dims, wav)?;
                let mse = kept
                    .iter()
                    .zip(&y)
                    .map(|(a, b)| ((a - b) as f64).powi(2))
                    .sum::<f64>()
                    / n as f64;
                psnr.push(10.0 * (255.0f64 * 255.0 / mse).log10());
            }
            let above = |t: f32| 100.0 * c.iter().filter(|v| v.abs() > t).count() as f64 / n as f64;
            println!(
                "| {xw:?} | {dw:?} | {:.2} dB | {:.2} dB | {:.2} dB | {:.2}% | {:.2}% |",
                psnr[0],
                psnr[1],
                psnr[2],
                above(2.0),
                above(8.0)
            );
        }
    }
    // Lossless: zeroth-order entropy of the integer coefficients of the
    // green channel (a rough proxy for the coded size; no context modelling).
    let (g, dims) = load_plane(&dir, true)?;
    let g: Vec<i32> = g.iter().map(|&v| v as i32).collect();
    println!(
        "\nlossless (green channel, integer transforms): zeroth-order entropy of all coefficients"
    );
    println!("| x1,x2 | d1,d2 | bits/sample |");
    println!("|---|---|---|");
    for xw in [Haar, Cdf53] {
        for dw in [Haar, Cdf53] {
            let wav = [xw, xw, dw, dw];
            let mut c = g.clone();
            forward_i32(&mut c, dims, wav)?;
            let mut hist = std::collections::HashMap::<i32, usize>::new();
            for &v in &c {
                *hist.entry(v).or_default() += 1;
            }
            let n = c.len() as f64;
            let h: f64 = hist
                .values()
                .map(|&k| {
                    let p = k as f64 / n;
                    -p * p.log2()
                })
                .sum();
            println!("| {xw:?} | {dw:?} | {h:.3} |");
        }
    }
    Ok(())
}

/// The compensated transforms of one HCI-sized plane: `-- compensated [REPS]`.
fn compensated(args: &[String]) -> lfw::Result<()> {
    use lfw::transform::{
        forward_f32_compensated, forward_i32_compensated, inverse_f32_compensated,
        inverse_i32_compensated, DisparityMap,
    };
    use Wavelet::*;
    let reps: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(3);
    let dims = [9, 9, 512, 512];
    let n: usize = dims.iter().product();
    let x: Vec<f32> = (0..n)
        .map(|i| ((i as u64).wrapping_mul(2_654_435_761) % 256) as f32)
        .collect();
    let xi: Vec<i32> = x.iter().map(|&v| v as i32).collect();
    let (rows, cols) = (64, 64);
    // Fractional disparities in runs of a few blocks, as a depth map gives.
    let px = |k: u64| -> Vec<f32> {
        (0..rows * cols as u64)
            .map(|b| (((b / 3).wrapping_mul(2_654_435_761 + k) % 33) as f32 - 16.0) / 8.0)
            .collect()
    };
    println!("threads: {}", rayon::current_num_threads());
    for camera_levels in [0, 1, 9] {
        let map = DisparityMap {
            warped: true,
            block: 8,
            rows: rows as usize,
            cols: cols as usize,
            px: [px(0), px(7)],
            camera_levels,
            sides: [Vec::new(), Vec::new()],
        };
        let wf = [Cdf53, Cdf53, Cdf97, Cdf97];
        let wi = [Cdf53, Cdf53, Cdf53, Cdf53];
        let mut y = x.clone();
        let (fw, fc) = time(reps, || {
            y.copy_from_slice(&x);
            forward_f32_compensated(&mut y, dims, wf, &map)
        })?;
        let c = y.clone();
        let (iw, ic) = time(reps, || {
            y.copy_from_slice(&c);
            inverse_f32_compensated(&mut y, dims, wf, &map)
        })?;
        let err = y
            .iter()
            .zip(&x)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        let mut yi = xi.clone();
        let (gw, gc) = time(reps, || {
            yi.copy_from_slice(&xi);
            forward_i32_compensated(&mut yi, dims, wi, &map)
        })?;
        let ci = yi.clone();
        let (hw, hc) = time(reps, || {
            yi.copy_from_slice(&ci);
            inverse_i32_compensated(&mut yi, dims, wi, &map)
        })?;
        println!(
            "camera levels {camera_levels}: f32 forward {:.0} ms (cpu {:.0}), inverse {:.0} ms (cpu {:.0}), max error {err:.2e}; \
             i32 forward {:.0} ms (cpu {:.0}), inverse {:.0} ms (cpu {:.0}), exact {}",
            fw * 1e3,
            fc * 1e3,
            iw * 1e3,
            ic * 1e3,
            gw * 1e3,
            gc * 1e3,
            hw * 1e3,
            hc * 1e3,
            yi == xi
        );
    }
    Ok(())
}
