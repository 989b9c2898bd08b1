//! The peer codecs, run as the Debian command-line tools on the same views:
//! JPEG 2000 and JPEG XL per view, HEVC and AV1 pseudo-video, and lossless
//! references.
//! Commands and settings are those of /work/shared/reference/README.md.

use super::common::{read_ppm, which, Point, Res, Views};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

/// Runs a command; on failure returns its stderr.
fn run(cmd: &mut Command) -> Res<String> {
    let out = cmd
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("{cmd:?}: {e}"))?;
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    if !out.status.success() {
        return Err(format!("{cmd:?} failed ({}): {stderr}", out.status));
    }
    Ok(stderr)
}

fn file_len(p: &Path) -> Res<u64> {
    std::fs::metadata(p)
        .map(|m| m.len())
        .map_err(|e| format!("{}: {e}", p.display()))
}

/// A peer that can be run, with the version string it reported.
pub struct Peer {
    /// Which peer.
    pub kind: PeerKind,
    /// Version, as the tool reports it.
    pub version: String,
}

/// The peers the tool knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PeerKind {
    /// `opj_compress` / `opj_decompress` per view.
    OpenJpeg,
    /// `cjxl` / `djxl` per view, effort 7.
    Jxl,
    /// ffmpeg + libx265, views as frames in serpentine order, 4:4:4.
    X265,
    /// ffmpeg + libaom (cpu-used 6, constant quality), the same frame order,
    /// 4:4:4, decoded with libdav1d: the strongest practical peer.
    Av1,
    /// `zstd -19` on the raw RGB samples.
    Zstd,
}

impl PeerKind {
    /// The codec name used in the reference files and our tables.
    pub fn codec(self) -> &'static str {
        match self {
            PeerKind::OpenJpeg => "openjpeg-per-view",
            PeerKind::Jxl => "libjxl-per-view-e7",
            PeerKind::X265 => "x265-444-medium",
            PeerKind::Av1 => "aom-av1-444",
            PeerKind::Zstd => "zstd-19-raw",
        }
    }

    /// All peers, in table order.
    pub const ALL: [PeerKind; 5] = [
        PeerKind::Av1,
        PeerKind::X265,
        PeerKind::OpenJpeg,
        PeerKind::Jxl,
        PeerKind::Zstd,
    ];

    /// The settings swept (the reference files' settings); `quick` keeps one lossy point.
    pub fn settings(self, quick: bool) -> Vec<String> {
        let s: &[&str] = match (self, quick) {
            (PeerKind::X265, false) => &["12", "17", "22", "27", "32", "37", "42"],
            (PeerKind::X265, true) => &["27"],
            (PeerKind::Av1, false) => &["8", "16", "24", "32", "40", "48", "56", "63"],
            (PeerKind::Av1, true) => &["32"],
            (PeerKind::OpenJpeg, false) => &["lossless", "12", "30", "80", "250", "800"],
            (PeerKind::OpenJpeg, true) => &["80"],
            (PeerKind::Jxl, false) => &["lossless", "1", "2", "4", "8", "16"],
            (PeerKind::Jxl, true) => &["4"],
            (PeerKind::Zstd, _) => &["lossless"],
        };
        s.iter().map(|s| s.to_string()).collect()
    }
}

/// Finds which peers are installed; the others come back as (name, reason).
pub fn detect() -> (Vec<Peer>, Vec<(PeerKind, String)>) {
    let mut have = Vec::new();
    let mut skipped = Vec::new();
    for kind in PeerKind::ALL {
        let needed: &[&str] = match kind {
            PeerKind::OpenJpeg => &["opj_compress", "opj_decompress"],
            PeerKind::Jxl => &["cjxl", "djxl"],
            PeerKind::X265 | PeerKind::Av1 => &["ffmpeg"],
            PeerKind::Zstd => &["zstd"],
        };
        if let Some(missing) = needed.iter().find(|p| which(p).is_none()) {
            skipped.push((kind, format!("`{missing}` not on PATH")));
            continue;
        }
        let version = match version_of(kind) {
            Ok(v) => v,
            Err(e) => {
                skipped.push((kind, e));
                continue;
            }
        };
        have.push(Peer { kind, version });
    }
    (have, skipped)
}

