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
    /// Render around damaged chunks of a `.lfw` stream instead of failing
    /// (their nodes are lost; stderr says which).
    #[arg(long)]
    pub salvage: bool,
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
#[command(after_help = "\
Refocusing: --focus-disparity D and --focus-depth Z move the bench's first
element, a transport (the image plane's distance to the optics, as in
formats/benches/refocus.toml), so that the content at disparity D or depth Z is
sharp. D is in pixels per view step along x1, positive when content moves
towards higher pixel indices as the view index grows (the convention of the
README and lfw §3.6): content in front of a camera array has D < 0, D = 0 is
infinity. Z is in world units beyond the light field plane (the scene side).
Focus shows only with an aperture (--aperture R, or the bench's).

Examples:
  lfw render ../shared/data/hci-antinous --bench formats/benches/perspective.toml -o view.png
  lfw render ../shared/data/lytro-flowers1 --bench formats/benches/refocus.toml --focus-disparity 0.625 -o focused.png")]
pub struct Args {
    #[command(flatten)]
    common: Common,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    /// Focus on the content that moves D pixels per view step (see below).
    #[arg(
        long,
        value_name = "D",
        allow_hyphen_values = true,
        conflicts_with = "focus_depth"
    )]
    focus_disparity: Option<f64>,
    /// Focus on the plane Z world units beyond the light field plane (`inf`: infinity).
    #[arg(long, value_name = "Z", allow_hyphen_values = true)]
    focus_depth: Option<f64>,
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
    /// Reading (and, for streams that need it, decoding) the source, ms.
    #[serde(skip_serializing_if = "Option::is_none")]
    load_ms: Option<f64>,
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
    /// Where `--focus-*` put the focus.
    #[serde(skip_serializing_if = "Option::is_none")]
    focus: Option<Focus>,
}

/// The focus `--focus-disparity` / `--focus-depth` asked for.
#[derive(serde::Serialize, Clone, Copy)]
struct Focus {
    /// Pixels per view step along x1 (the README's convention).
    disparity: f64,
    /// World units beyond the light field plane (`null`: infinity).
    depth: Option<f64>,
    /// The image plane's distance to the optics (the first transport's v3).
    image_distance: f64,
}

/// Applies `--focus-disparity` / `--focus-depth` for a field of `dims`
/// with `geometry` (the bench's `[field]` placement wins, as in rendering).
fn focus_bench(
    bench: &Bench,
    disparity: Option<f64>,
    depth: Option<f64>,
    lf: &dyn RaySource,
) -> Result<(Bench, Option<Focus>)> {
    if disparity.is_none() && depth.is_none() {
        return Ok((bench.clone(), None));
    }
    let dims = lf.dims();
    let geometry = bench
        .field
        .map_or_else(|| lf.geometry(), |p| lfw::Geometry { lo: p.lo, hi: p.hi });
    let (z, d) = match (disparity, depth) {
        (Some(d), _) => (lfw::optics::depth_of_disparity(&geometry, dims, d)?, d),
        (None, Some(z)) => {
            if z == 0.0 {
                return Err(Error::param(
                    "--focus-depth 0 is the light field plane itself: every disparity is infinite there",
                ));
            }
            // Invert depth_of_disparity: d = -dx / (z dd).
            let d1 = lfw::optics::depth_of_disparity(&geometry, dims, 1.0)?;
            (z, if z.is_infinite() { 0.0 } else { d1 / z })
        }
        (None, None) => unreachable!(),
    };
    let b = bench.with_focus_depth(z)?;
    let s = match b.elements[0] {
        lfw::optics::Element::Transport { v } => v[2],
        _ => unreachable!("with_focus_depth checked the first element"),
    };
    if b.sampling.aperture == 0.0 {
        eprintln!(
            "lfw: note: the bench is a pinhole (aperture 0), sharp at every depth: \
             the focus changes nothing without --aperture R"
        );
    }
    Ok((
        b,
        Some(Focus {
            disparity: d,
            depth: z.is_finite().then_some(z),
            image_distance: s,
        }),
    ))
}

/// What a frame is rendered from: a field in memory (direct) or a `.lfw`
/// stream (or a prefix of one) through a decoder's point queries.
enum Source {
    Field(LightField),
    Stream(Input),
}

