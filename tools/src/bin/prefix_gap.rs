//! How close each byte prefix of one default stream comes to a fresh encode
//! of the prefix's size (issue 14), and what the full stream costs against
//! the version 1 tree coder of the same transform.
//!
//! ```sh
//! cargo run --release -p lfw-tools --bin prefix_gap -- ../shared/data/hci-antinous [MORE ...]
//! ```
//!
//! For each field: one stream at `--bpp` (default 1), then for each
//! fraction (0.5% .. 100%) the PSNR-YUV of the prefix's decode, of a fresh
//! `--bpp` encode of the prefix's byte count, and their gap; then the
//! version 1 range-coded tree at the full stream's step for comparison.
//! Prints a Markdown table and, with `--json`, JSON lines; `--svg FILE`
//! also draws each field's gap against the prefix's share of the stream
//! (docs/prefix_gap.svg).

#[path = "../svg.rs"]
#[allow(dead_code)]
mod svg;

use lfw::decode::Decoder;
use lfw::stream::{encode, Coder, EncodeOptions, Rate};
use lfw::LightField;
use std::time::Instant;

const FRACTIONS: [f64; 8] = [0.005, 0.01, 0.02, 0.05, 0.10, 0.25, 0.50, 1.0];

fn psnr(orig: &LightField, bytes: &[u8]) -> lfw::Result<(f64, f64)> {
    let t = Instant::now();
    let f = Decoder::new(bytes)?.decode_field()?;
    let secs = t.elapsed().as_secs_f64();
    let m = lfw::metrics::compare(orig, &f)?;
    Ok((m.psnr_yuv.unwrap_or(m.psnr_rgb), secs))
}

fn main() -> lfw::Result<()> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let json = args.iter().any(|a| a == "--json");
    args.retain(|a| a != "--json");
    let mut svg_out = None;
    if let Some(i) = args.iter().position(|a| a == "--svg") {
        svg_out = Some(
            args.get(i + 1)
                .cloned()
                .ok_or_else(|| lfw::Error::param("--svg needs a file"))?,
        );
        args.drain(i..i + 2);
    }
    let mut series = Vec::new();
    let mut bpp = 1.0;
    if let Some(i) = args.iter().position(|a| a == "--bpp") {
        bpp = args
            .get(i + 1)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| lfw::Error::param("--bpp needs a number"))?;
        args.drain(i..i + 2);
    }
    if args.is_empty() {
        args.push("synth:planes".into());
    }
    println!("| field | fraction | bytes | prefix dB | fresh dB | gap dB | prefix decode s | full decode s |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for spec in &args {
        let orig = match lfw::field::open(spec) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("skipping {spec}: {e}");
                continue;
            }
        };
        let n: usize = orig.dims().iter().product();
        let t = Instant::now();
        let full = encode(
            &orig,
            &EncodeOptions {
                rate: Rate::Bpp(bpp),
                ..EncodeOptions::default()
            },
        )?;
        let enc_s = t.elapsed().as_secs_f64();
        let len = full.bytes.len();
        let (_, full_dec_s) = psnr(&orig, &full.bytes)?;
        let mut gaps = Vec::new();
        for f in FRACTIONS {
            let cut = ((len as f64 * f) as usize).max(1);
            let head =
                lfw::stream::Header::parse(&full.bytes, &lfw::stream::Limits::default())?.len;
            if cut < head {
                // A prefix shorter than the header (with its disparity
                // map) decodes nothing.
                println!(
                    "| {spec} | {:.1}% | {cut} | - | - | header is {head} bytes | - | {full_dec_s:.2} |",
                    100.0 * f
                );
                continue;
            }
            let (p, dec_s) = psnr(&orig, &full.bytes[..cut])?;
            let fresh = encode(
                &orig,
                &EncodeOptions {
                    rate: Rate::Bpp(8.0 * cut as f64 / n as f64),
                    ..EncodeOptions::default()
                },
            )?;
            let (q, _) = psnr(&orig, &fresh.bytes)?;
            println!(
                "| {spec} | {:.1}% | {cut} | {p:.2} | {q:.2} | {:+.2} | {dec_s:.2} | {full_dec_s:.2} |",
                100.0 * f,
                p - q
            );
            gaps.push((100.0 * f, p - q));
            if json {
                println!(
                    "{{\"field\":\"{spec}\",\"fraction\":{f},\"bytes\":{cut},\"fresh_bytes\":{},\"prefix_psnr_yuv\":{p:.4},\"fresh_psnr_yuv\":{q:.4},\"prefix_decode_s\":{dec_s:.3},\"full_decode_s\":{full_dec_s:.3}}}",
                    fresh.bytes.len()
                );
            }
        }
        let name = std::path::Path::new(spec)
            .file_name()
            .map_or(spec.clone(), |n| n.to_string_lossy().into_owned());
        series.push(svg::Series { name, points: gaps });
        // Version 1 tree, range coder, same transform and step: its PSNR at
        // the step is the same; bytes tell what the block code saves.
        let v1 = encode(
            &orig,
            &EncodeOptions {
                rate: Rate::Bpp(8.0 * len as f64 / n as f64),
                coder: Coder::Range,
                ..EncodeOptions::default()
            },
        )?;
        let (p1, _) = psnr(&orig, &v1.bytes)?;
        let (p2, _) = psnr(&orig, &full.bytes)?;
        println!(
            "| {spec} | v1 tree at the same size | {} | {p1:.2} | v2 {p2:.2} | {:+.2} | encode v2 {enc_s:.1} s | |",
            v1.bytes.len(),
            p2 - p1
        );
    }
    if let Some(path) = svg_out {
        let plot = svg::Plot {
            title: format!(
                "Prefixes of one {bpp} bpp default stream against fresh encodes of their size"
            ),
            x_label: "prefix (% of the stream's bytes)".into(),
            y_label: "PSNR-YUV gap (dB)".into(),
            x_log: true,
            y_log: false,
            series,
        };
        std::fs::write(&path, plot.to_svg())?;
        eprintln!("wrote {path}");
    }
    Ok(())
}
