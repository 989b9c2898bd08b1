//! `lfw progressive`: the same view rendered from growing prefixes of a
//! stream, with the quality and time of each; and the `--bytes N` /
//! `--fraction F` / `-` (stdin) input handling that `render` and `decode` share.
use super::util;
use lfw::decode::Decoder;
use lfw::field::{self, LightField, RaySource, Samples};
use lfw::optics::Bench;
use lfw::render::{render_f32, Frame};
use lfw::stream::incremental::IncrementalDecoder;
use lfw::stream::lazy::LazyDecoder;
use lfw::stream::mmap::MappedFile;
use lfw::stream::{Header, Limits};
use lfw::transform::Wavelet;
use lfw::{Error, Result};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Render one view from prefixes of a stream.
#[derive(clap::Args)]
#[command(after_help = "\
Writes DIR/prefix_PPPpct.png for prefixes of 1, 2, 5, 10, 25, 50 and 100 %
of SOURCE (each cut at that many bytes: the decoder uses every complete
chunk in it), and prints per frame the bytes used, PSNR against the
full-stream render, PSNR against the render of the original field (with
--original) and the time to open, decode and render the prefix.

Example:
  lfw progressive paper.lfw --bench cam.toml -o frames/ --original synth:paper")]
pub struct Args {
    /// The .lfw stream.
    source: PathBuf,
    /// Optical bench (TOML) giving the camera and the optics.
    #[arg(long)]
    bench: PathBuf,
    /// Output folder for the frames.
    #[arg(short, long)]
    output: PathBuf,
    /// The original light field (.npy, folder of views, synth:SCENE) to compare against.
    #[arg(long)]
    original: Option<String>,
    /// Overwrite existing frames.
    #[arg(long)]
    force: bool,
    /// Print the table as JSON.
    #[arg(long)]
    json: bool,
}

/// Prefix fractions of the series.
const FRACTIONS: [f64; 7] = [0.01, 0.02, 0.05, 0.10, 0.25, 0.50, 1.0];

#[derive(serde::Serialize)]
struct Row {
    /// Requested fraction of the stream.
    fraction: f64,
    /// Prefix length in bytes.
    bytes: u64,
    /// Bytes the decoder could use (up to the last complete chunk).
    bytes_used: u64,
    /// Complete chunks in the prefix.
    chunks: usize,
    /// PSNR (all channels) against the full-stream render, dB.
    psnr_full: f64,
    /// PSNR against the render of the original field, dB.
    psnr_original: Option<f64>,
    /// Open + render time, milliseconds.
    ms: f64,
    /// The frame written.
    file: PathBuf,
}

#[derive(serde::Serialize)]
struct Report {
    source: PathBuf,
    stream_bytes: u64,
    width: usize,
    height: usize,
    frames: Vec<Row>,
}

fn psnr(a: &[f32], b: &[f32], peak: f64) -> f64 {
    let sse: f64 = a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum();
    lfw::metrics::psnr(sse / a.len().max(1) as f64, peak)
}

/// Renders `frame` from `src` as f32 values (native range), failing when no ray hits.
fn render(src: &dyn RaySource, frame: &Frame) -> Result<Vec<f32>> {
    let mut img = vec![0f32; frame.width * frame.height * src.channels()];
    render_f32(src, frame, &mut img)?.require_hits()?;
    Ok(img)
}

/// Writes an image of `c` channels in the sample type `ty` as PNG.
fn write_png(
    path: &Path,
    img: &[f32],
    frame: &Frame,
    c: usize,
    ty: lfw::SampleType,
    force: bool,
) -> Result<()> {
    let lf = LightField::new(
        [1, 1, frame.height, frame.width],
        c,
        Samples::from_f32(ty, img),
    )?;
    util::write_atomic(path, force, |w| field::views::encode_view(&lf, 0, 0, w))
}

