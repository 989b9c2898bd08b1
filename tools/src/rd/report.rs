//! Tables, bpp-matched comparisons and the SVG plot of the rate-distortion tool.
//!
//! The plot is SVG written by hand (no plotting crate, no font files): text
//! is left to the viewer's `sans-serif`.

use super::common::Point;
use std::fmt::Write as _;

/// Bit rates at which curves are compared.
pub const MATCH_BPP: [f64; 5] = [0.02, 0.05, 0.1, 0.5, 1.0];

/// PSNR-YUV of a codec's lossy points at `bpp`, linear in log(bpp) between
/// the neighbouring points; `None` outside the measured range (no extrapolation).
pub fn psnr_at(points: &[&Point], bpp: f64) -> Option<f64> {
    let mut pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| !p.lossless() && p.bpp > 0.0)
        .map(|p| (p.bpp.ln(), p.psnr_yuv))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let x = bpp.ln();
    for w in pts.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        if x >= x0 && x <= x1 {
            let t = if x1 > x0 { (x - x0) / (x1 - x0) } else { 0.0 };
            return Some(y0 + t * (y1 - y0));
        }
    }
    // A single point matches only itself.
    pts.iter().find(|p| (p.0 - x).abs() < 1e-12).map(|p| p.1)
}

/// Codec names in first-seen order.
pub fn codecs(points: &[Point]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for p in points {
        if !v.contains(&p.codec) {
            v.push(p.codec.clone());
        }
    }
    v
}

fn of<'a>(points: &'a [Point], codec: &str) -> Vec<&'a Point> {
    points.iter().filter(|p| p.codec == codec).collect()
}

fn db(v: f64) -> String {
    if v.is_infinite() {
        "∞".into()
    } else {
        format!("{v:.2}")
    }
}

/// The markdown table of all points, then the reference rows.
pub fn table(points: &[Point], reference: &[Point]) -> String {
    let mut s = String::new();
    s.push_str("| codec | setting | bytes | bpp | PSNR-RGB | PSNR-Y | PSNR-YUV | enc s | dec s | Δ YUV vs reference |\n");
    s.push_str("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for p in points {
        let delta = reference
            .iter()
            .find(|r| r.codec == p.codec && r.setting == p.setting)
            .map(|r| {
                if p.lossless() && r.lossless() {
                    format!(
                        "bytes {:+.2}%",
                        100.0 * (p.bytes as f64 / r.bytes as f64 - 1.0)
                    )
                } else {
                    format!("{:+.3} dB", p.psnr_yuv - r.psnr_yuv)
                }
            })
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.4} | {} | {} | {} | {:.2} | {:.2} | {} |",
            p.codec,
            p.setting,
            p.bytes,
            p.bpp,
            db(p.psnr_rgb),
            db(p.psnr_y),
            db(p.psnr_yuv),
            p.enc_s,
            p.dec_s,
            delta
        );
    }
    s
}

/// A table of PSNR-YUV at [`MATCH_BPP`] per codec, and lfw's best curve
/// minus each other codec where both reach that rate.
pub fn matched(points: &[Point], jplm: &[Point]) -> String {
    let mut all: Vec<Point> = points.iter().filter(|p| !p.lossless()).cloned().collect();
    all.extend(jplm.iter().cloned());
    let names = codecs(&all);
    let mut s = String::new();
    s.push_str("| codec |");
    for b in MATCH_BPP {
        let _ = write!(s, " {b} bpp |");
    }
    s.push_str("\n|---|");
    for _ in MATCH_BPP {
        s.push_str("---:|");
    }
    s.push('\n');
    let at = |name: &str, b: f64| psnr_at(&of(&all, name), b);
    for n in &names {
        let _ = write!(s, "| {n} |");
        for b in MATCH_BPP {
            let _ = write!(
                s,
                " {} |",
                at(n, b).map(|v| format!("{v:.2}")).unwrap_or("–".into())
            );
        }
        s.push('\n');
    }
    // lfw's best curve: the highest PSNR of any lfw series at each rate.
    let lfw: Vec<&String> = names.iter().filter(|n| n.starts_with("lfw")).collect();
    if !lfw.is_empty() {
        let best = |b: f64| {
            lfw.iter()
                .filter_map(|n| at(n, b))
                .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
        };
        s.push_str("\nlfw (best series at each rate) minus each peer, PSNR-YUV dB:\n\n| peer |");
        for b in MATCH_BPP {
            let _ = write!(s, " {b} bpp |");
        }
        s.push_str("\n|---|");
        for _ in MATCH_BPP {
            s.push_str("---:|");
        }
        s.push('\n');
        for n in names.iter().filter(|n| !n.starts_with("lfw")) {
            let _ = write!(s, "| {n} |");
            for b in MATCH_BPP {
                let cell = match (best(b), at(n, b)) {
                    (Some(l), Some(p)) => format!("{:+.2}", l - p),
                    _ => "–".into(),
                };
                let _ = write!(s, " {cell} |");
            }
            s.push('\n');
        }
    }
    s
}

