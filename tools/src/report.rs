//! RESULTS.md, results.json and the SVG plots, from one run's [`Results`].

use crate::measure::{ErrorFig, Rate, Timing};
use crate::sections::RenderRow;
use crate::svg::{Plot, Series};
use crate::Results;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// Exact results are drawn at this PSNR in plots.
const EXACT_DB: f64 = 99.0;

/// The paper's Table 1 (2006 Xeon, 512x512): (direct, wavelet) fps, without and with AA.
const PAPER: [(f64, f64); 2] = [(417.0, 79.0), (228.0, 21.0)];

fn ms(t: &Timing) -> String {
    format!(
        "{:.3} ({:.3}-{:.3})",
        t.median_s * 1e3,
        t.min_s * 1e3,
        t.max_s * 1e3
    )
}

fn rate(r: &Rate, scale: f64, prec: usize) -> String {
    format!(
        "{:.p$} ({:.p$}-{:.p$})",
        r.median / scale,
        r.min / scale,
        r.max / scale,
        p = prec
    )
}

fn err(e: &ErrorFig) -> String {
    format!("{} (max {:.0})", e.label(), e.max_abs_error)
}

fn write_file(path: &Path, text: &str) -> lfw::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(|e| lfw::Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| lfw::Error::io(path, e))
}

fn find<'a>(rows: &'a [RenderRow], side: usize, source: &str, aa: &str) -> Option<&'a RenderRow> {
    rows.iter()
        .find(|r| r.side == side && r.source == source && r.aa == aa)
}

/// The names of every file [`write()`] writes into its folder.
pub const FILES: [&str; 7] = [
    "results.json",
    "psnr_vs_bpp.svg",
    "fps_vs_psnr.svg",
    "queries_vs_psnr.svg",
    "scaling.svg",
    "progressive.svg",
    "RESULTS.md",
];

/// Writes everything into `dir` (the caller has checked, or was told to
/// overwrite, the [`FILES`] there); returns the paths written.
pub fn write(res: &Results, dir: &Path) -> lfw::Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let json = serde_json::to_string_pretty(res).map_err(|e| lfw::Error::param(e.to_string()))?;
    let p = dir.join("results.json");
    write_file(&p, &json)?;
    written.push(p);
    for (name, plot) in plots(res) {
        let p = dir.join(name);
        write_file(&p, &plot.to_svg())?;
        written.push(p);
    }
    let p = dir.join("RESULTS.md");
    write_file(&p, &markdown(res))?;
    written.push(p);
    Ok(written)
}

