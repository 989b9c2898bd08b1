//! Replays, in plain `cargo test`, every input the fuzzers found a bug with
//! (`tests/regressions/<target>/*`) and the committed seeds
//! (`fuzz/seeds/<target>/*`), through the same target bodies the fuzzers
//! run (`fuzz/bodies/`). A panic here is a regression.

#[path = "../fuzz/bodies/bench_file.rs"]
mod bench_file;
#[path = "../fuzz/bodies/chunk_index.rs"]
mod chunk_index;
#[path = "../fuzz/bodies/decode.rs"]
mod decode;
#[path = "../fuzz/bodies/embedded.rs"]
mod embedded;
#[path = "../fuzz/bodies/import.rs"]
mod import;
#[path = "../fuzz/bodies/map_frames.rs"]
mod map_frames;
#[path = "../fuzz/bodies/roundtrip.rs"]
mod roundtrip;
#[path = "../fuzz/bodies/split.rs"]
mod split;
#[path = "../fuzz/bodies/transform.rs"]
mod transform;

use std::path::Path;

/// Runs `body` on every file of `tests/regressions/<target>` and
/// `fuzz/seeds/<target>`; returns how many there were.
fn replay(target: &str, body: fn(&[u8])) -> usize {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut n = 0;
    for dir in [
        root.join("tests/regressions").join(target),
        root.join("fuzz/seeds").join(target),
    ] {
        let Ok(rd) = std::fs::read_dir(&dir) else {
            continue;
        };
        let mut files: Vec<_> = rd
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.is_file())
            .collect();
        files.sort();
        for f in files {
            let data = std::fs::read(&f).unwrap();
            let r = std::panic::catch_unwind(|| body(&data));
            assert!(r.is_ok(), "fuzz target {target} panics on {}", f.display());
            n += 1;
        }
    }
    eprintln!("fuzz regressions: {target}: {n} inputs replayed");
    n
}

#[test]
fn decode_inputs() {
    assert!(replay("decode", decode::run) > 0);
}

/// Map frames: real ones (from the encoder), their every prefix and
/// single-byte damage, and a spread of grids over arbitrary bytes.
#[test]
fn map_frame_inputs() {
    let n = replay("map_frames", map_frames::run);
    let (rows, cols) = (9usize, 13usize);
    let v: Vec<i8> = (0..rows * cols)
        .map(|i| ((i / cols) as i32 * 3 - (i % cols) as i32 + (i % 5) as i32) as i8)
        .collect();
    let frame = lfw::stream::mapcode::encode_values([&v, &v], rows, cols);
    let mut input = vec![(rows - 1) as u8, (cols - 1) as u8];
    input.extend_from_slice(&frame);
    for cut in 2..=input.len() {
        map_frames::run(&input[..cut]);
    }
    for i in 2..input.len() {
        for bit in [1u8, 0x80] {
            let mut d = input.clone();
            d[i] ^= bit;
            map_frames::run(&d);
        }
    }
    for r in 0..16u8 {
        let junk: Vec<u8> = (0..64u32).map(|j| (j * 97 + r as u32 * 31) as u8).collect();
        map_frames::run(&[[r, 15 - r].as_slice(), &junk].concat());
    }
    eprintln!("map frames: {n} seeds, {} cuts", input.len() - 1);
}

#[test]
fn embedded_inputs() {
    assert!(replay("embedded", embedded::run) > 0);
}

/// Every single edit of each kind at a spread of places: the embedded
/// target's space, walked deterministically.
#[test]
fn embedded_edit_sweep() {
    for pick in 0..3u8 {
        for op in 0..5u8 {
            for at in (0..2000u16).step_by(7) {
                for v in [0u8, 1, 7, 200] {
                    let a = at.to_le_bytes();
                    embedded::run(&[pick, op, a[0], a[1], v]);
                }
            }
        }
    }
}

#[test]
fn chunk_index_inputs() {
    assert!(replay("chunk_index", chunk_index::run) > 0);
}

