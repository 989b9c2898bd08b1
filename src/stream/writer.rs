//! The encoder: colour transform, 4D wavelet, quantiser, tree, chunks.

use crate::error::{Error, Result};
use crate::field::{LightField, SampleType, Samples};
use crate::quant::{self, Quantiser};
use crate::stream::chunk::{self, ChunkHeader, ChunkNodes, CHUNK_HEADER_LEN};
use crate::stream::colour;
use crate::stream::entropy::{self, ChunkShape};
use crate::stream::header::{Coder, Colour, Header, Mode};
use crate::transform::shear::{self, Shear};
use crate::transform::{self, Wavelet};
use crate::tree::{self, Layout};
use rayon::prelude::*;

/// How the quantiser step is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rate {
    /// A fixed step (in sample units of the luma channel).
    Step(f32),
    /// Quality 1..=100, mapped by [`quant::quality_to_step`].
    Quality(u8),
    /// The finest step whose stream is at most this many bits per 4D sample.
    Bpp(f64),
    /// The coarsest step whose PSNR over all channels (estimated in the
    /// transform domain) is at least this many dB.
    Psnr(f64),
    /// Integer transform, no quantisation: exact.
    Lossless,
}

/// Encoder settings (plain data; [`Default`] is CDF 5/3 on the camera
/// axes and 9/7 on the pixel axes, disparity-compensated where it pays, at
/// quality 75, as a version 2 embedded stream (lfw §9) with automatic
/// chroma steps).
#[derive(Clone, Debug, PartialEq)]
pub struct EncodeOptions {
    /// Wavelet on the axis pairs `[x1x2, d1d2]`.
    pub wavelets: [Wavelet; 2],
    /// How the step is chosen.
    pub rate: Rate,
    /// Chroma step = luma step times this (lossy colour mode only); `None`
    /// picks it per field for PSNR-YUV (`auto_chroma` in the writer).
    pub chroma: Option<f32>,
    /// Reconstruction offset of the quantiser.
    pub offset: f32,
    /// Most nodes per chunk.
    pub chunk_nodes: usize,
    /// A chunk is closed once its raw records reach this many bytes.
    pub chunk_bytes: usize,
    /// zstd level of the chunk payloads (with [`Coder::Zstd`]).
    pub zstd_level: i32,
    /// Coder of the chunk payloads (header byte 38, lfw §4.2).
    pub coder: Coder,
    /// Quality layers (lfw §4.4): 1 writes one tree; `K` in `2..=16` writes
    /// the field at step `Δ * 2^(K-1)` then `K - 1` bit-plane refinements,
    /// so that prefixes are closer to a full encode of their size (lossy only).
    pub layers: usize,
    /// View shear `[s1, s2]` in pixels per view step (lfw §3.5); `None`
    /// estimates it from the field ([`shear::estimate`]).
    pub shear: Option<[i8; 2]>,
    /// Disparity-compensated lifting along the camera axes (lfw §3.6):
    /// `[δ1, δ2]` in pixels per view step (rounded to eighths). `None`
    /// estimates it ([`shear::estimate_disparity`]) when the camera axes use
    /// CDF 5/3 or 9/7 (5/3 in lossless mode) and `shear` is `None`; otherwise a stream
    /// has no disparity. `Some([0.0, 0.0])` turns it off.
    pub disparity: Option<[f64; 2]>,
}

impl Default for EncodeOptions {
    fn default() -> Self {
        EncodeOptions {
            wavelets: [Wavelet::Cdf53, Wavelet::Cdf97],
            rate: Rate::Quality(75),
            chroma: None,
            offset: quant::DEFAULT_OFFSET,
            chunk_nodes: 4096,
            chunk_bytes: 64 << 10,
            zstd_level: 3,
            coder: Coder::Embedded,
            layers: 1,
            shear: None,
            disparity: None,
        }
    }
}

impl EncodeOptions {
    /// The version 1 default: Haar on every axis, range-coded node trees
    /// (lfw §4-§5), the rest as [`Default`]. These are the streams the
    /// chunk-lazy, memory-mapped and incremental readers answer point
    /// queries from without a whole decode (lfw §6.2); they are several dB
    /// worse at the same size than the default.
    pub fn haar_tree() -> Self {
        EncodeOptions {
            wavelets: [Wavelet::Haar; 2],
            coder: Coder::Range,
            ..EncodeOptions::default()
        }
    }
}

/// What the encoder did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EncodeStats {
    /// Stream bytes.
    pub bytes: u64,
    /// Bits per 4D sample (crate docs).
    pub bpp: f64,
    /// Luma (channel 0) step; 1 in lossless mode.
    pub step: f32,
    /// Step per channel.
    pub steps: Vec<f32>,
    /// PSNR over all channels (RGB for colour fields) estimated from the
    /// coefficient errors of the weighted planes (lfw §3.3), mapped through
    /// the inverse colour transform, before clamping and rounding; `None` in
    /// lossless mode.
    pub psnr_estimate: Option<f64>,
    /// Levels of the pyramid.
    pub levels: usize,
    /// Nodes of the full tree.
    pub nodes_full: u64,
    /// Nodes kept after pruning.
    pub nodes_kept: u64,
    /// Nonzero coefficients stored.
    pub coefficients: u64,
    /// Chunks written.
    pub chunks: u64,
    /// Streams built while searching for the step (1 without a search).
    pub trials: usize,
    /// Stream bytes up to the end of each quality layer (lfw §4.4; empty
    /// for a single layer).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub layer_bytes: Vec<u64>,
}

/// An encoded stream.
#[derive(Clone, Debug)]
pub struct Encoded {
    /// The `.lfw` bytes.
    pub bytes: Vec<u8>,
    /// What the encoder did.
    pub stats: EncodeStats,
}

/// Prints the wall time of an encoder/decoder phase to stderr when the
/// environment variable `LFW_TIMING` is set (for benchmarks).
/// Also prints the process CPU seconds since the last call where Linux's
/// `/proc/self/stat` is readable.
pub(crate) fn phase(what: &str, since: &mut std::time::Instant) {
    if std::env::var_os("LFW_TIMING").is_some() {
        static LAST_CPU: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let cpu = process_cpu_ticks();
        let prev = LAST_CPU.swap(cpu, std::sync::atomic::Ordering::Relaxed);
        // The peak resident set so far, where Linux tells it: a phase
        // that raises it is where the memory goes.
        let peak = std::fs::read_to_string("/proc/self/status")
            .ok()
            .and_then(|s| {
                let l = s.lines().find(|l| l.starts_with("VmHWM:"))?;
                l.split_whitespace().nth(1)?.parse::<u64>().ok()
            })
            .map_or(String::new(), |kb| format!(", peak {} MB", kb / 1024));
        eprintln!(
            "lfw timing: {what} {:.3} s wall, {:.2} s cpu{peak}",
            since.elapsed().as_secs_f64(),
            cpu.saturating_sub(prev) as f64 / 100.0
        );
    }
    *since = std::time::Instant::now();
}

/// utime + stime of this process in clock ticks (0 where unknown).
pub fn process_cpu_ticks() -> u64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let rest = &s[s.rfind(')')? + 2..];
            let f: Vec<&str> = rest.split(' ').collect();
            Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
        })
        .unwrap_or(0)
}

/// The disparity of the compensated lifting (lfw §3.6) in eighths of a
/// pixel, `[0, 0]` for none, and the candidate disparity maps that pay
/// (finest first; see [`pick_map`]): [`EncodeOptions::disparity`] (never a
/// map) or the estimates.
fn choose_disparity(
    field: &LightField,
    opts: &EncodeOptions,
    lossless: bool,
) -> Result<([i8; 2], Vec<crate::transform::DisparityMap>)> {
    let cdf = opts.wavelets[0] != Wavelet::Haar;
    match opts.disparity {
        Some([0.0, 0.0]) => Ok(([0, 0], Vec::new())),
        Some(d) => {
            if !cdf {
                return Err(Error::param(
                    "a disparity needs cdf53 or cdf97 on the camera axes",
                ));
            }
            if opts.shear.is_some_and(|s| s != [0, 0]) {
                return Err(Error::param("give a view shear or a disparity, not both"));
            }
            let unit = crate::stream::header::DISPARITY_UNIT;
            let lim = 127.0 * unit;
            if d.iter().any(|v| !v.is_finite() || v.abs() > lim) {
                return Err(Error::param(format!(
                    "disparity {d:?} must be finite and within +-{lim} px per view step"
                )));
            }
            Ok((d.map(|v| (v / unit).round() as i8), Vec::new()))
        }
        // 9/7 in lossless mode is refused later, with its own message.
        None if cdf
            && opts.shear.is_none()
            && !(lossless && opts.wavelets[0] == Wavelet::Cdf97) =>
        {
            Ok(shear::estimate_alignment(field))
        }
        None => Ok(([0, 0], Vec::new())),
    }
}

