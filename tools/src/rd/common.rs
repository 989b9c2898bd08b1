//! Shared pieces of the rate-distortion tool: the view grid, the metrics of
//! /work/shared/reference/README.md, operating points and their JSONL form.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Any error of the tool, as a message (it is a report generator, not a library).
pub type Res<T> = Result<T, String>;

/// A light field as its grid of 8-bit RGB views.
pub struct Views {
    /// Name of the dataset (its folder name).
    pub name: String,
    /// Camera-grid rows and columns.
    pub rows: usize,
    /// Camera-grid columns.
    pub cols: usize,
    /// View width in pixels.
    pub w: usize,
    /// View height in pixels.
    pub h: usize,
    /// The PNG of each view, row-major over the grid.
    pub paths: Vec<PathBuf>,
    /// RGB samples, views row-major over the grid, each view row-major: the
    /// `(x1, x2, d1, d2, c)` layout of an lfw `LightField`.
    pub rgb: Vec<u8>,
}

impl Views {
    /// Pixels over all views (the bpp denominator).
    pub fn pixels(&self) -> u64 {
        (self.rows * self.cols * self.w * self.h) as u64
    }

    /// Bytes of one view's RGB samples.
    pub fn view_len(&self) -> usize {
        self.w * self.h * 3
    }

    /// Loads `dir/view_RR_CC.png`; `sub` keeps only a centred `sub x sub`
    /// block of views (the quick mode).
    pub fn load(dir: &Path, sub: Option<usize>) -> Res<Views> {
        let name = dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "field".into());
        let mut found = Vec::new();
        let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        for e in entries {
            let e = e.map_err(|e| format!("{}: {e}", dir.display()))?;
            let f = e.file_name().to_string_lossy().into_owned();
            if let Some(rc) = f.strip_prefix("view_").and_then(|s| s.strip_suffix(".png")) {
                let mut it = rc.split('_');
                if let (Some(r), Some(c), None) = (it.next(), it.next(), it.next()) {
                    if let (Ok(r), Ok(c)) = (r.parse::<usize>(), c.parse::<usize>()) {
                        found.push((r, c, e.path()));
                    }
                }
            }
        }
        if found.is_empty() {
            return Err(format!("{}: no view_RR_CC.png files", dir.display()));
        }
        let rows = found.iter().map(|v| v.0).max().unwrap_or(0) + 1;
        let cols = found.iter().map(|v| v.1).max().unwrap_or(0) + 1;
        if found.len() != rows * cols {
            return Err(format!(
                "{}: {} views do not fill a {rows}x{cols} grid",
                dir.display(),
                found.len()
            ));
        }
        found.sort();
        let (r0, c0, nr, nc) = match sub {
            Some(s) if s < rows || s < cols => {
                let (nr, nc) = (s.min(rows), s.min(cols));
                ((rows - nr) / 2, (cols - nc) / 2, nr, nc)
            }
            _ => (0, 0, rows, cols),
        };
        let mut paths = Vec::new();
        let mut rgb = Vec::new();
        let (mut w, mut h) = (0, 0);
        for (r, c, p) in &found {
            if *r < r0 || *r >= r0 + nr || *c < c0 || *c >= c0 + nc {
                continue;
            }
            let img = image::open(p)
                .map_err(|e| format!("{}: {e}", p.display()))?
                .to_rgb8();
            let (iw, ih) = (img.width() as usize, img.height() as usize);
            if paths.is_empty() {
                (w, h) = (iw, ih);
            } else if (iw, ih) != (w, h) {
                return Err(format!("{}: {iw}x{ih}, others are {w}x{h}", p.display()));
            }
            rgb.extend_from_slice(img.as_raw());
            paths.push(p.clone());
        }
        Ok(Views {
            name,
            rows: nr,
            cols: nc,
            w,
            h,
            paths,
            rgb,
        })
    }

    /// View indices (row-major) in serpentine order: row 0 left to right,
    /// row 1 right to left, and so on, so consecutive frames are neighbours.
    pub fn serpentine(&self) -> Vec<usize> {
        let mut v = Vec::with_capacity(self.rows * self.cols);
        for r in 0..self.rows {
            for k in 0..self.cols {
                let c = if r % 2 == 0 { k } else { self.cols - 1 - k };
                v.push(r * self.cols + c);
            }
        }
        v
    }
}

/// PSNR over RGB, Y and the weighted YUV, from one MSE over all views.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quality {
    /// PSNR of the R, G, B samples together.
    pub psnr_rgb: f64,
    /// PSNR of BT.601 full-range luma.
    pub psnr_y: f64,
    /// (6 PSNR_Y + PSNR_U + PSNR_V) / 8.
    pub psnr_yuv: f64,
}

