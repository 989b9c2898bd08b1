//! Windowed access to version 2 streams (lfw §9): a region, or a point
//! query, equals the same samples of the whole-field decode, bit for bit,
//! for every wavelet, order and mode, and reads only part of the blocks.

mod common;

use lfw::decode::Decoder;
use lfw::field::{LightField, SampleType, Samples};
use lfw::stream::{encode, EncodeOptions, Rate};
use lfw::transform::Wavelet;

/// Interleaved samples of the box `lo..hi` of a field of `dims`, `c` channels.
fn crop<T: Copy>(x: &[T], dims: [usize; 4], c: usize, lo: [usize; 4], hi: [usize; 4]) -> Vec<T> {
    let mut out = Vec::new();
    for a in lo[0]..hi[0] {
        for b in lo[1]..hi[1] {
            for y in lo[2]..hi[2] {
                let r = ((a * dims[1] + b) * dims[2] + y) * dims[3];
                out.extend_from_slice(&x[(r + lo[3]) * c..(r + hi[3]) * c]);
            }
        }
    }
    out
}

fn f32_bits(lf: &LightField) -> Vec<u32> {
    match lf.samples() {
        Samples::U8(v) => v.iter().map(|&x| x as u32).collect(),
        Samples::U16(v) => v.iter().map(|&x| x as u32).collect(),
        Samples::F32(v) => v.iter().map(|x| x.to_bits()).collect(),
    }
}

/// A scene with depth: the planes scene of `lfw synth`.
fn scene(dims: [usize; 4], ty: SampleType) -> LightField {
    lfw::synth::generate("planes", Some(dims), 0, ty, &|_| {}).unwrap()
}

fn boxes(dims: [usize; 4], seed: u64) -> Vec<([usize; 4], [usize; 4])> {
    let mut rng = common::Rng(seed);
    let mut v = vec![
        // One whole view, a tile of every view, a corner and a single sample.
        ([2, 1, 0, 0], [3, 2, dims[2], dims[3]]),
        (
            [0, 0, dims[2] / 4, dims[3] / 5],
            [dims[0], dims[1], dims[2] * 3 / 4, dims[3] * 3 / 5],
        ),
        ([0, 0, 0, 0], [1, 1, 3, 4]),
        ([dims[0] - 1, dims[1] - 1, dims[2] - 1, dims[3] - 1], dims),
    ];
    for _ in 0..3 {
        let lo: [usize; 4] = std::array::from_fn(|k| rng.below(dims[k]));
        let hi: [usize; 4] = std::array::from_fn(|k| lo[k] + 1 + rng.below(dims[k] - lo[k]));
        v.push((lo, hi));
    }
    v
}

/// Checks regions and point queries of `bytes` against its whole decode.
fn check(name: &str, bytes: &[u8]) {
    let full = Decoder::new(bytes).unwrap();
    let (d, c) = (full.header().dims, full.header().channels);
    let values = full.decode_values().unwrap();
    let field = full.decode_field().unwrap();
    let bits = f32_bits(&field);
    for (lo, hi) in boxes(d, 7) {
        let dec = Decoder::new(bytes).unwrap();
        let r = dec.decode_region(lo, hi).unwrap();
        assert_eq!(r.dims(), [0, 1, 2, 3].map(|k| hi[k] - lo[k]));
        assert!(
            f32_bits(&r) == crop(&bits, d, c, lo, hi),
            "{name}: region {lo:?}..{hi:?} differs from the whole decode"
        );
    }
    // Point queries: each tile decoded on demand, values bit-identical.
    let dec = Decoder::new(bytes).unwrap();
    let mut rng = common::Rng(3);
    let mut out = vec![0f32; c];
    for _ in 0..200 {
        let i: [usize; 4] = std::array::from_fn(|k| rng.below(d[k]));
        dec.query(i, &mut out).unwrap();
        let o = (((i[0] * d[1] + i[1]) * d[2] + i[2]) * d[3] + i[3]) * c;
        for ch in 0..c {
            assert_eq!(
                out[ch].to_bits(),
                values[o + ch].to_bits(),
                "{name}: query {i:?} channel {ch}"
            );
        }
    }
}

fn v2(wavelets: [Wavelet; 2], rate: Rate, disparity: Option<[f64; 2]>) -> EncodeOptions {
    EncodeOptions {
        wavelets,
        rate,
        disparity,
        ..EncodeOptions::default()
    }
}

#[test]
fn regions_and_queries_equal_the_whole_decode_in_every_mode() {
    use Wavelet::*;
    let dims = [5, 4, 40, 36];
    let lf = scene(dims, SampleType::U8);
    let cases: Vec<(&str, EncodeOptions)> = vec![
        ("default", v2([Cdf53, Cdf97], Rate::Step(6.0), None)),
        (
            "one-disparity",
            v2([Cdf53, Cdf97], Rate::Step(6.0), Some([0.75, -0.5])),
        ),
        (
            "plain-97",
            v2([Cdf97, Cdf97], Rate::Step(4.0), Some([0.0, 0.0])),
        ),
        ("haar", v2([Haar, Haar], Rate::Step(6.0), None)),
        ("lossless", v2([Cdf53, Cdf53], Rate::Lossless, None)),
        (
            "lossless-haar-pixels",
            v2([Cdf53, Haar], Rate::Lossless, None),
        ),
    ];
    for (name, o) in cases {
        let enc = encode(&lf, &o).unwrap();
        check(name, &enc.bytes);
        // A prefix reads as the stream it is.
        check(name, &enc.bytes[..enc.bytes.len() * 2 / 5]);
    }
    // A float field.
    let lf = scene([3, 3, 20, 24], SampleType::F32);
    let enc = encode(&lf, &v2([Cdf53, Cdf97], Rate::Step(0.01), None)).unwrap();
    check("f32", &enc.bytes);
}