/// Pixel-axis wavelets [`encode_lossless`] chooses between.
pub const LOSSLESS_PIXEL_WAVELETS: [Wavelet; 2] = [Wavelet::Cdf53, Wavelet::Haar];

/// A lossless encode whose pixel-axis wavelet the data decides: reversible
/// 5/3 on the camera axes and each of [`LOSSLESS_PIXEL_WAVELETS`] on the
/// pixels (the rest of `opts` as given), the smaller stream kept; its
/// `stats.trials` counts the whole encodes. Which wins depends on the
/// field: measured on the shared fields, Haar (the S-transform) on
/// hci-antinous (5.47 against 5.65 bpp) and lytro-flowers1 (7.72 against
/// 7.80), 5/3 on hci-dino (7.56 against 7.66). Both are first tried on
/// the middle of every view (a sixteenth of the pixels where the views
/// have 512 or more on each axis); a wavelet more than 2% smaller there
/// is the only one coded whole, else both are.
pub fn encode_lossless(field: &LightField, opts: &EncodeOptions) -> Result<Encoded> {
    let mut best: Option<Encoded> = None;
    let trial = |pixels: Wavelet| EncodeOptions {
        rate: Rate::Lossless,
        wavelets: [Wavelet::Cdf53, pixels],
        ..opts.clone()
    };
    // The alignment depends on the camera axes' wavelet alone: estimated
    // once for both encodes.
    let mut clock = std::time::Instant::now();
    phase("start", &mut clock);
    let alignment = choose_disparity(field, &trial(Wavelet::Cdf53), true)?;
    // Both wavelets on the middle of every view first: where one is
    // clearly smaller there, it is the only one coded in full.
    let mut wavelets = LOSSLESS_PIXEL_WAVELETS.to_vec();
    if let Some((crop, cropped)) = lossless_crop(field, &alignment)? {
        let sizes = LOSSLESS_PIXEL_WAVELETS
            .iter()
            .map(|&p| {
                let clock = std::time::Instant::now();
                Ok(encode_aligned(&crop, &trial(p), cropped.clone(), clock)?
                    .bytes
                    .len() as f64)
            })
            .collect::<Result<Vec<f64>>>()?;
        if std::env::var_os("LFW_TIMING").is_some() {
            eprintln!("lfw lossless crop: {sizes:?} bytes for {LOSSLESS_PIXEL_WAVELETS:?}");
        }
        let (lo, hi) = (sizes[0].min(sizes[1]), sizes[0].max(sizes[1]));
        if hi > lo * (1.0 + LOSSLESS_CROP_MARGIN) {
            wavelets = vec![LOSSLESS_PIXEL_WAVELETS[usize::from(sizes[1] < sizes[0])]];
        }
        phase("lossless crop", &mut clock);
    }
    for &pixels in &wavelets {
        let o = trial(pixels);
        let e = encode_aligned(field, &o, alignment.clone(), clock)?;
        clock = std::time::Instant::now();
        if best
            .as_ref()
            .map_or(true, |b| e.bytes.len() < b.bytes.len())
        {
            best = Some(e);
        }
    }
    let mut best = best.ok_or_else(|| Error::param("no lossless wavelet to try"))?;
    best.stats.trials = wavelets.len();
    Ok(best)
}

/// How much smaller (a fraction) one pixel wavelet's lossless code of the
/// crop must be for [`encode_lossless`] to code only that one in full.
/// On the shared fields the crop's margins follow the whole field's
/// (docs/DISPARITY.md, "Lossless"); a closer call codes both.
const LOSSLESS_CROP_MARGIN: f64 = 0.02;

/// The middle of every view ([`crop_window`]) as a field of its own, with
/// the alignment cropped to it; None where the views are too small for a
/// crop to cost much less than the field.
#[allow(clippy::type_complexity)]
fn lossless_crop(
    field: &LightField,
    (disparity, maps): &([i8; 2], Vec<crate::transform::DisparityMap>),
) -> Result<Option<(LightField, ([i8; 2], Vec<crate::transform::DisparityMap>))>> {
    let dims = field.dims();
    // The finest map is the one a lossless stream codes; the crop keeps
    // its blocks whole.
    let b = maps
        .first()
        .map_or(1, |m| if m.rows * m.cols > 1 { m.block } else { 1 });
    let (at, cd) = crop_window(dims, b);
    if cd[2] * cd[3] * 4 > dims[2] * dims[3] {
        return Ok(None);
    }
    let ch = field.channels();
    let samples = match field.samples() {
        Samples::U8(v) => Samples::U8(crop_views(v, dims, ch, at, cd)),
        Samples::U16(v) => Samples::U16(crop_views(v, dims, ch, at, cd)),
        Samples::F32(v) => Samples::F32(crop_views(v, dims, ch, at, cd)),
    };
    let crop = LightField::new(cd, ch, samples)?;
    let maps = maps.iter().take(1).map(|m| crop_map(m, at, cd)).collect();
    Ok(Some((crop, (*disparity, maps))))
}

/// Encodes a light field into a `.lfw` stream (formats/lfw.md).
pub fn encode(field: &LightField, opts: &EncodeOptions) -> Result<Encoded> {
    let mut clock = std::time::Instant::now();
    phase("start", &mut clock);
    let alignment = choose_disparity(field, opts, opts.rate == Rate::Lossless)?;
    encode_aligned(field, opts, alignment, clock)
}

