//! Streaming input and progressive prefixes: the incremental decoder fed in
//! pieces of any size equals the whole-buffer decoder, every chunk-boundary
//! prefix renders, and short or bad input gives clear errors.
mod common;

use common::lfw_cli;
use glam::{DMat4, DVec4};
use lfw::decode::Decoder;
use lfw::field::LightField;
use lfw::optics::RayOp;
use lfw::render::{render_f32, Frame};
use lfw::stream::incremental::{read_from, IncrementalDecoder, Status};
use lfw::stream::{encode, EncodeOptions, Limits, Rate};
use lfw::Error;

/// Waves plus noise; the `d2` wave does not move with the view.
fn field(dims: [usize; 4], c: usize) -> LightField {
    common::waves_u8(
        dims,
        c,
        &common::Waves {
            seed: 0xfeed,
            mean: 128.0,
            a: 70.0,
            a_view: 0.5,
            a_freq: 0.5,
            b: 30.0,
            b_view: 0.0,
            b_freq: 0.35,
            noise: 15,
        },
    )
}

fn opts(rate: Rate) -> EncodeOptions {
    EncodeOptions {
        rate,
        chunk_nodes: 5,
        ..EncodeOptions::haar_tree()
    }
}

/// A pinhole at the centre of the sampling plane looking along +z: pixel
/// `u` on the image plane reads the ray through the plane's origin with
/// slope `u` (x' = 0, d' = u): the centre view of the field.
fn pinhole(w: usize, h: usize) -> Frame {
    let mut lin = DMat4::ZERO;
    lin.x_axis = DVec4::new(0.0, 0.0, 1.0, 0.0);
    lin.y_axis = DVec4::new(0.0, 0.0, 0.0, 1.0);
    let op = RayOp {
        lin,
        off: DVec4::ZERO,
    };
    Frame::new(op, w, h, 2.0 / h as f64)
}

fn all_queries(dims: [usize; 4], c: usize, mut q: impl FnMut([usize; 4], &mut [f32])) -> Vec<f32> {
    let mut out = Vec::new();
    let mut v = [0f32; 4];
    for a in 0..dims[0] {
        for b in 0..dims[1] {
            for x in 0..dims[2] {
                for y in 0..dims[3] {
                    q([a, b, x, y], &mut v);
                    out.extend_from_slice(&v[..c]);
                }
            }
        }
    }
    out
}

fn feed_in(bytes: &[u8], mut sizes: impl FnMut() -> usize) -> IncrementalDecoder {
    let mut dec = IncrementalDecoder::new(Limits::default());
    let mut p = 0;
    while p < bytes.len() {
        let n = sizes().clamp(1, bytes.len() - p);
        dec.feed(&bytes[p..p + n]).unwrap();
        p += n;
    }
    dec
}

#[test]
fn split_feeding_equals_the_whole_buffer() {
    for (rate, c, what) in [
        (Rate::Step(5.0), 3, "lossy rgb"),
        (Rate::Lossless, 3, "lossless rgb"),
        (Rate::Step(2.0), 1, "grey"),
    ] {
        let lf = field([3, 4, 8, 6], c);
        let enc = encode(&lf, &opts(rate)).unwrap();
        let whole = Decoder::new(&enc.bytes).unwrap();
        let d = lf.dims();
        let want = all_queries(d, c, |i, o| whole.query(i, o).unwrap());
        let idx = lfw::stream::reader::scan(&enc.bytes, &Limits::default(), false).unwrap();
        let chunk = (idx.bytes_used as usize - idx.header.len) / idx.chunks.len();
        let mut rng = common::Rng(9);
        let ways: Vec<(&str, IncrementalDecoder)> = vec![
            ("1-byte", feed_in(&enc.bytes, || 1)),
            ("random", feed_in(&enc.bytes, || 1 + rng.below(200))),
            ("chunk-sized", feed_in(&enc.bytes, || chunk)),
            ("whole", feed_in(&enc.bytes, || usize::MAX)),
            (
                "reader",
                read_from(&enc.bytes[..], None, Limits::default()).unwrap(),
            ),
        ];
        for (how, dec) in ways {
            assert_eq!(dec.status(), Status::Complete, "{what} {how}");
            assert_eq!(dec.chunks(), idx.chunks.len(), "{what} {how}");
            assert_eq!(dec.bytes_used(), enc.bytes.len() as u64);
            let v = dec.view().unwrap();
            let got = all_queries(d, c, |i, o| v.query(i, o).unwrap());
            assert_eq!(
                got.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                want.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                "{what}: {how}"
            );
            let f = v.decode_field().unwrap();
            assert_eq!(
                f.samples(),
                whole.decode_region([0; 4], d).unwrap().samples(),
                "{what}: {how}"
            );
            if rate == Rate::Lossless {
                assert_eq!(f.samples(), lf.samples(), "{what}: {how} lossless");
            }
        }
    }
}