fn plots(res: &Results) -> Vec<(&'static str, Plot)> {
    let mut out = Vec::new();
    let all = res.machine.rayon_threads;
    let wavelets: Vec<String> = {
        let mut v: Vec<String> = res.codec.iter().map(|r| r.wavelet.clone()).collect();
        v.dedup();
        v
    };
    out.push((
        "psnr_vs_bpp.svg",
        Plot {
            title: "Rate-distortion, planes scene".into(),
            x_label: "bits per 4D sample (log)".into(),
            y_label: "PSNR-RGB, dB".into(),
            x_log: true,
            y_log: false,
            series: wavelets
                .iter()
                .map(|w| Series {
                    name: w.clone(),
                    points: res
                        .codec
                        .iter()
                        .filter(|r| &r.wavelet == w && r.threads == all)
                        .map(|r| (r.bpp, r.error.psnr_or(EXACT_DB)))
                        .collect(),
                })
                .collect(),
        },
    ));
    if let Some(r) = &res.render {
        let side = r.rows.first().map_or(0, |x| x.side);
        let mut fps = Vec::new();
        for src in [
            "direct",
            "stream-walk",
            "stream-cache",
            "stream-cache-first",
        ] {
            for aa in ["none", "bilinear"] {
                let pts: Vec<(f64, f64)> = r
                    .rows
                    .iter()
                    .filter(|x| x.source == src && x.aa == aa && x.side == side)
                    .map(|x| (x.error.psnr_or(EXACT_DB), x.fps.median))
                    .chain(
                        r.prefix_rows
                            .iter()
                            .filter(|x| x.row.source == src && x.row.aa == aa)
                            .map(|x| (x.row.error.psnr_or(EXACT_DB), x.row.fps.median)),
                    )
                    .collect();
                if !pts.is_empty() {
                    let mut pts = pts;
                    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                    fps.push(Series {
                        name: format!("{src}, aa {aa}"),
                        points: pts,
                    });
                }
            }
        }
        out.push((
            "fps_vs_psnr.svg",
            Plot {
                title: format!(
                    "Rendering {side}x{side}, paper scene (exact drawn at {EXACT_DB} dB)"
                ),
                x_label: "PSNR vs direct bilinear render, dB".into(),
                y_label: "frames per second (log)".into(),
                x_log: false,
                y_log: true,
                series: fps,
            },
        ));
    }
    let mut qs = Vec::new();
    for (from, access) in [
        ("memory", "random"),
        ("memory", "coherent"),
        ("mmap", "random"),
        ("mmap", "coherent"),
    ] {
        let thread_counts: Vec<usize> = if all == 1 { vec![1] } else { vec![1, all] };
        for &threads in &thread_counts {
            let mut pts: Vec<(f64, f64)> = res
                .queries
                .iter()
                .filter(|q| q.from == from && q.access == access && q.threads == threads)
                .map(|q| (q.error.psnr_or(EXACT_DB), q.qps.median))
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            if !pts.is_empty() {
                qs.push(Series {
                    name: format!("{from} {access} {threads}t"),
                    points: pts,
                });
            }
        }
    }
    out.push((
        "queries_vs_psnr.svg",
        Plot {
            title: "Point queries from memory (haar, cdf53, cdf97; full and 10% prefix)".into(),
            x_label: "PSNR of the queried values, dB".into(),
            y_label: "queries per second (log)".into(),
            x_log: false,
            y_log: true,
            series: qs,
        },
    ));
    let sc = &res.scaling;
    out.push((
        "scaling.svg",
        Plot {
            title: "Cost against field size, planes scene".into(),
            x_label: "4D samples (log)".into(),
            y_label: "seconds (log)".into(),
            x_log: true,
            y_log: true,
            series: vec![
                Series {
                    name: "encode".into(),
                    points: sc
                        .iter()
                        .map(|r| (r.rays as f64, r.encode.median_s))
                        .collect(),
                },
                Series {
                    name: "decode".into(),
                    points: sc
                        .iter()
                        .map(|r| (r.rays as f64, r.decode.median_s))
                        .collect(),
                },
                Series {
                    name: "1e5 queries, 1 thr".into(),
                    points: sc
                        .iter()
                        .map(|r| (r.rays as f64, r.query_ns * 1e-4))
                        .collect(),
                },
                Series {
                    name: "MB written / 100".into(),
                    points: sc
                        .iter()
                        .map(|r| (r.rays as f64, r.bytes as f64 / 1e8))
                        .collect(),
                },
            ],
        },
    ));
    out.push((
        "progressive.svg",
        Plot {
            title: "Progressive decoding: prefixes of one stream".into(),
            x_label: "bits per 4D sample read (log)".into(),
            y_label: "PSNR-RGB, dB".into(),
            x_log: true,
            y_log: false,
            series: vec![Series {
                name: "haar, q75".into(),
                points: res
                    .progressive
                    .iter()
                    .map(|r| (r.bpp, r.error.psnr_or(EXACT_DB)))
                    .collect(),
            }],
        },
    ));
    out
}