/// [`encode`] with the disparity and candidate maps of [`choose_disparity`]
/// given, the phases timed from `clock`.
fn encode_aligned(
    field: &LightField,
    opts: &EncodeOptions,
    (disparity, mut maps): ([i8; 2], Vec<crate::transform::DisparityMap>),
    mut clock: std::time::Instant,
) -> Result<Encoded> {
    phase("alignment", &mut clock);
    let lossless = opts.rate == Rate::Lossless;
    // Maps beside no disparity compete with no compensation (`pick_map`),
    // which lossless mode, taking the finest map unweighed, cannot do.
    if lossless && disparity == [0, 0] {
        maps.clear();
    }
    // Version 2 reads a map warped at the deeper camera levels (lfw §3.6).
    for m in &mut maps {
        m.warped = opts.coder == Coder::Embedded;
    }
    // Lossless rates dwarf any map: the finest serves best. Lossy streams
    // start from the middle side and let `pick_map` move.
    let first_map = if lossless {
        0
    } else {
        maps.iter()
            .position(|m| m.block == shear::MAP_BLOCK)
            .unwrap_or(maps.len() / 2)
    };
    let disparity_map = (!maps.is_empty()).then(|| maps[first_map].clone());
    let shear = match (disparity, opts.shear) {
        // A map beside no disparity: the estimate found no shear either.
        _ if disparity_map.is_some() => [0, 0],
        ([0, 0], None) => shear::estimate(field),
        ([0, 0], Some(s)) => s,
        _ => [0, 0],
    };
    let view_shear = Shear::new(field.dims(), shear);
    let sheared;
    let field = if view_shear.is_identity() {
        field
    } else {
        sheared = view_shear.forward_field(field)?;
        &sheared
    };
    phase("shear", &mut clock);
    let dims = field.dims();
    let c = field.channels();
    let n = field.num_rays();
    let layout = Layout::new(dims);
    let ty = field.sample_type();
    let w = opts.wavelets;
    let axis_w = [w[0], w[0], w[1], w[1]];
    if opts.chunk_nodes == 0 || opts.chunk_nodes > u32::MAX as usize {
        return Err(Error::param("chunk_nodes must be in 1..2^32"));
    }
    let chroma_ok = opts.chroma.map_or(true, |m| m.is_finite() && m > 0.0);
    if !((0.0..1.0).contains(&opts.offset) && chroma_ok) {
        return Err(Error::param("offset must be in [0, 1) and chroma > 0"));
    }
    crate::stream::layers::check_options(opts.layers, lossless)?;
    let colour = match (c >= 3, lossless) {
        (false, _) => Colour::None,
        (true, true) => Colour::YcocgR,
        (true, false) => Colour::Ycbcr601,
    };
    let mut header = Header {
        version_minor: if disparity != [0, 0] || disparity_map.is_some() {
            crate::stream::header::VERSION_MINOR_DISPARITY
        } else if view_shear.is_identity() {
            crate::stream::header::VERSION_MINOR
        } else {
            crate::stream::header::VERSION_MINOR_SHEAR
        },
        dims,
        channels: c,
        sample_type: ty,
        colour,
        mode: if lossless {
            Mode::Lossless
        } else {
            Mode::LossyWeighted
        },
        wavelets: w,
        coder: opts.coder,
        levels: layout.levels(),
        offset: opts.offset,
        steps: [0.0; 4],
        shear: if view_shear.is_identity() {
            [0; 2]
        } else {
            shear
        },
        disparity: if disparity_map.is_some() {
            [0, 0]
        } else {
            disparity
        },
        // lfw §3.6: one disparity starts camera first (halved views alias
        // differently, so the 4D pyramid's deeper camera levels predict
        // badly), a map in the 4D pyramid (camera first scales its block
        // disparities by up to the camera grid's size, which breaks at
        // depth edges); version 2 lossy streams then let `pick_map` move
        // the order by the rate proxy (docs/DISPARITY.md).
        camera_levels: if disparity != [0, 0] && disparity_map.is_none() {
            transform::levels([dims[0], dims[1], 1, 1]).max(1)
        } else {
            0
        },
        separable_weights: false,
        disparity_map,
        view_gains: Vec::new(),
        geometry: field.geometry,
        total_nodes: 0,
        total_chunks: 0,
        len: 0,
        layers: opts.layers,
    };
    let v2 = opts.coder == Coder::Embedded;
    header.separable_weights = header.camera_levels > 0 && v2;
    if v2 && !lossless {
        // lfw §3.7: divided out before centring, multiplied back by the decoder.
        let t = disparity.map(|e| e as f64 * crate::stream::header::DISPARITY_UNIT);
        header.view_gains = shear::estimate_gains(field, t);
    }
    if v2 {
        // Version 2.0 holds every 1.x feature (lfw §9.1).
        header.version_minor = header.embedded_minor();
    }
    header.len = header.to_bytes().len();
    let centre = header.centre();
    if lossless {
        if ty == SampleType::F32 {
            return Err(Error::param("--lossless needs integer samples (u8 or u16)"));
        }
        if w.contains(&Wavelet::Cdf97) {
            return Err(Error::param(
                "--lossless needs a reversible wavelet (haar or cdf53)",
            ));
        }
        let mut planes = vec![0i32; n * c];
        fill_planes_i32(field, colour, centre as i32, &mut planes);
        phase("colour", &mut clock);
        match header.disparity() {
            None => planes
                .par_chunks_mut(n)
                .try_for_each(|p| transform::forward_i32(p, dims, axis_w))?,
            // The compensated passes spread each level over threads themselves.
            Some(d) => planes
                .chunks_mut(n)
                .try_for_each(|p| transform::forward_i32_compensated(p, dims, axis_w, &d))?,
        }
        phase("transform", &mut clock);
        header.steps = [1.0; 4];
        if opts.coder == Coder::Embedded {
            let (bytes, mut stats) = serialise_embedded(
                &mut header,
                &crate::stream::embedded::Planes::Lossless { planes: &planes },
                crate::stream::embedded::Budget::All,
            )?;
            stats.step = 1.0;
            stats.steps = vec![1.0; c];
            return Ok(Encoded { bytes, stats });
        }
        let views: Vec<&[i32]> = planes.chunks(n).collect();
        let (bytes, mut stats) = serialise(&layout, &views[..], &mut header, opts)?;
        stats.step = 1.0;
        stats.steps = vec![1.0; c];
        return Ok(Encoded { bytes, stats });
    }
    let mut planes = vec![0f32; n * c];
    fill_planes_f32(field, colour, centre, &header.gains(), &mut planes);
    phase("colour", &mut clock);
    let peak = ty.peak();
    let unit = (peak / 255.0) as f32;
    // A global disparity's order is chosen like a map's (version 2 lossy).
    let global = maps.is_empty() && v2 && header.disparity().is_some();
    if global {
        maps = header.disparity().into_iter().collect();
    }
    let picked = if maps.is_empty() {
        None
    } else {
        let at = match opts.rate {
            Rate::Step(s) if s.is_finite() && s > 0.0 => MapRate::Step(s),
            Rate::Quality(qv) => MapRate::Step(quant::quality_to_step(qv, peak)),
            // A uniform quantiser's error, step^2 / 12, at the target.
            Rate::Psnr(p) if p.is_finite() && p > 0.0 => {
                MapRate::Step((peak * 12f64.sqrt() * 10f64.powf(-p / 20.0)) as f32)
            }
            Rate::Bpp(b) if b.is_finite() && b > 0.0 => MapRate::Bits(b * n as f64),
            _ => MapRate::Step(unit),
        };
        // With no global disparity, plain lifting competes with the maps.
        let plain = disparity == [0, 0];
        Some(pick_map(
            &planes[..n],
            &header,
            &maps,
            if global { 0 } else { first_map },
            unit,
            at,
            plain && !global,
            global,
        )?)
    };
    let luma_done = matches!(picked, Some(Some(_)));
    if let Some(Some((map, luma))) = picked {
        if !v2 && map.sides.iter().any(|v| !v.is_empty()) {
            header.version_minor = crate::stream::header::VERSION_MINOR_SIDES;
        }
        header.camera_levels = map.camera_levels;
        header.separable_weights = map.camera_levels > 0 && v2;
        if !global {
            header.disparity_map = Some(map);
        }
        if v2 {
            header.version_minor = header.embedded_minor();
        }
        planes[..n].copy_from_slice(&luma);
    } else if picked.is_some() {
        // No compensation beat the maps: plain lifting.
        header.disparity_map = None;
        header.camera_levels = 0;
        header.separable_weights = false;
        header.version_minor = if v2 {
            header.embedded_minor()
        } else {
            crate::stream::header::VERSION_MINOR
        };
    }
    header.len = header.to_bytes().len();
    phase("disparity map", &mut clock);
    // `pick_map` hands back its luma transformed and weighted.
    let skip = usize::from(luma_done);
    match header.disparity() {
        None => planes
            .par_chunks_mut(n)
            .skip(skip)
            .try_for_each(|p| transform::forward_f32(p, dims, axis_w))?,
        // The compensated passes spread each level over threads, but a
        // level with few lines of views leaves a core idle: the chroma
        // planes go side by side as well.
        Some(d) => planes
            .par_chunks_mut(n)
            .skip(skip)
            .try_for_each(|p| transform::forward_f32_compensated(p, dims, axis_w, &d))?,
    }
    phase("transform", &mut clock);
    // Weighted steps (lfw §3.3): one step per channel on the scaled planes.
    let weights = quant::PositionWeights::new(dims, w, header.weight_levels())?;
    planes
        .chunks_mut(n)
        .skip(skip)
        .for_each(|p| weights.apply(p));
    phase("weights", &mut clock);
    let matrices = colour::lossy_matrices(colour);
    // Squared coefficient errors of the weighted planes (about the
    // sample-domain error): on each plane's sample for the chroma steps, on
    // the whole plane for a PSNR target.
    let samples: Vec<Sampled> = planes.chunks(n).map(Sampled::of).collect();
    let sq_error = |step: f32| {
        let q = Quantiser::new(step).with_offset(opts.offset);
        let inv = 1.0 / step;
        move |x: f32| {
            let e = (x - q.dequantise(q.quantise_with_inverse(x, inv))) as f64;
            e * e
        }
    };
    // Mean squared error of plane `ch`'s sample at `step`.
    let sampled_mse = |ch: usize, step: f32| -> f64 {
        samples[ch].sum(sq_error(step)) / (CHROMA_STRIDE * samples[ch].len()) as f64
    };
    let se_of = |ch: usize, step: f32| -> f64 {
        let f = sq_error(step);
        planes[ch * n..(ch + 1) * n]
            .par_chunks(RUN)
            .map(|b| b.iter().map(|&x| f(x)).sum::<f64>())
            .sum::<f64>()
    };
    // Variance of the final rounding to integer samples, per coded channel.
    let rounding: [f64; 3] = match (matrices, ty) {
        (_, SampleType::F32) | (None, _) => [0.0; 3],
        (Some((m, _)), _) => m.map(|r| r.iter().map(|&v| (v as f64).powi(2)).sum::<f64>() / 12.0),
    };
    let steps_for = |step: f32| -> [f32; 4] {
        let mut s = [step; 4];
        match opts.chroma {
            _ if colour == Colour::None => {}
            Some(m) => (s[1], s[2]) = (step * m, step * m),
            None => {
                let mse = |ch: usize, m: f32| sampled_mse(ch, step * m) + rounding[ch];
                let dy = mse(0, 1.0);
                for (ch, sc) in s.iter_mut().enumerate().take(3).skip(1) {
                    *sc = step * auto_chroma(dy, |m| mse(ch, m));
                }
            }
        }
        s
    };
    // Squared RGB error per unit squared error of each coded channel: the
    // squared column norms of the inverse colour matrix (1 when orthonormal).
    let mut to_rgb = [1f64; 4];
    if let Some((_, inv)) = matrices {
        for (j, w) in to_rgb.iter_mut().take(3).enumerate() {
            *w = (0..3).map(|i| (inv[i][j] as f64).powi(2)).sum();
        }
    }
    let psnr_of = |steps: &[f32; 4]| -> f64 {
        let se: f64 = (0..c).map(|ch| se_of(ch, steps[ch]) * to_rgb[ch]).sum();
        let mse = se / (n * c) as f64;
        if mse <= 0.0 {
            f64::INFINITY
        } else {
            10.0 * (peak * peak / mse).log10()
        }
    };
    let mut trials = 1;
    let step = match opts.rate {
        Rate::Step(s) if s.is_finite() && s > 0.0 => s,
        Rate::Step(s) => return Err(Error::param(format!("step must be > 0, got {s}"))),
        Rate::Quality(qv) if (1..=100).contains(&qv) => quant::quality_to_step(qv, peak),
        Rate::Quality(qv) => {
            return Err(Error::param(format!("quality must be 1..=100, got {qv}")))
        }
        Rate::Psnr(p) if p.is_finite() && p > 0.0 => {
            quant::search_step(unit / 16.0, unit * 4096.0, 24, p, true, |s| {
                Ok(psnr_of(&steps_for(s)))
            })?
            .0
        }
        Rate::Psnr(p) => return Err(Error::param(format!("psnr target must be > 0, got {p}"))),
        Rate::Bpp(b) if b.is_finite() && b > 0.0 && opts.coder == Coder::Embedded => {
            // One embedded code, cut at the budget (lfw §9.7): its base step
            // only needs to be fine enough, so a rate proxy on a sample of
            // the coefficients, with one plane to spare, picks it.
            let target_bits = b * n as f64;
            // The automatic chroma factors change slowly with the step
            // (and each costs nine passes over the planes): take them once,
            // at the step where the luma alone would fill the budget.
            let (luma_s, _) =
                quant::search_step(unit / 64.0, unit * 4096.0, 20, target_bits, false, |s| {
                    Ok(rate_proxy(&samples[0], s))
                })?;
            let factors = steps_for(luma_s).map(|x| x / luma_s);
            let (s, _) =
                quant::search_step(unit / 64.0, unit * 4096.0, 20, target_bits, false, |s| {
                    Ok((0..c)
                        .map(|ch| rate_proxy(&samples[ch], s * factors[ch]))
                        .sum::<f64>())
                })?;
            s / 2.0
        }
        Rate::Bpp(b) if b.is_finite() && b > 0.0 => {
            let mut tries = 0;
            let (s, _) = quant::search_step(unit / 16.0, unit * 4096.0, 12, b, false, |s| {
                tries += 1;
                header.steps = steps_for(s);
                let src = Quantised::new(&planes, n, &header.steps, opts.offset);
                let (bytes, _) =
                    crate::stream::layers::serialise(&layout, &src, &mut header, opts)?;
                Ok(8.0 * bytes.len() as f64 / n as f64)
            })?;
            trials = tries + 1;
            s
        }
        Rate::Bpp(b) => return Err(Error::param(format!("bpp target must be > 0, got {b}"))),
        Rate::Lossless => unreachable!("handled above"),
    };
    let steps = steps_for(step);
    phase("step search", &mut clock);
    header.steps = steps;
    if opts.coder == Coder::Embedded {
        if opts.layers > 1 {
            return Err(Error::param(
                "--layers is for version 1 streams (--coder range or zstd); \
                 version 2 streams are always layered by rate",
            ));
        }
        let budget = match opts.rate {
            Rate::Bpp(b) => crate::stream::embedded::Budget::Bytes((b * n as f64 / 8.0) as u64),
            _ => crate::stream::embedded::Budget::All,
        };
        let mut step = step;
        let mut steps = steps;
        let mut trials = 0;
        loop {
            trials += 1;
            let src = crate::stream::embedded::Planes::Lossy {
                planes: &planes,
                steps,
                offset: opts.offset,
            };
            let (bytes, mut stats) = serialise_embedded(&mut header, &src, budget)?;
            // A base step too coarse for the budget: refine it (rare; the
            // rate proxy has a plane to spare).
            if let crate::stream::embedded::Budget::Bytes(t) = budget {
                if (bytes.len() as f64) < 0.99 * t as f64 && trials < 4 && step > unit / 256.0 {
                    step /= 4.0;
                    steps = steps_for(step);
                    header.steps = steps;
                    continue;
                }
            }
            stats.step = step;
            stats.steps = steps[..c].to_vec();
            stats.psnr_estimate = match budget {
                crate::stream::embedded::Budget::All => Some(psnr_of(&steps)),
                crate::stream::embedded::Budget::Bytes(_) => None,
            };
            stats.trials = trials;
            return Ok(Encoded { bytes, stats });
        }
    }
    let src = Quantised::new(&planes, n, &steps, opts.offset);
    let (bytes, mut stats) = crate::stream::layers::serialise(&layout, &src, &mut header, opts)?;
    stats.step = step;
    stats.steps = steps[..c].to_vec();
    stats.psnr_estimate = Some(psnr_of(&steps));
    stats.trials = trials;
    Ok(Encoded { bytes, stats })
}