#[test]
fn every_chunk_boundary_prefix_renders() {
    let lf = field([3, 3, 16, 16], 3);
    let enc = encode(&lf, &opts(Rate::Step(3.0))).unwrap();
    let idx = lfw::stream::reader::scan(&enc.bytes, &Limits::default(), false).unwrap();
    let frame = pinhole(16, 16);
    let mut full = vec![0f32; 16 * 16 * 3];
    let stats = render_f32(&lf, &frame, &mut full).unwrap();
    assert_eq!(stats.hits, 256, "the frame sees the whole centre view");
    let mut dec = IncrementalDecoder::new(Limits::default());
    let mut fed = 0usize;
    let mut last_err = f64::INFINITY;
    let mut errors = Vec::new();
    for (k, ch) in idx.chunks.iter().enumerate() {
        let end = ch.end() as usize;
        let done = dec.feed(&enc.bytes[fed..end]).unwrap();
        fed = end;
        assert_eq!(done, 1, "chunk {k}: one chunk completes per boundary");
        let view = dec.view().unwrap();
        let mut img = vec![0f32; 16 * 16 * 3];
        render_f32(&view, &frame, &mut img).unwrap();
        // The same prefix through the whole-buffer decoder renders the same image.
        let mem = Decoder::new(&enc.bytes[..end]).unwrap();
        let mut img2 = vec![0f32; 16 * 16 * 3];
        render_f32(&mem, &frame, &mut img2).unwrap();
        assert_eq!(img, img2, "prefix {end}");
        let mse = img
            .iter()
            .zip(&full)
            .map(|(a, b)| ((a - b) as f64).powi(2))
            .sum::<f64>()
            / img.len() as f64;
        errors.push((ch.header.level, mse));
        last_err = mse;
    }
    // Once every chunk is in, the render is the lossy full-stream one.
    assert!(dec.is_complete());
    assert!(last_err.is_finite());
    // The full stream's field is within the bound its coefficient errors
    // set: each coded channel below its step `Δ_c / w_min` per coefficient,
    // Haar synthesis orthogonal with norms <= 1 (lfw §3.3), then at most
    // the squared Frobenius norm of the inverse YCbCr matrix (lfw §3.2:
    // 1.402, 0.344136, 0.714136, 1.772 and three ones) over 3 channels.
    let v = Decoder::new(&enc.bytes).unwrap().decode_values().unwrap();
    let field_mse = v
        .iter()
        .enumerate()
        .map(|(i, &x)| (x as f64 - lf.samples().get(i) as f64).powi(2))
        .sum::<f64>()
        / v.len() as f64;
    let w = lfw::quant::subband_weights(lf.dims(), [lfw::transform::Wavelet::Haar; 2]);
    let w_min = w[1..].iter().flatten().fold(1f32, |a, &b| a.min(b)) as f64;
    let f2 = 3.0 + 1.402f64.powi(2) + 0.344136f64.powi(2) + 0.714136f64.powi(2) + 1.772f64.powi(2);
    let bound: f64 = enc
        .stats
        .steps
        .iter()
        .map(|&d| (d as f64 / w_min).powi(2))
        .sum::<f64>()
        * f2
        / 3.0;
    assert!(field_mse < bound, "field mse {field_mse}, bound {bound}");
    // At level boundaries the error shrinks (breadth-first order, lfw §4.3).
    let mut by_level: Vec<(usize, f64)> = Vec::new();
    for (k, &(l, e)) in errors.iter().enumerate() {
        if !matches!(errors.get(k + 1), Some(&(nl, _)) if nl == l) {
            by_level.push((l, e));
        }
    }
    for w in by_level.windows(2) {
        assert!(w[1].1 <= w[0].1 + 1e-9, "level ends {by_level:?}");
    }
    assert!(by_level.first().unwrap().1 > 10.0 * by_level.last().unwrap().1.max(0.1));
}