const COLOURS: [&str; 8] = [
    "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf",
];

/// PSNR-YUV against bpp (log x axis), one polyline per codec; `jplm` dashed.
pub fn svg(title: &str, points: &[Point], jplm: &[Point]) -> String {
    let lossy: Vec<&Point> = points
        .iter()
        .chain(jplm)
        .filter(|p| !p.lossless() && p.bpp > 0.0 && p.psnr_yuv.is_finite())
        .collect();
    let (w, h) = (760.0, 500.0);
    let (ml, mr, mt, mb) = (60.0, 20.0, 40.0, 50.0);
    let xmin_l = lossy
        .iter()
        .map(|p| p.bpp.log10())
        .fold(f64::INFINITY, f64::min);
    let xmax_l = lossy
        .iter()
        .map(|p| p.bpp.log10())
        .fold(f64::NEG_INFINITY, f64::max);
    let ymin = lossy
        .iter()
        .map(|p| p.psnr_yuv)
        .fold(f64::INFINITY, f64::min);
    let ymax = lossy
        .iter()
        .map(|p| p.psnr_yuv)
        .fold(f64::NEG_INFINITY, f64::max);
    let (x0, x1) = if lossy.is_empty() {
        (-2.0, 1.0)
    } else {
        (xmin_l.floor(), xmax_l.ceil().max(xmin_l.floor() + 1.0))
    };
    let (y0, y1) = if lossy.is_empty() {
        (20.0, 50.0)
    } else {
        (
            (ymin / 5.0).floor() * 5.0,
            ((ymax / 5.0).ceil() * 5.0).max((ymin / 5.0).floor() * 5.0 + 5.0),
        )
    };
    let px = |bpp: f64| ml + (bpp.log10() - x0) / (x1 - x0) * (w - ml - mr);
    let py = |db: f64| h - mb - (db - y0) / (y1 - y0) * (h - mt - mb);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#,
        w / 2.0,
        esc(title)
    );
    // Grid: decades with 2 and 5 between them; 5 dB steps.
    let mut e = x0 as i32;
    while f64::from(e) <= x1 {
        for m in [1.0, 2.0, 5.0] {
            let v = m * 10f64.powi(e);
            if v.log10() > x1 + 1e-9 {
                break;
            }
            let x = px(v);
            let major = m == 1.0;
            let _ = writeln!(
                s,
                r#"<line x1="{x:.1}" y1="{mt}" x2="{x:.1}" y2="{:.1}" stroke="{}" />"#,
                h - mb,
                if major { "#bbb" } else { "#e5e5e5" }
            );
            let _ = writeln!(
                s,
                r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
                h - mb + 16.0,
                fmt_tick(v)
            );
        }
        e += 1;
    }
    let mut y = y0;
    while y <= y1 + 1e-9 {
        let yy = py(y);
        let _ = writeln!(
            s,
            r##"<line x1="{ml}" y1="{yy:.1}" x2="{:.1}" y2="{yy:.1}" stroke="#ddd" />"##,
            w - mr
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{y:.0}</text>"#,
            ml - 6.0,
            yy + 4.0
        );
        y += 5.0;
    }
    let _ = writeln!(
        s,
        r#"<rect x="{ml}" y="{mt}" width="{:.1}" height="{:.1}" fill="none" stroke="black"/>"#,
        w - ml - mr,
        h - mt - mb
    );
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">bits per pixel (all views, log scale)</text>"#,
        (ml + w - mr) / 2.0,
        h - 12.0
    );
    let _ = writeln!(
        s,
        r#"<text x="16" y="{:.1}" text-anchor="middle" transform="rotate(-90 16 {:.1})">PSNR-YUV (dB)</text>"#,
        (mt + h - mb) / 2.0,
        (mt + h - mb) / 2.0
    );
    let mut all: Vec<Point> = points.to_vec();
    all.extend(jplm.iter().cloned());
    // A "-zstd" series shares its base series' colour, drawn dotted.
    let bases: Vec<String> = codecs(&all)
        .iter()
        .map(|n| n.trim_end_matches("-zstd").to_string())
        .fold(Vec::new(), |mut v, n| {
            if !v.contains(&n) {
                v.push(n);
            }
            v
        });
    let mut drawn = 0usize;
    for name in codecs(&all).iter() {
        let mut pts: Vec<&Point> = lossy.iter().copied().filter(|p| &p.codec == name).collect();
        if pts.is_empty() {
            continue;
        }
        pts.sort_by(|a, b| a.bpp.total_cmp(&b.bpp));
        let base = name.trim_end_matches("-zstd");
        let ci = bases.iter().position(|b| b == base).unwrap_or(0);
        let colour = COLOURS[ci % COLOURS.len()];
        let reference = jplm.iter().any(|p| &p.codec == name);
        let dash = if reference {
            r#" stroke-dasharray="6 4""#
        } else if name.ends_with("-zstd") {
            r#" stroke-dasharray="2 3""#
        } else {
            ""
        };
        let path: Vec<String> = pts
            .iter()
            .map(|p| format!("{:.1},{:.1}", px(p.bpp), py(p.psnr_yuv)))
            .collect();
        let _ = writeln!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="2"{dash}/>"#,
            path.join(" ")
        );
        for p in &pts {
            let _ = writeln!(
                s,
                r#"<circle cx="{:.1}" cy="{:.1}" r="3.5" fill="{colour}"><title>{} {}: {:.4} bpp, {:.2} dB</title></circle>"#,
                px(p.bpp),
                py(p.psnr_yuv),
                esc(&p.codec),
                esc(&p.setting),
                p.bpp,
                p.psnr_yuv
            );
        }
        let ly = mt + 16.0 + 18.0 * drawn as f64;
        drawn += 1;
        let _ = writeln!(
            s,
            r#"<line x1="{:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{colour}" stroke-width="2"{dash}/>"#,
            ml + 12.0,
            ml + 36.0
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}">{}{}</text>"#,
            ml + 42.0,
            ly + 4.0,
            esc(name),
            if reference {
                " (fixed reference points)"
            } else if name.ends_with("-zstd") {
                " (zstd payloads)"
            } else {
                ""
            }
        );
    }
    s.push_str("</svg>\n");
    s
}

