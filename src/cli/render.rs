//! `lfw render` and `lfw sequence`: images through an optical bench (paper eqs. 17-19).
use super::progressive::{Input, PrefixArgs};
use super::util;
use lfw::field::{LightField, SampleType};
use lfw::optics::Bench;
use lfw::render::{render_f32, render_u8, Aa, Frame, RenderStats};
use lfw::{Error, RaySource, Result};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options shared by `render` and `sequence`.
#[derive(clap::Args)]
pub struct Common {
    /// Light field: a `.lfw` stream (`-`: one on standard input, rendered from what arrives), a `.npy` file, a folder of `view_RR_CC.png`, or `synth:SCENE[@N1,N2,N3,N4]`.
    pub source: String,
    /// Optical bench file (TOML), e.g. formats/benches/perspective.toml.
    #[arg(long)]
    pub bench: PathBuf,
    /// Image size in pixels, `WxH` (overrides the bench; the image plane keeps its world height).
    #[arg(long)]
    pub size: Option<String>,
    /// Interpolation: nearest on all axes, or bilinear on the sparse pair (overrides the bench).
    #[arg(long, value_enum)]
    pub aa: Option<AaArg>,
    /// Aperture radius in image-plane slope units, 0 for a pinhole (overrides the bench).
    #[arg(long)]
    pub aperture: Option<f64>,
    /// Rays per pixel for the aperture integral (overrides the bench).
    #[arg(long)]
    pub aperture_samples: Option<usize>,
    /// A prefix of a `.lfw` stream (`--bytes N` or `--fraction F`).
    #[command(flatten)]
    pub prefix: PrefixArgs,
    /// Overwrite existing outputs.
    #[arg(long)]
    pub force: bool,
    /// Print the measurements as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `--aa` values.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum AaArg {
    /// Nearest sample on all four axes.
    None,
    /// Bilinear on the sparse pair of axes, nearest on the dense pair.
    Bilinear,
}

/// Arguments of `lfw render`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    common: Common,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
}

/// Arguments of `lfw sequence`.
#[derive(clap::Args)]
pub struct SequenceArgs {
    #[command(flatten)]
    common: Common,
    /// The parameter to sweep, `ELEMENT.PARAM=FROM:TO`: element index in the
    /// bench file (0-based) and one of v1 v2 v3 degrees n1 n2 r f.
    #[arg(long)]
    sweep: String,
    /// Number of frames (FROM and TO included).
    #[arg(long, default_value_t = 24)]
    frames: usize,
    /// Output folder; frames are written as frame_0000.png, frame_0001.png, ...
    #[arg(short, long)]
    output: PathBuf,
}

#[derive(serde::Serialize)]
struct Report {
    output: String,
    width: usize,
    height: usize,
    ms_per_frame: f64,
    pixels: u64,
    hits: u64,
    hit_fraction: f64,
    flipped: bool,
    sparse: lfw::render::Pair,
    rays_per_pixel: usize,
    bytes_used: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    value: Option<f64>,
}

/// What a frame is rendered from: a field in memory (direct) or a `.lfw`
/// stream (or a prefix of one) through a decoder's point queries.
enum Source {
    Field(LightField),
    Stream(Input),
}

impl Source {
    /// Calls `f` with the rays, the sample type and (streams) the bytes used.
    fn with_rays<R>(
        &self,
        f: impl FnOnce(&dyn RaySource, SampleType, Option<u64>) -> Result<R>,
    ) -> Result<R> {
        match self {
            Source::Field(lf) => f(lf, lf.sample_type(), None),
            Source::Stream(input) => {
                input.with_source(|rays, header, used| f(rays, header.sample_type, Some(used)))
            }
        }
    }
}

fn open_source(c: &Common) -> Result<Source> {
    if c.source == "-" || c.source.ends_with(".lfw") {
        let input = Input::open(Path::new(&c.source), &c.prefix, true)?;
        return Ok(Source::Stream(input));
    }
    if c.prefix.is_set() {
        return Err(Error::param(
            "--bytes and --fraction apply to a .lfw source only",
        ));
    }
    Ok(Source::Field(lfw::field::open(&c.source)?))
}

fn parse_size(s: &str) -> Result<(usize, usize)> {
    let bad = || Error::param(format!("--size must be WxH, got '{s}'"));
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    Ok((
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    ))
}

fn load_bench(c: &Common) -> Result<Bench> {
    let mut b = Bench::from_path(&c.bench)?;
    if let Some(s) = &c.size {
        let (w, h) = parse_size(s)?;
        b = b.with_pixels(w, h)?;
    }
    if let Some(aa) = c.aa {
        b.sampling.aa = match aa {
            AaArg::None => Aa::None,
            AaArg::Bilinear => Aa::Bilinear,
        };
    }
    if let Some(a) = c.aperture {
        b.sampling.aperture = a;
    }
    if let Some(n) = c.aperture_samples {
        b.sampling.aperture_samples = n;
    }
    b.validate()?;
    Ok(b)
}

/// Renders one frame to 8-bit pixels: u8 data directly, others scaled by 255 / peak.
fn render_png_pixels(
    lf: &dyn RaySource,
    ty: SampleType,
    fr: &Frame,
) -> Result<(Vec<u8>, RenderStats, f64)> {
    let n = fr.width * fr.height * lf.channels();
    let t = Instant::now();
    let (px, st) = if ty == SampleType::U8 {
        let mut out = vec![0u8; n];
        let st = render_u8(lf, fr, &mut out)?;
        (out, st)
    } else {
        let mut out = vec![0f32; n];
        let st = render_f32(lf, fr, &mut out)?;
        let k = 255.0 / ty.peak() as f32;
        (
            out.iter()
                .map(|&v| (v * k).round().clamp(0.0, 255.0) as u8)
                .collect(),
            st,
        )
    };
    Ok((px, st, t.elapsed().as_secs_f64() * 1e3))
}