fn version_of(kind: PeerKind) -> Res<String> {
    let text = |cmd: &mut Command| -> String {
        cmd.stdin(Stdio::null())
            .output()
            .map(|o| {
                String::from_utf8_lossy(&o.stdout).into_owned()
                    + &String::from_utf8_lossy(&o.stderr)
            })
            .unwrap_or_default()
    };
    Ok(match kind {
        PeerKind::OpenJpeg => {
            let t = text(Command::new("opj_compress").arg("-h"));
            t.lines()
                .find(|l| l.contains("openjp2 library"))
                .and_then(|l| l.split("against").nth(1))
                .map(|v| format!("opj_compress, {}", v.trim().trim_end_matches('.')))
                .unwrap_or_else(|| "opj_compress (version unknown)".into())
        }
        PeerKind::Jxl => text(Command::new("cjxl").arg("--version"))
            .lines()
            .next()
            .unwrap_or("cjxl (version unknown)")
            .trim()
            .to_string(),
        PeerKind::X265 => {
            let enc = text(Command::new("ffmpeg").args(["-hide_banner", "-encoders"]));
            if !enc.contains("libx265") {
                return Err("ffmpeg has no libx265 encoder".into());
            }
            let v = text(Command::new("ffmpeg").arg("-version"));
            let first = v.lines().next().unwrap_or("ffmpeg").trim();
            let first = first.split(" Copyright").next().unwrap_or(first);
            format!(
                "{first}, libx265 {}",
                x265_version().unwrap_or_else(|| "(unknown)".into())
            )
        }
        PeerKind::Av1 => {
            let enc = text(Command::new("ffmpeg").args(["-hide_banner", "-encoders"]));
            let dec = text(Command::new("ffmpeg").args(["-hide_banner", "-decoders"]));
            if !enc.contains("libaom-av1") || !dec.contains("libdav1d") {
                return Err("ffmpeg has no libaom-av1 encoder or no libdav1d decoder".into());
            }
            let v = text(Command::new("ffmpeg").arg("-version"));
            let libs = |name: &str| {
                v.lines()
                    .find(|l| l.contains("configuration:"))
                    .is_some_and(|l| l.contains(name))
            };
            let first = v.lines().next().unwrap_or("ffmpeg").trim();
            let first = first.split(" Copyright").next().unwrap_or(first);
            format!(
                "{first}, libaom-av1 (cpu-used 6), libdav1d{}",
                if libs("--enable-libaom") {
                    ""
                } else {
                    " (configuration unknown)"
                }
            )
        }
        PeerKind::Zstd => text(Command::new("zstd").arg("--version"))
            .trim()
            .trim_matches('*')
            .trim()
            .to_string(),
    })
}

/// Encodes one black frame to learn the x265 version from its log.
fn x265_version() -> Option<String> {
    let out = Command::new("ffmpeg")
        .args([
            "-hide_banner",
            "-f",
            "lavfi",
            "-i",
            "color=c=black:s=64x64:d=0.04",
            "-frames:v",
            "1",
            "-c:v",
            "libx265",
            "-f",
            "null",
            "-",
        ])
        .stdin(Stdio::null())
        .output()
        .ok()?;
    let log = String::from_utf8_lossy(&out.stderr);
    let line = log.lines().find(|l| l.contains("HEVC encoder version"))?;
    Some(line.split("version").nth(1)?.trim().to_string())
}

/// Runs one peer at all its settings on `views`, in `tmp`.
pub fn run_peer(kind: PeerKind, views: &Views, tmp: &Path, quick: bool) -> Res<Vec<Point>> {
    let mut pts = Vec::new();
    for s in kind.settings(quick) {
        let p = match kind {
            PeerKind::OpenJpeg => openjpeg(views, tmp, &s)?,
            PeerKind::Jxl => jxl(views, tmp, &s)?,
            PeerKind::X265 => x265(views, tmp, &s)?,
            PeerKind::Av1 => av1(views, tmp, &s)?,
            PeerKind::Zstd => zstd(views, tmp)?,
        };
        eprintln!(
            "  {:<20} {:<10} {:>7.4} bpp  PSNR-YUV {:>7.3} dB",
            p.codec, p.setting, p.bpp, p.psnr_yuv
        );
        pts.push(p);
    }
    Ok(pts)
}

