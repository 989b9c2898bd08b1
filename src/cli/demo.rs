//! `lfw demo`: the first command to run. Makes (or loads) a light field,
//! encodes it, renders it through the paper's perspective camera from the
//! raw samples, from the whole stream and from a small prefix of it, and
//! prints what each cost against the error it gave.
use super::util;
use super::util::outln;
use lfw::decode::Decoder;
use lfw::field::Samples;
use lfw::optics::Bench;
use lfw::render::{render_u8, Frame};
use lfw::stream::{encode, EncodeOptions, Rate};
use lfw::{field, Error, LightField, RaySource, Result};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The paper's perspective camera (eq. 19), bilinear AA.
const PERSPECTIVE: &str = include_str!("../../formats/benches/perspective.toml");

/// Marks a folder as written by `lfw demo`, so a second run may replace its files.
const MARKER: &str = ".lfw-demo";

/// Run the demo: encode, render from the stream, from a prefix and from a
/// fresh encode of the prefix's size, compare.
#[derive(clap::Args)]
#[command(after_help = "\
Writes into DIR: scene.lfw (the stream), direct.png (rendered from the raw
samples), stream.png (from the whole stream), prefix.png (from the first
PREFIX percent of the stream's bytes) and fresh.png (from a stream encoded
afresh at the prefix's size, which the prefix should come close to).
Running it again replaces the files of an earlier demo in DIR; a folder
that a demo did not make needs --force.

Examples:
  lfw demo
  lfw demo synth:paper@64,64,64,64 -o paper-demo
  lfw demo ../shared/data/lytro-flowers1 --prefix 5")]
pub struct Args {
    /// Light field: .npy, folder of views, or synth:SCENE[@N1,N2,N3,N4].
    #[arg(default_value = "synth:planes@9,9,128,128")]
    source: String,
    /// Output folder.
    #[arg(short, long, default_value = "lfw-demo")]
    output: PathBuf,
    /// Frame side in pixels.
    #[arg(long, default_value_t = 256)]
    size: usize,
    /// Percent of the stream's bytes for the prefix render.
    #[arg(long, default_value_t = 10.0)]
    prefix: f64,
    /// Write into a folder that an earlier demo did not make.
    #[arg(long)]
    force: bool,
    /// Print the table as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(serde::Serialize)]
struct Row {
    what: String,
    bytes: Option<u64>,
    bpp: Option<f64>,
    seconds: f64,
    /// PSNR against the direct render (`None`: the reference itself, or identical).
    psnr_db: Option<f64>,
    file: Option<PathBuf>,
}

fn psnr_u8(a: &[u8], b: &[u8]) -> Option<f64> {
    let se: f64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum();
    let mse = se / a.len().max(1) as f64;
    (mse > 0.0).then(|| 10.0 * (255.0 * 255.0 / mse).log10())
}

/// Median seconds of 3 renders (after one warm-up), and the image.
fn render_timed(src: &dyn RaySource, frame: &Frame) -> Result<(Vec<u8>, f64)> {
    let mut img = vec![0u8; frame.width * frame.height * src.channels()];
    render_u8(src, frame, &mut img)?.require_hits()?;
    let mut t: Vec<f64> = (0..3)
        .map(|_| {
            let s = Instant::now();
            let r = render_u8(src, frame, &mut img);
            (r, s.elapsed().as_secs_f64())
        })
        .map(|(r, t)| r.map(|_| t))
        .collect::<Result<_>>()?;
    t.sort_by(f64::total_cmp);
    Ok((img, t[1]))
}

/// A rendered frame as an 8-bit PNG (through the view exporter).
fn write_png(img: Vec<u8>, frame: &Frame, channels: usize, path: &Path) -> Result<()> {
    let lf = LightField::new(
        [1, 1, frame.height, frame.width],
        channels,
        Samples::U8(img),
    )?;
    let mut bytes = Vec::new();
    field::views::encode_view(&lf, 0, 0, &mut bytes)?;
    util::write_atomic(path, true, |w| {
        std::io::Write::write_all(w, &bytes).map_err(|e| Error::io(path, e))
    })
}

/// Makes `dir` (or reuses one a demo made); fails on a foreign non-empty folder without `force`.
fn prepare(dir: &Path, force: bool) -> Result<()> {
    if dir.exists() {
        let ours = dir.join(MARKER).exists();
        let empty = std::fs::read_dir(dir)
            .map_err(|e| Error::io(dir, e))?
            .next()
            .is_none();
        if !ours && !empty && !force {
            return Err(Error::param(format!(
                "{} exists and was not made by lfw demo (use --force or another -o)",
                dir.display()
            )));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let m = dir.join(MARKER);
    std::fs::write(&m, b"files written by lfw demo; a rerun replaces them\n")
        .map_err(|e| Error::io(&m, e))
}

/// Runs `lfw demo`.
pub fn run(a: Args) -> Result<()> {
    if !(a.prefix > 0.0 && a.prefix <= 100.0) {
        return Err(Error::param(format!(
            "--prefix {} must be in (0, 100]",
            a.prefix
        )));
    }
    let frame = Bench::from_toml_str(PERSPECTIVE)?
        .with_pixels(a.size, a.size)?
        .frame()?;
    prepare(&a.output, a.force)?;
    let mut rows = Vec::new();

    let t = Instant::now();
    let lf = super::view::load(&a.source)?;
    let rays = lf.num_rays() as f64;
    rows.push(Row {
        what: format!(
            "load {} {} x {} channels",
            a.source,
            util::dims(lf.dims()),
            lf.channels()
        ),
        bytes: Some((lf.samples().len() * lf.sample_type().bytes()) as u64),
        bpp: None,
        seconds: t.elapsed().as_secs_f64(),
        psnr_db: None,
        file: None,
    });

    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_message("encoding (cdf53 x cdf97, quality 75)");
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    let t = Instant::now();
    let enc = encode(&lf, &EncodeOptions::default());
    pb.finish_and_clear();
    let enc = enc?;
    let enc_s = t.elapsed().as_secs_f64();
    let stream_path = a.output.join("scene.lfw");
    util::write_atomic(&stream_path, true, |w| {
        std::io::Write::write_all(w, &enc.bytes).map_err(|e| Error::io(&stream_path, e))
    })?;
    rows.push(Row {
        what: "encode (cdf53 x cdf97, quality 75)".into(),
        bytes: Some(enc.bytes.len() as u64),
        bpp: Some(enc.stats.bpp),
        seconds: enc_s,
        psnr_db: enc.stats.psnr_estimate,
        file: Some(stream_path),
    });

    let px = format!("{}x{}", frame.width, frame.height);
    let (direct, direct_s) = render_timed(&lf, &frame)?;
    let dec = Decoder::new(&enc.bytes)?;
    let (full, full_s) = render_timed(&dec, &frame)?;
    let n = ((enc.bytes.len() as f64 * a.prefix / 100.0).round() as usize).min(enc.bytes.len());
    let pdec = Decoder::new(&enc.bytes[..n])?;
    let used = pdec.usage().bytes;
    let (part, part_s) = render_timed(&pdec, &frame)?;
    // What a file of the prefix's size gives: the prefix should be close.
    let small = encode(
        &lf,
        &EncodeOptions {
            rate: Rate::Bpp(8.0 * used as f64 / rays),
            ..EncodeOptions::default()
        },
    )?;
    let sdec = Decoder::new(&small.bytes)?;
    let (fresh, fresh_s) = render_timed(&sdec, &frame)?;
    let ch = lf.channels();
    for (what, img, s, bytes, name) in [
        (
            format!("render {px} from the raw samples"),
            direct.clone(),
            direct_s,
            None,
            "direct.png",
        ),
        (
            format!("render {px} from the whole stream"),
            full,
            full_s,
            Some(enc.bytes.len() as u64),
            "stream.png",
        ),
        (
            format!("render {px} from a {}% prefix", a.prefix),
            part,
            part_s,
            Some(used),
            "prefix.png",
        ),
        (
            format!("render {px} from a fresh encode of that size"),
            fresh,
            fresh_s,
            Some(small.bytes.len() as u64),
            "fresh.png",
        ),
    ] {
        let path = a.output.join(name);
        let psnr = psnr_u8(&img, &direct);
        write_png(img, &frame, ch, &path)?;
        rows.push(Row {
            what,
            bpp: bytes.map(|b| 8.0 * b as f64 / rays),
            bytes,
            seconds: s,
            psnr_db: psnr,
            file: Some(path),
        });
    }

    if a.json {
        return util::print_json(&rows);
    }
    outln!(
        "{:<52} {:>10} {:>8} {:>10} {:>10}",
        "step",
        "bytes",
        "bpp",
        "time",
        "error"
    )?;
    for r in &rows {
        let err = match (&r.psnr_db, r.what.starts_with("render")) {
            (Some(p), _) => format!("{p:.1} dB"),
            (None, true) if r.what.contains("raw") => "reference".into(),
            (None, true) => "identical".into(),
            (None, false) => String::new(),
        };
        let time = if r.seconds < 1.0 {
            format!("{:.1} ms", r.seconds * 1e3)
        } else {
            format!("{:.2} s", r.seconds)
        };
        outln!(
            "{:<52} {:>10} {:>8} {:>10} {:>10}",
            r.what,
            r.bytes.map_or(String::new(), |b| b.to_string()),
            r.bpp.map_or(String::new(), |b| format!("{b:.3}")),
            time,
            err
        )?;
    }
    outln!("(render error: PSNR against the render from the raw samples; encode: the encoder's estimate for the whole field)")?;
    outln!("wrote:")?;
    for r in &rows {
        if let Some(f) = &r.file {
            outln!("  {}", f.display())?;
        }
    }
    Ok(())
}