fn fmt_tick(v: f64) -> String {
    let s = format!("{v:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(codec: &str, bpp: f64, db: f64) -> Point {
        Point {
            codec: codec.into(),
            setting: String::new(),
            bytes: 0,
            bpp,
            psnr_rgb: db,
            psnr_y: db,
            psnr_yuv: db,
            enc_s: 0.0,
            dec_s: 0.0,
        }
    }

    #[test]
    fn interpolation_is_linear_in_log_bpp_and_never_extrapolates() {
        let a = pt("a", 0.01, 30.0);
        let b = pt("a", 1.0, 50.0);
        // 0.1 is half way between 0.01 and 1 on a log axis.
        assert!((psnr_at(&[&a, &b], 0.1).unwrap() - 40.0).abs() < 1e-9);
        assert_eq!(psnr_at(&[&a, &b], 2.0), None);
        assert_eq!(psnr_at(&[&a, &b], 0.005), None);
    }

    #[test]
    fn svg_has_one_polyline_per_codec() {
        let pts = vec![pt("x", 0.1, 30.0), pt("x", 0.2, 33.0), pt("y", 0.05, 28.0)];
        let s = svg("t", &pts, &[pt("jplm", 0.1, 31.0)]);
        assert_eq!(s.matches("<polyline").count(), 3);
        assert_eq!(s.matches("stroke-dasharray=\"6 4\"").count(), 2); // jplm line + legend
    }
}