fn markdown(res: &Results) -> String {
    let m = &res.machine;
    let mut s = String::new();
    let _ = writeln!(s, "# lfw: speed against error\n");
    let _ = writeln!(
        s,
        "Generated by `lfw-bench` (tools/src/main.rs); every speed stands beside the error it \
         costs, measured in the same run. Times are the median over the repetitions, with the \
         min-max range in parentheses.\n"
    );
    let _ = writeln!(s, "- **Machine**: {} cores, {} (rayon pool of {} threads); shared with other jobs, so the ranges matter", m.cores, m.cpu, m.rayon_threads);
    let _ = writeln!(s, "- **Commit**: `{}`", m.commit);
    let _ = writeln!(
        s,
        "- **Command**: `{}` (mode: {}, {:.0} s in all)",
        m.command, m.mode, res.total_s
    );
    let _ = writeln!(s, "- **Raw data**: `results.json` beside this file");
    let _ = writeln!(
        s,
        "- **Load**: the run got {:.2} cores on average (CPU time / wall time of the whole run; \
         other jobs share the machine). *CPU ms* columns give the CPU time per run summed over threads.\n",
        res.cpu_s / res.total_s
    );

    if let Some(r) = &res.render {
        render_md(&mut s, r, m.cores);
    }
    let _ = writeln!(s, "## Codec throughput\n");
    if let Some(c) = res.codec.first() {
        let _ = writeln!(
            s,
            "`planes` scene {:?} (u8 RGB, {:.1} MB of raw samples). MB/s are of raw samples. \
             Decode = `Decoder::new` (entropy decode of every chunk) + `decode_field` (inverse \
             transform). PSNR-RGB of the decoded field against the original.\n",
            c.dims, c.raw_mb
        );
    }
    let _ = writeln!(
        s,
        "| wavelet | step | threads | bpp | PSNR | encode MB/s | decode MB/s |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for c in &res.codec {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3} | {} | {} | {} |",
            c.wavelet,
            c.step,
            c.threads,
            c.bpp,
            err(&c.error),
            rate(&c.encode_mb_s, 1.0, 1),
            rate(&c.decode_mb_s, 1.0, 1)
        );
    }
    let _ = writeln!(s, "\n![PSNR vs bpp](psnr_vs_bpp.svg)\n");

    let _ = writeln!(s, "## Point queries\n");
    let _ = writeln!(
        s,
        "Streams of the codec scene at quality 75; *prefix* is the fraction of the stream's \
         bytes given to the decoder. Random: uniform indices; coherent: runs along d2 (one \
         view row). 1 thread: `Decoder::sample` in a loop on a 1-thread pool; all cores: \
         `query_batch`. PSNR is of the queried values against the original samples at the same \
         indices. *memory*: `Decoder` over the bytes in memory (every chunk entropy-decoded when \
         opened); *mmap*: `lfw::stream::mmap::open`, a `LazyDecoder` over the mapped file that \
         decodes chunks on demand into a bounded cache (warm after the warm-up run). Point \
         queries walk a single Haar chain (eqs. 21-22): the mmap reader refuses CDF 5/3 and 9/7 \
         streams, while `Decoder` answers them without an error but with values that are not \
         the field's (the PSNR column shows it); render those through the block cache, which \
         decodes them whole.\n"
    );
    let _ = writeln!(
        s,
        "| wavelet | prefix | bpp | from | access | threads | Mqueries/s | ns/query | PSNR |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for q in &res.queries {
        let _ = writeln!(
            s,
            "| {} | {:.0}% | {:.3} | {} | {} | {} | {} | {:.0} | {} |",
            q.wavelet,
            q.prefix * 100.0,
            q.bpp,
            q.from,
            q.access,
            q.threads,
            rate(&q.qps, 1e6, 2),
            1e9 / q.qps.median,
            err(&q.error)
        );
    }
    let _ = writeln!(s, "\n![queries vs PSNR](queries_vs_psnr.svg)\n");

    let _ = writeln!(s, "## Progressive decoding\n");
    let _ = writeln!(
        s,
        "Prefixes of one stream (codec scene, Haar, quality 75).\n"
    );
    let _ = writeln!(
        s,
        "| prefix | bytes used | bpp | levels complete | open ms | decode_field ms | PSNR |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for p in &res.progressive {
        let _ = writeln!(
            s,
            "| {:.0}% | {} | {:.3} | {} | {} | {} | {} |",
            p.prefix * 100.0,
            p.bytes,
            p.bpp,
            p.levels_complete,
            ms(&p.open),
            ms(&p.decode),
            err(&p.error)
        );
    }
    let _ = writeln!(s, "\n![progressive](progressive.svg)\n");

    let _ = writeln!(s, "## Scaling with field size\n");
    let _ = writeln!(s, "`planes` scene, Haar, quality 75; encode and decode on all cores, queries on one thread.\n");
    let _ = writeln!(
        s,
        "| dims | 4D samples | encode s | decode s | bytes | bpp | ns/query | PSNR |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for x in &res.scaling {
        let _ = writeln!(
            s,
            "| {:?} | {} | {:.4} ({:.4}-{:.4}) | {:.4} ({:.4}-{:.4}) | {} | {:.3} | {:.0} | {} |",
            x.dims,
            x.rays,
            x.encode.median_s,
            x.encode.min_s,
            x.encode.max_s,
            x.decode.median_s,
            x.decode.min_s,
            x.decode.max_s,
            x.bytes,
            x.bpp,
            x.query_ns,
            err(&x.error)
        );
    }
    if let (Some(a), Some(b)) = (res.scaling.first(), res.scaling.last()) {
        let g = (b.rays as f64 / a.rays as f64).ln();
        let _ = writeln!(
            s,
            "\nOver {:.0}x in samples: encode time grows as samples^{:.2}, decode as samples^{:.2}, bytes as samples^{:.2}, query time as samples^{:.2}.",
            b.rays as f64 / a.rays as f64,
            (b.encode.median_s / a.encode.median_s).ln() / g,
            (b.decode.median_s / a.decode.median_s).ln() / g,
            (b.bytes as f64 / a.bytes as f64).ln() / g,
            (b.query_ns / a.query_ns).ln() / g,
        );
    }
    let _ = writeln!(s, "\n![scaling](scaling.svg)\n");
    let _ = writeln!(s, "## Profiles\n\nSee [PROFILE.md](PROFILE.md) for where the stream renderer spends its time.");
    s
}

