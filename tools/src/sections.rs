//! The five measurements of the report: Table 1, codec, queries, progressive, scaling.

use crate::measure::{compare, once, time, ErrorFig, Rate, Reps, Timing};
use lfw::decode::Decoder;
use lfw::optics::{compose, Element};
use lfw::render::cache::BlockCache;
use lfw::render::{render_u8, Aa, Frame};
use lfw::stream::{encode, EncodeOptions, Rate as Quality};
use lfw::transform::Wavelet;
use lfw::{LightField, RaySource, Result};
use serde::Serialize;

/// Sizes and repetition counts of one run.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Dims of the `paper` scene for Table 1.
    pub paper_dims: [usize; 4],
    /// The Table 1 frame side (512 in the paper).
    pub table_side: usize,
    /// Other frame sides, for the cost per pixel.
    pub other_sides: Vec<usize>,
    /// Timed frames per render cell (fast sources).
    pub frames: Reps,
    /// Prefix fractions of the stream rendered at the Table 1 size.
    pub render_prefixes: Vec<f64>,
    /// Timed frames per render cell for the per-ray tree walk (slow).
    pub slow_frames: Reps,
    /// Dims of the `planes` scene for codec, queries and progressive.
    pub codec_dims: [usize; 4],
    /// Quantiser steps of the codec sweep.
    pub steps: Vec<f32>,
    /// Repetitions of an encode or decode.
    pub codec_reps: Reps,
    /// Point queries per measurement.
    pub queries: usize,
    /// Prefix fractions of the progressive section.
    pub prefixes: Vec<f64>,
    /// Field sizes of the scaling section.
    pub scaling_dims: Vec<[usize; 4]>,
}

impl Plan {
    /// `tiny`: for the test; `quick`: about a minute; otherwise the full report.
    pub fn new(quick: bool, tiny: bool) -> Plan {
        if tiny {
            return Plan {
                paper_dims: [16, 16, 16, 16],
                table_side: 64,
                other_sides: vec![32],
                render_prefixes: vec![0.2],
                frames: Reps { warmup: 1, reps: 3 },
                slow_frames: Reps { warmup: 1, reps: 2 },
                codec_dims: [4, 4, 16, 16],
                steps: vec![2.0, 8.0],
                codec_reps: Reps { warmup: 0, reps: 2 },
                queries: 2000,
                prefixes: vec![0.25, 1.0],
                scaling_dims: vec![[2, 2, 8, 8], [4, 4, 8, 8], [4, 4, 16, 16], [8, 8, 16, 16]],
            };
        }
        if quick {
            return Plan {
                paper_dims: [64, 64, 64, 64],
                table_side: 512,
                other_sides: vec![128],
                render_prefixes: vec![0.05],
                frames: Reps { warmup: 2, reps: 9 },
                slow_frames: Reps { warmup: 0, reps: 2 },
                codec_dims: [9, 9, 64, 64],
                steps: vec![2.0, 8.0],
                codec_reps: Reps { warmup: 0, reps: 2 },
                queries: 100_000,
                prefixes: vec![0.02, 0.1, 0.3, 1.0],
                scaling_dims: vec![
                    [4, 4, 16, 16],
                    [8, 8, 16, 16],
                    [8, 8, 32, 32],
                    [16, 16, 64, 64],
                ],
            };
        }
        Plan {
            paper_dims: [128, 128, 64, 64],
            table_side: 512,
            other_sides: vec![128, 256, 1024],
            render_prefixes: vec![0.02, 0.05, 0.1, 0.2, 0.5],
            frames: Reps {
                warmup: 3,
                reps: 25,
            },
            slow_frames: Reps { warmup: 1, reps: 3 },
            codec_dims: [9, 9, 128, 128],
            steps: vec![1.0, 2.0, 4.0, 8.0, 16.0],
            codec_reps: Reps { warmup: 1, reps: 3 },
            queries: 200_000,
            prefixes: vec![0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0],
            scaling_dims: vec![
                [4, 4, 32, 32],
                [8, 8, 32, 32],
                [8, 8, 64, 64],
                [16, 16, 64, 64],
                [16, 16, 128, 128],
            ],
        }
    }
}