fn psnr(sse: f64, n: f64) -> f64 {
    if sse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0 * 255.0 / (sse / n)).log10()
    }
}

/// Metrics exactly as /work/shared/reference/README.md defines them: one MSE
/// over all samples of all views, peak 255, Y/U/V by BT.601 full range
/// (computed from the RGB differences; the 128 offsets cancel).
pub fn quality(orig: &[u8], dec: &[u8]) -> Res<Quality> {
    if orig.len() != dec.len() || !orig.len().is_multiple_of(3) {
        return Err(format!(
            "decoded size {} does not match the original {}",
            dec.len(),
            orig.len()
        ));
    }
    let (mut se_rgb, mut se_y, mut se_u, mut se_v) = (0f64, 0f64, 0f64, 0f64);
    for (a, b) in orig.chunks_exact(3).zip(dec.chunks_exact(3)) {
        let dr = f64::from(a[0]) - f64::from(b[0]);
        let dg = f64::from(a[1]) - f64::from(b[1]);
        let db = f64::from(a[2]) - f64::from(b[2]);
        se_rgb += dr * dr + dg * dg + db * db;
        let dy = 0.299 * dr + 0.587 * dg + 0.114 * db;
        let du = -0.168_736 * dr - 0.331_264 * dg + 0.5 * db;
        let dv = 0.5 * dr - 0.418_688 * dg - 0.081_312 * db;
        se_y += dy * dy;
        se_u += du * du;
        se_v += dv * dv;
    }
    let px = (orig.len() / 3) as f64;
    let (y, u, v) = (psnr(se_y, px), psnr(se_u, px), psnr(se_v, px));
    Ok(Quality {
        psnr_rgb: psnr(se_rgb, 3.0 * px),
        psnr_y: y,
        psnr_yuv: (6.0 * y + u + v) / 8.0,
    })
}

/// One operating point of one codec on one dataset.
#[derive(Clone, Debug)]
pub struct Point {
    /// Codec name, as in the reference files (`openjpeg-per-view`, ...).
    pub codec: String,
    /// Its setting (`r=80`, `qp=22`, `lossless`, ...).
    pub setting: String,
    /// Compressed size of all views.
    pub bytes: u64,
    /// 8 * bytes / pixels over all views.
    pub bpp: f64,
    /// PSNR over RGB.
    pub psnr_rgb: f64,
    /// PSNR of Y.
    pub psnr_y: f64,
    /// Weighted PSNR-YUV.
    pub psnr_yuv: f64,
    /// Wall seconds to encode all views (including process start-up for peers).
    pub enc_s: f64,
    /// Wall seconds to decode all views.
    pub dec_s: f64,
}

impl Point {
    /// Builds a point from a decoded field.
    pub fn measure(
        views: &Views,
        codec: &str,
        setting: &str,
        bytes: u64,
        decoded: &[u8],
        enc_s: f64,
        dec_s: f64,
    ) -> Res<Point> {
        let q = quality(&views.rgb, decoded)?;
        Ok(Point {
            codec: codec.into(),
            setting: setting.into(),
            bytes,
            bpp: 8.0 * bytes as f64 / views.pixels() as f64,
            psnr_rgb: q.psnr_rgb,
            psnr_y: q.psnr_y,
            psnr_yuv: q.psnr_yuv,
            enc_s,
            dec_s,
        })
    }

    /// Whether the point is lossless (infinite PSNR).
    pub fn lossless(&self) -> bool {
        self.psnr_rgb.is_infinite()
    }

    /// One JSONL line in the reference files' form (lossless PSNR is `Infinity`,
    /// as Python's json writes it).
    pub fn to_jsonl(&self) -> String {
        fn num(v: f64, digits: usize) -> String {
            if v.is_infinite() {
                "Infinity".into()
            } else {
                format!("{v:.digits$}")
            }
        }
        let mut s = String::new();
        let _ = write!(
            s,
            "{{\"codec\": {}, \"setting\": {}, \"bytes\": {}, \"bpp\": {}, \"psnr_rgb\": {}, \"psnr_y\": {}, \"psnr_yuv\": {}, \"enc_s\": {}, \"dec_s\": {}}}",
            serde_json::Value::from(self.codec.as_str()),
            serde_json::Value::from(self.setting.as_str()),
            self.bytes,
            num(self.bpp, 5),
            num(self.psnr_rgb, 3),
            num(self.psnr_y, 3),
            num(self.psnr_yuv, 3),
            num(self.enc_s, 2),
            num(self.dec_s, 2)
        );
        s
    }