/// A rough size in bits of a plane's coefficients at `step`, from its
/// [`Sampled`] values: about `log2 |q| + 2` bits for a nonzero index and
/// none for a zero (zeros cost little in a context-coded bit-plane and any
/// fixed cost would swamp the budget at low rates). Only used to pick the
/// base step of an embedded code, which is then cut at the exact size.
fn rate_proxy(plane: &Sampled, step: f32) -> f64 {
    let inv = 1.0 / step;
    plane.sum(|w| {
        let m = (w.abs() * inv) as u32;
        if m == 0 {
            0.0
        } else {
            (32 - m.leading_zeros()) as f64 + 2.0
        }
    })
}

/// Values per run of a plane that [`Sampled`] keeps.
const RUN: usize = 1 << 16;
/// Samples [`Sampled`] keeps of a whole run.
const RUN_SAMPLES: usize = RUN.div_ceil(CHROMA_STRIDE);

/// Every [`CHROMA_STRIDE`]-th value of a plane in runs of [`RUN`]: what
/// the estimates look at. The encoder evaluates dozens
/// of estimates per candidate transform; a compact copy lets each read a
/// seventh of the plane's memory instead of every cache line of it.
struct Sampled(Vec<f32>);

impl Sampled {
    /// The sample of `plane` weighted by `weights`, as [`Sampled::of`]
    /// the weighted plane would take it.
    fn weighted(plane: &[f32], weights: &quant::PositionWeights) -> Sampled {
        Sampled(weights.weighted_sample(plane, RUN, CHROMA_STRIDE))
    }

    /// The sample of `plane`.
    fn of(plane: &[f32]) -> Sampled {
        Sampled(
            plane
                .par_chunks(RUN)
                .flat_map_iter(|b| b.iter().step_by(CHROMA_STRIDE).copied())
                .collect(),
        )
    }

    /// Values in the sample.
    fn len(&self) -> usize {
        self.0.len()
    }

    /// The sum of `f` over the sample (per run, over threads), scaled to the
    /// whole plane.
    fn sum(&self, f: impl Fn(f32) -> f64 + Sync) -> f64 {
        let sum: f64 = self
            .0
            .par_chunks(RUN_SAMPLES)
            .map(|b| b.iter().map(|&w| f(w)).sum::<f64>())
            .sum();
        sum * CHROMA_STRIDE as f64
    }
}

/// Squared error of a weighted plane's coefficients quantised at `step`
/// with reconstruction offset `offset`, from its [`Sampled`] values.
fn weighted_distortion(plane: &Sampled, step: f32, offset: f32) -> f64 {
    let inv = 1.0 / step;
    plane.sum(|w| {
        let a = w.abs();
        let m = (a * inv) as u32;
        let r = if m == 0 {
            0.0
        } else {
            (m as f32 + offset) * step
        };
        ((a - r) as f64).powi(2)
    })
}

/// The operating point [`pick_map`] compares the maps at.
#[derive(Clone, Copy)]
enum MapRate {
    /// A base step (of the weighted planes).
    Step(f32),
    /// A budget in bits for the whole stream.
    Bits(f64),
}

