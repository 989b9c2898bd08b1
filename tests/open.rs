//! `lfw::open`, the front door for files: over a memory map it gives the
//! same bits as the in-memory [`Decoder`] for every stream version and
//! mode (queries, batches, regions, whole decodes and renders), and it
//! leaves a version 2 stream's blocks undecoded until they are needed.

mod common;

use lfw::field::{LightField, RaySource, SampleType, Samples};
use lfw::stream::{encode, EncodeOptions, Rate};
use lfw::transform::Wavelet;
use lfw::{Decoder, Opened};

fn bits(lf: &LightField) -> Vec<u32> {
    match lf.samples() {
        Samples::U8(v) => v.iter().map(|&x| x as u32).collect(),
        Samples::U16(v) => v.iter().map(|&x| x as u32).collect(),
        Samples::F32(v) => v.iter().map(|x| x.to_bits()).collect(),
    }
}

fn scene(dims: [usize; 4]) -> LightField {
    lfw::synth::generate("planes", Some(dims), 0, SampleType::U8, &|_| {}).unwrap()
}

/// Opens `bytes` from a file and checks every door against `Decoder::new`.
fn check(dir: &std::path::Path, name: &str, bytes: &[u8], chunked: bool) {
    let path = dir.join(format!("{name}.lfw"));
    std::fs::write(&path, bytes).unwrap();
    let opened = lfw::open(&path).unwrap();
    assert_eq!(
        matches!(opened, Opened::Chunks(_)),
        chunked,
        "{name}: the wrong decoder was chosen"
    );
    let mem = Decoder::new(bytes).unwrap();
    assert_eq!(opened.header(), mem.header());
    let (d, c) = (mem.header().dims, mem.header().channels);
    // Queries first, on a fresh door: nothing decoded before them.
    let mut rng = common::Rng(11);
    let idx: Vec<[usize; 4]> = (0..150)
        .map(|_| std::array::from_fn(|k| rng.below(d[k])))
        .collect();
    let (mut a, mut b) = (vec![0f32; c], vec![0f32; c]);
    for &i in &idx {
        match (opened.query(i, &mut a), mem.query(i, &mut b)) {
            (Ok(()), Ok(())) => assert!(
                a.iter()
                    .map(|v| v.to_bits())
                    .eq(b.iter().map(|v| v.to_bits())),
                "{name}: query {i:?}: {a:?} against {b:?}"
            ),
            (Err(_), Err(_)) => {}
            (x, y) => panic!("{name}: query {i:?}: {x:?} against {y:?}"),
        }
    }
    let (mut ba, mut bb) = (vec![0f32; c * idx.len()], vec![0f32; c * idx.len()]);
    if opened.query_batch(&idx, &mut ba).is_ok() {
        mem.query_batch(&idx, &mut bb).unwrap();
        assert!(ba == bb, "{name}: query batches differ");
    }
    let (lo, hi) = ([d[0] / 2, 0, d[2] / 3, 1], [d[0], d[1], d[2], d[3] - 1]);
    match (opened.decode_region(lo, hi), mem.decode_region(lo, hi)) {
        (Ok(ra), Ok(rb)) => assert!(bits(&ra) == bits(&rb), "{name}: regions differ"),
        // Version 1 streams with CDF axes have no region decode.
        (Err(_), Err(_)) => assert!(!mem.header().embedded() && !chunked, "{name}"),
        (x, y) => panic!("{name}: regions: {:?} against {:?}", x.err(), y.err()),
    }
    let (fa, fb) = (opened.decode_field().unwrap(), mem.decode_field().unwrap());
    assert_eq!(fa.dims(), d);
    if chunked && fb.sample_type() == SampleType::F32 {
        // The chunk reader sums each sample's chain (eqs. 21-22), the
        // in-memory whole decode runs the inverse pyramid: f32 rounding apart.
        let (Samples::F32(x), Samples::F32(y)) = (fa.samples(), fb.samples()) else {
            panic!("{name}: sample types differ");
        };
        let worst = x
            .iter()
            .zip(y)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(worst <= 1e-5, "{name}: whole decodes differ by {worst}");
    } else {
        assert!(bits(&fa) == bits(&fb), "{name}: whole decodes differ");
    }
    assert_eq!(RaySource::dims(&opened), d);
    assert_eq!(opened.channels(), c);
}