/// Bytes of raw samples in a field (the MB/s denominator).
fn raw_mb(f: &LightField) -> f64 {
    (f.samples().len() * f.sample_type().bytes()) as f64 / 1e6
}

fn peak(f: &LightField) -> f64 {
    f.sample_type().peak()
}

/// The stored values of a field as f32.
fn values(f: &LightField) -> Vec<f32> {
    f.samples().to_f32()
}

fn opts(w: Wavelet, rate: Quality) -> EncodeOptions {
    EncodeOptions {
        wavelets: [w; 2],
        rate,
        ..EncodeOptions::default()
    }
}

fn wname(w: Wavelet) -> &'static str {
    match w {
        Wavelet::Haar => "haar",
        Wavelet::Cdf53 => "cdf53",
        Wavelet::Cdf97 => "cdf97",
    }
}

/// Every wavelet the encoder supports in lossy mode.
pub const WAVELETS: [Wavelet; 3] = [Wavelet::Haar, Wavelet::Cdf53, Wavelet::Cdf97];

// ---------------------------------------------------------------- Table 1

/// The paper's perspective camera (eq. 19): `M = T_v H_f`, lens `f = 1`
/// on the image plane, the light field plane `t = 3` beyond it, an image
/// plane 1 unit high (formats/benches/perspective.toml).
pub fn perspective(side: usize, aa: Aa) -> Result<Frame> {
    let op = compose(&[
        Element::Lens { f: 1.0 },
        Element::Transport { v: [0.0, 0.0, 3.0] },
    ])?;
    let mut f = Frame::new(op, side, side, 1.0 / side as f64);
    f.aa = aa;
    Ok(f)
}

/// One cell of the render tables.
#[derive(Clone, Debug, Serialize)]
pub struct RenderRow {
    /// Frame side in pixels.
    pub side: usize,
    /// `direct`, `stream-walk`, `stream-cache` (steady state) or `stream-cache-first`.
    pub source: String,
    /// `none` or `bilinear`.
    pub aa: String,
    /// Seconds per frame.
    pub time: Timing,
    /// Frames per second.
    pub fps: Rate,
    /// Nanoseconds per pixel at the median.
    pub ns_per_pixel: f64,
    /// Median time over the direct render with the same AA.
    pub ratio_vs_direct: f64,
    /// Against the reference frame (direct, bilinear AA, original samples).
    pub error: ErrorFig,
    /// Against the direct render with the same AA (the floor's 40 dB test).
    pub error_vs_direct_same_aa: ErrorFig,
}

/// Table 1 and the other sizes.
#[derive(Clone, Debug, Serialize)]
pub struct RenderSection {
    /// Dims of the field.
    pub dims: [usize; 4],
    /// Stream bytes and bpp at the default quality.
    pub stream_bytes: u64,
    /// Bits per 4D sample.
    pub stream_bpp: f64,
    /// PSNR of the whole decoded field against the original.
    pub stream_field_error: ErrorFig,
    /// Seconds to ray cast the scene, to encode it, and to open the stream.
    pub scene_s: f64,
    /// Seconds to encode.
    pub encode_s: f64,
    /// Seconds for `Decoder::new` (entropy decode of every chunk).
    pub open_s: f64,
    /// Blocks the cache decoded for one frame at the Table 1 size, and the total.
    pub cache_blocks: (usize, usize),
    /// All cells.
    pub rows: Vec<RenderRow>,
    /// Table 1 size from prefixes of the stream (block cache, steady state).
    pub prefix_rows: Vec<PrefixRenderRow>,
}

/// A render from a prefix of the stream.
#[derive(Clone, Debug, Serialize)]
pub struct PrefixRenderRow {
    /// Fraction of the stream's bytes.
    pub prefix: f64,
    /// Bits per 4D sample of the bytes used.
    pub bpp: f64,
    /// The cell.
    pub row: RenderRow,
}

fn frame_of(src: &dyn RaySource, frame: &Frame) -> Result<Vec<u8>> {
    let mut out = vec![0u8; frame.width * frame.height * src.channels()];
    let st = render_u8(src, frame, &mut out)?;
    st.require_hits()?;
    Ok(out)
}