/// Which of the candidate disparity maps `maps` (finest first) to code
/// with, in which order, and the luma plane `luma` transformed with it
/// and weighted (lfw §3.3), as the stream codes it.
///
/// The candidate with the least estimated rate at the operating point's
/// error wins: the rate proxy of the weighted luma plane at the step that
/// gives the first map's error there (each candidate's error gain, from a
/// crop, times its weighted error) plus the map's header bytes. For a budget the step
/// is the one whose luma proxy fills 3/4 of it (about the luma's share at
/// the automatic chroma steps) with the map `first`. The walk starts at
/// `first` and moves to finer, then coarser sides while the estimate
/// falls, so it transforms the luma two to four times; coarser maps than
/// its winner follow, scored over the decades and within [`MAP_SLACK`]
/// at the step; then the order
/// (version 2 only: every count of camera levels on whole views, lfw
/// §3.6, in one incremental sweep) and one-sided blocks are tried on the
/// winner. With `plain` (no global disparity), plain lifting competes too
/// (`None` when it wins). With `global`, `maps` is the global disparity
/// alone, which the header keeps in bytes 61-62: only its order is chosen.
#[allow(clippy::too_many_arguments)]
fn pick_map(
    luma: &[f32],
    header: &Header,
    maps: &[crate::transform::DisparityMap],
    first: usize,
    unit: f32,
    at: MapRate,
    plain: bool,
    global: bool,
) -> Result<Option<(crate::transform::DisparityMap, Vec<f32>)>> {
    let dims = header.dims;
    let w = header.wavelets;
    let axis_w = [w[0], w[0], w[1], w[1]];
    let v2 = header.coder == Coder::Embedded;
    // The transformed luma, its weighted copy, and the map's header bits.
    let header_of = |m: &crate::transform::DisparityMap| -> Header {
        let mut h = header.clone();
        if !global {
            h.disparity_map = Some(m.clone());
        }
        h.camera_levels = m.camera_levels;
        h.separable_weights = m.camera_levels > 0 && v2;
        if v2 {
            h.version_minor = h.embedded_minor();
        }
        h
    };
    // Candidates are kept unweighted and estimated from a weighted
    // sample; only the winner is weighed (the caller codes it as it is).
    let weights = |h: &Header| quant::PositionWeights::new(dims, w, h.weight_levels());
    let sample =
        |h: &Header, p: &[f32]| -> Result<Sampled> { Ok(Sampled::weighted(p, &weights(h)?)) };
    let transformed = |m: &crate::transform::DisparityMap| -> Result<(Vec<f32>, Sampled, f64)> {
        let h = header_of(m);
        let d = h
            .disparity()
            .ok_or_else(|| Error::param("a disparity map without a disparity"))?;
        let mut p = luma.to_vec();
        transform::forward_f32_compensated(&mut p, dims, axis_w, &d)?;
        let wp = sample(&h, &p)?;
        if std::env::var_os("LFW_TIMING").is_some() {
            eprintln!(
                "lfw trial: block {} camera levels {} sides {}",
                m.block,
                m.camera_levels,
                m.sides.iter().any(|s| !s.is_empty())
            );
        }
        Ok((p, wp, 8.0 * h.to_bytes().len() as f64))
    };
    let (p0, wp0, head0) = transformed(&maps[first])?;
    let step = match at {
        MapRate::Step(s) => s,
        MapRate::Bits(bits) => {
            let target = (0.75 * bits - head0).max(1.0);
            quant::search_step(unit / 64.0, unit * 4096.0, 16, target, false, |s| {
                Ok(rate_proxy(&wp0, s))
            })?
            .0
        }
    };
    let offset = header.offset;
    let gain = |m: &crate::transform::DisparityMap| -> Result<f64> {
        let (se, weighted_se) =
            crop_error(m, dims, w, header_of(m).weight_levels(), luma, step, offset)?;
        Ok(if weighted_se > 0.0 {
            se / weighted_se
        } else {
            1.0
        })
    };
    // The walk compares the maps at equal error, the one the first map
    // has at `step` (its error gain times its weighted error): finer maps
    // synthesise a unit of weighted error into more sample error (hci-dino:
    // 1.035, 1.015, 0.995 for 4, 8 and 16 px blocks), which a comparison
    // at equal steps missed.
    let g0 = gain(&maps[first])?;
    let walk_target = g0 * weighted_distortion(&wp0, step, offset);
    let rate_at = |wp: &Sampled, g: f64, target: f64, from: f32| -> f64 {
        let mut s = from;
        // D grows about as the step squared: a few fixed-point steps.
        for _ in 0..3 {
            let d = g * weighted_distortion(wp, s, offset);
            if !(d > 0.0 && target > 0.0) {
                break;
            }
            s = (s as f64 * (target / d).sqrt()).clamp(s as f64 / 2.0, s as f64 * 2.0) as f32;
        }
        rate_proxy(wp, s)
    };
    let mut best = (
        maps[first].clone(),
        p0,
        rate_at(&wp0, g0, walk_target, step) + head0,
    );
    let mut best_wp = wp0;
    // The best's index and error gain, which the orders' scores (below)
    // start from.
    let (mut best_k, mut best_g) = (first, g0);
    // The samples and gains of the candidates the walk left behind, which
    // the coarser maps' scores (below) read again.
    let mut seen: Vec<Option<(Sampled, f64)>> = maps.iter().map(|_| None).collect();
    for dir in [-1isize, 1] {
        let mut k = first as isize + dir;
        let mut moved = false;
        while k >= 0 && (k as usize) < maps.len() {
            let m = &maps[k as usize];
            let (t, g) = rayon::join(|| transformed(m), || gain(m));
            let ((p, wp, head), g) = (t?, g?);
            let est = rate_at(&wp, g, walk_target, step) + head;
            if est >= best.2 {
                seen[k as usize] = Some((wp, g));
                break;
            }
            seen[best_k] = Some((std::mem::replace(&mut best_wp, wp), best_g));
            best = (m.clone(), p, est);
            (best_k, best_g) = (k as usize, g);
            moved = true;
            k += dir;
        }
        if moved {
            break;
        }
    }
    // The order (lfw §3.6): every count of camera levels on whole views,
    // from the 4D pyramid to camera first, in one incremental sweep. The
    // orders' syntheses turn one weighted step into different errors (up
    // to 11% apart on hci-antinous, docs/DISPARITY.md): from here on each
    // candidate is weighed at the steps that give the distortions the
    // walk's winner has at `step` and at ORDER_STEPS coarser ones (its error
    // gain times its weighted error), by the mean log of its rates there:
    // an embedded stream serves every prefix, and BD-PSNR averages over
    // log rate.
    let head_of = |m: &crate::transform::DisparityMap| 8.0 * header_of(m).to_bytes().len() as f64;
    // The coarser steps count while the walk winner's stream there (its
    // proxy over the luma's share of a budget, plus the header) is worth
    // scoring: at least MIN_SCORED_BPP.
    let samples: f64 = dims.iter().map(|&v| v as f64).product();
    let best_head = head_of(&best.0);
    let scored: Vec<f32> = ORDER_STEPS
        .iter()
        .copied()
        .filter(|&f| {
            f == 1.0
                || rate_proxy(&best_wp, step * f) / 0.75 + best_head >= MIN_SCORED_BPP * samples
        })
        .collect();
    let targets: Vec<f64> = scored
        .iter()
        .map(|&f| best_g * weighted_distortion(&best_wp, step * f, offset))
        .collect();
    // The log rates of `m` (weighted plane `wp`, error gain `g`, header
    // bits `head`) at the target distortions, the walk's step first.
    let log_rates = |wp: &Sampled, g: f64, head: f64| -> Vec<f64> {
        scored
            .iter()
            .zip(&targets)
            .map(|(&f, &target)| (rate_at(wp, g, target, step * f) + head).max(1.0).ln())
            .collect()
    };
    // Their mean, the score a candidate is ranked by.
    let score_at = |m: &crate::transform::DisparityMap, g: f64, rates: &[f64]| -> f64 {
        let score = rates.iter().sum::<f64>() / rates.len() as f64;
        if std::env::var_os("LFW_TIMING").is_some() {
            eprintln!(
                "lfw trial: block {} camera levels {} sides {}: error gain {g:.4}, score {score:.5}, at the step {:.5}",
                m.block,
                m.camera_levels,
                m.sides.iter().any(|s| !s.is_empty()),
                rates[0]
            );
        }
        score
    };
    let score_of = |m: &crate::transform::DisparityMap, wp: &Sampled, g: f64, head: f64| -> f64 {
        score_at(m, g, &log_rates(wp, g, head))
    };
    // A candidate's plane, its weighted sample and its error gain, the
    // crop beside the whole transform.
    let trial = |m: &crate::transform::DisparityMap| -> Result<(Vec<f32>, Sampled, f64)> {
        let (t, g) = rayon::join(|| transformed(m), || gain(m));
        let (p, wp, _) = t?;
        Ok((p, wp, g?))
    };
    let walk_rates = log_rates(&best_wp, best_g, best_head);
    best.2 = score_at(&best.0, best_g, &walk_rates);
    drop(best_wp);
    // Coarser maps than the walk's winner, weighed over the decades as the
    // orders are: a fine map's header bytes are a small part of the
    // stream at the walk's step and a large one of its small prefixes
    // (hci-dino at 1 bpp: a 4-px map, 6.4 kB of header). One is taken
    // only while its rate at the walk's step stays within MAP_SLACK of the
    // walk winner's: the whole stream is what its budget buys.
    for (m, seen) in maps.iter().zip(seen).skip(best_k + 1) {
        // The walk's first map is coarser than a finer winner: its plane
        // is transformed again only if it wins.
        let (plane, wp, g) = match seen {
            Some((wp, g)) => (None, wp, g),
            None => {
                let (p, wp, g) = trial(m)?;
                (Some(p), wp, g)
            }
        };
        let rates = log_rates(&wp, g, head_of(m));
        let est = score_at(m, g, &rates);
        if est >= best.2 || rates[0] > walk_rates[0] + MAP_SLACK.ln_1p() {
            break;
        }
        let p = match plane {
            Some(p) => p,
            None => transformed(m)?.0,
        };
        best = (m.clone(), p, est);
        best_g = g;
    }
    // The error gain of every other order of the winner (version 2 sweeps
    // them all), side by side: a crop is small, and its transforms alone
    // keep the cores only partly busy. Its own order's is `best_g`.
    let walk = best.0.clone();
    let at_order = |h: usize| crate::transform::DisparityMap {
        camera_levels: h,
        ..walk.clone()
    };
    let mut orders = Vec::new();
    if v2 {
        orders.extend(
            (0..=transform::levels([dims[0], dims[1], 1, 1])).filter(|&h| h != walk.camera_levels),
        );
    }
    // The one-sided blocks (below) depend on the map alone, not the order.
    let (order_gains, sides) = rayon::join(
        || {
            orders
                .par_iter()
                .map(|&h| gain(&at_order(h)))
                .collect::<Result<Vec<f64>>>()
        },
        || (!global).then(|| shear::estimate_sides(luma, dims, &walk, SIDE_KEEP)),
    );
    let order_gains = order_gains?;
    let order_gain = |h: usize| -> Result<f64> {
        match orders.iter().position(|&k| k == h) {
            Some(i) => Ok(order_gains[i]),
            None if h == walk.camera_levels => Ok(best_g),
            None => gain(&at_order(h)),
        }
    };
    if v2 {
        if best.0.camera_levels != 0 {
            let m = at_order(0);
            let (p, wp, _) = transformed(&m)?;
            let est = score_of(&m, &wp, order_gain(0)?, head_of(&m));
            if est < best.2 {
                best = (m, p, est);
            }
        }
        let d = header_of(&best.0)
            .disparity()
            .ok_or_else(|| Error::param("a disparity map without a disparity"))?;
        transform::forward_f32_compensated_orders(luma, dims, axis_w, &d, |h, p| {
            // The walk's winner was scored in its own order already.
            if h == walk.camera_levels {
                return Ok(());
            }
            let m = at_order(h);
            let est = score_of(&m, &sample(&header_of(&m), p)?, order_gain(h)?, head_of(&m));
            if est < best.2 {
                // Into the held plane's buffer: a second plane beside it
                // would raise the encoder's peak by a luma plane.
                best.1.clear();
                best.1.extend_from_slice(p);
                best.0 = m;
                best.2 = est;
            }
            Ok(())
        })?;
    }
    // One-sided prediction where a neighbour is occluded, kept when the
    // estimate falls (a global disparity has no map to hold the sides).
    let mut sided = best.0.clone();
    if let Some(sides) = sides {
        sided.sides = sides;
    }
    if sided.sides.iter().any(|s| !s.is_empty()) {
        let (p, wp, g) = trial(&sided)?;
        let est = score_of(&sided, &wp, g, head_of(&sided));
        if est < best.2 {
            best = (sided, p, est);
        }
    }
    if plain {
        // Maps beside no global disparity compete with plain lifting, the
        // compensated transform of a zero map.
        let zero = crate::transform::DisparityMap::uniform(dims, [0.0, 0.0]);
        let (_, wp, g) = trial(&zero)?;
        let plain = Header {
            disparity_map: None,
            ..header.clone()
        };
        let est = score_of(&zero, &wp, g, 8.0 * plain.to_bytes().len() as f64);
        if est <= best.2 {
            return Ok(None);
        }
    }
    let (map, mut plane) = (best.0, best.1);
    weights(&header_of(&map))?.apply(&mut plane);
    Ok(Some((map, plane)))
}

