//! Frames per second of direct rendering (eq. 18) at 512x512.
//!
//! `cargo run --release --example render_bench [-- FRAMES]`
//!
//! Fields (synthetic, u8 RGB, made here so the figure does not depend on
//! any other module): the paper's 128x128x64x64 layout (positions [-1, 1],
//! slopes +-tan 60 degrees, the paper's 120 degree field) and a camera-array
//! layout 9x9x512x512 (default placement). Camera: formats/benches/perspective.toml
//! (eq. 19, f = 1, t = 3) and an orbit frame. Prints one line per case.
use lfw::field::{Geometry, LightField, Samples};
use lfw::optics::Bench;
use lfw::render::{render_u8, Aa};
use std::time::Instant;

/// CPU seconds (user + system) used by this process so far, from
/// /proc/self/stat; the machine is shared, so wall time alone overstates
/// the cost of a frame when other jobs run.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<f64> = after
        .split_whitespace()
        .map(|x| x.parse().unwrap_or(0.0))
        .collect();
    // Fields 14 and 15 of stat (utime, stime) in clock ticks of 1/100 s.
    (f.get(11).copied().unwrap_or(0.0) + f.get(12).copied().unwrap_or(0.0)) / 100.0
}

fn field(dims: [usize; 4], geom: Geometry) -> LightField {
    // A textured plane at depth 1.5 plus a little view dependence, quantised
    // to u8: smooth enough to look like an image, cheap to generate.
    let n = dims.iter().product::<usize>() * 3;
    let mut v = vec![0u8; n];
    let mut o = 0;
    for a in 0..dims[0] {
        let x1 = geom.coord(dims, 0, a as f64);
        for b in 0..dims[1] {
            let x2 = geom.coord(dims, 1, b as f64);
            for c in 0..dims[2] {
                let u1 = x1 + 1.5 * geom.coord(dims, 2, c as f64);
                for d in 0..dims[3] {
                    let u2 = x2 + 1.5 * geom.coord(dims, 3, d as f64);
                    let check = ((u1 * 4.0).floor() as i64 + (u2 * 4.0).floor() as i64) & 1;
                    v[o] = (40 + 160 * check) as u8;
                    v[o + 1] = (128.0 + 100.0 * (u1 * 3.0).sin()) as u8;
                    v[o + 2] = (128.0 + 100.0 * (u2 * 5.0).cos()) as u8;
                    o += 3;
                }
            }
        }
    }
    LightField::new(dims, 3, Samples::U8(v))
        .and_then(|lf| lf.with_geometry(geom))
        .expect("valid field")
}

fn main() -> lfw::Result<()> {
    let frames: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(300);
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/formats/benches/");
    let t60 = 60f64.to_radians().tan();
    let cases = [
        (
            "paper 128x128x64x64",
            [128, 128, 64, 64],
            Geometry {
                lo: [-1.0, -1.0, -t60, -t60],
                hi: [1.0, 1.0, t60, t60],
            },
        ),
        (
            "cache-resident 16^4",
            [16, 16, 16, 16],
            Geometry::default_for([16, 16, 16, 16]),
        ),
        (
            "array 9x9x512x512",
            [9, 9, 512, 512],
            Geometry::default_for([9, 9, 512, 512]),
        ),
    ];
    println!(
        "threads {}, {frames} frames per case, 512x512 RGB u8 out",
        rayon::current_num_threads()
    );
    // LFW_BENCH_ONLY=substring restricts the cases (for profiling).
    let only = std::env::var("LFW_BENCH_ONLY").unwrap_or_default();
    for (name, dims, geom) in cases {
        if !name.contains(only.as_str()) {
            continue;
        }
        let t = Instant::now();
        let lf = field(dims, geom);
        eprintln!("{name}: generated in {:.1} s", t.elapsed().as_secs_f64());
        for bench in ["perspective", "orbit"] {
            let b = Bench::from_path(std::path::Path::new(&format!("{dir}{bench}.toml")))?;
            for aa in [Aa::None, Aa::Bilinear] {
                let label = format!("{name} {bench} {aa:?}");
                if std::env::var("LFW_BENCH_AA").is_ok_and(|a| !label.ends_with(&a)) {
                    continue;
                }
                let mut fr = b.frame()?;
                fr.aa = aa;
                let mut out = vec![0u8; fr.width * fr.height * 3];
                let mut hits = 0;
                for _ in 0..10 {
                    hits = render_u8(&lf, &fr, &mut out)?.hits;
                }
                let mut times = Vec::with_capacity(frames);
                let cpu0 = cpu_seconds();
                for _ in 0..frames {
                    let t = Instant::now();
                    render_u8(&lf, &fr, &mut out)?;
                    times.push(t.elapsed().as_secs_f64());
                }
                let cpu = (cpu_seconds() - cpu0) / frames as f64;
                times.sort_by(|a, b| a.total_cmp(b));
                let median = times[times.len() / 2];
                let mean = times.iter().sum::<f64>() / times.len() as f64;
                println!(
                    "{name:22} {bench:12} aa={:8} median {:6.3} ms ({:5.0} fps), mean {:6.3} ms, \
                     best {:6.3} ms ({:5.0} fps), CPU {:6.3} ms/frame, hits {:.1}%",
                    format!("{aa:?}"),
                    median * 1e3,
                    1.0 / median,
                    mean * 1e3,
                    times[0] * 1e3,
                    1.0 / times[0],
                    cpu * 1e3,
                    100.0 * hits as f64 / (512.0 * 512.0)
                );
            }
        }
    }
    Ok(())
}