#[test]
fn a_tile_of_every_view_reads_part_of_the_blocks() {
    let dims = [3, 3, 512, 512];
    let lf = scene(dims, SampleType::U8);
    let enc = encode(
        &lf,
        &v2([Wavelet::Cdf53, Wavelet::Cdf97], Rate::Step(4.0), None),
    )
    .unwrap();
    let dec = Decoder::new(&enc.bytes).unwrap();
    assert!(dec.header().compensated(), "the planes scene has depth");
    assert_eq!(dec.blocks_decoded().map(|b| b.0), Some(0));
    let (lo, hi) = ([0, 0, 0, 0], [3, 3, 48, 48]);
    let tile = dec.decode_region(lo, hi).unwrap();
    let (used, all) = dec.blocks_decoded().unwrap();
    assert!(
        used * 2 < all,
        "the tile decoded {used} of {all} code-blocks"
    );
    let whole = Decoder::new(&enc.bytes).unwrap().decode_field().unwrap();
    assert!(
        f32_bits(&tile) == crop(&f32_bits(&whole), dims, 3, lo, hi),
        "the tile differs from the whole decode"
    );
}

#[test]
fn lfw_view_of_a_stream_decodes_one_view_and_matches_the_whole_decode() {
    let dir = std::env::temp_dir().join(format!("lfw-region-view-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let run = |args: &[&str]| {
        let o = common::lfw_cli(&dir, args, None);
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    run(&["synth", "planes", "--dims", "5,4,40,36", "-o", "p.npy"]);
    run(&["encode", "p.npy", "-o", "p.lfw"]);
    run(&["decode", "p.lfw", "-o", "back.npy"]);
    run(&["view", "p.lfw", "--at", "3,1", "-o", "s.png"]);
    run(&["view", "back.npy", "--at", "3,1", "-o", "f.png"]);
    let (s, f) = (
        std::fs::read(dir.join("s.png")).unwrap(),
        std::fs::read(dir.join("f.png")).unwrap(),
    );
    assert!(
        s == f,
        "the view decoded alone differs from the whole decode's"
    );
    // The whole grid of a stream, and a view outside the grid.
    run(&["view", "p.lfw", "-o", "grid/"]);
    assert_eq!(std::fs::read_dir(dir.join("grid")).unwrap().count(), 20);
    let o = common::lfw_cli(&dir, &["view", "p.lfw", "--at", "5,0", "-o", "x.png"], None);
    assert_eq!(o.status.code(), Some(2));
    assert!(!dir.join("x.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Rendering a stream renders what its whole decode renders, bit for bit,
/// whether the frame's footprint is decoded alone or the whole field.
#[test]
fn renders_of_a_stream_equal_renders_of_its_decode() {
    use lfw::render::render_u8;
    let lf = scene([9, 9, 64, 64], SampleType::U8);
    let enc = encode(
        &lf,
        &v2([Wavelet::Cdf53, Wavelet::Cdf97], Rate::Step(4.0), None),
    )
    .unwrap();
    let whole = Decoder::new(&enc.bytes).unwrap().decode_field().unwrap();
    let benches = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("formats/benches");
    let mut windowed = 0;
    for name in [
        "ball-lens",
        "perspective",
        "orbit",
        "two-lens",
        "glass-slab",
    ] {
        let b = lfw::optics::Bench::from_path(&benches.join(format!("{name}.toml")))
            .unwrap()
            .with_pixels(96, 80)
            .unwrap();
        let mut fr = b.frame().unwrap();
        for spread in [1.0, 3.0] {
            // A field spread over a wider ray space: the frame reads its middle only.
            let mut g = whole.geometry;
            g.lo.iter_mut().for_each(|v| *v *= spread);
            g.hi.iter_mut().for_each(|v| *v *= spread);
            fr.geometry = Some(g);
            let dec = Decoder::new(&enc.bytes).unwrap();
            let mut a = vec![0u8; 96 * 80 * 3];
            let mut w = a.clone();
            let sa = render_u8(&dec, &fr, &mut a).unwrap();
            let sw = render_u8(&whole, &fr, &mut w).unwrap();
            assert_eq!(sa, sw);
            assert!(a == w, "{name} x{spread}: the stream's render differs");
            // The footprint path decodes blocks one by one; the whole
            // decode leaves the block cache empty.
            if dec.blocks_decoded().unwrap().0 > 0 {
                windowed += 1;
            }
        }
    }
    assert!(
        windowed > 0,
        "no frame was rendered from its footprint alone"
    );
}