fn write_png(path: &Path, force: bool, px: &[u8], w: usize, h: usize, ch: usize) -> Result<()> {
    use image::ImageEncoder;
    let color = match ch {
        1 => image::ExtendedColorType::L8,
        2 => image::ExtendedColorType::La8,
        3 => image::ExtendedColorType::Rgb8,
        _ => image::ExtendedColorType::Rgba8,
    };
    util::write_atomic(path, force, |wr| {
        image::codecs::png::PngEncoder::new(wr)
            .write_image(px, w as u32, h as u32, color)
            .map_err(|e| Error::param(format!("{}: PNG encoding failed: {e}", path.display())))
    })
}

fn report(
    out: &Path,
    fr: &Frame,
    st: &RenderStats,
    ms: f64,
    bytes_used: Option<u64>,
    value: Option<f64>,
) -> Report {
    Report {
        output: out.display().to_string(),
        width: fr.width,
        height: fr.height,
        ms_per_frame: ms,
        pixels: st.pixels,
        hits: st.hits,
        hit_fraction: st.hits as f64 / st.pixels as f64,
        flipped: st.flipped,
        sparse: st.sparse,
        rays_per_pixel: st.rays_per_pixel,
        bytes_used,
        value,
    }
}

/// `lfw render`.
pub fn run(args: Args) -> Result<()> {
    util::check_output(&args.output, args.common.force)?;
    let bench = load_bench(&args.common)?;
    let src = open_source(&args.common)?;
    let fr = bench.frame()?;
    let r = src.with_rays(|lf, ty, used| {
        let (px, st, ms) = render_png_pixels(lf, ty, &fr)?;
        st.require_hits()?;
        write_png(
            &args.output,
            args.common.force,
            &px,
            fr.width,
            fr.height,
            lf.channels(),
        )?;
        Ok(report(&args.output, &fr, &st, ms, used, None))
    })?;
    let ms = r.ms_per_frame;
    if args.common.json {
        util::print_json(&r)?;
    } else {
        eprintln!(
            "{}: {}x{} in {:.2} ms, {:.1}% of pixels hit the field",
            r.output,
            r.width,
            r.height,
            ms,
            100.0 * r.hit_fraction
        );
    }
    Ok(())
}

/// `ELEMENT.PARAM=FROM:TO`.
fn parse_sweep(s: &str) -> Result<(usize, String, f64, f64)> {
    let bad = || Error::param(format!("--sweep must be ELEMENT.PARAM=FROM:TO, got '{s}'"));
    let (lhs, rhs) = s.split_once('=').ok_or_else(bad)?;
    let (el, name) = lhs.split_once('.').ok_or_else(bad)?;
    let (a, b) = rhs.split_once(':').ok_or_else(bad)?;
    let el: usize = el.trim().parse().map_err(|_| bad())?;
    let a: f64 = a.trim().parse().map_err(|_| bad())?;
    let b: f64 = b.trim().parse().map_err(|_| bad())?;
    if !a.is_finite() || !b.is_finite() {
        return Err(bad());
    }
    Ok((el, name.trim().to_string(), a, b))
}

/// `lfw sequence`.
pub fn run_sequence(args: SequenceArgs) -> Result<()> {
    let (el, name, from, to) = parse_sweep(&args.sweep)?;
    if args.frames == 0 || args.frames > 100_000 {
        return Err(Error::param("--frames must be 1..=100000"));
    }
    let bench = load_bench(&args.common)?;
    let value = |k: usize| {
        if args.frames == 1 {
            from
        } else {
            from + (to - from) * k as f64 / (args.frames - 1) as f64
        }
    };
    // Validate every frame's optics before any work or output.
    let benches = (0..args.frames)
        .map(|k| bench.with_param(el, &name, value(k)))
        .collect::<Result<Vec<_>>>()?;
    std::fs::create_dir_all(&args.output).map_err(|e| Error::io(&args.output, e))?;
    let paths: Vec<PathBuf> = (0..args.frames)
        .map(|k| args.output.join(format!("frame_{k:04}.png")))
        .collect();
    for p in &paths {
        util::check_output(p, args.common.force)?;
    }
    let src = open_source(&args.common)?;
    let pb = util::progress(args.frames as u64, "rendering");
    let mut reports = Vec::with_capacity(args.frames);
    src.with_rays(|lf, ty, used| {
        for (k, (b, path)) in benches.iter().zip(&paths).enumerate() {
            let fr = b.frame()?;
            let (px, st, ms) = render_png_pixels(lf, ty, &fr)?;
            if st.hits == 0 {
                pb.suspend(|| eprintln!("lfw: frame {k}: no ray hits the field (background only)"));
            }
            write_png(
                path,
                args.common.force,
                &px,
                fr.width,
                fr.height,
                lf.channels(),
            )?;
            reports.push(report(path, &fr, &st, ms, used, Some(value(k))));
            pb.inc(1);
        }
        Ok(())
    })?;
    pb.finish_and_clear();
    if args.common.json {
        util::print_json(&reports)?;
    } else {
        let mean = reports.iter().map(|r| r.ms_per_frame).sum::<f64>() / reports.len() as f64;
        eprintln!(
            "{} frames in {}, {mean:.2} ms per frame",
            reports.len(),
            args.output.display()
        );
    }
    Ok(())
}