/// The squared error, in samples and in the weighted domain, of the luma
/// plane `luma` coded with `map`'s transform and order at `step` with
/// reconstruction offset `offset`, on the luma's middle quarter (at least
/// 128 px, whole blocks of a map) of each long pixel axis, a sixteenth of
/// the views' pixels, in all views: the crop is transformed with the
/// matching part of the map, weighted, quantised, and synthesised back.
/// Their ratio is the error gain [`pick_map`] weighs each candidate with:
/// how much sample error the candidate's synthesis makes of a unit of
/// weighted error (1 when the weights are the synthesis norms).
///
/// Unit white noise, the earlier measure, spreads the error evenly over
/// the subbands; a working step zeroes most of the fine coefficients,
/// whose error is their own value, concentrated where prediction fails.
/// On the greyscale luma of hci-dino at step 4 the full fields' gains are
/// 1.075 (4D pyramid) and 1.052 (one camera level on whole views): white
/// noise gave 1.076 and 1.172, and put the wrong order first by 0.4 dB;
/// this crop gives 1.061 and 1.065 (docs/DISPARITY.md item 12).
fn crop_error(
    map: &crate::transform::DisparityMap,
    dims: [usize; 4],
    w: [Wavelet; 2],
    weight_levels: usize,
    luma: &[f32],
    step: f32,
    offset: f32,
) -> Result<(f64, f64)> {
    // One disparity for the whole view (a global disparity, or plain
    // lifting as a zero map) holds on any crop.
    let uniform = map.rows == 1 && map.cols == 1;
    let (at, cd) = crop_window(dims, if uniform { 1 } else { map.block });
    let cm = crop_map(map, at, cd);
    let orig = crop_views(luma, dims, 1, at, cd);
    let axis_w = [w[0], w[0], w[1], w[1]];
    let mut x = orig.clone();
    transform::forward_f32_compensated(&mut x, cd, axis_w, &cm)?;
    let pw = quant::PositionWeights::new(cd, w, weight_levels)?;
    pw.apply(&mut x);
    let q = Quantiser::new(step).with_offset(offset);
    let inv = 1.0 / step;
    let mut weighted_se = 0f64;
    for v in x.iter_mut() {
        let r = q.dequantise(q.quantise_with_inverse(*v, inv));
        weighted_se += ((*v - r) as f64).powi(2);
        *v = r;
    }
    // Unweight: the weights are positional, so weighing ones gives them.
    let mut wts = vec![1f32; x.len()];
    pw.apply(&mut wts);
    x.iter_mut().zip(&wts).for_each(|(v, &wt)| *v /= wt);
    transform::inverse_f32_compensated(&mut x, cd, axis_w, &cm)?;
    let se: f64 = x
        .iter()
        .zip(&orig)
        .map(|(a, b)| ((a - b) as f64).powi(2))
        .sum();
    Ok((se, weighted_se))
}

/// The crop of [`crop_error`]: the middle quarter (at least 128 px, whole
/// blocks of side `b`) of each long pixel axis; its first pixel on the two
/// pixel axes and its dims.
fn crop_window(dims: [usize; 4], b: usize) -> ([usize; 2], [usize; 4]) {
    let mut cd = dims;
    let mut at = [0usize; 2];
    for k in 0..2 {
        let n = dims[2 + k];
        if n >= 8 * b && n > 128 {
            let len = (n / 4).max(128).div_ceil(b) * b;
            at[k] = (n - len) / 2 / b * b;
            cd[2 + k] = len;
        }
    }
    (at, cd)
}

/// The crop [`crop_window`] gives (`at`, `cd`) of every view of the
/// samples `v` of a field of `dims` with `ch` channels per pixel.
fn crop_views<T: Copy>(
    v: &[T],
    dims: [usize; 4],
    ch: usize,
    at: [usize; 2],
    cd: [usize; 4],
) -> Vec<T> {
    let row = dims[3] * ch;
    let mut out = Vec::with_capacity(dims[0] * dims[1] * cd[2] * cd[3] * ch);
    for view in v.chunks_exact(dims[2] * row) {
        for r in view.chunks_exact(row).skip(at[0]).take(cd[2]) {
            out.extend_from_slice(&r[at[1] * ch..(at[1] + cd[3]) * ch]);
        }
    }
    out
}

/// The part of `map` over the crop [`crop_window`] gives (`at`, `cd`).
fn crop_map(
    map: &crate::transform::DisparityMap,
    at: [usize; 2],
    cd: [usize; 4],
) -> crate::transform::DisparityMap {
    if map.rows == 1 && map.cols == 1 {
        return crate::transform::DisparityMap {
            block: cd[2].max(cd[3]).max(1),
            ..map.clone()
        };
    }
    let b = map.block;
    let (r0, c0) = (at[0] / b, at[1] / b);
    let (rows, cols) = (cd[2].div_ceil(b), cd[3].div_ceil(b));
    let block = |i: usize| (r0 + i / cols) * map.cols + c0 + i % cols;
    crate::transform::DisparityMap {
        warped: map.warped,
        block: b,
        rows,
        cols,
        px: map
            .px
            .clone()
            .map(|v| (0..rows * cols).map(|i| v[block(i)]).collect()),
        camera_levels: map.camera_levels,
        sides: map.sides.clone().map(|v| {
            if v.is_empty() {
                v
            } else {
                (0..rows * cols).map(|i| v[block(i)]).collect()
            }
        }),
    }
}

/// The steps, as multiples of the operating step, at whose distortions
/// [`pick_map`] weighs the orders: the target and about one, two and
/// three decades of rate below it, as far down as [`MIN_SCORED_BPP`]
/// (an embedded stream's small prefixes are streams too; the coarsest
/// reaches that floor only from high-rate streams: on the shared fields it
/// changed the pick of hci-antinous at 1 bpp alone, docs/DISPARITY.md).
const ORDER_STEPS: [f32; 4] = [1.0, 4.0, 16.0, 64.0];