fn setting_label(kind: PeerKind, s: &str) -> String {
    match (kind, s) {
        (_, "lossless") => "lossless".into(),
        (PeerKind::OpenJpeg, r) => format!("r={r}"),
        (PeerKind::Jxl, d) => format!("d={d}"),
        (PeerKind::X265, q) => format!("qp={q}"),
        (PeerKind::Av1, q) => format!("crf={q},cpu-used=6"),
        (PeerKind::Zstd, _) => "lossless".into(),
    }
}

/// Per-view codec: one encoder process and one decoder process per view.
fn per_view(
    views: &Views,
    tmp: &Path,
    kind: PeerKind,
    s: &str,
    ext: &str,
    enc: impl Fn(&Path, &Path) -> Command,
    dec: impl Fn(&Path, &Path) -> Command,
) -> Res<Point> {
    let files: Vec<PathBuf> = (0..views.paths.len())
        .map(|i| tmp.join(format!("v{i:04}.{ext}")))
        .collect();
    let t = Instant::now();
    for (src, dst) in views.paths.iter().zip(&files) {
        run(&mut enc(src, dst))?;
    }
    let enc_s = t.elapsed().as_secs_f64();
    let mut bytes = 0;
    for f in &files {
        bytes += file_len(f)?;
    }
    let ppm: Vec<PathBuf> = (0..files.len())
        .map(|i| tmp.join(format!("d{i:04}.ppm")))
        .collect();
    let t = Instant::now();
    for (src, dst) in files.iter().zip(&ppm) {
        run(&mut dec(src, dst))?;
    }
    let dec_s = t.elapsed().as_secs_f64();
    let mut decoded = Vec::with_capacity(views.rgb.len());
    for p in &ppm {
        let (w, h, rgb) = read_ppm(p)?;
        if (w, h) != (views.w, views.h) {
            return Err(format!("{}: decoded {w}x{h}", p.display()));
        }
        decoded.extend_from_slice(&rgb);
    }
    for f in files.iter().chain(&ppm) {
        let _ = std::fs::remove_file(f);
    }
    Point::measure(
        views,
        kind.codec(),
        &setting_label(kind, s),
        bytes,
        &decoded,
        enc_s,
        dec_s,
    )
}

fn openjpeg(views: &Views, tmp: &Path, s: &str) -> Res<Point> {
    let r = s.to_string();
    per_view(
        views,
        tmp,
        PeerKind::OpenJpeg,
        s,
        "j2k",
        |src, dst| {
            let mut c = Command::new("opj_compress");
            c.arg("-i").arg(src).arg("-o").arg(dst);
            if r != "lossless" {
                c.args(["-r", &r]);
            }
            c
        },
        |src, dst| {
            let mut c = Command::new("opj_decompress");
            c.arg("-i").arg(src).arg("-o").arg(dst);
            c
        },
    )
}

fn jxl(views: &Views, tmp: &Path, s: &str) -> Res<Point> {
    let d = if s == "lossless" { "0" } else { s }.to_string();
    per_view(
        views,
        tmp,
        PeerKind::Jxl,
        s,
        "jxl",
        |src, dst| {
            let mut c = Command::new("cjxl");
            c.arg(src).arg(dst).args(["-d", &d, "-e", "7", "--quiet"]);
            c
        },
        |src, dst| {
            let mut c = Command::new("djxl");
            c.arg(src).arg(dst).arg("--quiet");
            c
        },
    )
}

fn x265(views: &Views, tmp: &Path, qp: &str) -> Res<Point> {
    let params = format!("qp={qp}:log-level=error");
    pseudo_video(
        views,
        tmp,
        PeerKind::X265,
        qp,
        &[
            "-c:v",
            "libx265",
            "-preset",
            "medium",
            "-x265-params",
            &params,
            "-f",
            "hevc",
        ],
        &[],
    )
}

