//! The default encoder against the peers' rate-distortion points in
//! `../shared/reference/peers-<dataset>.jsonl` (and, for a codec that file
//! lacks, the points the rd tool measured here in `docs/rd-<dataset>.jsonl`),
//! at a few rates, and the BD-PSNR-YUV over the rates both cover.
//!
//! ```sh
//! cargo run --release -p lfw-tools --bin vs_peers -- ../shared/data/hci-antinous [MORE ...]
//! ```
//!
//! Each field is encoded with `EncodeOptions::default()` at `--bpp` for
//! each rate (one embedded code cut at the budget), decoded, and scored
//! like the peers (PSNR-YUV, BT.601, 6:1:1 over the whole field). A peer's
//! PSNR at a rate is interpolated linearly in log(bpp) between its points.

use lfw::decode::Decoder;
use lfw::stream::{encode, EncodeOptions, Rate};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

const RATES: [f64; 7] = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0];

fn interp(curve: &[(f64, f64)], bpp: f64) -> Option<f64> {
    let x = bpp.ln();
    curve.windows(2).find_map(|w| {
        let (a, b) = (w[0], w[1]);
        let (xa, xb) = (a.0.ln(), b.0.ln());
        (xa <= x && x <= xb).then(|| a.1 + (b.1 - a.1) * (x - xa) / (xb - xa))
    })
}

/// BD-PSNR (Bjontegaard, cubic fit of PSNR over log rate, integrated over
/// the overlap) of `a` over `b`.
fn bd_psnr(a: &[(f64, f64)], b: &[(f64, f64)]) -> Option<f64> {
    // Gauss-Jordan on a 4 x 5 matrix reads best with indices.
    #[allow(clippy::needless_range_loop)]
    fn fit(p: &[(f64, f64)]) -> Option<[f64; 4]> {
        if p.len() < 4 {
            return None;
        }
        // Least squares of a cubic in log10 rate.
        let mut m = [[0f64; 5]; 4];
        for &(r, q) in p {
            let x = r.log10();
            let xs = [1.0, x, x * x, x * x * x];
            for i in 0..4 {
                for j in 0..4 {
                    m[i][j] += xs[i] * xs[j];
                }
                m[i][4] += xs[i] * q;
            }
        }
        for c in 0..4 {
            let piv = (c..4).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))?;
            m.swap(c, piv);
            if m[c][c].abs() < 1e-12 {
                return None;
            }
            for r in 0..4 {
                if r != c {
                    let f = m[r][c] / m[c][c];
                    for k in c..5 {
                        m[r][k] -= f * m[c][k];
                    }
                }
            }
        }
        Some(std::array::from_fn(|i| m[i][4] / m[i][i]))
    }
    let (fa, fb) = (fit(a)?, fit(b)?);
    let lo = a.first()?.0.max(b.first()?.0).log10();
    let hi = a.last()?.0.min(b.last()?.0).log10();
    if hi <= lo {
        return None;
    }
    let int = |c: [f64; 4], x: f64| {
        c[0] * x + c[1] * x * x / 2.0 + c[2] * x.powi(3) / 3.0 + c[3] * x.powi(4) / 4.0
    };
    Some(((int(fa, hi) - int(fa, lo)) - (int(fb, hi) - int(fb, lo))) / (hi - lo))
}

fn main() -> lfw::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    for spec in &args {
        let name = Path::new(spec)
            .file_name()
            .and_then(|s| s.to_str())
            .unwrap_or(spec);
        // The reference points first; a codec they lack (AV1 on the fields
        // added later) from the points the rd tool measured here (docs/).
        let files = [
            Path::new(spec)
                .join("../../reference")
                .join(format!("peers-{name}.jsonl")),
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../docs")
                .join(format!("rd-{name}.jsonl")),
        ];
        let mut peers: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
        for file in &files {
            let Ok(text) = std::fs::read_to_string(file) else {
                continue;
            };
            let mut found: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
            for line in text.lines() {
                let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
                    continue;
                };
                let (Some(c), Some(b), Some(p)) = (
                    v["codec"].as_str(),
                    v["bpp"].as_f64(),
                    v["psnr_yuv"].as_f64(),
                ) else {
                    continue;
                };
                if c.starts_with("lfw") || c.contains("zstd") || p > 90.0 {
                    continue;
                }
                found.entry(c.to_string()).or_default().push((b, p));
            }
            for (c, pts) in found {
                peers.entry(c).or_insert(pts);
            }
        }
        for c in peers.values_mut() {
            c.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        let orig = match lfw::field::open(spec) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("skipping {spec}: {e}");
                continue;
            }
        };
        let n: usize = orig.dims().iter().product();
        let names: Vec<&String> = peers.keys().collect();
        println!("\n### {name}\n");
        print!("| bpp | lfw bytes | lfw dB | enc s | dec s |");
        for p in &names {
            print!(" vs {p} |");
        }
        println!();
        println!("|---:|---:|---:|---:|---:|{}", "---:|".repeat(names.len()));
        let mut ours = Vec::new();
        for bpp in RATES {
            let t = Instant::now();
            let e = encode(
                &orig,
                &EncodeOptions {
                    rate: Rate::Bpp(bpp),
                    ..EncodeOptions::default()
                },
            )?;
            let enc_s = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let f = Decoder::new(&e.bytes)?.decode_field()?;
            let dec_s = t.elapsed().as_secs_f64();
            let m = lfw::metrics::compare(&orig, &f)?;
            let q = m.psnr_yuv.unwrap_or(m.psnr_rgb);
            let real = 8.0 * e.bytes.len() as f64 / n as f64;
            ours.push((real, q));
            print!(
                "| {bpp} | {} | {q:.2} | {enc_s:.2} | {dec_s:.2} |",
                e.bytes.len()
            );
            for p in &names {
                match interp(&peers[*p], real) {
                    Some(v) => print!(" {:+.2} |", q - v),
                    None => print!(" - |"),
                }
            }
            println!();
        }
        print!("| BD-PSNR | | | | |");
        for p in &names {
            match bd_psnr(&ours, &peers[*p]) {
                Some(v) => print!(" {v:+.2} |"),
                None => print!(" - |"),
            }
        }
        println!();
    }
    Ok(())
}