/// The lowest rate, in bits per sample, at which [`pick_map`] weighs the
/// orders: half the lowest rate that codec comparisons score (JPEG Pleno's
/// common test conditions and our peers' sweeps start at 0.01 bpp). Below
/// it a stream's header is a large part of its bytes and no order decides
/// anything a reader sees, yet the mean log rate would let it swing the
/// choice.
const MIN_SCORED_BPP: f64 = 0.005;

/// How much more rate, at the operating step, a coarser disparity map than
/// the best there may cost [`pick_map`] for the smaller prefixes it buys:
/// 1%, the whole stream's allowance of issue 14.
const MAP_SLACK: f64 = 0.01;

/// A block predicts from one neighbour alone when that leaves less than
/// this fraction of the residual of both ([`shear::estimate_sides`]).
const SIDE_KEEP: f64 = 0.9;

/// Writes a version 2 stream (lfw §9): header, block table, layers. Sets
/// the header's block and layer counts.
fn serialise_embedded(
    header: &mut Header,
    src: &crate::stream::embedded::Planes,
    budget: crate::stream::embedded::Budget,
) -> Result<(Vec<u8>, EncodeStats)> {
    let mut clock = std::time::Instant::now();
    let head_len = header.to_bytes().len();
    let coded = crate::stream::embedded::encode(header, src, budget, head_len)?;
    phase("blocks + layers", &mut clock);
    header.total_nodes = coded.blocks;
    header.total_chunks = coded.layers;
    let mut out = header.to_bytes();
    out.extend_from_slice(&coded.body);
    let n: usize = header.dims.iter().product();
    let stats = EncodeStats {
        bytes: out.len() as u64,
        bpp: 8.0 * out.len() as f64 / n as f64,
        step: 0.0,
        steps: Vec::new(),
        psnr_estimate: None,
        levels: header.levels,
        nodes_full: coded.blocks,
        nodes_kept: coded.blocks,
        coefficients: 0,
        chunks: coded.layers,
        trials: 1,
        layer_bytes: coded.layer_bytes,
    };
    Ok((out, stats))
}

/// Every how many coefficients the automatic chroma steps look at (odd, so
/// that it samples every subband of the Mallat layout).
const CHROMA_STRIDE: usize = 7;

/// The chroma step factor `m` (chroma step = `m` * luma step) that
/// maximises PSNR-YUV = (6 PSNR_Y + PSNR_U + PSNR_V) / 8 (the JPEG Pleno
/// weighting) to first order. Since PSNR is logarithmic, a unit of squared
/// error in a channel costs in proportion to the channel's weight over its
/// own error; equal rate-distortion slopes then ask for squared steps in
/// proportion to `D_c / w_c`, so `m = sqrt(6 D_c / D_Y)`, iterated from
/// `m = 1` on `mse(m)`, the chroma MSE at factor `m` (`dy` is the luma MSE,
/// rounding included), and kept in `[1/4, 4]`. At fine steps `D_c` grows
/// like `m^2` and the iteration runs to the upper end: chroma is then
/// coarse by design, and PSNR-RGB falls behind PSNR-YUV. Measured on the
/// shared light fields, scaling this `m` by 0.7, 0.85, 1.4 or 2 loses up
/// to 0.3 dB, and it matches or beats every fixed factor tried (0.5 to 4).
fn auto_chroma(dy: f64, mse: impl Fn(f32) -> f64) -> f32 {
    let mut m = 1f32;
    if dy <= 0.0 {
        return m;
    }
    for _ in 0..4 {
        m = (6.0 * mse(m) / dy).sqrt().clamp(0.25, 4.0) as f32;
    }
    m
}

/// The sample values of a field as f32, channel by channel through `f`.
trait Sample: Copy + Send + Sync {
    fn f(self) -> f32;
}
impl Sample for u8 {
    fn f(self) -> f32 {
        self as f32
    }
}
impl Sample for u16 {
    fn f(self) -> f32 {
        self as f32
    }
}
impl Sample for f32 {
    fn f(self) -> f32 {
        self
    }
}

/// Rays per parallel block of the colour pass.
const COLOUR_BLOCK: usize = 1 << 14;

/// Splits `C` planes of `n` values into per-block rows of mutable slices:
/// `out[b][ch]` is block `b` of plane `ch`.
fn plane_blocks<T>(planes: &mut [T], n: usize) -> Vec<Vec<&mut [T]>> {
    let mut cols: Vec<Vec<&mut [T]>> = (0..n.div_ceil(COLOUR_BLOCK)).map(|_| Vec::new()).collect();
    for plane in planes.chunks_mut(n) {
        for (bi, blk) in plane.chunks_mut(COLOUR_BLOCK).enumerate() {
            cols[bi].push(blk);
        }
    }
    cols
}

/// Centred, colour-transformed, planar f32 samples (lfw §3.2), in one
/// pass; each view divided by its gain first (lfw §3.7; `gains` empty:
/// none).
fn fill_planes_f32(
    field: &LightField,
    colour: Colour,
    centre: f32,
    gains: &[f32],
    planes: &mut [f32],
) {
    fn go<T: Sample>(
        src: &[T],
        c: usize,
        colour: Colour,
        centre: f32,
        inv: &[f32],
        img: usize,
        planes: &mut [f32],
    ) {
        let n = src.len() / c;
        plane_blocks(planes, n)
            .into_par_iter()
            .enumerate()
            .for_each(|(bi, mut outs)| {
                let base = bi * COLOUR_BLOCK;
                let len = outs[0].len();
                let px = src[base * c..(base + len) * c].chunks_exact(c);
                // x * 1.0 is x: without gains the values are as before.
                let s = |j: usize| inv.get((base + j) / img).copied().unwrap_or(1.0);
                if let Some((m, _)) = colour::lossy_matrices(colour) {
                    for (j, p) in px.enumerate() {
                        let s = s(j);
                        let v = |x: T| x.f() * s - centre;
                        let (r, g, b) = (v(p[0]), v(p[1]), v(p[2]));
                        for (i, row) in m.iter().enumerate() {
                            outs[i][j] = row[0] * r + row[1] * g + row[2] * b;
                        }
                        if c == 4 {
                            outs[3][j] = v(p[3]);
                        }
                    }
                } else {
                    for (j, p) in px.enumerate() {
                        let s = s(j);
                        for (o, x) in outs.iter_mut().zip(p) {
                            o[j] = x.f() * s - centre;
                        }
                    }
                }
            });
    }
    let c = field.channels();
    let d = field.dims();
    let inv: Vec<f32> = gains.iter().map(|&g| 1.0 / g).collect();
    let img = (d[2] * d[3]).max(1);
    match field.samples() {
        Samples::U8(v) => go(v, c, colour, centre, &inv, img, planes),
        Samples::U16(v) => go(v, c, colour, centre, &inv, img, planes),
        Samples::F32(v) => go(v, c, colour, centre, &inv, img, planes),
    }
}

/// Centred, colour-transformed, planar integer samples (lfw §3.2), in one pass.
fn fill_planes_i32(field: &LightField, colour: Colour, centre: i32, planes: &mut [i32]) {
    fn go<T: Sample>(src: &[T], c: usize, colour: Colour, centre: i32, planes: &mut [i32]) {
        let n = src.len() / c;
        plane_blocks(planes, n)
            .into_par_iter()
            .enumerate()
            .for_each(|(bi, mut outs)| {
                let base = bi * COLOUR_BLOCK;
                let len = outs[0].len();
                let px = src[base * c..(base + len) * c].chunks_exact(c);
                let v = |x: T| x.f() as i32 - centre;
                if colour == Colour::YcocgR {
                    for (j, p) in px.enumerate() {
                        let y = colour::ycocg_forward([v(p[0]), v(p[1]), v(p[2])]);
                        for (i, yi) in y.into_iter().enumerate() {
                            outs[i][j] = yi;
                        }
                        if c == 4 {
                            outs[3][j] = v(p[3]);
                        }
                    }
                } else {
                    for (j, p) in px.enumerate() {
                        for (o, &x) in outs.iter_mut().zip(p) {
                            o[j] = v(x);
                        }
                    }
                }
            });
    }
    let c = field.channels();
    match field.samples() {
        Samples::U8(v) => go(v, c, colour, centre, planes),
        Samples::U16(v) => go(v, c, colour, centre, planes),
        Samples::F32(v) => go(v, c, colour, centre, planes),
    }
}

/// Float planes quantised on the fly (one quantiser per plane).
struct Quantised<'a> {
    planes: &'a [f32],
    n: usize,
    q: [Quantiser; 4],
    inv: [f32; 4],
}