fn render_md(s: &mut String, r: &crate::sections::RenderSection, cores: usize) {
    let side = r.rows.first().map_or(0, |x| x.side);
    let _ = writeln!(s, "## Table 1 of the paper, reproduced\n");
    let _ = writeln!(
        s,
        "{side}x{side} frames of the `paper` scene ({:?}: {} x {} positions, {} x {} directions over \
         120 x 120 degrees, u8 RGB) through the paper's perspective camera (eq. 19, \
         `M = T_v H_f`, f = 1, t = 3; formats/benches/perspective.toml). The stream is the \
         default encode (Haar, quality 75): {} bytes, {:.3} bpp, whole-field {}. Ray casting the \
         scene took {:.1} s, encoding {:.1} s, opening the stream {:.2} s.\n",
        r.dims, r.dims[0], r.dims[1], r.dims[2], r.dims[3], r.stream_bytes, r.stream_bpp,
        err(&r.stream_field_error), r.scene_s, r.encode_s, r.open_s
    );
    let _ = writeln!(
        s,
        "PSNR is against the reference frame: the direct render with bilinear AA from the \
         original samples. *stream-walk* renders straight from `Decoder` (every ray walks the \
         tree, eqs. 21-22); *stream-cache* goes through the decoded-block cache \
         (lfw::render::cache): before each frame it finds the 8^4-sample blocks the frame's rays \
         can read (a strided pass over the affine pixel-to-sample map), decodes the missing ones \
         by point queries into a field-sized buffer, and the renderer reads that buffer through \
         its in-memory path; steady state = a repeated frame with the cache warm, the touch pass \
         included. *stream-cache-first* is a fresh cache per frame (the first frame, or a camera \
         that never revisits a block). The frame touched \
         {} of the {} blocks.\n",
        r.cache_blocks.0, r.cache_blocks.1
    );
    let _ = writeln!(s, "| | AA | paper fps (2006 Xeon) | lfw fps | lfw ms/frame | CPU ms/frame | x direct (paper) | x direct (lfw) | PSNR vs reference |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for (k, aa) in ["none", "bilinear"].iter().enumerate() {
        for src in [
            "direct",
            "stream-walk",
            "stream-cache",
            "stream-cache-first",
        ] {
            if let Some(row) = find(&r.rows, side, src, aa) {
                let (pfps, pratio) = match src {
                    "direct" => (format!("{:.0}", PAPER[k].0), "1".to_string()),
                    "stream-walk" => (
                        format!("{:.0} (wavelet)", PAPER[k].1),
                        format!("{:.1}", PAPER[k].0 / PAPER[k].1),
                    ),
                    _ => ("".into(), "".into()),
                };
                let _ = writeln!(
                    s,
                    "| {src} | {aa} | {pfps} | {} | {} | {:.3} | {pratio} | {:.2} | {} |",
                    rate(&row.fps, 1.0, 0),
                    ms(&row.time),
                    row.time.cpu_median_s * 1e3,
                    row.ratio_vs_direct,
                    err(&row.error)
                );
            }
        }
    }
    let _ = writeln!(s, "\n### Floors (issue 7)\n");
    let floor = |ok: bool| if ok { "met" } else { "**not met**" };
    if let (Some(dn), Some(db)) = (
        find(&r.rows, side, "direct", "none"),
        find(&r.rows, side, "direct", "bilinear"),
    ) {
        for (row, lim, what) in [(dn, 417.0, "no AA"), (db, 228.0, "bilinear")] {
            let cpu_fps = cores as f64 / row.time.cpu_median_s;
            let _ = writeln!(
                s,
                "- direct, {what} >= {lim:.0} fps: {:.0} fps wall-clock, {}. CPU time {:.2} ms/frame, \
                 i.e. {cpu_fps:.0} fps if the {cores} cores were free and scaled perfectly ({})",
                row.fps.median,
                floor(row.fps.median >= lim),
                row.time.cpu_median_s * 1e3,
                if cpu_fps >= lim { "would meet it" } else { "would not meet it either" }
            );
        }
    }
    for src in ["stream-walk", "stream-cache", "stream-cache-first"] {
        for (aa, lim) in [("none", 2.0), ("bilinear", 3.0)] {
            if let Some(row) = find(&r.rows, side, src, aa) {
                let db = row.error_vs_direct_same_aa.psnr_or(EXACT_DB);
                let _ = writeln!(
                    s,
                    "- {src}, aa {aa}: {:.2}x direct (limit {lim}x), {} vs direct with the same AA (limit > 40 dB): {}",
                    row.ratio_vs_direct,
                    row.error_vs_direct_same_aa.label(),
                    floor(row.ratio_vs_direct <= lim && db > 40.0)
                );
            }
        }
    }
    if !r.prefix_rows.is_empty() {
        let _ = writeln!(
            s,
            "\n### From prefixes of the stream ({side}x{side}, fps vs PSNR)\n"
        );
        let _ = writeln!(
            s,
            "| prefix | bpp | source | AA | fps | x direct | PSNR vs reference |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|");
        for p in &r.prefix_rows {
            let _ = writeln!(
                s,
                "| {:.0}% | {:.3} | {} | {} | {} | {:.2} | {} |",
                p.prefix * 100.0,
                p.bpp,
                p.row.source,
                p.row.aa,
                rate(&p.row.fps, 1.0, 0),
                p.row.ratio_vs_direct,
                err(&p.row.error)
            );
        }
    }
    let _ = writeln!(s, "\n### Cost per pixel at other frame sizes\n");
    let _ = writeln!(
        s,
        "| side | source | AA | fps | ms/frame | ns/pixel | x direct | PSNR vs reference |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    let mut sides: Vec<usize> = r.rows.iter().map(|x| x.side).collect();
    sides.sort();
    sides.dedup();
    for sd in sides {
        for row in r.rows.iter().filter(|x| x.side == sd) {
            let _ = writeln!(
                s,
                "| {sd} | {} | {} | {} | {} | {:.1} | {:.2} | {} |",
                row.source,
                row.aa,
                rate(&row.fps, 1.0, 0),
                ms(&row.time),
                row.ns_per_pixel,
                row.ratio_vs_direct,
                err(&row.error)
            );
        }
    }
    let _ = writeln!(s, "\n![fps vs PSNR](fps_vs_psnr.svg)\n");
}