/// Runs `lfw progressive`.
pub fn run(args: Args) -> Result<()> {
    let bench = Bench::from_path(&args.bench)?;
    let frame = bench.frame()?;
    let map = MappedFile::open(&args.source)?;
    let total = map.len() as u64;
    let full_dec = LazyDecoder::new(&map[..])?;
    let header = full_dec.header().clone();
    let (c, ty, peak) = (
        header.channels,
        header.sample_type,
        header.sample_type.peak(),
    );
    let full = render(&full_dec, &frame)?;
    drop(full_dec);
    let original = match &args.original {
        Some(spec) => {
            let lf = field::open(spec)?;
            if lf.dims() != header.dims || lf.channels() != c {
                return Err(Error::param(format!(
                    "--original has dims {:?} x {}, the stream {:?} x {c}",
                    lf.dims(),
                    lf.channels(),
                    header.dims
                )));
            }
            Some(render(&lf, &frame)?)
        }
        None => None,
    };
    std::fs::create_dir_all(&args.output).map_err(|e| Error::io(&args.output, e))?;
    let paths: Vec<PathBuf> = FRACTIONS
        .iter()
        .map(|f| {
            args.output
                .join(format!("prefix_{:03}pct.png", (f * 100.0).round() as u32))
        })
        .collect();
    for p in &paths {
        util::check_output(p, args.force)?;
    }
    let pb = util::progress(FRACTIONS.len() as u64, "prefixes");
    let mut rows = Vec::new();
    for (&f, path) in FRACTIONS.iter().zip(paths) {
        let n = ((total as f64 * f).ceil() as u64).min(total);
        let t = Instant::now();
        let (img, used, chunks) = match LazyDecoder::new(&map[..n as usize]) {
            Ok(dec) => {
                let mut img = vec![0f32; frame.width * frame.height * c];
                render_f32(&dec, &frame, &mut img)?;
                (img, dec.index().bytes_used, dec.index().chunks.len())
            }
            // A prefix shorter than the header renders nothing: skip it.
            Err(Error::Truncated { .. }) => {
                pb.inc(1);
                continue;
            }
            Err(e) => return Err(e),
        };
        let ms = t.elapsed().as_secs_f64() * 1e3;
        write_png(&path, &img, &frame, c, ty, args.force)?;
        rows.push(Row {
            fraction: f,
            bytes: n,
            bytes_used: used,
            chunks,
            psnr_full: psnr(&img, &full, peak),
            psnr_original: original.as_ref().map(|o| psnr(&img, o, peak)),
            ms,
            file: path,
        });
        pb.inc(1);
    }
    pb.finish_and_clear();
    if args.json {
        return util::print_json(&Report {
            source: args.source,
            stream_bytes: total,
            width: frame.width,
            height: frame.height,
            frames: rows,
        });
    }
    println!(
        "{:>8} {:>12} {:>12} {:>7} {:>10} {:>10} {:>9}",
        "prefix", "bytes", "used", "chunks", "PSNR full", "PSNR orig", "ms"
    );
    for r in &rows {
        let orig = r.psnr_original.map_or("-".into(), |p| format!("{p:.2}"));
        println!(
            "{:>7.0}% {:>12} {:>12} {:>7} {:>10.2} {:>10} {:>9.1}",
            r.fraction * 100.0,
            r.bytes,
            r.bytes_used,
            r.chunks,
            r.psnr_full,
            orig,
            r.ms
        );
    }
    Ok(())
}

/// `--bytes N` / `--fraction F`: use only a prefix of the stream (flatten
/// into a command's `Args` with `#[command(flatten)]`).
#[derive(clap::Args, Clone, Copy, Debug, Default)]
pub struct PrefixArgs {
    /// Use only the first N bytes of the stream (a progressive preview).
    #[arg(long, value_name = "N", conflicts_with = "fraction")]
    pub bytes: Option<u64>,
    /// Use only this fraction (0 < F <= 1) of the stream's bytes (files only).
    #[arg(long, value_name = "F")]
    pub fraction: Option<f64>,
}

impl PrefixArgs {
    /// True when a prefix was asked for.
    pub fn is_set(&self) -> bool {
        self.bytes.is_some() || self.fraction.is_some()
    }

    /// The prefix length for a stream of `total` bytes (`None`: unknown, stdin).
    pub fn limit(&self, total: Option<u64>) -> Result<Option<u64>> {
        match (self.bytes, self.fraction) {
            (Some(n), _) => Ok(Some(total.map_or(n, |t| n.min(t)))),
            (None, Some(f)) => {
                if !(f > 0.0 && f <= 1.0) {
                    return Err(Error::param(format!("--fraction {f} must be in (0, 1]")));
                }
                let t = total.ok_or_else(|| {
                    Error::param(
                        "--fraction needs a file (the length of stdin is unknown); use --bytes",
                    )
                })?;
                Ok(Some(((t as f64 * f).ceil() as u64).min(t)))
            }
            (None, None) => Ok(None),
        }
    }
}

