//! codec-bench: encode / full decode / point query timings of the lfw codec.
//!
//! `cargo run --release -p lfw-tools --bin codec_bench -- [SPEC] [--step S | --lossless]`
//! SPEC defaults to a smooth procedural 128x128x64x64 RGB u8 field built here.
use lfw::decode::Decoder;
use lfw::field::{LightField, Samples};
use lfw::stream::{encode, EncodeOptions, Rate};
use std::time::Instant;

fn smooth(dims: [usize; 4]) -> LightField {
    let n: usize = dims.iter().product();
    let mut v = vec![0u8; n * 3];
    for (i, px) in v.chunks_mut(3).enumerate() {
        let d3 = i % dims[3];
        let d2 = (i / dims[3]) % dims[2];
        let x2 = (i / (dims[3] * dims[2])) % dims[1];
        let x1 = i / (dims[3] * dims[2] * dims[1]);
        // A few "objects": discs whose position shifts with the camera (parallax).
        let u = d3 as f32 + 0.05 * x2 as f32;
        let w = d2 as f32 + 0.05 * x1 as f32;
        let r = ((u - 30.0).powi(2) + (w - 30.0).powi(2)).sqrt();
        let base = if r < 12.0 {
            200.0
        } else {
            40.0 + 2.0 * (u * 0.2).sin() * 20.0
        };
        px[0] = base as u8;
        px[1] = (base * 0.7 + (w * 0.1).cos() * 10.0) as u8;
        px[2] = (255.0 - base) as u8;
    }
    LightField::new(dims, 3, Samples::U8(v)).expect("valid field")
}

/// CPU nanoseconds of this thread (Linux schedstat), 0 where unknown.
fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split(' ').next()?.parse().ok())
        .unwrap_or(0)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut rate = Rate::Step(4.0);
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--lossless" => rate = Rate::Lossless,
            "--step" => {
                i += 1;
                rate = Rate::Step(args[i].parse().expect("step"));
            }
            _ => {}
        }
        i += 1;
    }
    if args.first().map(String::as_str) == Some("rd") {
        // rd SPEC STEP CHROMA: one rate-distortion point with a chroma step factor.
        let lf = lfw::field::open(&args[1]).expect("open");
        let step: f32 = args[2].parse().expect("step");
        let chroma: f32 = args[3].parse().expect("chroma");
        let opts = EncodeOptions {
            rate: Rate::Step(step),
            chroma: Some(chroma),
            ..EncodeOptions::default()
        };
        let enc = encode(&lf, &opts).expect("encode");
        let back = Decoder::new(&enc.bytes)
            .expect("open")
            .decode_field()
            .expect("decode");
        let m = lfw::metrics::compare_with(&lf, &back, false).expect("compare");
        println!(
            "{} step {step} chroma {chroma}: bpp {:.4} psnr_y {:.2} psnr_yuv {:.2} psnr_rgb {:.2}",
            args[1],
            enc.stats.bpp,
            m.psnr_y.unwrap_or(f64::NAN),
            m.psnr_yuv.unwrap_or(f64::NAN),
            m.psnr_rgb
        );
        return;
    }
    if let Some(path) = args.iter().find(|a| a.ends_with(".lfw")) {
        let bytes = std::fs::read(path).expect("read .lfw");
        let t = Instant::now();
        let dec = Decoder::new(&bytes).expect("open");
        println!(
            "open {:.3} s, {} MB of records",
            t.elapsed().as_secs_f64(),
            dec.memory_bytes() >> 20
        );
        queries(&dec);
        return;
    }
    let dims = [128, 128, 64, 64];
    let t = Instant::now();
    let lf = smooth(dims);
    eprintln!(
        "field {:?} built in {:.2} s",
        dims,
        t.elapsed().as_secs_f64()
    );
    let opts = EncodeOptions {
        rate,
        ..EncodeOptions::default()
    };
    let t = Instant::now();
    let enc = encode(&lf, &opts).expect("encode");
    let te = t.elapsed().as_secs_f64();
    println!(
        "encode {:.3} s, {} bytes, {:.4} bpp, nodes {}/{}",
        te,
        enc.bytes.len(),
        enc.stats.bpp,
        enc.stats.nodes_kept,
        enc.stats.nodes_full
    );
    let t = Instant::now();
    let dec = Decoder::new(&enc.bytes).expect("open");
    let to = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let f = dec.decode_field().expect("decode");
    let td = t.elapsed().as_secs_f64();
    println!("open (all chunks) {:.3} s, decode_field {:.3} s", to, td);
    queries(&dec);
    let mse: f64 = f
        .samples()
        .to_f32()
        .iter()
        .zip(lf.samples().to_f32())
        .map(|(a, b)| ((a - b) as f64).powi(2))
        .sum::<f64>()
        / (lf.num_rays() * 3) as f64;
    println!(
        "mse {:.4} psnr {:.2} dB",
        mse,
        10.0 * (255f64.powi(2) / mse).log10()
    );
}

/// Single-thread random point queries: wall and thread-CPU nanoseconds each.
fn queries(dec: &Decoder) {
    let dims = dec.header().dims;
    let mut s = 0u64;
    let mut idx = Vec::with_capacity(1 << 20);
    for _ in 0..(1 << 20) {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s = s.wrapping_add(0x9e3779b97f4a7c15);
        idx.push([0, 1, 2, 3].map(|k| ((s >> (16 * k)) as usize & 0xffff) % dims[k]));
    }
    let mut out = [0f32; 4];
    let mut acc = 0f32;
    let cpu0 = thread_cpu_ns();
    let t = Instant::now();
    for &i in &idx {
        dec.query(i, &mut out).expect("query");
        acc += out[0];
    }
    let tq = t.elapsed().as_secs_f64();
    let cq = (thread_cpu_ns() - cpu0) as f64 * 1e-9;
    println!(
        "query {:.1} ns wall, {:.1} ns cpu each (single thread, {} random), checksum {acc}",
        tq * 1e9 / idx.len() as f64,
        cq * 1e9 / idx.len() as f64,
        idx.len()
    );
}