/// Renders Table 1 of the paper and the other sizes.
pub fn render(plan: &Plan, log: &dyn Fn(&str)) -> Result<RenderSection> {
    let (field, scene_s) = once(|| lfw::synth::by_name("paper", Some(plan.paper_dims), 0));
    let field = field?;
    log(&format!(
        "paper scene {:?} ray cast in {scene_s:.2} s",
        plan.paper_dims
    ));
    let (enc, encode_s) = once(|| encode(&field, &EncodeOptions::default()));
    let enc = enc?;
    let (dec, open_s) = once(|| Decoder::new(&enc.bytes));
    let dec = dec?;
    log(&format!(
        "encoded {} bytes ({:.3} bpp) in {encode_s:.2} s, opened in {open_s:.2} s",
        enc.bytes.len(),
        enc.stats.bpp
    ));
    let stream_field_error = {
        let d = dec.decode_field()?;
        match (field.samples(), d.samples()) {
            (lfw::field::Samples::U8(a), lfw::field::Samples::U8(b)) => compare(b, a, 255.0),
            _ => compare(&values(&d), &values(&field), peak(&field)),
        }
    };
    let mut rows = Vec::new();
    let mut cache_blocks = (0, 0);
    let mut sides = vec![plan.table_side];
    sides.extend(
        plan.other_sides
            .iter()
            .copied()
            .filter(|&s| s != plan.table_side),
    );
    for &side in &sides {
        let reference = frame_of(&field, &perspective(side, Aa::Bilinear)?)?;
        for aa in [Aa::None, Aa::Bilinear] {
            let fr = perspective(side, aa)?;
            let aa_name = if aa == Aa::None { "none" } else { "bilinear" };
            let direct = frame_of(&field, &fr)?;
            let mut cells: Vec<(String, Timing, Vec<u8>)> = Vec::new();
            let t = time(plan.frames, || frame_of(&field, &fr));
            cells.push(("direct".into(), t, direct.clone()));
            let t = time(plan.slow_frames, || frame_of(&dec, &fr));
            cells.push(("stream-walk".into(), t, frame_of(&dec, &fr)?));
            // First frame: a fresh cache each time.
            let t = time(plan.slow_frames, || -> Result<Vec<u8>> {
                let mut c = BlockCache::new(&dec)?;
                frame_of(c.prepare(&fr)?, &fr)
            });
            let mut cache = BlockCache::new(&dec)?;
            let img = frame_of(cache.prepare(&fr)?, &fr)?;
            if side == plan.table_side && aa == Aa::Bilinear {
                cache_blocks = cache.filled();
            }
            cells.push(("stream-cache-first".into(), t, img.clone()));
            let t = time(plan.frames, || -> Result<Vec<u8>> {
                frame_of(cache.prepare(&fr)?, &fr)
            });
            cells.push(("stream-cache".into(), t, img));
            let direct_t = cells[0].1.median_s;
            for (source, t, img) in cells {
                rows.push(RenderRow {
                    side,
                    source,
                    aa: aa_name.into(),
                    fps: t.rate(1.0),
                    ns_per_pixel: t.median_s * 1e9 / (side * side) as f64,
                    ratio_vs_direct: t.median_s / direct_t,
                    error: compare(&img, &reference, 255.0),
                    error_vs_direct_same_aa: compare(&img, &direct, 255.0),
                    time: t,
                });
            }
            let last = &rows[rows.len() - 4..];
            log(&format!(
                "{side}^2 aa={aa_name}: {}",
                last.iter()
                    .map(|r| format!("{} {:.0} fps", r.source, r.fps.median))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
    }
    let mut prefix_rows = Vec::new();
    let side = plan.table_side;
    let reference = frame_of(&field, &perspective(side, Aa::Bilinear)?)?;
    for &p in &plan.render_prefixes {
        let n = ((enc.bytes.len() as f64 * p) as usize).min(enc.bytes.len());
        let pdec = Decoder::new(&enc.bytes[..n])?;
        let bpp = 8.0 * pdec.usage().bytes as f64 / field.num_rays() as f64;
        for aa in [Aa::None, Aa::Bilinear] {
            let fr = perspective(side, aa)?;
            let aa_name = if aa == Aa::None { "none" } else { "bilinear" };
            let direct = frame_of(&field, &fr)?;
            let direct_t = rows
                .iter()
                .find(|r: &&RenderRow| r.side == side && r.source == "direct" && r.aa == aa_name)
                .map_or(f64::NAN, |r| r.time.median_s);
            let mut cache = BlockCache::new(&pdec)?;
            let img = frame_of(cache.prepare(&fr)?, &fr)?;
            let t = time(plan.frames, || -> Result<Vec<u8>> {
                frame_of(cache.prepare(&fr)?, &fr)
            });
            prefix_rows.push(PrefixRenderRow {
                prefix: p,
                bpp,
                row: RenderRow {
                    side,
                    source: "stream-cache".into(),
                    aa: aa_name.into(),
                    fps: t.rate(1.0),
                    ns_per_pixel: t.median_s * 1e9 / (side * side) as f64,
                    ratio_vs_direct: t.median_s / direct_t,
                    error: compare(&img, &reference, 255.0),
                    error_vs_direct_same_aa: compare(&img, &direct, 255.0),
                    time: t,
                },
            });
        }
        log(&format!(
            "render from a {:.0}% prefix ({bpp:.3} bpp) done",
            p * 100.0
        ));
    }
    Ok(RenderSection {
        prefix_rows,
        dims: plan.paper_dims,
        stream_bytes: enc.bytes.len() as u64,
        stream_bpp: enc.stats.bpp,
        stream_field_error,
        scene_s,
        encode_s,
        open_s,
        cache_blocks,
        rows,
    })
}

// ---------------------------------------------------------------- codec

/// One encode/decode measurement.
#[derive(Clone, Debug, Serialize)]
pub struct CodecRow {
    /// Field dims.
    pub dims: [usize; 4],
    /// Megabytes of raw samples.
    pub raw_mb: f64,
    /// Wavelet on both axis pairs.
    pub wavelet: String,
    /// Quantiser step (luma, 8-bit units).
    pub step: f32,
    /// Threads of the rayon pool.
    pub threads: usize,
    /// Stream bytes.
    pub bytes: u64,
    /// Bits per 4D sample.
    pub bpp: f64,
    /// Decoded field against the original.
    pub error: ErrorFig,
    /// Seconds per encode.
    pub encode: Timing,
    /// Encode MB/s of raw samples.
    pub encode_mb_s: Rate,
    /// Seconds per decode (`Decoder::new` and `decode_field`).
    pub decode: Timing,
    /// Decode MB/s of raw samples.
    pub decode_mb_s: Rate,
}

fn field_error(orig: &LightField, dec: &LightField) -> ErrorFig {
    match (orig.samples(), dec.samples()) {
        (lfw::field::Samples::U8(a), lfw::field::Samples::U8(b)) => compare(b, a, 255.0),
        _ => compare(&values(dec), &values(orig), peak(orig)),
    }
}

fn codec_point(field: &LightField, w: Wavelet, step: f32, reps: Reps) -> Result<CodecRow> {
    let o = opts(w, Quality::Step(step));
    let enc = encode(field, &o)?;
    let dec = Decoder::new(&enc.bytes)?.decode_field()?;
    let error = field_error(field, &dec);
    let mb = raw_mb(field);
    let te = time(reps, || encode(field, &o));
    let td = time(reps, || {
        Decoder::new(&enc.bytes).and_then(|d| d.decode_field())
    });
    Ok(CodecRow {
        dims: field.dims(),
        raw_mb: mb,
        wavelet: wname(w).into(),
        step,
        threads: rayon::current_num_threads(),
        bytes: enc.bytes.len() as u64,
        bpp: enc.stats.bpp,
        error,
        encode_mb_s: te.rate(mb),
        encode: te,
        decode_mb_s: td.rate(mb),
        decode: td,
    })
}

/// Encode and decode throughput against bpp and PSNR, per wavelet and step,
/// on one thread and on all cores.
pub fn codec(plan: &Plan, log: &dyn Fn(&str)) -> Result<Vec<CodecRow>> {
    let field = lfw::synth::by_name("planes", Some(plan.codec_dims), 0)?;
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| lfw::Error::param(e.to_string()))?;
    let mut rows = Vec::new();
    for w in WAVELETS {
        for &step in &plan.steps {
            for single in [false, true] {
                let r = if single {
                    one.install(|| codec_point(&field, w, step, plan.codec_reps))?
                } else {
                    codec_point(&field, w, step, plan.codec_reps)?
                };
                log(&format!(
                    "codec {} step {step} threads {}: {:.3} bpp {}, enc {:.1} MB/s, dec {:.1} MB/s",
                    r.wavelet,
                    r.threads,
                    r.bpp,
                    r.error.label(),
                    r.encode_mb_s.median,
                    r.decode_mb_s.median
                ));
                rows.push(r);
            }
        }
    }
    Ok(rows)
}

// ---------------------------------------------------------------- queries

/// Point queries per second from one stream.
#[derive(Clone, Debug, Serialize)]
pub struct QueryRow {
    /// Wavelet of the stream.
    pub wavelet: String,
    /// Fraction of the stream's bytes given to the decoder.
    pub prefix: f64,
    /// Bits per 4D sample of those bytes.
    pub bpp: f64,
    /// `random` (uniform over the field) or `coherent` (consecutive along d2).
    pub access: String,
    /// `memory` (`Decoder` over a byte slice) or `mmap` (`LazyDecoder` over a mapped file).
    pub from: String,
    /// 1, or all cores (`Decoder::query_batch`).
    pub threads: usize,
    /// Seconds per batch of queries.
    pub time: Timing,
    /// Queries per second.
    pub qps: Rate,
    /// The queried values against the original samples at the same indices.
    pub error: ErrorFig,
}

/// A small xorshift generator (reproducible, no dependency).
pub struct Rng(pub u64);
impl Rng {
    /// Next 64 random bits.
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    /// Uniform in `0..n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// `n` indices: uniform random, or runs of consecutive samples along d2.
pub fn query_indices(dims: [usize; 4], n: usize, coherent: bool, seed: u64) -> Vec<[usize; 4]> {
    let mut rng = Rng(seed | 1);
    let mut v = Vec::with_capacity(n);
    while v.len() < n {
        let mut i = [0, 1, 2, 3].map(|k| rng.below(dims[k]));
        if coherent {
            i[3] = 0;
            for j in 0..dims[3] {
                if v.len() == n {
                    break;
                }
                i[3] = j;
                v.push(i);
            }
        } else {
            v.push(i);
        }
    }
    v
}

/// Where queries read the stream from.
enum Src<'a> {
    /// A [`Decoder`] over the bytes in memory (every chunk decoded on open).
    Memory(&'a Decoder),
    /// A lazy decoder over a memory-mapped file (chunks decoded on demand, cached).
    Mmap(&'a lfw::stream::lazy::LazyDecoder<lfw::stream::mmap::MappedFile>),
}

impl Src<'_> {
    fn name(&self) -> &'static str {
        match self {
            Src::Memory(_) => "memory",
            Src::Mmap(_) => "mmap",
        }
    }
    fn ray(&self) -> &dyn RaySource {
        match self {
            Src::Memory(d) => *d,
            Src::Mmap(d) => *d,
        }
    }
    fn batch(&self, idx: &[[usize; 4]], out: &mut [f32]) -> Result<()> {
        match self {
            Src::Memory(d) => d.query_batch(idx, out),
            Src::Mmap(d) => d.query_batch(idx, out),
        }
    }
}

fn query_rows(
    plan: &Plan,
    field: &LightField,
    w: Wavelet,
    bytes: &[u8],
    prefix: f64,
    one: &rayon::ThreadPool,
) -> Result<Vec<QueryRow>> {
    let n = ((bytes.len() as f64 * prefix) as usize).min(bytes.len());
    let dec = Decoder::new(&bytes[..n])?;
    let path = std::env::temp_dir().join(format!(
        "lfw-bench-{}-{}-{}.lfw",
        std::process::id(),
        wname(w),
        (prefix * 1000.0) as u32
    ));
    std::fs::write(&path, &bytes[..n]).map_err(|e| lfw::Error::io(&path, e))?;
    let mapped = lfw::stream::mmap::open(&path);
    let dims = field.dims();
    let c = field.channels();
    let bpp = 8.0 * dec.usage().bytes as f64 / field.num_rays() as f64;
    let mut rows = Vec::new();
    let mut sources = vec![Src::Memory(&dec)];
    match &mapped {
        Ok(m) => sources.push(Src::Mmap(m)),
        Err(e) => eprintln!("  (no mmap queries for {}: {e})", wname(w)),
    }
    for src in &sources {
        for coherent in [false, true] {
            let idx = query_indices(dims, plan.queries, coherent, 7);
            let mut out = vec![0f32; idx.len() * c];
            src.batch(&idx, &mut out)?;
            let truth: Vec<f32> = idx
                .iter()
                .flat_map(|&i| (0..c).map(move |ch| (i, ch)))
                .map(|(i, ch)| field.get(i, ch))
                .collect();
            let error = compare(&out, &truth, peak(field));
            for single in [true, false] {
                let mut run = || {
                    let mut o = vec![0f32; idx.len() * c];
                    if single {
                        let r = src.ray();
                        let mut v = [0f32; 4];
                        for (k, &i) in idx.iter().enumerate() {
                            r.sample(i, &mut v[..c]);
                            o[k * c..(k + 1) * c].copy_from_slice(&v[..c]);
                        }
                    } else {
                        let _ = src.batch(&idx, &mut o);
                    }
                    o
                };
                let t = if single {
                    one.install(|| time(plan.codec_reps, &mut run))
                } else {
                    time(plan.codec_reps, &mut run)
                };
                rows.push(QueryRow {
                    wavelet: wname(w).into(),
                    prefix,
                    bpp,
                    access: if coherent { "coherent" } else { "random" }.into(),
                    from: src.name().into(),
                    threads: if single {
                        1
                    } else {
                        rayon::current_num_threads()
                    },
                    qps: t.rate(idx.len() as f64),
                    time: t,
                    error,
                });
            }
        }
    }
    drop(sources);
    drop(mapped);
    let _ = std::fs::remove_file(&path);
    Ok(rows)
}

/// Random and coherent point queries per second against the error of the
/// stream they read: Haar and the biorthogonal wavelets, full and prefix.
pub fn queries(plan: &Plan, log: &dyn Fn(&str)) -> Result<Vec<QueryRow>> {
    let field = lfw::synth::by_name("planes", Some(plan.codec_dims), 0)?;
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| lfw::Error::param(e.to_string()))?;
    let mut rows = Vec::new();
    for w in WAVELETS {
        let enc = encode(&field, &opts(w, Quality::Quality(75)))?;
        for prefix in [1.0, 0.1] {
            let r = query_rows(plan, &field, w, &enc.bytes, prefix, &one)?;
            for q in &r {
                log(&format!(
                    "queries {} prefix {} from {} {} threads {}: {:.2} M/s, {}",
                    q.wavelet,
                    q.prefix,
                    q.from,
                    q.access,
                    q.threads,
                    q.qps.median / 1e6,
                    q.error.label()
                ));
            }
            rows.extend(r);
        }
    }
    Ok(rows)
}

// ---------------------------------------------------------------- progressive

/// Decoding a prefix of the stream.
#[derive(Clone, Debug, Serialize)]
pub struct ProgressiveRow {
    /// Fraction of the stream's bytes.
    pub prefix: f64,
    /// Bytes used (to the end of the last complete chunk).
    pub bytes: u64,
    /// Bits per 4D sample of the bytes used.
    pub bpp: f64,
    /// Levels of the tree complete in the prefix.
    pub levels_complete: usize,
    /// Seconds for `Decoder::new` on the prefix.
    pub open: Timing,
    /// Seconds for `decode_field` after opening.
    pub decode: Timing,
    /// Decoded field against the original.
    pub error: ErrorFig,
}

/// Time and PSNR per prefix size (Haar, default quality).
pub fn progressive(plan: &Plan, log: &dyn Fn(&str)) -> Result<Vec<ProgressiveRow>> {
    let field = lfw::synth::by_name("planes", Some(plan.codec_dims), 0)?;
    let enc = encode(&field, &EncodeOptions::default())?;
    let mut rows = Vec::new();
    for &p in &plan.prefixes {
        let n = ((enc.bytes.len() as f64 * p).round() as usize).min(enc.bytes.len());
        let bytes = &enc.bytes[..n];
        let dec = Decoder::new(bytes)?;
        let error = field_error(&field, &dec.decode_field()?);
        let open = time(plan.codec_reps, || Decoder::new(bytes));
        let decode = time(plan.codec_reps, || dec.decode_field());
        let u = dec.usage();
        let r = ProgressiveRow {
            prefix: p,
            bytes: u.bytes,
            bpp: 8.0 * u.bytes as f64 / field.num_rays() as f64,
            levels_complete: u.levels_complete,
            open,
            decode,
            error,
        };
        log(&format!(
            "prefix {p}: {} bytes, {:.3} bpp, {}, open {:.1} ms, decode {:.1} ms",
            r.bytes,
            r.bpp,
            r.error.label(),
            open.median_s * 1e3,
            decode.median_s * 1e3
        ));
        rows.push(r);
    }
    Ok(rows)
}

// ---------------------------------------------------------------- scaling

/// Costs at one field size.
#[derive(Clone, Debug, Serialize)]
pub struct ScalingRow {
    /// Field dims.
    pub dims: [usize; 4],
    /// 4D samples.
    pub rays: usize,
    /// Seconds per encode (all cores, default quality).
    pub encode: Timing,
    /// Seconds per decode (`Decoder::new` and `decode_field`).
    pub decode: Timing,
    /// Stream bytes.
    pub bytes: u64,
    /// Bits per 4D sample.
    pub bpp: f64,
    /// Seconds per batch of random point queries, one thread.
    pub query: Timing,
    /// Queries in the batch.
    pub query_batch: usize,
    /// Nanoseconds per query at the median.
    pub query_ns: f64,
    /// Decoded field against the original.
    pub error: ErrorFig,
}

/// Encode, decode, size and query time against field size.
pub fn scaling(plan: &Plan, log: &dyn Fn(&str)) -> Result<Vec<ScalingRow>> {
    let mut rows = Vec::new();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| lfw::Error::param(e.to_string()))?;
    for &dims in &plan.scaling_dims {
        let field = lfw::synth::by_name("planes", Some(dims), 0)?;
        let o = EncodeOptions::default();
        let enc = encode(&field, &o)?;
        let dec = Decoder::new(&enc.bytes)?;
        let error = field_error(&field, &dec.decode_field()?);
        let encode_t = time(plan.codec_reps, || encode(&field, &o));
        let decode_t = time(plan.codec_reps, || {
            Decoder::new(&enc.bytes).and_then(|d| d.decode_field())
        });
        let nq = plan.queries.min(200_000);
        let idx = query_indices(dims, nq, false, 11);
        let c = field.channels();
        let q = one.install(|| {
            time(plan.codec_reps, || {
                let mut v = [0f32; 4];
                let mut acc = 0f32;
                for &i in &idx {
                    dec.sample(i, &mut v[..c]);
                    acc += v[0];
                }
                acc
            })
        });
        let r = ScalingRow {
            dims,
            rays: field.num_rays(),
            encode: encode_t,
            decode: decode_t,
            bytes: enc.bytes.len() as u64,
            bpp: enc.stats.bpp,
            query_ns: q.median_s * 1e9 / nq as f64,
            query: q,
            query_batch: nq,
            error,
        };
        log(&format!(
            "scaling {dims:?}: enc {:.3} s, dec {:.3} s, {} bytes, query {:.0} ns, {}",
            r.encode.median_s,
            r.decode.median_s,
            r.bytes,
            r.query_ns,
            r.error.label()
        ));
        rows.push(r);
    }
    Ok(rows)
}
