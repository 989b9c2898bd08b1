//! Timing with warm-up and repetitions, error figures, and the machine description.

use serde::Serialize;
use std::time::Instant;

/// Repetition counts of one run of the benchmark.
#[derive(Clone, Copy, Debug)]
pub struct Reps {
    /// Untimed runs before measuring (caches, page faults, lazy tables).
    pub warmup: usize,
    /// Timed runs; the median and the min-max are reported.
    pub reps: usize,
}

/// Seconds per run: median and range over the timed repetitions.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Timing {
    /// Median seconds per run.
    pub median_s: f64,
    /// Fastest run.
    pub min_s: f64,
    /// Slowest run.
    pub max_s: f64,
    /// Timed runs.
    pub reps: usize,
    /// Median CPU seconds per run, summed over the process' threads
    /// (/proc/self/task/*/schedstat): on a loaded machine `cpu_s / median_s`
    /// shows how many cores the run actually got.
    pub cpu_median_s: f64,
}

impl Timing {
    /// Runs per second at the median, and at the slowest and fastest run.
    pub fn rate(&self, per_run: f64) -> Rate {
        Rate {
            median: per_run / self.median_s,
            min: per_run / self.max_s,
            max: per_run / self.min_s,
        }
    }
}

/// A throughput (per second): median and range.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Rate {
    /// At the median time.
    pub median: f64,
    /// At the slowest run.
    pub min: f64,
    /// At the fastest run.
    pub max: f64,
}

/// CPU seconds this process has run, over all its threads (0 where
/// /proc is unavailable).
pub fn cpu_seconds() -> f64 {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return 0.0;
    };
    let mut ns = 0u64;
    for e in dir.flatten() {
        if let Ok(s) = std::fs::read_to_string(e.path().join("schedstat")) {
            ns += s
                .split_whitespace()
                .next()
                .and_then(|x| x.parse::<u64>().ok())
                .unwrap_or(0);
        }
    }
    ns as f64 * 1e-9
}

fn median(t: &mut [f64]) -> f64 {
    t.sort_by(f64::total_cmp);
    let n = t.len();
    if n % 2 == 1 {
        t[n / 2]
    } else {
        0.5 * (t[n / 2 - 1] + t[n / 2])
    }
}

/// Times `f` after `r.warmup` untimed calls, `r.reps` times.
pub fn time<T>(r: Reps, mut f: impl FnMut() -> T) -> Timing {
    for _ in 0..r.warmup {
        std::hint::black_box(f());
    }
    let (mut t, mut cpu): (Vec<f64>, Vec<f64>) = (0..r.reps.max(1))
        .map(|_| {
            let c = cpu_seconds();
            let s = Instant::now();
            std::hint::black_box(f());
            let w = s.elapsed().as_secs_f64();
            (w, cpu_seconds() - c)
        })
        .unzip();
    let m = median(&mut t);
    Timing {
        median_s: m,
        min_s: t[0],
        max_s: t[t.len() - 1],
        reps: t.len(),
        cpu_median_s: median(&mut cpu),
    }
}

/// Seconds of one call (for things too slow to repeat, such as a first frame).
pub fn once<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let s = Instant::now();
    let v = f();
    (v, s.elapsed().as_secs_f64())
}

/// The error a speed figure was bought with, against a named reference.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ErrorFig {
    /// PSNR in dB over all values; `None` when the two agree exactly.
    pub psnr_db: Option<f64>,
    /// Largest absolute difference, in sample units.
    pub max_abs_error: f64,
}

impl ErrorFig {
    /// PSNR for plotting: exact results are drawn at `cap` dB.
    pub fn psnr_or(&self, cap: f64) -> f64 {
        self.psnr_db.unwrap_or(cap).min(cap)
    }

    /// `"41.23 dB"` or `"exact"`.
    pub fn label(&self) -> String {
        match self.psnr_db {
            Some(p) => format!("{p:.2} dB"),
            None => "exact".into(),
        }
    }
}

/// PSNR and max error of `a` against the reference `b` (same length), peak `peak`.
pub fn compare<A: Copy + Into<f64>, B: Copy + Into<f64>>(a: &[A], b: &[B], peak: f64) -> ErrorFig {
    assert_eq!(a.len(), b.len(), "compared buffers differ in length");
    let mut se = 0.0f64;
    let mut max = 0.0f64;
    for (&x, &y) in a.iter().zip(b) {
        let d = x.into() - y.into();
        se += d * d;
        max = max.max(d.abs());
    }
    let mse = se / a.len().max(1) as f64;
    ErrorFig {
        psnr_db: (mse > 0.0).then(|| 10.0 * (peak * peak / mse).log10()),
        max_abs_error: max,
    }
}

/// Where and how the numbers were measured.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    /// CPU model from /proc/cpuinfo.
    pub cpu: String,
    /// Logical cores the OS reports.
    pub cores: usize,
    /// Threads of the all-core rayon pool.
    pub rayon_threads: usize,
    /// `git describe --always --dirty` of the working tree.
    pub commit: String,
    /// The command line that produced the report.
    pub command: String,
    /// `--quick` or full.
    pub mode: String,
    /// UTC time the run started (seconds since the epoch).
    pub started_unix: u64,
}

impl Machine {
    /// Reads /proc/cpuinfo and git; falls back to "unknown".
    pub fn detect(mode: &str) -> Machine {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let cpu = cpuinfo
            .lines()
            .find_map(|l| l.strip_prefix("model name").and_then(|r| r.split_once(':')))
            .map(|(_, m)| m.trim().to_string())
            .unwrap_or_else(|| "unknown".into());
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let commit = std::process::Command::new("git")
            .args(["describe", "--always", "--dirty"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_else(|| "unknown".into());
        let args: Vec<String> = std::env::args().skip(1).collect();
        Machine {
            cpu,
            cores,
            rayon_threads: rayon::current_num_threads(),
            commit,
            command: format!(
                "cargo run --release -p lfw-tools --bin lfw-bench -- {}",
                args.join(" ")
            )
            .trim_end()
            .to_string(),
            mode: mode.into(),
            started_unix: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
        }
    }
}