fn av1(views: &Views, tmp: &Path, crf: &str) -> Res<Point> {
    pseudo_video(
        views,
        tmp,
        PeerKind::Av1,
        crf,
        &[
            "-c:v",
            "libaom-av1",
            "-cpu-used",
            "6",
            "-row-mt",
            "1",
            "-tiles",
            "2x2",
            "-crf",
            crf,
            "-b:v",
            "0",
            "-f",
            "obu",
        ],
        &["-c:v", "libdav1d"],
    )
}

/// The views as frames of one video in serpentine order, 4:4:4, encoded
/// with `codec_args` and decoded by ffmpeg (`decoder_args` before `-i`).
fn pseudo_video(
    views: &Views,
    tmp: &Path,
    kind: PeerKind,
    s: &str,
    codec_args: &[&str],
    decoder_args: &[&str],
) -> Res<Point> {
    let vl = views.view_len();
    let order = views.serpentine();
    let raw = tmp.join("frames.rgb");
    let mut frames = Vec::with_capacity(views.rgb.len());
    for &i in &order {
        frames.extend_from_slice(&views.rgb[i * vl..(i + 1) * vl]);
    }
    std::fs::write(&raw, &frames).map_err(|e| format!("{}: {e}", raw.display()))?;
    drop(frames);
    let size = format!("{}x{}", views.w, views.h);
    let video = tmp.join("video.bin");
    let t = Instant::now();
    run(Command::new("ffmpeg")
        .args(["-y", "-hide_banner", "-loglevel", "error"])
        .args([
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s:v",
            &size,
            "-framerate",
            "25",
            "-i",
        ])
        .arg(&raw)
        .args(["-pix_fmt", "yuv444p"])
        .args(codec_args)
        .arg(&video))?;
    let enc_s = t.elapsed().as_secs_f64();
    let bytes = file_len(&video)?;
    let out = tmp.join("decoded.rgb");
    let t = Instant::now();
    run(Command::new("ffmpeg")
        .args(["-y", "-hide_banner", "-loglevel", "error"])
        .args(decoder_args)
        .arg("-i")
        .arg(&video)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24"])
        .arg(&out))?;
    let dec_s = t.elapsed().as_secs_f64();
    let dec = std::fs::read(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    if dec.len() != views.rgb.len() {
        return Err(format!(
            "{}: decoded {} bytes, expected {}",
            kind.codec(),
            dec.len(),
            views.rgb.len()
        ));
    }
    // Back from serpentine frame order to the grid order.
    let mut decoded = vec![0u8; dec.len()];
    for (f, &i) in order.iter().enumerate() {
        decoded[i * vl..(i + 1) * vl].copy_from_slice(&dec[f * vl..(f + 1) * vl]);
    }
    for f in [&raw, &video, &out] {
        let _ = std::fs::remove_file(f);
    }
    Point::measure(
        views,
        kind.codec(),
        &setting_label(kind, s),
        bytes,
        &decoded,
        enc_s,
        dec_s,
    )
}

fn zstd(views: &Views, tmp: &Path) -> Res<Point> {
    let raw = tmp.join("samples.raw");
    std::fs::write(&raw, &views.rgb).map_err(|e| format!("{}: {e}", raw.display()))?;
    let zst = tmp.join("samples.raw.zst");
    let t = Instant::now();
    run(Command::new("zstd")
        .args(["-19", "-q", "-f"])
        .arg(&raw)
        .arg("-o")
        .arg(&zst))?;
    let enc_s = t.elapsed().as_secs_f64();
    let bytes = file_len(&zst)?;
    let back = tmp.join("samples.back");
    let t = Instant::now();
    run(Command::new("zstd")
        .args(["-d", "-q", "-f"])
        .arg(&zst)
        .arg("-o")
        .arg(&back))?;
    let dec_s = t.elapsed().as_secs_f64();
    let dec = std::fs::read(&back).map_err(|e| format!("{}: {e}", back.display()))?;
    for f in [&raw, &zst, &back] {
        let _ = std::fs::remove_file(f);
    }
    Point::measure(
        views,
        PeerKind::Zstd.codec(),
        "lossless",
        bytes,
        &dec,
        enc_s,
        dec_s,
    )
}
