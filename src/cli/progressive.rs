//! `lfw progressive`: the same view rendered from growing prefixes of a
//! stream, with the quality and time of each; and the `--bytes N` /
//! `--fraction F` / `-` (stdin) input handling that `render` and `decode` share.
use super::util;
use super::util::outln;
use lfw::decode::{DecodeOptions, Decoder};
use lfw::field::{self, LightField, RaySource, Samples};
use lfw::optics::Bench;
use lfw::render::{render_f32, Frame};
use lfw::stream::incremental::IncrementalDecoder;
use lfw::stream::lazy::LazyDecoder;
use lfw::stream::mmap::MappedFile;
use lfw::stream::{ChunkInfo, Header, Limits};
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

With --reencode (needs --original) each prefix is also decoded whole and
compared with the original field (PSNR-YUV), next to a single-layer encode of
the original whose size is at most the prefix's (the --bpp search, same
wavelets, coder and offset): the gap is what the prefix loses against the
best stream of its size (issue 6). Streams written with `encode --layers K`
(lfw §4.4) narrow it.

Example:
  lfw progressive paper.lfw --bench cam.toml -o frames/ --original synth:paper
  lfw progressive antinous.lfw --bench formats/benches/perspective.toml -o f/ \
      --original ../shared/data/hci-antinous --reencode")]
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
    /// Also compare each prefix's whole field with the original and with a
    /// single-layer re-encode of the same size (slow: one --bpp search each).
    #[arg(long, requires = "original")]
    reencode: bool,
    /// Render around damaged chunks instead of failing (their nodes are
    /// lost; stderr says which).
    #[arg(long)]
    salvage: bool,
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
    /// With --reencode: the prefix's field against the original, and the
    /// re-encode of the same size.
    #[serde(skip_serializing_if = "Option::is_none")]
    field: Option<FieldRow>,
}

/// Whole-field quality of a prefix and of a re-encode of its size (issue 6).
#[derive(serde::Serialize)]
struct FieldRow {
    /// PSNR-YUV (PSNR over all channels for 1-2 channels) of the prefix, dB.
    psnr_yuv: f64,
    /// Bytes of the single-layer re-encode (at most the prefix length).
    reencode_bytes: u64,
    /// Its quantiser step.
    reencode_step: f32,
    /// Its PSNR-YUV, dB.
    reencode_psnr_yuv: f64,
    /// `reencode_psnr_yuv - psnr_yuv`, dB.
    gap_db: f64,
}

/// A random-access source over a stream prefix, chosen by its header: the
/// decoder of version 2 streams, which decodes what a frame reads (lfw
/// §9.8); for version 1, the chunk-lazy reader for Haar streams (point
/// queries, lfw §6.2), the in-memory decoder for quality-layered ones (lfw
/// §4.4), which the lazy reader does not walk, or a whole decode for
/// streams with CDF axes. The
/// one place that makes this choice, for `progressive` and (through
/// [`Input::with_source`]) `render` and `sequence`.
enum Opened<'a> {
    Lazy(Box<LazyDecoder<&'a [u8]>>),
    Memory(Box<Decoder>),
    /// A stream with CDF axes, decoded whole once: a per-ray biorthogonal
    /// query reads thousands of coefficients, a whole decode a few per sample.
    Field(Box<Decoder>, Box<LightField>),
}