#[test]
fn every_door_gives_the_same_bits_in_every_mode() {
    use Wavelet::*;
    let dir = std::env::temp_dir().join(format!("lfw-open-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let lf = scene([5, 4, 40, 36]);
    let v2 = |wavelets, rate| EncodeOptions {
        wavelets,
        rate,
        ..EncodeOptions::default()
    };
    for (name, o) in [
        ("default", v2([Cdf53, Cdf97], Rate::Step(6.0))),
        ("lossless", v2([Cdf53, Cdf53], Rate::Lossless)),
        ("v2-haar", v2([Haar, Haar], Rate::Step(6.0))),
    ] {
        let enc = encode(&lf, &o).unwrap();
        let h = Decoder::new(&enc.bytes).unwrap().header().clone();
        assert!(h.embedded(), "{name} writes version 2");
        check(&dir, name, &enc.bytes, false);
        check(
            &dir,
            &format!("{name}-prefix"),
            &enc.bytes[..enc.bytes.len() / 3],
            false,
        );
    }
    // Version 1: single-layer Haar streams go to the chunk-lazy reader,
    // the others are decoded whole when opened.
    for case in common::cases() {
        check(&dir, case.name, &case.bytes, case.haar);
    }
    let layered = EncodeOptions {
        layers: 3,
        ..common::opts(Rate::Quality(60), [Haar, Haar])
    };
    let enc = encode(&common::field_u8([4, 4, 8, 8], 3, 9), &layered).unwrap();
    check(&dir, "layered", &enc.bytes, false);
    // Errors, not panics: a missing file, an empty one, a foreign one.
    assert!(lfw::open(dir.join("missing.lfw")).is_err());
    std::fs::write(dir.join("empty.lfw"), b"").unwrap();
    assert!(lfw::open(dir.join("empty.lfw")).is_err());
    std::fs::write(dir.join("png.lfw"), b"\x89PNG\r\n\x1a\n0000000000000000").unwrap();
    assert!(lfw::open(dir.join("png.lfw")).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_mapped_default_stream_decodes_blocks_on_demand_and_renders_the_same() {
    use lfw::render::render_u8;
    let dir = std::env::temp_dir().join(format!("lfw-open-render-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let lf = scene([5, 5, 192, 160]);
    let enc = encode(&lf, &EncodeOptions::default()).unwrap();
    let path = dir.join("s.lfw");
    std::fs::write(&path, &enc.bytes).unwrap();
    let opened = lfw::open(&path).unwrap();
    let Opened::Decoder(dec) = &opened else {
        panic!("a version 2 stream opened with the chunk reader");
    };
    let (none, all) = dec.blocks_decoded().unwrap();
    assert_eq!(none, 0, "opening decoded blocks");
    let mut v = [0f32; 3];
    opened.query([4, 4, 10, 10], &mut v).unwrap();
    let (one, _) = dec.blocks_decoded().unwrap();
    assert!(
        one > 0 && one * 2 < all,
        "one query decoded {one} of {all} blocks"
    );
    // A frame through the map equals the frame of the whole decode.
    let whole = Decoder::new(&enc.bytes).unwrap().decode_field().unwrap();
    let benches = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("formats/benches");
    let b = lfw::optics::Bench::from_path(&benches.join("ball-lens.toml"))
        .unwrap()
        .with_pixels(64, 48)
        .unwrap();
    let fr = b.frame().unwrap();
    let (mut a, mut w) = (vec![0u8; 64 * 48 * 3], vec![0u8; 64 * 48 * 3]);
    let sa = render_u8(&opened, &fr, &mut a).unwrap();
    let sw = render_u8(&whole, &fr, &mut w).unwrap();
    assert_eq!(sa, sw);
    assert!(a == w, "the mapped stream's render differs");
    let _ = std::fs::remove_dir_all(&dir);
}