impl<'a> Quantised<'a> {
    fn new(planes: &'a [f32], n: usize, steps: &[f32; 4], offset: f32) -> Self {
        Quantised {
            planes,
            n,
            q: steps.map(|step| Quantiser { step, offset }),
            inv: steps.map(|s| 1.0 / s),
        }
    }
}

impl tree::Source for Quantised<'_> {
    fn channels(&self) -> usize {
        self.planes.len() / self.n
    }
    #[inline]
    fn value(&self, ch: usize, i: usize) -> i32 {
        self.q[ch].quantise_with_inverse(self.planes[ch * self.n + i], self.inv[ch])
    }
}

/// Builds the pruned tree of the coefficients and writes header and chunks
/// (lfw §4, §5). Sets `header.total_nodes` and `total_chunks`.
pub(crate) fn serialise<S: tree::Source + ?Sized>(
    layout: &Layout,
    src: &S,
    header: &mut Header,
    opts: &EncodeOptions,
) -> Result<(Vec<u8>, EncodeStats)> {
    let n: usize = layout.dims().iter().product();
    let mut clock = std::time::Instant::now();
    let pruned = tree::build(layout, src);
    phase("tree build", &mut clock);
    // Stream index of each level's first node.
    let mut level_start = Vec::with_capacity(pruned.levels.len());
    let mut s = 0u64;
    for lv in &pruned.levels {
        level_start.push(s);
        s += lv.nodes.len() as u64;
    }
    // Pieces of <= chunk_nodes nodes, encoded in parallel.
    let mut pieces = Vec::new();
    for (li, lv) in pruned.levels.iter().enumerate() {
        let next_start = level_start.get(li + 1).copied().unwrap_or(s);
        let mut cb = next_start.max(1) - 1;
        let mut lo = 0;
        while lo < lv.nodes.len() {
            let hi = (lo + opts.chunk_nodes).min(lv.nodes.len());
            pieces.push(Piece {
                lv,
                lo,
                hi,
                first: level_start[li] + lo as u64,
                children_before: cb,
            });
            cb += lv.masks[lo..hi]
                .iter()
                .map(|m| m.count_ones() as u64)
                .sum::<u64>();
            lo = hi;
        }
    }
    let c = header.channels;
    let encoded: Vec<(Vec<u8>, u64)> = pieces
        .par_iter()
        .map(|p| encode_piece(p, c, layout.split_mask(p.lv.level), opts))
        .collect::<Result<_>>()?;
    phase("chunks", &mut clock);
    let chunks: u64 = encoded.iter().map(|e| e.1).sum();
    let coefficients: u64 = pruned.levels.iter().map(|l| l.vals.len() as u64).sum();
    header.total_nodes = pruned.kept_nodes;
    header.total_chunks = chunks;
    let mut out = header.to_bytes();
    out.reserve(encoded.iter().map(|e| e.0.len()).sum());
    for e in &encoded {
        out.extend_from_slice(&e.0);
    }
    let stats = EncodeStats {
        bytes: out.len() as u64,
        bpp: 8.0 * out.len() as f64 / n as f64,
        step: 0.0,
        steps: Vec::new(),
        psnr_estimate: None,
        levels: layout.levels(),
        nodes_full: pruned.full_nodes,
        nodes_kept: pruned.kept_nodes,
        coefficients,
        chunks,
        trials: 1,
        layer_bytes: Vec::new(),
    };
    Ok((out, stats))
}

/// A run of nodes of one level, to be written as one or more chunks.
struct Piece<'a> {
    lv: &'a tree::LevelNodes,
    lo: usize,
    hi: usize,
    first: u64,
    children_before: u64,
}

/// Encodes a piece into chunks, closing a chunk when its raw records reach
/// `opts.chunk_bytes` (either coder: the split does not depend on it).
/// `split` is the level's split mask. Returns the bytes and the number of
/// chunks.
fn encode_piece(p: &Piece, c: usize, split: u8, opts: &EncodeOptions) -> Result<(Vec<u8>, u64)> {
    let lv = p.lv;
    let level = lv.level;
    let mut out = Vec::new();
    let mut count = 0u64;
    let mut raw = Vec::new();
    let mut start = p.lo;
    let mut cb = p.children_before;
    let mut raw_bytes = 0usize;
    let per_node = if level >= 2 { 2 } else { 0 } + 2 * c;
    for j in p.lo..p.hi {
        let (a, b) = (lv.val_start[j] as usize, lv.val_start[j + 1] as usize);
        raw_bytes += per_node + lv.vals[a..b].iter().map(|&v| varint_len(v)).sum::<usize>();
        if raw_bytes < opts.chunk_bytes && j + 1 < p.hi {
            continue;
        }
        // Close the chunk [start, j].
        let nodes = ChunkNodes {
            masks: lv.masks[start..=j].to_vec(),
            sig: lv.sig[start * c..(j + 1) * c].to_vec(),
            vals: lv.vals[lv.val_start[start] as usize..b].to_vec(),
        };
        raw.clear();
        chunk::encode_raw(level, &nodes, &mut raw);
        // `raw_len` records the raw size under either coder (lfw §4.2).
        let payload = match opts.coder {
            Coder::Zstd => zstd::bulk::compress(&raw, opts.zstd_level)
                .map_err(|e| Error::param(format!("zstd: {e}")))?,
            // Embedded streams are written by `serialise_embedded`, never here.
            Coder::Range | Coder::Embedded => {
                let shape = ChunkShape {
                    level,
                    channels: c,
                    split,
                    root: p.first == 0 && start == p.lo,
                };
                entropy::encode_nodes(&shape, &nodes)?
            }
        };
        let h = ChunkHeader {
            level,
            first_node: p.first + (start - p.lo) as u64,
            nodes: (j + 1 - start) as u64,
            children_before: cb,
            payload_len: payload.len() as u64,
            raw_len: raw.len() as u64,
            payload_crc: crc32fast::hash(&payload),
            layer: 0,
        };
        out.reserve(CHUNK_HEADER_LEN + payload.len());
        out.extend_from_slice(&h.to_bytes());
        out.extend_from_slice(&payload);
        count += 1;
        cb += nodes
            .masks
            .iter()
            .map(|m| m.count_ones() as u64)
            .sum::<u64>();
        start = j + 1;
        raw_bytes = 0;
    }
    Ok((out, count))
}

#[inline]
fn varint_len(v: i32) -> usize {
    let z = ((v << 1) ^ (v >> 31)) as u32;
    (32 - z.leading_zeros() as usize).div_ceil(7).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::Samples;

    /// On a field too small to crop, [`crop_error`] is the squared error of
    /// the stream the encoder writes at that step, decoded (f32 samples,
    /// so no final rounding), in whichever order the encoder took: the gain
    /// describes what the coder does, not white noise.
    #[test]
    fn the_crop_error_is_the_decoded_error() {
        let dims = [3, 3, 48, 64];
        let mut v = Vec::new();
        let mut seed = 7u64;
        for i1 in 0..3 {
            for i2 in 0..3 {
                for y in 0..48 {
                    for x in 0..64 {
                        // A plane moving 2.5 / -1.5 px per view step, and noise.
                        let (yy, xx) = (y as f64 - 2.5 * i1 as f64, x as f64 + 1.5 * i2 as f64);
                        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
                        let noise = (seed >> 40) as f64 / (1u64 << 24) as f64 - 0.5;
                        let t = 128.0
                            + 60.0 * (0.31 * yy).sin() * (0.23 * xx).cos()
                            + 25.0 * (0.9 * xx + 0.4 * yy).sin()
                            + 4.0 * noise;
                        v.push(t as f32);
                    }
                }
            }
        }
        let field = LightField::new(dims, 1, Samples::F32(v.clone())).unwrap();
        for step in [1.0f32, 6.0] {
            let opts = EncodeOptions {
                rate: Rate::Step(step),
                disparity: Some([2.5, -1.5]),
                ..EncodeOptions::default()
            };
            let enc = encode(&field, &opts).unwrap();
            let header = Header::parse(&enc.bytes, &crate::stream::Limits::default()).unwrap();
            let map = header.disparity().expect("a compensated stream");
            let decoded = crate::decode::Decoder::new(&enc.bytes)
                .unwrap()
                .decode_field()
                .unwrap();
            let Samples::F32(d) = decoded.samples() else {
                panic!("f32 samples decode to f32")
            };
            let decoded_se: f64 = d
                .iter()
                .zip(&v)
                .map(|(a, b)| ((a - b) as f64).powi(2))
                .sum();
            let luma: Vec<f32> = v.iter().map(|&x| x - header.centre()).collect();
            let (se, weighted_se) = crop_error(
                &map,
                dims,
                header.wavelets,
                header.weight_levels(),
                &luma,
                header.steps[0],
                header.offset,
            )
            .unwrap();
            assert!(
                (se - decoded_se).abs() <= 1e-3 * decoded_se,
                "step {step}, order {}: predicted {se}, decoded {decoded_se}",
                map.camera_levels
            );
            assert!(weighted_se > 0.0);
        }
    }
}