    /// Parses one line of a reference file (accepts `Infinity`).
    pub fn from_jsonl(line: &str) -> Res<Point> {
        let fixed = line.replace("Infinity", "\"inf\"");
        let v: serde_json::Value =
            serde_json::from_str(&fixed).map_err(|e| format!("{e}: {line}"))?;
        let f = |k: &str| -> Res<f64> {
            match &v[k] {
                serde_json::Value::Number(n) => n.as_f64().ok_or_else(|| format!("{k}: {line}")),
                serde_json::Value::String(s) if s == "inf" => Ok(f64::INFINITY),
                _ => Err(format!("missing {k}: {line}")),
            }
        };
        let s = |k: &str| -> Res<String> {
            v[k].as_str()
                .map(str::to_owned)
                .ok_or_else(|| format!("missing {k}: {line}"))
        };
        Ok(Point {
            codec: s("codec")?,
            setting: s("setting")?,
            bytes: f("bytes")? as u64,
            bpp: f("bpp")?,
            psnr_rgb: f("psnr_rgb")?,
            psnr_y: f("psnr_y")?,
            psnr_yuv: f("psnr_yuv")?,
            enc_s: f("enc_s")?,
            dec_s: f("dec_s")?,
        })
    }
}

/// Reads a binary PPM (P6, maxval 255) as written by opj_decompress and djxl.
pub fn read_ppm(path: &Path) -> Res<(usize, usize, Vec<u8>)> {
    let data = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let bad = || format!("{}: not an 8-bit binary PPM", path.display());
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 {
        while i < data.len() && (data[i].is_ascii_whitespace() || data[i] == b'#') {
            if data[i] == b'#' {
                while i < data.len() && data[i] != b'\n' {
                    i += 1;
                }
            } else {
                i += 1;
            }
        }
        let start = i;
        while i < data.len() && !data[i].is_ascii_whitespace() {
            i += 1;
        }
        if start == i {
            return Err(bad());
        }
        fields.push(String::from_utf8_lossy(&data[start..i]).into_owned());
    }
    i += 1; // the single whitespace byte after maxval
    let (w, h) = match (fields[1].parse::<usize>(), fields[2].parse::<usize>()) {
        (Ok(w), Ok(h)) => (w, h),
        _ => return Err(bad()),
    };
    if fields[0] != "P6" || fields[3] != "255" || data.len() < i + w * h * 3 {
        return Err(bad());
    }
    Ok((w, h, data[i..i + w * h * 3].to_vec()))
}

/// Where a program is on `PATH`, if anywhere.
pub fn which(prog: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(prog))
        .find(|p| p.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quality_matches_hand_computed_values() {
        // One pixel off by (+3, 0, 0) out of two pixels.
        let a = [10u8, 20, 30, 40, 50, 60];
        let b = [13u8, 20, 30, 40, 50, 60];
        let q = quality(&a, &b).unwrap();
        // RGB MSE = 9 / 6 = 1.5.
        assert!((q.psnr_rgb - 10.0 * (65025.0f64 / 1.5).log10()).abs() < 1e-9);
        // dY = 0.299 * 3 = 0.897, MSE_Y = 0.897^2 / 2.
        let y = 10.0 * (65025.0 / (0.897f64 * 0.897 / 2.0)).log10();
        assert!((q.psnr_y - y).abs() < 1e-9);
        let u = 10.0 * (65025.0 / (0.506_208f64 * 0.506_208 / 2.0)).log10();
        let v = 10.0 * (65025.0 / (1.5f64 * 1.5 / 2.0)).log10();
        assert!((q.psnr_yuv - (6.0 * y + u + v) / 8.0).abs() < 1e-9);
        assert!(quality(&a, &a).unwrap().psnr_yuv.is_infinite());
    }

    #[test]
    fn jsonl_round_trips_with_infinity() {
        let line = r#"{"codec": "zstd-19-raw", "setting": "lossless", "bytes": 20554796, "bpp": 7.74423, "psnr_rgb": Infinity, "psnr_y": Infinity, "psnr_yuv": Infinity, "enc_s": 56.51, "dec_s": 0.0}"#;
        let p = Point::from_jsonl(line).unwrap();
        assert_eq!(p.bytes, 20_554_796);
        assert!(p.lossless());
        assert_eq!(
            Point::from_jsonl(&p.to_jsonl()).unwrap().to_jsonl(),
            p.to_jsonl()
        );
    }
}