/// Every single edit of each kind at a spread of places over the three
/// streams of the chunk-index target, walked deterministically.
#[test]
fn chunk_index_edit_sweep() {
    for pick in 0..3u8 {
        for op in 0..7u8 {
            for at in (0..1500u16).step_by(11) {
                for v in [0u8, 1, 13, 200] {
                    let a = at.to_le_bytes();
                    chunk_index::run(&[pick, op, a[0], a[1], v]);
                }
            }
        }
    }
}

#[test]
fn import_inputs() {
    assert!(replay("import", import::run) > 0);
}

#[test]
fn roundtrip_inputs() {
    assert!(replay("roundtrip", roundtrip::run) > 0);
}

#[test]
fn transform_inputs() {
    assert!(replay("transform", transform::run) > 0);
}

#[test]
fn bench_file_inputs() {
    assert!(replay("bench_file", bench_file::run) > 0);
}

#[test]
fn split_inputs() {
    assert!(replay("split", split::run) > 0);
}

/// Writes the committed seeds (`fuzz/seeds/<target>/`) from real small
/// streams and hand-written benches. Run on purpose:
/// `cargo test --test fuzz_regressions -- --ignored generate_seeds`.
#[test]
#[ignore = "writes fuzz/seeds/; run on purpose"]
fn generate_seeds() {
    use lfw::field::{LightField, Samples};
    use lfw::stream::{encode, EncodeOptions, Rate};
    use lfw::transform::Wavelet;
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds");
    let write = |target: &str, name: &str, data: &[u8]| {
        let d = root.join(target);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join(name), data).unwrap();
    };
    // decode: mode byte (strict / salvage) + a real stream, incl. a 1-sample one.
    type Spec = (&'static str, [usize; 4], usize, Rate, [Wavelet; 2]);
    let fields: [Spec; 5] = [
        (
            "haar-q50",
            [2, 2, 4, 4],
            3,
            Rate::Quality(50),
            [Wavelet::Haar; 2],
        ),
        (
            "lossless",
            [2, 3, 4, 5],
            1,
            Rate::Lossless,
            [Wavelet::Haar; 2],
        ),
        (
            "cdf53",
            [2, 2, 4, 6],
            1,
            Rate::Quality(70),
            [Wavelet::Cdf53; 2],
        ),
        (
            "cdf97",
            [2, 2, 4, 4],
            2,
            Rate::Quality(70),
            [Wavelet::Cdf97; 2],
        ),
        (
            "one-sample",
            [1, 1, 1, 1],
            4,
            Rate::Lossless,
            [Wavelet::Haar; 2],
        ),
    ];
    for (i, (name, dims, c, rate, wavelets)) in fields.into_iter().enumerate() {
        let n = dims.iter().product::<usize>() * c;
        let v: Vec<u8> = (0..n).map(|j| ((j * 37 + i * 11) % 251) as u8).collect();
        let lf = LightField::new(dims, c, Samples::U8(v)).unwrap();
        let opts = EncodeOptions {
            rate,
            wavelets,
            chunk_nodes: 3,
            ..EncodeOptions::haar_tree()
        };
        let bytes = encode(&lf, &opts).unwrap().bytes;
        // split: piece sizes (one piece; 1, 7, 64 bytes in turn; 1 byte
        // with empty feeds between) + the same stream.
        for (tag, head) in [
            ("whole", &[0u8][..]),
            ("1-7-64", &[3, 1, 7, 64][..]),
            ("bytes", &[2, 0, 1][..]),
        ] {
            write(
                "split",
                &format!("{name}-{tag}.bin"),
                &[head, &bytes].concat(),
            );
        }
        for mode in [0u8, 1] {
            write(
                "decode",
                &format!("{name}-{mode}.bin"),
                &[&[mode][..], &bytes].concat(),
            );
        }
    }
    // roundtrip: 6 setting bytes (dims, channels, wavelets/mode), then samples.
    for (name, head) in [
        ("haar-lossless", [1u8, 2, 3, 3, 2, 0x87]),
        ("cdf53-lossless-u16", [2, 1, 3, 5, 0, 0xca]),
        ("haar-lossy", [3, 3, 1, 1, 2, 0x00]),
        ("cdf97-lossy", [1, 1, 5, 5, 0, 0x08]),
    ] {
        let body: Vec<u8> = (0..300u32).map(|j| (j * 89 % 256) as u8).collect();
        write(
            "roundtrip",
            &format!("{name}.bin"),
            &[&head[..], &body].concat(),
        );
    }
    // transform: dims, 4 wavelets, then samples.
    for (name, head) in [
        ("haar", [3u8, 4, 5, 6, 0, 0, 0, 0]),
        ("mixed", [7, 1, 8, 2, 0, 1, 2, 1]),
        ("odd97", [4, 6, 10, 2, 2, 2, 2, 2]),
    ] {
        let body: Vec<u8> = (0..200u32).map(|j| (j * 131 % 256) as u8).collect();
        write(
            "transform",
            &format!("{name}.bin"),
            &[&head[..], &body].concat(),
        );
    }
    // chunk_index: a pick byte, then 4-byte edits (op, offset, value).
    for (name, data) in [
        ("intact", &[0u8][..]),
        ("flip", &[0, 0, 90, 0, 3][..]),
        ("delete", &[0, 2, 120, 0, 0][..]),
        ("zero-zstd", &[1, 1, 80, 0, 200][..]),
        ("appended", &[0, 5, 0, 0, 1][..]),
        ("layered-gap", &[2, 2, 100, 0, 31, 4, 10, 0, 60][..]),
    ] {
        write("chunk_index", &format!("{name}.bin"), data);
    }
    // import: 0 + a .npy; 1 (or 3: a 1 x 2 grid) + a PNG, incl. a claim
    // of 20000 x 20000 gray pixels in a few bytes.
    let lf = LightField::new([1, 2, 3, 4], 3, Samples::U8((0..72).collect())).unwrap();
    let mut npy = Vec::new();
    lfw::field::npy::write(&lf, &mut npy).unwrap();
    write("import", "u8.npy.bin", &[&[0u8][..], &npy].concat());
    let png = |w: u32, h: u32, ct: image::ExtendedColorType, data: &[u8]| {
        use image::ImageEncoder;
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(data, w, h, ct)
            .unwrap();
        out
    };
    let gray = png(4, 3, image::ExtendedColorType::L8, &[7; 12]);
    write("import", "gray.png.bin", &[&[1u8][..], &gray].concat());
    write("import", "gray-pair.png.bin", &[&[3u8][..], &gray].concat());
    let rgb16 = png(2, 2, image::ExtendedColorType::Rgb16, &[9; 24]);
    write("import", "rgb16.png.bin", &[&[1u8][..], &rgb16].concat());
    let mut bomb = png(1, 1, image::ExtendedColorType::L8, &[0]);
    // IHDR's width and height (bytes 16..24) rewritten, CRC and all.
    bomb[16..24].copy_from_slice(&[0, 0, 0x4e, 0x20, 0, 0, 0x4e, 0x20]);
    let crc = crc32fast::hash(&bomb[12..29]);
    bomb[29..33].copy_from_slice(&crc.to_be_bytes());
    write("import", "bomb.png.bin", &[&[3u8][..], &bomb].concat());
    // bench_file: benches in the format of src/optics/bench.rs.
    write(
        "bench_file",
        "perspective.toml",
        b"[camera]\npixels = [64, 48]\nheight = 1.0\n\n[[element]]\ntype = \"lens\"\nf = 1.0\n\n[[element]]\ntype = \"transport\"\nv = [0, 0, 3.0]\n",
    );
    write(
        "bench_file",
        "everything.toml",
        b"[camera]\npixels = [8, 8]\nheight = 0.5\n\n[sampling]\naa = \"bilinear\"\naperture = 0.1\naperture_samples = 4\nbackground = [0, 0.5, 1]\n\n[field]\nlo = [-1, -1, -1, -1]\nhi = [1, 1, 1, 1]\n\n[[element]]\ntype = \"rotate\"\naxis = 1\ndegrees = 10.0\n\n[[element]]\ntype = \"planar\"\nn1 = 1.0\nn2 = 1.5\n\n[[element]]\ntype = \"curved\"\nn1 = 1.5\nn2 = 1.0\nr = -2.0\n\n[[element]]\ntype = \"transport\"\nv = [0.1, 0, 1.0]\n",
    );
}
