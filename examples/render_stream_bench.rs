//! Direct vs stream rendering of the `paper` scene (128x128x64x64, lfw::synth)
//! through formats/benches/perspective.toml at 512x512: frames per second,
//! nearest and bilinear, and the stream/direct time ratio (paper Table 1).
//!
//! `cargo run --release --example render_stream_bench [-- FRAMES [QUALITY]]`
use lfw::decode::Decoder;
use lfw::optics::Bench;
use lfw::render::{render_u8, Aa};
use lfw::stream::{encode, EncodeOptions, Rate};
use lfw::RaySource;
use std::time::Instant;

fn time(src: &dyn RaySource, fr: &lfw::render::Frame, frames: usize) -> lfw::Result<f64> {
    let mut out = vec![0u8; fr.width * fr.height * src.channels()];
    render_u8(src, fr, &mut out)?;
    let mut t = Vec::with_capacity(frames);
    for _ in 0..frames {
        let s = Instant::now();
        render_u8(src, fr, &mut out)?;
        t.push(s.elapsed().as_secs_f64());
    }
    t.sort_by(|a, b| a.total_cmp(b));
    Ok(t[t.len() / 2])
}

fn main() -> lfw::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let frames: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let quality: u8 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(75);
    let t = Instant::now();
    let lf = lfw::synth::by_name("paper", None, 0)?;
    eprintln!(
        "paper field generated in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    let opts = EncodeOptions {
        rate: Rate::Quality(quality),
        ..EncodeOptions::haar_tree()
    };
    let enc = encode(&lf, &opts)?;
    eprintln!(
        "encoded in {:.1} s: {} bytes, {:.3} bpp",
        t.elapsed().as_secs_f64(),
        enc.stats.bytes,
        enc.stats.bpp
    );
    let dec = Decoder::new(&enc.bytes)?;
    let bench = Bench::from_path(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/formats/benches/perspective.toml"
    )))?;
    println!(
        "threads {}, 512x512, median of {frames} frames",
        rayon::current_num_threads()
    );
    for aa in [Aa::None, Aa::Bilinear] {
        let mut fr = bench.frame()?;
        fr.aa = aa;
        let d = time(&lf, &fr, frames)?;
        let s = time(&dec, &fr, frames)?;
        println!(
            "aa={:8} direct {:7.3} ms ({:5.0} fps), stream {:7.3} ms ({:5.0} fps), stream/direct {:.1}x",
            format!("{aa:?}"),
            d * 1e3,
            1.0 / d,
            s * 1e3,
            1.0 / s,
            s / d
        );
    }
    Ok(())
}