#[test]
fn short_and_bad_input_gives_clear_errors() {
    let lf = field([2, 3, 4, 4], 3);
    let enc = encode(&lf, &opts(Rate::Step(4.0))).unwrap();
    let idx = lfw::stream::reader::scan(&enc.bytes, &Limits::default(), false).unwrap();
    let hlen = idx.header.len;
    // The header alone, byte by byte: no error while it arrives, and a
    // clear truncation error from view() until it is complete.
    let mut dec = IncrementalDecoder::new(Limits::default());
    for k in 0..hlen {
        assert!(matches!(dec.status(), Status::NeedHeader(_)));
        match dec.view() {
            Err(Error::Truncated {
                needed, available, ..
            }) => {
                assert_eq!(available, k as u64);
                assert!(needed > k as u64);
            }
            other => panic!("prefix {k}: {other:?}"),
        }
        dec.feed(&enc.bytes[k..k + 1]).unwrap();
    }
    assert_eq!(dec.status(), Status::Partial { chunks: 0 });
    // Header only: queries answer the mid-grey nothing-decoded value.
    let mut v = [0f32; 3];
    dec.view().unwrap().query([0, 0, 0, 0], &mut v).unwrap();
    let mem = Decoder::new(&enc.bytes[..hlen]).unwrap();
    let mut w = [0f32; 3];
    mem.query([0, 0, 0, 0], &mut w).unwrap();
    assert_eq!(v, w);
    // Not a stream at all.
    let mut junk = IncrementalDecoder::new(Limits::default());
    assert!(matches!(
        junk.feed(b"GIF89a, not an lfw stream"),
        Err(Error::Format { .. })
    ));
    assert!(junk.feed(b"more").is_err(), "a failed decoder stays failed");
    // A damaged payload fails at the chunk, keeping what came before.
    let mut bad = enc.bytes.clone();
    let second = idx.chunks[1];
    bad[second.payload_range().start] ^= 0x10;
    let mut dec = IncrementalDecoder::new(Limits::default());
    let r = dec.feed(&bad);
    assert!(
        matches!(r, Err(Error::Checksum { offset, .. }) if offset == second.offset),
        "{r:?}"
    );
    assert_eq!(dec.chunks(), 1);
    assert!(dec.view().is_ok());
    // Bytes after the end of the stream.
    let mut dec = IncrementalDecoder::new(Limits::default());
    dec.feed(&enc.bytes).unwrap();
    assert!(matches!(dec.feed(b"x"), Err(Error::Format { .. })));
    let mut long = enc.bytes.clone();
    long.extend_from_slice(&[0u8; 100]);
    assert!(IncrementalDecoder::new(Limits::default())
        .feed(&long)
        .is_err());
    // A reader stopped at N bytes reads no further.
    let n = idx.chunks[2].end();
    let dec = read_from(&enc.bytes[..], Some(n), Limits::default()).unwrap();
    assert_eq!(dec.received(), n);
    assert_eq!(dec.chunks(), 3);
    // Random garbage in random pieces never panics.
    let mut rng = common::Rng(77);
    for _ in 0..200 {
        let mut b = enc.bytes.clone();
        for _ in 0..1 + rng.below(4) {
            let i = rng.below(b.len());
            b[i] ^= 1 << rng.below(8);
        }
        let cut = rng.below(b.len() + 1);
        let mut dec = IncrementalDecoder::new(Limits::tight());
        let mut p = 0;
        while p < cut {
            let n = (1 + rng.below(64)).min(cut - p);
            if dec.feed(&b[p..p + n]).is_err() {
                break;
            }
            p += n;
        }
        if let Ok(v) = dec.view() {
            let mut o = [0f32; 4];
            let _ = v.query([1, 2, 3, 3], &mut o);
        }
    }
}