/// A stream opened for reading by `render` / `decode`: a mapped file (cut
/// to the prefix), standard input decoded while it arrives, or standard
/// input read whole.
pub enum Input {
    /// A file, memory-mapped, and the prefix length to use.
    Mapped(MappedFile, usize),
    /// Standard input of a Haar stream, fed through the incremental decoder.
    Stdin(Box<IncrementalDecoder>),
    /// Standard input kept as bytes: for `decode`, or a stream with CDF
    /// axes (no incremental point queries).
    Bytes(Vec<u8>),
}

fn is_haar(h: &Header) -> bool {
    h.wavelets == [Wavelet::Haar; 2]
}

impl Input {
    /// Opens `path` (`-` for stdin) with the prefix options. `incremental`:
    /// decode a Haar stream on stdin while it arrives (for queries), else
    /// keep its bytes.
    pub fn open(path: &Path, prefix: &PrefixArgs, incremental: bool) -> Result<Input> {
        if path.as_os_str() == "-" {
            let n = prefix.limit(None)?;
            return read_stdin(std::io::stdin().lock(), n, incremental);
        }
        let map = MappedFile::open(path)?;
        let n = prefix
            .limit(Some(map.len() as u64))?
            .unwrap_or(map.len() as u64) as usize;
        Ok(Input::Mapped(map, n))
    }

    /// The bytes in memory or mapped (the prefix), if they were kept.
    pub fn bytes(&self) -> Option<&[u8]> {
        match self {
            Input::Mapped(map, n) => Some(&map[..*n]),
            Input::Bytes(b) => Some(b),
            Input::Stdin(_) => None,
        }
    }

    /// Bytes of the whole input: the file's length, or what stdin gave.
    pub fn total(&self) -> u64 {
        match self {
            Input::Mapped(map, _) => map.len() as u64,
            Input::Bytes(b) => b.len() as u64,
            Input::Stdin(d) => d.received(),
        }
    }

    /// Calls `f` with a random-access source over the (prefix of the)
    /// stream, its header and the bytes it uses: the chunk-lazy decoder for
    /// Haar streams (point queries, lfw §6.2), the whole-buffer decoder for
    /// streams with CDF axes.
    pub fn with_source<R>(
        &self,
        f: impl FnOnce(&dyn RaySource, &Header, u64) -> Result<R>,
    ) -> Result<R> {
        if let Input::Stdin(dec) = self {
            let v = dec.view()?;
            return f(&v, v.header(), dec.bytes_used());
        }
        let bytes = self.bytes().unwrap_or_default();
        if is_haar(&Header::parse(bytes, &Limits::default())?) {
            let dec = LazyDecoder::new(bytes)?;
            f(&dec, dec.header(), dec.index().bytes_used)
        } else {
            let dec = Decoder::new(bytes)?;
            f(&dec, dec.header(), dec.usage().bytes)
        }
    }
}

/// Reads a stream from `r` (at most `limit` bytes). A Haar stream is fed to
/// the incremental decoder piece by piece as it arrives; the bytes are kept
/// only until the header shows whether the stream is one.
fn read_stdin(r: impl Read, limit: Option<u64>, incremental: bool) -> Result<Input> {
    let mut r = r.take(limit.unwrap_or(u64::MAX));
    let mut kept = Vec::new();
    if !incremental {
        r.read_to_end(&mut kept)?;
        return Ok(Input::Bytes(kept));
    }
    let mut dec = IncrementalDecoder::new(Limits::default());
    let mut buf = vec![0u8; 64 << 10];
    loop {
        let n = match r.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e.into()),
        };
        let had_header = dec.header().is_some();
        if !had_header {
            kept.extend_from_slice(&buf[..n]);
        }
        dec.feed(&buf[..n])?;
        match dec.header() {
            Some(h) if !had_header && !is_haar(h) => {
                r.read_to_end(&mut kept)?;
                return Ok(Input::Bytes(kept));
            }
            Some(_) if !had_header => kept = Vec::new(),
            _ => {}
        }
    }
    Ok(Input::Stdin(Box::new(dec)))
}
