//! Issue 13's render figures: a 512 x 512 perspective frame
//! (formats/benches/perspective.toml) from the default stream of a field,
//! opened through `lfw::open` (a memory map), against the direct frame
//! from the field in memory: the cold first frame of a freshly opened
//! file, then warm frames (median), nearest and bilinear, with PSNR of
//! the stream's frame against the direct one.
//!
//! `cargo run --release --example stream_render_bench [-- FIELD [FRAMES]]`
//!
//! FIELD: a folder of `view_RR_CC.png` or `synth:SCENE` (default
//! `synth:paper`, the paper's 128 x 128 x 64 x 64 scene). The stream is
//! written once to the system's temporary folder and removed after.
use lfw::optics::Bench;
use lfw::render::{render_u8, Aa};
use lfw::stream::{encode, EncodeOptions};
use lfw::RaySource;
use std::time::Instant;

/// The median time of `frames` renders of `fr` from `src`.
fn median(src: &dyn RaySource, fr: &lfw::render::Frame, frames: usize) -> lfw::Result<f64> {
    let mut out = vec![0u8; fr.width * fr.height * src.channels()];
    let mut t = (0..frames.max(1))
        .map(|_| {
            let s = Instant::now();
            render_u8(src, fr, &mut out).map(|_| s.elapsed().as_secs_f64())
        })
        .collect::<lfw::Result<Vec<f64>>>()?;
    t.sort_by(f64::total_cmp);
    Ok(t[t.len() / 2])
}

fn frame(src: &dyn RaySource, fr: &lfw::render::Frame) -> lfw::Result<Vec<u8>> {
    let mut out = vec![0u8; fr.width * fr.height * src.channels()];
    render_u8(src, fr, &mut out)?;
    Ok(out)
}

fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let se: f64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum();
    lfw::metrics::psnr(se / a.len() as f64, 255.0)
}

fn main() -> lfw::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("synth:paper", |s| s.as_str());
    let frames: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(50);
    let field = match name.strip_prefix("synth:") {
        Some(scene) => lfw::synth::by_name(scene, None, 0)?,
        None => lfw::field::views::read(std::path::Path::new(name))?,
    };
    let t = Instant::now();
    let enc = encode(&field, &EncodeOptions::default())?;
    let path = std::env::temp_dir().join(format!("stream_render_bench_{}.lfw", std::process::id()));
    std::fs::write(&path, &enc.bytes)?;
    println!(
        "{name}: dims {:?}, default stream {} bytes ({:.3} bpp), encoded in {:.1} s",
        field.dims(),
        enc.bytes.len(),
        8.0 * enc.bytes.len() as f64 / field.dims().iter().product::<usize>() as f64,
        t.elapsed().as_secs_f64()
    );
    let bench = Bench::from_path(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/formats/benches/perspective.toml"
    )))?;
    for aa in [Aa::None, Aa::Bilinear] {
        let mut fr = bench.frame()?;
        fr.aa = aa;
        let direct = median(&field, &fr, frames)?;
        let t = Instant::now();
        let opened = lfw::open(&path)?;
        let cold_img = frame(&opened, &fr)?;
        let cold = t.elapsed().as_secs_f64();
        let warm = median(&opened, &fr, frames)?;
        let p = psnr(&cold_img, &frame(&field, &fr)?);
        println!(
            "{aa:?}: direct {:.3} ms ({:.0} fps); stream cold (open + first frame) {:.1} ms = {:.0}x direct; warm {:.3} ms = {:.2}x direct; stream frame {p:.2} dB against the direct one",
            direct * 1e3,
            1.0 / direct,
            cold * 1e3,
            cold / direct,
            warm * 1e3,
            warm / direct
        );
    }
    std::fs::remove_file(&path)?;
    Ok(())
}