/// The real-data figure of issue 6: PSNR of a prefix of N bytes against a
/// separate encode of the same field whose whole stream is at most N bytes.
/// Prints the table; run with
/// `cargo test --release --test progressive -- --ignored --nocapture prefix_quality`.
#[test]
#[ignore]
fn prefix_quality_against_reencodes_on_hci_antinous() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let Some(dir) = [
        "../shared/data/hci-antinous",
        "../../shared/data/hci-antinous",
    ]
    .iter()
    .map(|p| root.join(p))
    .find(|p| p.is_dir()) else {
        eprintln!("skipping: ../shared/data/hci-antinous is absent");
        return;
    };
    let lf = lfw::field::open(dir.to_str().unwrap()).unwrap();
    let step: f32 = std::env::var("LFW_STEP")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2.0);
    let full = encode(
        &lf,
        &EncodeOptions {
            rate: Rate::Step(step),
            ..EncodeOptions::haar_tree()
        },
    )
    .unwrap();
    let total = full.bytes.len();
    let samples: usize = lf.dims().iter().product();
    println!(
        "hci-antinous {:?}, full stream step {step}: {total} bytes, {:.4} bpp",
        lf.dims(),
        8.0 * total as f64 / samples as f64
    );
    println!("| prefix | bytes | bpp | PSNR prefix (dB) | re-encode bytes | re-encode step | PSNR re-encode (dB) | gap (dB) |");
    println!("|---|---|---|---|---|---|---|---|");
    for f in [0.01, 0.02, 0.05, 0.10, 0.25, 0.50, 1.0] {
        let n = ((total as f64 * f).ceil() as usize).min(total);
        let dec = Decoder::new(&full.bytes[..n]).unwrap();
        let p = lfw::metrics::compare(&lf, &dec.decode_field().unwrap())
            .unwrap()
            .psnr_rgb;
        let bpp = 8.0 * n as f64 / samples as f64;
        let re = encode(
            &lf,
            &EncodeOptions {
                rate: Rate::Bpp(bpp),
                ..EncodeOptions::haar_tree()
            },
        )
        .unwrap();
        let q = lfw::metrics::compare(
            &lf,
            &Decoder::new(&re.bytes).unwrap().decode_field().unwrap(),
        )
        .unwrap()
        .psnr_rgb;
        println!(
            "| {:.0}% | {n} | {bpp:.4} | {p:.2} | {} | {:.2} | {q:.2} | {:.2} |",
            f * 100.0,
            re.bytes.len(),
            re.stats.step,
            q - p
        );
        if f == 1.0 {
            // The whole stream and a re-encode to its own size are the same encode, near enough.
            assert!(
                (q - p).abs() < 0.5,
                "full stream {p} dB vs re-encode {q} dB"
            );
        }
    }
}

fn ok(o: &std::process::Output) {
    assert!(
        o.status.success(),
        "lfw failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Encodes a small paper scene with `wavelet` into `dir/s.lfw`; returns its bytes.
fn cli_stream(dir: &std::path::Path, wavelet: &str) -> Vec<u8> {
    ok(&lfw_cli(
        dir,
        &[
            "encode",
            "synth:paper@8,8,32,32",
            "-o",
            "s.lfw",
            "--step",
            "4",
            "--wavelet",
            wavelet,
            "--coder",
            "range",
        ],
        None,
    ));
    std::fs::read(dir.join("s.lfw")).unwrap()
}

const BENCH: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/formats/benches/perspective.toml"
);

#[test]
fn cli_render_fraction_one_and_stdin_equal_the_file_render() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let bytes = cli_stream(dir, "haar");
    let render = |src: &str, out: &str, extra: &[&str], stdin: Option<&[u8]>| {
        let mut a = vec![
            "render", src, "--bench", BENCH, "--size", "48x32", "-o", out,
        ];
        a.extend_from_slice(extra);
        ok(&lfw_cli(dir, &a, stdin));
        std::fs::read(dir.join(out)).unwrap()
    };
    let full = render("s.lfw", "full.png", &[], None);
    assert_eq!(
        render("s.lfw", "f1.png", &["--fraction", "1.0"], None),
        full
    );
    assert_eq!(render("-", "stdin.png", &[], Some(&bytes)), full);
    // A prefix: --fraction F is --bytes ceil(F * len), from a file or a pipe,
    // and it is a different (coarser) picture.
    let n = (bytes.len() as f64 * 0.05).ceil() as usize;
    let ns = n.to_string();
    let part = render("s.lfw", "f05.png", &["--fraction", "0.05"], None);
    assert_eq!(render("s.lfw", "b05.png", &["--bytes", &ns], None), part);
    assert_eq!(
        render("-", "s05.png", &["--bytes", &ns], Some(&bytes)),
        part
    );
    assert_ne!(part, full);
    // The rest of the stream on the pipe is not needed for the prefix.
    assert_eq!(
        render("-", "s05b.png", &["--bytes", &ns], Some(&bytes[..n])),
        part
    );
}