impl Source {
    /// Calls `f` with the rays, the sample type, (streams) the bytes used,
    /// and a check that fails once a query met a damaged chunk (call it
    /// before writing: [`Input::with_source`]).
    fn with_rays<R>(
        &self,
        salvage: bool,
        f: impl FnOnce(&dyn RaySource, SampleType, Option<u64>, &dyn Fn() -> Result<()>) -> Result<R>,
    ) -> Result<R> {
        match self {
            Source::Field(lf) => f(lf, lf.sample_type(), None, &|| Ok(())),
            Source::Stream(input) => input.with_source(salvage, |rays, header, used, check| {
                f(rays, header.sample_type, Some(used), check)
            }),
        }
    }
}

fn open_source(c: &Common) -> Result<Source> {
    if c.source == "-" || c.source.ends_with(".lfw") {
        // Salvage needs the bytes (the incremental reader of stdin is strict).
        let input = Input::open(Path::new(&c.source), &c.prefix, !c.salvage)?;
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
        load_ms: None,
        ms_per_frame: ms,
        pixels: st.pixels,
        hits: st.hits,
        hit_fraction: st.hits as f64 / st.pixels as f64,
        flipped: st.flipped,
        sparse: st.sparse,
        rays_per_pixel: st.rays_per_pixel,
        bytes_used,
        value,
        focus: None,
    }
}

/// `lfw render`.
pub fn run(args: Args) -> Result<()> {
    let inputs = [Path::new(&args.common.source), &args.common.bench];
    util::check_output_of(&args.output, args.common.force, &inputs)?;
    let t0 = Instant::now();
    let bench = load_bench(&args.common)?;
    let src = open_source(&args.common)?;
    let pb = util::spinner(format!("reading {}", args.common.source), args.common.json);
    let r = src.with_rays(args.common.salvage, |lf, ty, used, check| {
        // The source is read by now; a version 2 stream is decoded by the
        // render below, as far as the frame reads it (lfw §9.8).
        let load_ms = t0.elapsed().as_secs_f64() * 1e3;
        let (bench, focus) = focus_bench(&bench, args.focus_disparity, args.focus_depth, lf)?;
        let fr = bench.frame()?;
        pb.set_message("rendering");
        let (px, st, ms) = render_png_pixels(lf, ty, &fr)?;
        pb.finish_and_clear();
        check()?;
        st.require_hits()?;
        write_png(
            &args.output,
            args.common.force,
            &px,
            fr.width,
            fr.height,
            lf.channels(),
        )?;
        let mut r = report(&args.output, &fr, &st, ms, used, None);
        r.load_ms = Some(load_ms);
        r.focus = focus;
        Ok(r)
    });
    pb.finish_and_clear();
    let r = r?;
    if args.common.json {
        util::print_json(&r)?;
    } else {
        let focus = r.focus.map_or(String::new(), |f| match f.depth {
            Some(z) => format!(
                ", focused at disparity {:.3} px per view step (depth {z:.4}, image plane at {:.5})",
                f.disparity, f.image_distance
            ),
            None => format!(
                ", focused at infinity (disparity 0, image plane at {:.5})",
                f.image_distance
            ),
        });
        eprintln!(
            "{}: {}x{}, source loaded in {:.2} s, rendered in {:.2} ms{}, {:.1}% of pixels hit the field{focus}",
            r.output,
            r.width,
            r.height,
            r.load_ms.unwrap_or(0.0) / 1e3,
            r.ms_per_frame,
            if r.bytes_used.is_some() {
                " (with the decoding the frame needed)"
            } else {
                ""
            },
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
        let inputs = [Path::new(&args.common.source), &args.common.bench];
        util::check_output_of(p, args.common.force, &inputs)?;
    }
    let src = open_source(&args.common)?;
    let pb = util::progress(args.frames as u64, "rendering");
    let mut reports = Vec::with_capacity(args.frames);
    src.with_rays(args.common.salvage, |lf, ty, used, check| {
        for (k, (b, path)) in benches.iter().zip(&paths).enumerate() {
            let fr = b.frame()?;
            let (px, st, ms) = render_png_pixels(lf, ty, &fr)?;
            check()?;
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