impl<'a> Opened<'a> {
    /// Opens `bytes`. A damaged stream is an error, as in `lfw decode`
    /// (the chunk-lazy reader checks every payload's CRC up front, since
    /// its queries would otherwise render around the damage silently),
    /// unless `salvage`: then the in-memory decoder in salvage mode, whose
    /// [`Opened::lost`] lists what was lost.
    fn open(bytes: &'a [u8], salvage: bool) -> Result<Opened<'a>> {
        let h = Header::parse(bytes, &Limits::default())?;
        let opts = DecodeOptions {
            salvage,
            ..DecodeOptions::default()
        };
        if h.embedded() {
            // Version 2: the renderer decodes each frame's footprint alone
            // (`RaySource::windowed`), or the whole field once when the
            // footprint covers half of it.
            Ok(Opened::Memory(Box::new(Decoder::with_options(
                bytes, opts,
            )?)))
        } else if !is_haar(&h) {
            let d = Decoder::with_options(bytes, opts)?;
            let f = d.decode_field()?;
            Ok(Opened::Field(Box::new(d), Box::new(f)))
        } else if !h.chain_readable() || salvage {
            Ok(Opened::Memory(Box::new(Decoder::with_options(
                bytes, opts,
            )?)))
        } else {
            let d = LazyDecoder::new(bytes)?;
            check_payloads(bytes, &d.index().chunks)?;
            Ok(Opened::Lazy(Box::new(d)))
        }
    }
    /// Byte offsets of the chunks lost to damage: those the salvage
    /// decoder skipped, or those the lazy reader's queries found damaged.
    fn lost(&self) -> Vec<u64> {
        match self {
            Opened::Lazy(d) => d
                .damaged()
                .iter()
                .filter_map(|&k| d.index().chunks.get(k as usize).map(|c| c.offset))
                .collect(),
            Opened::Memory(d) | Opened::Field(d, _) => d.usage().lost_chunks.clone(),
        }
    }
    /// Bytes after the end of the stream that the salvage decoder ignored
    /// (a strict one refuses them).
    fn trailing(&self) -> u64 {
        match self {
            Opened::Lazy(_) => 0,
            Opened::Memory(d) | Opened::Field(d, _) => d.usage().trailing_bytes,
        }
    }
    /// An error when chunks were lost and `salvage` is off (the message of
    /// `lfw decode`: the chunk and its byte offset).
    fn check_damage(&self, salvage: bool) -> Result<()> {
        let lost = self.lost();
        match lost.first() {
            Some(&offset) if !salvage => Err(damaged_error(self.chunk_at(offset), offset)),
            _ => Ok(()),
        }
    }
    /// Index of the chunk at byte `offset` (0 when unknown).
    fn chunk_at(&self, offset: u64) -> u64 {
        if let Opened::Lazy(d) = self {
            if let Some(c) = d.index().chunks.iter().find(|c| c.offset == offset) {
                return c.index;
            }
        }
        0
    }
    fn source(&self) -> &dyn RaySource {
        match self {
            Opened::Lazy(d) => d.as_ref(),
            Opened::Memory(d) => d.as_ref(),
            Opened::Field(_, f) => f.as_ref(),
        }
    }
    fn header(&self) -> &Header {
        match self {
            Opened::Lazy(d) => d.header(),
            Opened::Memory(d) | Opened::Field(d, _) => d.header(),
        }
    }
    /// Bytes used and complete chunks.
    fn used(&self) -> (u64, usize) {
        match self {
            Opened::Lazy(d) => (d.index().bytes_used, d.index().chunks.len()),
            Opened::Memory(d) | Opened::Field(d, _) => (d.usage().bytes, d.usage().chunks as usize),
        }
    }
}

/// The error for a damaged chunk found while rendering.
fn damaged_error(chunk: u64, offset: u64) -> Error {
    Error::Checksum { chunk, offset }
}

/// Every payload's CRC (lfw §4.1), in parallel: the first damaged chunk is
/// an [`Error::Checksum`], as when `lfw decode` meets it.
fn check_payloads(bytes: &[u8], chunks: &[ChunkInfo]) -> Result<()> {
    use rayon::prelude::*;
    let bad = chunks
        .par_iter()
        .filter(|c| {
            !matches!(bytes.get(c.payload_range()),
                Some(p) if crc32fast::hash(p) == c.header.payload_crc)
        })
        .min_by_key(|c| c.offset);
    match bad {
        Some(c) => Err(damaged_error(c.index, c.offset)),
        None => Ok(()),
    }
}

/// The stderr lines of a salvaged render: what was lost, and the bytes
/// after the end of the stream that were ignored.
pub fn salvage_note(lost: &[u64], trailing: u64) {
    if !lost.is_empty() {
        eprintln!(
            "lfw: --salvage: {} damaged chunk(s) rendered as missing (at byte offsets {:?})",
            lost.len(),
            lost
        );
    }
    if trailing > 0 {
        eprintln!("lfw: --salvage: {trailing} bytes after the end of the stream ignored");
    }
}

/// PSNR-YUV of `b` against `a` (PSNR over all channels below 3 channels).
fn field_psnr(a: &LightField, b: &LightField) -> Result<f64> {
    let m = lfw::metrics::compare(a, b)?;
    Ok(m.psnr_yuv.unwrap_or(m.psnr_rgb))
}

/// The prefix's whole field against `orig`, and a single-layer encode of
/// `orig` of at most `n` bytes with the stream's other settings.
fn field_row(prefix: &[u8], n: u64, orig: &LightField, salvage: bool) -> Result<FieldRow> {
    use lfw::stream::{EncodeOptions, Rate};
    let dec = Decoder::with_options(
        prefix,
        DecodeOptions {
            salvage,
            ..DecodeOptions::default()
        },
    )?;
    let h = dec.header().clone();
    let psnr_yuv = field_psnr(orig, &dec.decode_field()?)?;
    drop(dec);
    let rays: usize = h.dims.iter().product();
    // The same chroma ratio as the stream's (layer 0 holds it too).
    let chroma =
        (h.colour != lfw::stream::Colour::None && h.channels >= 3).then(|| h.steps[1] / h.steps[0]);
    let enc = lfw::stream::encode(
        orig,
        &EncodeOptions {
            wavelets: h.wavelets,
            rate: Rate::Bpp(8.0 * n as f64 / rays as f64),
            chroma,
            offset: h.offset,
            coder: h.coder,
            layers: 1,
            // The same view alignment: a compensated stream's disparity is
            // re-estimated (deterministic), else the stream's shear.
            shear: (!h.compensated()).then_some(h.shear),
            disparity: (!h.compensated()).then_some([0.0; 2]),
            ..EncodeOptions::default()
        },
    )?;
    let re = Decoder::new(&enc.bytes)?.decode_field()?;
    let reencode_psnr_yuv = field_psnr(orig, &re)?;
    Ok(FieldRow {
        psnr_yuv,
        reencode_bytes: enc.stats.bytes,
        reencode_step: enc.stats.step,
        reencode_psnr_yuv,
        gap_db: reencode_psnr_yuv - psnr_yuv,
    })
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
    let (map, used, _) = open_file(&args.source, Ok)?;
    let map = &map[..used];
    let total = used as u64;
    let full_dec = Opened::open(map, args.salvage)?;
    let header = full_dec.header().clone();
    let (c, ty, peak) = (
        header.channels,
        header.sample_type,
        header.sample_type.peak(),
    );
    let full = render(full_dec.source(), &frame)?;
    full_dec.check_damage(args.salvage)?;
    let lost = full_dec.lost();
    let trailing = full_dec.trailing();
    drop(full_dec);
    let mut original_field = None;
    let original = match &args.original {
        Some(spec) => {
            let lf = field::open(spec)?;
            if lf.dims() != header.dims || lf.channels() != c {
                return Err(Error::param(format!(
                    "--original is {} x {} channels, the stream {} x {c}",
                    util::dims(lf.dims()),
                    lf.channels(),
                    util::dims(header.dims)
                )));
            }
            let img = render(&lf, &frame)?;
            if args.reencode {
                original_field = Some(lf);
            }
            Some(img)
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
        let mut inputs = vec![args.source.as_path(), &args.bench];
        if let Some(o) = &args.original {
            inputs.push(Path::new(o));
        }
        util::check_output_of(p, args.force, &inputs)?;
    }
    let pb = util::progress(FRACTIONS.len() as u64, "prefixes");
    let mut rows = Vec::new();
    for (&f, path) in FRACTIONS.iter().zip(paths) {
        let n = ((total as f64 * f).ceil() as u64).min(total);
        let t = Instant::now();
        let (img, used, chunks) = match Opened::open(&map[..n as usize], args.salvage) {
            Ok(dec) => {
                let mut img = vec![0f32; frame.width * frame.height * c];
                render_f32(dec.source(), &frame, &mut img)?;
                dec.check_damage(args.salvage)?;
                let (used, chunks) = dec.used();
                (img, used, chunks)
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
        let field = match &original_field {
            Some(o) => Some(field_row(&map[..n as usize], n, o, args.salvage)?),
            None => None,
        };
        rows.push(Row {
            fraction: f,
            bytes: n,
            bytes_used: used,
            chunks,
            psnr_full: psnr(&img, &full, peak),
            psnr_original: original.as_ref().map(|o| psnr(&img, o, peak)),
            ms,
            file: path,
            field,
        });
        pb.inc(1);
    }
    pb.finish_and_clear();
    if args.salvage {
        salvage_note(&lost, trailing);
    }
    if args.json {
        return util::print_json(&Report {
            source: args.source,
            stream_bytes: total,
            width: frame.width,
            height: frame.height,
            frames: rows,
        });
    }
    outln!(
        "{:>8} {:>12} {:>12} {:>7} {:>10} {:>10} {:>9}",
        "prefix",
        "bytes",
        "used",
        "chunks",
        "PSNR full",
        "PSNR orig",
        "ms"
    )?;
    for r in &rows {
        let orig = r.psnr_original.map_or("-".into(), |p| format!("{p:.2}"));
        outln!(
            "{:>7.0}% {:>12} {:>12} {:>7} {:>10.2} {:>10} {:>9.1}",
            r.fraction * 100.0,
            r.bytes,
            r.bytes_used,
            r.chunks,
            r.psnr_full,
            orig,
            r.ms
        )?;
    }
    if args.reencode {
        outln!(
            "\n{:>8} {:>12} {:>12} {:>12} {:>12} {:>8}",
            "prefix",
            "bytes",
            "PSNR-YUV",
            "re-encode",
            "PSNR-YUV",
            "gap dB"
        )?;
        for r in &rows {
            if let Some(f) = &r.field {
                outln!(
                    "{:>7.0}% {:>12} {:>12.2} {:>12} {:>12.2} {:>8.2}",
                    r.fraction * 100.0,
                    r.bytes,
                    f.psnr_yuv,
                    f.reencode_bytes,
                    f.reencode_psnr_yuv,
                    f.gap_db
                )?;
            }
        }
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

/// The bytes of a stream file: read into memory when they fit the memory
/// budget, so that another program truncating or rewriting the file
/// meanwhile gives a short prefix or a checksum error, never the `SIGBUS`
/// of a mapping (issue 17 item 3); mapped only when larger than the budget
/// (`lfw::stream::mmap` documents that risk). Every command that takes a
/// stream reads all of its payloads anyway (decode, the renderers' CRC
/// check), so the copy costs no extra I/O.
pub enum FileBytes {
    /// Read into memory.
    Read(Vec<u8>),
    /// Mapped (larger than the memory budget).
    Mapped(MappedFile),
}

impl std::ops::Deref for FileBytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            FileBytes::Read(v) => v,
            FileBytes::Mapped(m) => m,
        }
    }
}

/// Opens the first `prefix(len)` bytes of the stream file `path` of `len`
/// bytes ([`FileBytes`]); returns them, how many of them to use (fewer
/// than asked when the file shrank meanwhile) and `len`.
pub fn open_file(
    path: &Path,
    prefix: impl FnOnce(u64) -> Result<u64>,
) -> Result<(FileBytes, usize, u64)> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let n = prefix(len)?.min(len);
    if n > lfw::field::memory::budget() {
        let map = MappedFile::open(path)?;
        let used = (n as usize).min(map.len());
        return Ok((FileBytes::Mapped(map), used, len));
    }
    let mut v = lfw::field::memory::try_with_capacity("bytes of the stream file", n as usize)?;
    file.take(n)
        .read_to_end(&mut v)
        .map_err(|e| Error::io(path, e))?;
    let used = v.len();
    Ok((FileBytes::Read(v), used, len))
}

/// A stream opened for reading by `render` / `decode`: a file (read or
/// mapped: [`FileBytes`], cut to the prefix), standard input decoded while
/// it arrives, or standard input read whole.
pub enum Input {
    /// A file, the prefix length to use and the file's length.
    File(FileBytes, usize, u64),
    /// Standard input of a Haar stream, fed through the incremental decoder.
    Stdin(Box<IncrementalDecoder>),
    /// Standard input kept as bytes: for `decode`, or a stream with CDF
    /// axes (no incremental point queries).
    Bytes(Vec<u8>),
}

/// A version 1 Haar stream: the kind the chunk-lazy and incremental
/// readers walk (lfw §6.2).
fn is_haar(h: &Header) -> bool {
    h.wavelets == [Wavelet::Haar; 2] && !h.embedded()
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
        // A pipe or a device (`<(cat x.lfw)`, `/dev/zero`): no length to
        // map, read through the header check instead.
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if !meta.is_file() && !meta.is_dir() {
            let n = prefix.limit(None)?;
            let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
            return read_stream(f, n).map(Input::Bytes).map_err(|e| match e {
                Error::Io { source, .. } => Error::io(path, source),
                e => e,
            });
        }
        let (bytes, n, len) = open_file(path, |len| Ok(prefix.limit(Some(len))?.unwrap_or(len)))?;
        Ok(Input::File(bytes, n, len))
    }

    /// The bytes in memory or mapped (the prefix), if they were kept.
    pub fn bytes(&self) -> Option<&[u8]> {
        match self {
            Input::File(b, n, _) => Some(&b[..*n]),
            Input::Bytes(b) => Some(b),
            Input::Stdin(_) => None,
        }
    }

    /// Bytes of the whole input: the file's length, or what stdin gave.
    pub fn total(&self) -> u64 {
        match self {
            Input::File(_, _, len) => *len,
            Input::Bytes(b) => b.len() as u64,
            Input::Stdin(d) => d.received(),
        }
    }

    /// Calls `f` with a random-access source over the (prefix of the)
    /// stream, its header and the bytes it uses: the incremental decoder's
    /// view for a Haar stream on stdin, else the source [`Opened`] picks.
    ///
    /// A damaged stream is an error unless `salvage` (then a line on
    /// stderr says what was lost); `f` gets a check to call before it
    /// writes anything, which fails once a query has met damage.
    pub fn with_source<R>(
        &self,
        salvage: bool,
        f: impl FnOnce(&dyn RaySource, &Header, u64, &dyn Fn() -> Result<()>) -> Result<R>,
    ) -> Result<R> {
        if let Input::Stdin(dec) = self {
            let v = dec.view()?;
            return f(&v, v.header(), dec.bytes_used(), &|| Ok(()));
        }
        let opened = Opened::open(self.bytes().unwrap_or_default(), salvage)?;
        let check = || opened.check_damage(salvage);
        let r = f(opened.source(), opened.header(), opened.used().0, &check)?;
        check()?;
        if salvage {
            salvage_note(&opened.lost(), opened.trailing());
        }
        Ok(r)
    }
}

/// `r.read(buf)`, retried when interrupted.
fn read(r: &mut dyn Read, buf: &mut [u8]) -> std::io::Result<usize> {
    loop {
        match r.read(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            other => return other,
        }
    }
}

/// Reads a whole stream from `r` (a pipe, a device: no length known), at
/// most `limit` bytes. The header is checked as soon as its bytes have
/// arrived (the magic after 8): garbage (`/dev/zero`) is refused there,
/// not read until memory runs out; what follows is bounded by the memory
/// budget.
pub fn read_stream(r: impl Read, limit: Option<u64>) -> Result<Vec<u8>> {
    let mut r = r.take(limit.unwrap_or(u64::MAX));
    let mut kept = Vec::new();
    let mut buf = vec![0u8; 64 << 10];
    loop {
        let n = read(&mut r, &mut buf)?;
        if n == 0 {
            return Ok(kept);
        }
        kept.extend_from_slice(&buf[..n]);
        match Header::parse(&kept, &Limits::default()) {
            Ok(_) => break,
            Err(Error::Truncated { .. }) => {}
            Err(e) => return Err(e),
        }
    }
    let rest = read_stream_body(&mut r, kept.len() as u64)?;
    kept.extend_from_slice(&rest);
    Ok(kept)
}

/// The rest of a stream whose first `have` bytes were read, within the
/// memory budget.
fn read_stream_body(r: &mut impl Read, have: u64) -> Result<Vec<u8>> {
    let budget = lfw::field::memory::budget();
    let mut rest = Vec::new();
    r.take(budget.saturating_sub(have).saturating_add(1))
        .read_to_end(&mut rest)?;
    let total = have + rest.len() as u64;
    if total > budget {
        return Err(Error::Limit {
            what: "bytes of the stream read into memory (memory budget)",
            value: total,
            limit: budget,
        });
    }
    Ok(rest)
}

/// Reads a stream from `r` (at most `limit` bytes). A Haar tree stream is
/// fed to the incremental decoder piece by piece as it arrives; the bytes
/// are kept only until the header shows whether the stream is one (others,
/// version 2 streams included, are read whole, through [`read_stream`]'s
/// header check and within the memory budget).
fn read_stdin(r: impl Read, limit: Option<u64>, incremental: bool) -> Result<Input> {
    if !incremental {
        return read_stream(r, limit).map(Input::Bytes);
    }
    let mut r = r.take(limit.unwrap_or(u64::MAX));
    let mut kept = Vec::new();
    let mut dec = IncrementalDecoder::new(Limits::default());
    let mut buf = vec![0u8; 64 << 10];
    // Until the header is whole: keep the bytes, feed nothing.
    loop {
        let n = read(&mut r, &mut buf)?;
        if n == 0 {
            // A stream shorter than its header: the decoder says so.
            dec.feed(&kept)?;
            return Ok(Input::Stdin(Box::new(dec)));
        }
        kept.extend_from_slice(&buf[..n]);
        match Header::parse(&kept, &Limits::default()) {
            // Quality layers (lfw §4.4): no incremental point queries
            // either; the in-memory decoder gets the whole stream.
            Ok(h) if h.chain_readable() => break,
            Ok(_) => {
                let rest = read_stream_body(&mut r, kept.len() as u64)?;
                kept.extend_from_slice(&rest);
                return Ok(Input::Bytes(kept));
            }
            Err(Error::Truncated { .. }) => continue,
            Err(e) => return Err(e),
        }
    }
    dec.feed(&kept)?;
    drop(kept);
    loop {
        let n = read(&mut r, &mut buf)?;
        if n == 0 {
            break;
        }
        dec.feed(&buf[..n])?;
    }
    Ok(Input::Stdin(Box::new(dec)))
}