#[test]
fn cli_render_of_a_cdf_stream_from_stdin_equals_the_file_render() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let bytes = cli_stream(dir, "cdf53");
    let render = |src: &str, out: &str, stdin: Option<&[u8]>| {
        let a = ["render", src, "--bench", BENCH, "--size", "8x6", "-o", out];
        ok(&lfw_cli(dir, &a, stdin));
        std::fs::read(dir.join(out)).unwrap()
    };
    assert_eq!(
        render("-", "a.png", Some(&bytes)),
        render("s.lfw", "b.png", None)
    );
}

#[test]
fn cli_decode_from_stdin_and_prefix_flags() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let bytes = cli_stream(dir, "haar");
    let decode = |src: &str, out: &str, extra: &[&str], stdin: Option<&[u8]>| {
        let mut a = vec!["decode", src, "-o", out];
        a.extend_from_slice(extra);
        ok(&lfw_cli(dir, &a, stdin));
        std::fs::read(dir.join(out)).unwrap()
    };
    let full = decode("s.lfw", "full.npy", &[], None);
    assert_eq!(decode("-", "stdin.npy", &[], Some(&bytes)), full);
    assert_eq!(decode("s.lfw", "f1.npy", &["--fraction", "1"], None), full);
    let n = ((bytes.len() as f64) * 0.3).ceil().to_string();
    let part = decode("s.lfw", "f3.npy", &["--fraction", "0.3"], None);
    assert_eq!(decode("s.lfw", "b3.npy", &["--bytes", &n], None), part);
    assert_eq!(decode("-", "s3.npy", &["--bytes", &n], Some(&bytes)), part);
    assert_ne!(part, full);
    // Bad prefix options: exit code 2 and a one-line reason.
    for (args, stdin, why) in [
        (
            vec!["decode", "-", "-o", "x.npy", "--fraction", "0.5"],
            Some(&bytes[..]),
            "--fraction needs a file",
        ),
        (
            vec!["decode", "s.lfw", "-o", "x.npy", "--fraction", "0"],
            None,
            "must be in (0, 1]",
        ),
        (
            vec![
                "render",
                "s.lfw",
                "--bench",
                BENCH,
                "-o",
                "x.png",
                "--fraction",
                "1.5",
            ],
            None,
            "must be in (0, 1]",
        ),
        (
            vec![
                "render",
                "synth:constant",
                "--bench",
                BENCH,
                "-o",
                "x.png",
                "--bytes",
                "10",
            ],
            None,
            "apply to a .lfw source only",
        ),
    ] {
        let o = lfw_cli(dir, &args, stdin);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(why), "{args:?}: {err}");
    }
    let o = lfw_cli(
        dir,
        &[
            "decode",
            "s.lfw",
            "-o",
            "x.npy",
            "--bytes",
            "9",
            "--fraction",
            "0.5",
        ],
        None,
    );
    assert!(!o.status.success(), "--bytes and --fraction together");
    // A header cut short on stdin: a clear error, not a panic.
    let o = lfw_cli(dir, &["decode", "-", "-o", "x.npy"], Some(&bytes[..10]));
    assert_eq!(o.status.code(), Some(2));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
}
