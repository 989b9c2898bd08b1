//! Hand-written SVG line plots: axes, linear or log ticks, polylines, a
//! legend in plain `<text>` (no font library: the viewer picks the font).

use std::fmt::Write;

/// One named line of points.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// `(x, y)` in data units, drawn in this order.
    pub points: Vec<(f64, f64)>,
}

/// A plot of several series.
#[derive(Clone, Debug)]
pub struct Plot {
    /// Title above the plot.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// Log-scaled x axis.
    pub x_log: bool,
    /// Log-scaled y axis.
    pub y_log: bool,
    /// The lines.
    pub series: Vec<Series>,
}

const W: f64 = 720.0;
const H: f64 = 460.0;
const L: f64 = 80.0;
const R: f64 = 200.0;
const T: f64 = 40.0;
const B: f64 = 60.0;
const COLOURS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A tick label without trailing zeros.
fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e6).contains(&a) {
        return format!("{v:.0e}");
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// Axis range and ticks: `(lo, hi, ticks)` in data units.
fn axis(vals: &[f64], log: bool) -> (f64, f64, Vec<f64>) {
    let (mut lo, mut hi) = vals
        .iter()
        .filter(|v| v.is_finite() && (!log || **v > 0.0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        (lo, hi) = if log { (1.0, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        let (a, b) = (
            lo.log10().floor(),
            hi.log10().ceil().max(lo.log10().floor() + 1.0),
        );
        let mut ticks = Vec::new();
        let decades = (b - a) as i32;
        for e in a as i32..=b as i32 {
            for m in [1.0, 2.0, 5.0] {
                if decades > 4 && m != 1.0 {
                    continue;
                }
                let t = m * 10f64.powi(e);
                if t >= 10f64.powf(a) && t <= 10f64.powf(b) {
                    ticks.push(t);
                }
            }
        }
        (10f64.powf(a), 10f64.powf(b), ticks)
    } else {
        if hi - lo < 1e-12 {
            lo -= 1.0;
            hi += 1.0;
        }
        let raw = (hi - lo) / 6.0;
        let mag = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0]
            .iter()
            .map(|m| m * mag)
            .find(|s| *s >= raw)
            .unwrap_or(10.0 * mag);
        let a = (lo / step).floor() * step;
        let b = (hi / step).ceil() * step;
        let ticks = (0..=((b - a) / step).round() as usize)
            .map(|i| a + i as f64 * step)
            .collect();
        (a, b, ticks)
    }
}

impl Plot {
    /// The plot as a standalone SVG document.
    pub fn to_svg(&self) -> String {
        let xs: Vec<f64> = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .collect();
        let ys: Vec<f64> = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .collect();
        let (x0, x1, xt) = axis(&xs, self.x_log);
        let (y0, y1, yt) = axis(&ys, self.y_log);
        let f = |v: f64, lo: f64, hi: f64, log: bool| -> f64 {
            if log {
                (v.log10() - lo.log10()) / (hi.log10() - lo.log10())
            } else {
                (v - lo) / (hi - lo)
            }
        };
        let px = |x: f64| L + f(x, x0, x1, self.x_log) * (W - L - R);
        let py = |y: f64| H - B - f(y, y0, y1, self.y_log) * (H - T - B);
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(s, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#,
            (L + W - R) / 2.0,
            esc(&self.title)
        );
        for &t in &xt {
            let x = px(t);
            let _ = writeln!(
                s,
                r##"<line x1="{x:.1}" y1="{T}" x2="{x:.1}" y2="{}" stroke="#e5e5e5"/><text x="{x:.1}" y="{}" text-anchor="middle">{}</text>"##,
                H - B,
                H - B + 16.0,
                fmt_tick(t)
            );
        }
        for &t in &yt {
            let y = py(t);
            let _ = writeln!(
                s,
                r##"<line x1="{L}" y1="{y:.1}" x2="{}" y2="{y:.1}" stroke="#e5e5e5"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##,
                W - R,
                L - 6.0,
                y + 4.0,
                fmt_tick(t)
            );
        }
        let _ = writeln!(
            s,
            r##"<rect x="{L}" y="{T}" width="{}" height="{}" fill="none" stroke="#333"/>"##,
            W - L - R,
            H - T - B
        );
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            (L + W - R) / 2.0,
            H - 18.0,
            esc(&self.x_label)
        );
        let _ = writeln!(
            s,
            r#"<text x="18" y="{:.1}" text-anchor="middle" transform="rotate(-90 18 {:.1})">{}</text>"#,
            (T + H - B) / 2.0,
            (T + H - B) / 2.0,
            esc(&self.y_label)
        );
        for (i, ser) in self.series.iter().enumerate() {
            let c = COLOURS[i % COLOURS.len()];
            let pts: Vec<(f64, f64)> = ser
                .points
                .iter()
                .filter(|p| {
                    p.0.is_finite()
                        && p.1.is_finite()
                        && (!self.x_log || p.0 > 0.0)
                        && (!self.y_log || p.1 > 0.0)
                })
                .map(|&(x, y)| (px(x), py(y)))
                .collect();
            if pts.len() > 1 {
                let d: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
                let _ = writeln!(
                    s,
                    r#"<polyline fill="none" stroke="{c}" stroke-width="2" points="{}"/>"#,
                    d.join(" ")
                );
            }
            for (x, y) in &pts {
                let _ = writeln!(s, r#"<circle cx="{x:.1}" cy="{y:.1}" r="3" fill="{c}"/>"#);
            }
            let ly = T + 10.0 + 18.0 * i as f64;
            let lx = W - R + 12.0;
            let _ = writeln!(
                s,
                r#"<line x1="{lx}" y1="{ly}" x2="{}" y2="{ly}" stroke="{c}" stroke-width="2"/><text x="{}" y="{}">{}</text>"#,
                lx + 22.0,
                lx + 28.0,
                ly + 4.0,
                esc(&ser.name)
            );
        }
        s.push_str("</svg>\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_are_powers_of_ten_within_range() {
        let (lo, hi, t) = axis(&[3.0, 4000.0], true);
        assert_eq!((lo, hi), (1.0, 10000.0));
        assert!(t.contains(&10.0) && t.contains(&1000.0) && t.contains(&5.0));
        assert!(t.iter().all(|&x| (lo..=hi).contains(&x)));
    }

    #[test]
    fn linear_ticks_cover_the_data_with_round_steps() {
        let (lo, hi, t) = axis(&[21.3, 47.9], false);
        assert!(lo <= 21.3 && hi >= 47.9);
        assert_eq!(t[1] - t[0], 5.0);
    }

    #[test]
    fn points_map_inside_the_frame() {
        let p = Plot {
            title: "t <1>".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            x_log: true,
            y_log: false,
            series: vec![Series {
                name: "a&b".into(),
                points: vec![(1.0, 0.0), (100.0, 10.0)],
            }],
        };
        let s = p.to_svg();
        assert!(s.contains("t &lt;1&gt;") && s.contains("a&amp;b"));
        // x = 1 sits on the left edge of the frame, x = 100 on the right.
        assert!(s.contains(&format!("points=\"{L:.1},")));
        assert!(s.contains(&format!("{:.1},", W - R)));
    }
}
