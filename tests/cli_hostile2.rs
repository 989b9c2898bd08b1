//! Hostile input, round two (issue 17): unbounded reads of pipes and
//! devices, allocations sized by a header or by the user, damaged streams
//! through the renderers, `--force` on what is not a regular file or is an
//! input, and the smaller cases. Every refusal is one line on stderr and
//! exit code 2, never an abort, a hang or a silent success.

mod common;

use common::{field_u8, lfw_cli};
use lfw::field::{LightField, Samples};
use lfw::stream::{encode, EncodeOptions, Header, Limits, Rate};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The bench of the tests: a small perspective camera.
const BENCH: &str = "\
[camera]
pixels = [16, 16]
height = 1.0

[[element]]
type = \"transport\"
v = [0, 0, 2.0]
";

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit code 2 and exactly one line on stderr that contains every one of `words`.
#[track_caller]
fn refused(o: &Output, words: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "exit code: {e}");
    assert_eq!(e.trim_end().lines().count(), 1, "one-line message: {e}");
    for w in words {
        assert!(e.contains(w), "'{w}' missing from: {e}");
    }
}

/// Runs `lfw args` in `dir` with `stdin` read from the file `input`
/// (a device such as `/dev/zero`), killed after 60 s: a command that reads
/// its input without end fails the test instead of hanging it.
fn lfw_from(dir: &Path, args: &[&str], input: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_lfw"))
        .current_dir(dir)
        .args(args)
        .stdin(std::fs::File::open(input).unwrap())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("lfw {args:?} < {input}: still reading after 60 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// A small real stream (Haar, several chunks) and the field's `.npy`.
fn small_stream(dir: &Path) -> (String, Vec<u8>) {
    let lf = field_u8([4, 4, 16, 16], 3, 7);
    let opts = EncodeOptions {
        rate: Rate::Quality(60),
        chunk_nodes: 6,
        ..EncodeOptions::haar_tree()
    };
    let bytes = encode(&lf, &opts).unwrap().bytes;
    let p = dir.join("small.lfw");
    std::fs::write(&p, &bytes).unwrap();
    (p.to_string_lossy().into_owned(), bytes)
}

fn write_bench(dir: &Path, text: &str) -> String {
    let p = dir.join("cam.toml");
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

/// A valid header (CRC and all) for `dims` x `channels`, as a stream
/// prefix that holds no chunk: every check passes, the sizes are a claim.
fn forged_header(dims: [usize; 4], channels: usize) -> Vec<u8> {
    let lf = field_u8([2, 2, 4, 4], channels, 3);
    let bytes = encode(&lf, &EncodeOptions::haar_tree()).unwrap().bytes;
    let mut h = Header::parse(&bytes, &Limits::default()).unwrap();
    h.dims = dims;
    h.channels = channels;
    h.levels = lfw::tree::Layout::new(dims).levels();
    h.total_nodes = 1;
    h.total_chunks = 1;
    let out = h.to_bytes();
    // The forged header is one the reader accepts.
    let back = Header::parse(&out, &Limits::default()).unwrap();
    assert_eq!(back.dims, dims);
    out
}

// ---------- item 4: unbounded reads ----------

#[cfg(target_os = "linux")]
#[test]
fn garbage_on_stdin_or_devices_is_refused_at_the_magic() {
    let t = tempfile::tempdir().unwrap();
    let (stream, _) = small_stream(t.path());
    let bench = write_bench(t.path(), BENCH);
    for dev in ["/dev/zero", "/dev/urandom"] {
        let r = lfw_from(t.path(), &["decode", "-", "-o", "x.npy"], dev);
        refused(&r, &["bad magic"]);
        let r = lfw_from(
            t.path(),
            &["render", "-", "--bench", &bench, "-o", "x.png"],
            dev,
        );
        refused(&r, &["bad magic"]);
        let r = lfw_from(t.path(), &["info", dev], "/dev/null");
        refused(&r, &["bad magic"]);
        // A bench file has a natural size: 1 MiB.
        let r = lfw_from(
            t.path(),
            &["render", &stream, "--bench", dev, "-o", "x.png"],
            "/dev/null",
        );
        refused(&r, &["bench file bytes", "1048576"]);
        assert!(!t.path().join("x.png").exists() && !t.path().join("x.npy").exists());
    }
    // The stream itself still reads from a pipe, and `info` from a device-like path.
    let r = lfw_from(t.path(), &["decode", "-", "-o", "ok.npy"], &stream);
    assert!(r.status.success(), "{}", stderr(&r));
    let r = lfw_from(t.path(), &["info", "/dev/stdin"], &stream);
    assert!(r.status.success(), "{}", stderr(&r));
}

// ---------- items 1 and 5: allocations sized by a header or the user ----------

#[test]
fn huge_header_claims_are_a_limit_not_an_abort() {
    let t = tempfile::tempdir().unwrap();
    let bench = write_bench(t.path(), BENCH);
    for (name, dims, c) in [
        ("long.lfw", [u32::MAX as usize, 1, 1, 1], 4),
        ("big.lfw", [256, 256, 256, 1024], 1),
    ] {
        let p = t.path().join(name);
        std::fs::write(&p, forged_header(dims, c)).unwrap();
        let p = p.to_str().unwrap();
        let r = lfw_cli(t.path(), &["info", p], None);
        assert!(r.status.success(), "{}", stderr(&r));
        for salvage in [false, true] {
            let mut args = vec!["decode", p, "-o", "o.npy", "--memory", "1G"];
            if salvage {
                args.push("--salvage");
            }
            let r = lfw_cli(t.path(), &args, None);
            refused(&r, &["memory budget", "limit 1073741824"]);
            assert!(!t.path().join("o.npy").exists());
        }
        // Rendering a small image needs point queries only: no plane, no
        // table as long as the claimed axis.
        let r = lfw_cli(
            t.path(),
            &[
                "render", p, "--bench", &bench, "-o", "r.png", "--force", "--memory", "1G",
            ],
            None,
        );
        assert!(r.status.success(), "{name}: {}", stderr(&r));
    }
}

/// A quality-layered stream (weighted lossy mode) whose header claims
/// 2^32 - 1 views: the subband weights, computed over a line as long as
/// the longest axis, are checked against the budget (decode, render and
/// progressive aborted on a 32 GiB allocation).
#[test]
fn huge_claims_of_layered_streams_are_a_limit() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let bench = write_bench(d, BENCH);
    let lf = field_u8([2, 2, 4, 4], 3, 3);
    let opts = EncodeOptions {
        rate: Rate::Step(2.0),
        layers: 3,
        ..EncodeOptions::haar_tree()
    };
    let bytes = encode(&lf, &opts).unwrap().bytes;
    let mut h = Header::parse(&bytes, &Limits::default()).unwrap();
    assert_eq!(h.mode, lfw::stream::Mode::LossyWeighted);
    let dims = [u32::MAX as usize, 1, 1, 1];
    h.dims = dims;
    h.channels = 4;
    h.steps[3] = h.steps[0];
    h.levels = lfw::tree::Layout::new(dims).levels();
    std::fs::write(d.join("l.lfw"), h.to_bytes()).unwrap();
    let m = ["--memory", "1G"];
    for args in [
        &["decode", "l.lfw", "-o", "o.npy"][..],
        &["render", "l.lfw", "--bench", &bench, "-o", "o.png"][..],
        &["progressive", "l.lfw", "--bench", &bench, "-o", "frames"][..],
    ] {
        let r = lfw_cli(d, &[args, &m[..]].concat(), None);
        refused(&r, &["memory budget"]);
    }
}

#[test]
fn synthetic_scenes_and_imports_respect_the_budget() {
    let t = tempfile::tempdir().unwrap();
    let r = lfw_cli(
        t.path(),
        &[
            "encode",
            "synth:planes@4294967296,1,1,1",
            "-o",
            "s.lfw",
            "--memory",
            "1G",
        ],
        None,
    );
    refused(&r, &["synthetic field", "memory budget"]);
    assert!(!t.path().join("s.lfw").exists());
    // A small scene still fits a small budget.
    let r = lfw_cli(
        t.path(),
        &[
            "encode",
            "synth:planes@2,2,8,8",
            "-o",
            "s.lfw",
            "--memory",
            "64M",
        ],
        None,
    );
    assert!(r.status.success(), "{}", stderr(&r));
    // A bad budget is refused before anything runs.
    for bad in ["lots", "0", "-5G"] {
        let flag = format!("--memory={bad}");
        let r = lfw_cli(t.path(), &["info", "s.lfw", &flag], None);
        refused(&r, &["--memory", bad]);
    }
}

/// A PNG of `w` x `h` gray pixels whose data is a few garbage bytes: the
/// size is only a claim, made in a file of about 70 bytes.
fn png_bomb(w: u32, h: u32) -> Vec<u8> {
    fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut c = kind.to_vec();
        c.extend_from_slice(data);
        out.extend_from_slice(&c);
        out.extend_from_slice(&crc32fast::hash(&c).to_be_bytes());
    }
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]); // 8-bit gray, no interlace
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &[0x78, 0x01, 0, 0, 0, 0]);
    chunk(&mut out, b"IEND", &[]);
    out
}

#[test]
fn png_bombs_are_refused_before_decoding() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("bombs");
    std::fs::create_dir(&dir).unwrap();
    for r in 0..3 {
        for c in 0..3 {
            std::fs::write(
                dir.join(format!("view_{r:02}_{c:02}.png")),
                png_bomb(20000, 20000),
            )
            .unwrap();
        }
    }
    // 9 views of 400 MB: 3.6 GB declared, against a 1 GiB budget.
    let r = lfw_cli(
        t.path(),
        &[
            "encode",
            dir.to_str().unwrap(),
            "-o",
            "b.lfw",
            "--memory",
            "1G",
        ],
        None,
    );
    refused(&r, &["memory budget", "3600000000"]);
    assert!(!t.path().join("b.lfw").exists());
}

// ---------- item 2: damaged streams through the renderers ----------

/// A stream with one bit flipped in the payload of chunk `which` (from the
/// end: 1 is the last), and that chunk's byte offset.
fn damaged(coder: lfw::stream::Coder, which: usize) -> (Vec<u8>, u64) {
    let lf = field_u8([4, 4, 16, 16], 3, 11);
    let opts = EncodeOptions {
        rate: Rate::Quality(60),
        chunk_nodes: 6,
        coder,
        ..EncodeOptions::haar_tree()
    };
    let mut b = encode(&lf, &opts).unwrap().bytes;
    let chunks = lfw::stream::reader::scan(&b, &Limits::default(), false)
        .unwrap()
        .chunks;
    assert!(chunks.len() > which, "{} chunks", chunks.len());
    let c = chunks[chunks.len() - which];
    let p = c.payload_range();
    b[p.start + p.len() / 2] ^= 0x10;
    (b, c.offset)
}

/// The default (version 2, lfw §9) stream damaged: render says what
/// decode says.
#[test]
fn damaged_default_streams_render_as_they_decode() {
    let t = tempfile::tempdir().unwrap();
    let bench = write_bench(t.path(), BENCH);
    let lf = field_u8([4, 4, 16, 16], 3, 11);
    let mut b = encode(&lf, &EncodeOptions::default()).unwrap().bytes;
    let at = b.len() - 30;
    b[at] ^= 0x20;
    std::fs::write(t.path().join("bad.lfw"), &b).unwrap();
    let d = lfw_cli(t.path(), &["decode", "bad.lfw", "-o", "d.npy"], None);
    assert_eq!(d.status.code(), Some(2), "{}", stderr(&d));
    for cmd in ["render", "progressive"] {
        let out = if cmd == "render" { "r.png" } else { "prog" };
        let r = lfw_cli(
            t.path(),
            &[cmd, "bad.lfw", "--bench", &bench, "-o", out],
            None,
        );
        refused(&r, &[]);
        assert_eq!(stderr(&r), stderr(&d), "{cmd}");
        let r = lfw_cli(
            t.path(),
            &[cmd, "bad.lfw", "--bench", &bench, "-o", out, "--salvage"],
            None,
        );
        assert!(r.status.success(), "{cmd}: {}", stderr(&r));
        assert!(stderr(&r).contains("--salvage"), "{cmd}: {}", stderr(&r));
    }
}

#[test]
fn damaged_streams_do_not_render_silently() {
    use lfw::stream::Coder;
    let t = tempfile::tempdir().unwrap();
    let bench = write_bench(t.path(), BENCH);
    for (coder, which) in [(Coder::Zstd, 1), (Coder::Range, 1), (Coder::Zstd, 3)] {
        let (bytes, offset) = damaged(coder, which);
        let bad = t.path().join("bad.lfw");
        std::fs::write(&bad, &bytes).unwrap();
        let bad = bad.to_str().unwrap();
        let at = format!("byte {offset}");
        let case = format!("{coder:?}, chunk -{which}");
        // decode refuses it: the renderers must agree.
        let r = lfw_cli(t.path(), &["decode", bad, "-o", "d.npy"], None);
        refused(&r, &["checksum", &at]);
        let render = ["render", bad, "--bench", &bench, "-o", "r.png"];
        let sequence = [
            "sequence",
            bad,
            "--bench",
            &bench,
            "--sweep",
            "0.v3=1.5:2.5",
            "--frames",
            "2",
            "-o",
            "seq",
        ];
        let progressive = ["progressive", bad, "--bench", &bench, "-o", "prog"];
        for (args, out) in [
            (&render[..], "r.png"),
            (&sequence[..], "seq"),
            (&progressive[..], "prog"),
        ] {
            let r = lfw_cli(t.path(), args, None);
            refused(&r, &["checksum", &at]);
            let out = t.path().join(out);
            let n = std::fs::read_dir(&out).map_or(0, |e| e.count());
            assert!(!out.is_file() && n == 0, "{case}: {args:?} wrote {out:?}");
            // --salvage renders what is intact and says what was lost.
            let mut args = args.to_vec();
            args.push("--salvage");
            let r = lfw_cli(t.path(), &args, None);
            let e = stderr(&r);
            assert!(r.status.success(), "{case}: {args:?}: {e}");
            assert!(
                e.contains("--salvage") && e.contains(&format!("[{offset}]")),
                "{case}: {args:?}: {e}"
            );
        }
        assert!(t.path().join("r.png").exists());
        assert!(t.path().join("seq/frame_0001.png").exists());
        assert!(t.path().join("prog/prefix_100pct.png").exists());
        // Stdin: refused without --salvage, rendered with it.
        let r = lfw_cli(
            t.path(),
            &["render", "-", "--bench", &bench, "-o", "s.png"],
            Some(&bytes),
        );
        assert_eq!(r.status.code(), Some(2), "{case}: {}", stderr(&r));
        let r = lfw_cli(
            t.path(),
            &["render", "-", "--bench", &bench, "-o", "s.png", "--salvage"],
            Some(&bytes),
        );
        assert!(r.status.success(), "{case}: {}", stderr(&r));
        for p in ["r.png", "s.png", "seq", "prog"] {
            let p = t.path().join(p);
            if p.is_dir() {
                std::fs::remove_dir_all(&p).unwrap();
            } else {
                std::fs::remove_file(&p).unwrap();
            }
        }
    }
}

// ---------- item 8: --force on what is not a regular file, or is an input ----------

#[cfg(unix)]
#[test]
fn force_replaces_regular_files_only_and_never_an_input() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let bench = write_bench(d, BENCH);
    let npy = d.join("in.npy");
    lfw::field::save_npy(&field_u8([2, 2, 8, 8], 3, 5), &npy, false).unwrap();
    let npy_bytes = std::fs::read(&npy).unwrap();
    let (stream, stream_bytes) = small_stream(d);
    let npy_s = npy.to_str().unwrap();
    // The output is the input, by name or through a hard link.
    std::fs::hard_link(&npy, d.join("alias.npy")).unwrap();
    std::fs::hard_link(&stream, d.join("alias.lfw")).unwrap();
    std::fs::hard_link(&stream, d.join("stream.npy")).unwrap();
    for args in [
        vec!["encode", npy_s, "-o", npy_s, "--force"],
        vec!["encode", npy_s, "-o", "alias.npy", "--force"],
        vec![
            "render", &stream, "--bench", &bench, "-o", &stream, "--force",
        ],
        vec![
            "render",
            &stream,
            "--bench",
            &bench,
            "-o",
            "alias.lfw",
            "--force",
        ],
        vec![
            "render", &stream, "--bench", &bench, "-o", &bench, "--force",
        ],
        vec!["decode", "alias.lfw", "-o", "stream.npy", "--force"],
    ] {
        let r = lfw_cli(d, &args, None);
        refused(&r, &["is the input"]);
    }
    assert_eq!(std::fs::read(&npy).unwrap(), npy_bytes, "input kept");
    assert_eq!(std::fs::read(&stream).unwrap(), stream_bytes, "input kept");
    assert!(std::fs::read(&bench).unwrap().starts_with(b"[camera]"));
    // Things that are not regular files: a symlink (to a regular file, and
    // dangling), a folder, a FIFO.
    let target = d.join("target.png");
    std::fs::write(&target, b"keep").unwrap();
    std::os::unix::fs::symlink(&target, d.join("link.png")).unwrap();
    std::os::unix::fs::symlink(d.join("nowhere.png"), d.join("dangling.png")).unwrap();
    std::fs::create_dir(d.join("folder.png")).unwrap();
    let fifo = Command::new("mkfifo")
        .arg(d.join("fifo.png"))
        .status()
        .is_ok_and(|s| s.success());
    let mut outs = vec![
        ("link.png", "symbolic link"),
        ("dangling.png", "symbolic link"),
        ("folder.png", "folder"),
    ];
    if fifo {
        outs.push(("fifo.png", "device, pipe or socket"));
    } else {
        eprintln!("SKIPPED the FIFO case: no mkfifo here");
    }
    for (out, kind) in outs {
        let r = lfw_cli(
            d,
            &["render", &stream, "--bench", &bench, "-o", out, "--force"],
            None,
        );
        refused(&r, &[kind, "regular files only"]);
        let r = lfw_cli(d, &["encode", npy_s, "-o", out, "--force"], None);
        refused(&r, &[kind]);
        let m = std::fs::symlink_metadata(d.join(out)).unwrap();
        assert!(!m.file_type().is_file(), "{out} was replaced by a file");
    }
    assert_eq!(std::fs::read(&target).unwrap(), b"keep");
    assert!(!d.join("nowhere.png").exists());
    // A regular file is still replaced with --force.
    let r = lfw_cli(
        d,
        &[
            "render",
            &stream,
            "--bench",
            &bench,
            "-o",
            "target.png",
            "--force",
        ],
        None,
    );
    assert!(r.status.success(), "{}", stderr(&r));
    assert_ne!(std::fs::read(&target).unwrap(), b"keep");
}

// ---------- item 10: the smaller ones ----------

#[test]
fn limit_messages_give_the_count_or_say_it_overflowed() {
    let t = tempfile::tempdir().unwrap();
    // 65536^3 x 3 channels = 844424930131968 samples: a count that fits.
    let r = lfw_cli(
        t.path(),
        &["encode", "synth:planes@65536,65536,65536,1", "-o", "x.lfw"],
        None,
    );
    refused(
        &r,
        &[
            "samples in a light field is 844424930131968",
            "limit 17179869184",
        ],
    );
    // 2^32 x 2^32 x 2^32 x 3: more than u64 holds.
    let r = lfw_cli(
        t.path(),
        &[
            "encode",
            "synth:planes@4294967296,4294967296,4294967296,1",
            "-o",
            "x.lfw",
        ],
        None,
    );
    refused(&r, &["overflow"]);
    assert!(
        !stderr(&r).contains("18446744073709551615"),
        "{}",
        stderr(&r)
    );
}

#[test]
fn bench_arrays_have_their_length_and_toml_errors_are_one_line() {
    let t = tempfile::tempdir().unwrap();
    let (stream, _) = small_stream(t.path());
    let run = |text: &str| {
        let bench = write_bench(t.path(), text);
        lfw_cli(
            t.path(),
            &["render", &stream, "--bench", &bench, "-o", "r.png"],
            None,
        )
    };
    let r = run(&BENCH.replace("[16, 16]", "[8, 8, 8]"));
    refused(&r, &["line 2", "invalid length 3", "2 values"]);
    let r = run(&BENCH.replace("[16, 16]", "[8]"));
    refused(&r, &["invalid length 1"]);
    let r = run(
        "[camera]\npixels = [16, 16]\nheight = 1.0\n[field]\nlo = [0, 0, 0]\nhi = [1, 1, 1, 1]\n",
    );
    refused(&r, &["line 5", "4 values"]);
    // A syntax error: the TOML parser's own text spans several lines.
    let r = run("[camera]\npixels = [16, 16\nheight = 1.0\n");
    refused(&r, &["bench file line 3", "expected"]);
    let r = run("[camera]\npixels = [16, 16]\nheight = 1.0\nheight = 2.0\n");
    refused(&r, &["bench file line 4"]);
    assert!(!t.path().join("r.png").exists());
    let r = run(BENCH);
    assert!(r.status.success(), "{}", stderr(&r));
}

/// lfw §3.1: the steps of the channels c >= C are written as 0.
#[test]
fn unused_steps_are_zero() {
    let cases = [
        (1, Rate::Quality(50)),
        (3, Rate::Quality(70)),
        (3, Rate::Lossless),
    ];
    for ((c, rate), v2) in cases.iter().flat_map(|&x| [(x, false), (x, true)]) {
        let lf = field_u8([2, 2, 8, 8], c, 9);
        // The version 1 tree and the default (version 2, lfw §9).
        let base = match (v2, rate) {
            (true, Rate::Lossless) => EncodeOptions {
                wavelets: [lfw::transform::Wavelet::Cdf53; 2],
                ..EncodeOptions::default()
            },
            (true, _) => EncodeOptions::default(),
            (false, _) => EncodeOptions::haar_tree(),
        };
        let b = encode(&lf, &EncodeOptions { rate, ..base }).unwrap().bytes;
        for k in 0..4 {
            let s = f32::from_le_bytes(b[44 + 4 * k..48 + 4 * k].try_into().unwrap());
            if k < c {
                assert!(s > 0.0, "{c} channels, {rate:?}: step {k} is {s}");
            } else {
                assert_eq!(
                    s.to_bits(),
                    0,
                    "{c} channels, {rate:?}: unused step {k} is {s}"
                );
            }
        }
        assert_eq!(
            lfw::decode::Decoder::new(&b)
                .unwrap()
                .decode_field()
                .unwrap()
                .channels(),
            c
        );
    }
}

// ---------- item 6: salvage accounting ----------

/// `decode --salvage --json` of `bytes`: (chunks decoded, lost offsets, lost without offset).
fn salvaged(dir: &Path, bytes: &[u8]) -> (u64, Vec<u64>, u64) {
    std::fs::write(dir.join("s.lfw"), bytes).unwrap();
    let r = lfw_cli(
        dir,
        &[
            "decode",
            "s.lfw",
            "-o",
            "s.npy",
            "--salvage",
            "--json",
            "--force",
        ],
        None,
    );
    assert!(r.status.success(), "{}", stderr(&r));
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let lost = j["lost_chunks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    (
        j["chunks"].as_u64().unwrap(),
        lost,
        j["lost_unlocated"].as_u64().unwrap(),
    )
}

#[test]
fn salvage_recovers_every_intact_chunk_and_counts_the_lost() {
    let t = tempfile::tempdir().unwrap();
    let (_, bytes) = small_stream(t.path());
    let chunks = lfw::stream::reader::scan(&bytes, &Limits::default(), false)
        .unwrap()
        .chunks;
    let n = chunks.len() as u64;
    assert!(n >= 6, "{n} chunks");
    for (k, c) in chunks.iter().enumerate().take(chunks.len() - 1).skip(1) {
        let mid = c.payload_range().start + c.payload_range().len() / 2;
        // One byte deleted inside the payload: that chunk is lost, the next
        // one (now a byte earlier than announced) is found again.
        let mut b = bytes.clone();
        b.remove(mid);
        assert_eq!(
            salvaged(t.path(), &b),
            (n - 1, vec![c.offset], 0),
            "delete in chunk {k}"
        );
        // One byte inserted: the same, and the one-byte gap is no lost chunk.
        let mut b = bytes.clone();
        b.insert(mid, 0x5a);
        assert_eq!(
            salvaged(t.path(), &b),
            (n - 1, vec![c.offset], 0),
            "insert in chunk {k}"
        );
    }
    // Chunks 1..=3 zeroed, headers and all: the first is located, the two
    // others are counted.
    let mut b = bytes.clone();
    let (lo, hi) = (chunks[1].offset as usize, chunks[3].end() as usize);
    b[lo..hi].fill(0);
    assert_eq!(salvaged(t.path(), &b), (n - 3, vec![chunks[1].offset], 2));
    let r = lfw_cli(
        t.path(),
        &["decode", "s.lfw", "-o", "s.npy", "--salvage", "--force"],
        None,
    );
    let out = String::from_utf8_lossy(&r.stdout).into_owned();
    assert!(
        out.contains("lost chunks    3") && out.contains("2 more"),
        "{out}"
    );
}

/// The sweep of issue 17: 1,000 streams damaged by a deleted, inserted or
/// zeroed run of bytes at a random place after the stream header. Salvage
/// recovers exactly the chunks the damage left intact, and, when the last
/// chunk is intact, accounts for every other one as lost.
#[test]
fn salvage_sweep_recovers_exactly_the_intact_chunks() {
    use lfw::decode::{DecodeOptions, Decoder};
    let cases = common::cases();
    let mut rng = common::Rng(0x5a1_7a9e);
    let mut tally = [0usize; 3];
    // Chunks in the streams, left intact by the damage, and recovered.
    let mut totals = [0u64; 3];
    for i in 0..1000 {
        let case = &cases[i % cases.len()];
        let bytes = &case.bytes;
        let index = lfw::stream::reader::scan(bytes, &Limits::default(), false).unwrap();
        let chunks = &index.chunks;
        let start = index.header.len;
        let at = start + rng.below(bytes.len() - start);
        let op = rng.below(3);
        tally[op] += 1;
        let mut b = bytes.clone();
        // Per chunk: is it intact after the damage?
        let intact: Vec<bool> = match op {
            0 => {
                let len = (1 + rng.below(16)).min(bytes.len() - at);
                b.drain(at..at + len);
                chunks
                    .iter()
                    .map(|c| c.end() as usize <= at || c.offset as usize >= at + len)
                    .collect()
            }
            1 => {
                let len = 1 + rng.below(16);
                let ins: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
                b.splice(at..at, ins);
                chunks
                    .iter()
                    .map(|c| c.end() as usize <= at || c.offset as usize >= at)
                    .collect()
            }
            _ => {
                let len = (1 + rng.below(1024)).min(bytes.len() - at);
                b[at..at + len].fill(0);
                chunks
                    .iter()
                    .map(|c| {
                        let r = c.offset as usize..c.end() as usize;
                        bytes[r.clone()] == b[r]
                    })
                    .collect()
            }
        };
        let want = intact.iter().filter(|&&k| k).count() as u64;
        let what = format!("case {i} ({}), op {op} at {at}", case.name);
        let d = Decoder::with_options(
            &b,
            DecodeOptions {
                salvage: true,
                ..DecodeOptions::default()
            },
        )
        .unwrap_or_else(|e| panic!("{what}: {e}"));
        let u = d.usage();
        assert_eq!(u.chunks, want, "{what}: recovered chunks");
        totals[0] += chunks.len() as u64;
        totals[1] += want;
        totals[2] += u.chunks;
        if intact.last() == Some(&true) {
            assert_eq!(
                u.lost_chunks.len() as u64 + u.lost_unlocated,
                chunks.len() as u64 - want,
                "{what}: lost {:?} + {}",
                u.lost_chunks,
                u.lost_unlocated
            );
        }
    }
    assert!(tally.iter().all(|&n| n > 250), "{tally:?}");
    eprintln!(
        "salvage sweep: {tally:?} deletions, insertions, zeroed runs; chunks {}, intact {}, recovered {}",
        totals[0], totals[1], totals[2]
    );
}

// ---------- item 9: interrupted writes ----------

/// The PID of a process that has ended.
fn dead_pid() -> u32 {
    let mut c = Command::new("true").spawn().unwrap();
    let pid = c.id();
    c.wait().unwrap();
    pid
}

#[cfg(target_os = "linux")]
#[test]
fn stale_temporaries_of_dead_runs_are_removed_and_live_ones_kept() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let dead = dead_pid();
    let live = std::process::id();
    let stale = d.join(format!(".x.lfw.{dead}.tmp"));
    let alive = d.join(format!(".x.lfw.{live}.tmp"));
    let other = d.join(format!(".y.lfw.{dead}.tmp"));
    let stale_dir = d.join(format!(".x.lfw.{}.tmp", dead_pid()));
    for p in [&stale, &alive, &other] {
        std::fs::write(p, b"left behind").unwrap();
    }
    std::fs::create_dir(&stale_dir).unwrap();
    let r = lfw_cli(d, &["encode", "synth:planes@2,2,8,8", "-o", "x.lfw"], None);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(!stale.exists(), "the temporary of a dead run is removed");
    assert!(alive.exists(), "a live process's temporary is kept");
    assert!(other.exists(), "another output's temporary is kept");
    assert!(stale_dir.is_dir(), "only regular files are removed");
    // The same for decode's .npy and for the views of a folder.
    let npy_stale = d.join(format!(".x.npy.{dead}.tmp"));
    let view_stale = d.join(format!("views/.view_00_01.png.{dead}.tmp"));
    std::fs::write(&npy_stale, b"left behind").unwrap();
    std::fs::create_dir(d.join("views")).unwrap();
    std::fs::write(&view_stale, b"left behind").unwrap();
    let r = lfw_cli(d, &["decode", "x.lfw", "-o", "x.npy"], None);
    assert!(r.status.success(), "{}", stderr(&r));
    let r = lfw_cli(d, &["decode", "x.lfw", "-o", "views"], None);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(!npy_stale.exists() && !view_stale.exists());
    assert!(d.join("views/view_01_01.png").is_file());
}

/// A decode to a folder that fails midway (a per-file size limit, as a
/// full disk) leaves no truncated view under a view's name, and no temporary.
#[cfg(target_os = "linux")]
#[test]
fn views_are_written_whole_or_not_at_all() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    // Noise views of 96 x 96 RGB: each PNG is larger than the 8 KiB cap.
    let r = lfw_cli(
        d,
        &[
            "encode",
            "synth:noise@2,2,96,96",
            "-o",
            "n.lfw",
            "--lossless",
        ],
        None,
    );
    assert!(r.status.success(), "{}", stderr(&r));
    let r = Command::new("/bin/sh")
        .arg("-c")
        .arg("trap '' XFSZ; ulimit -f 8 && exec \"$0\" decode n.lfw -o views")
        .arg(env!("CARGO_BIN_EXE_lfw"))
        .current_dir(d)
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    // The folder is written as a temporary folder renamed at the end: no
    // folder at all, and no temporary (into an existing folder: no view).
    assert!(!d.join("views").exists());
    assert_eq!(temporaries(d), Vec::<String>::new());
    std::fs::create_dir(d.join("views")).unwrap();
    std::fs::write(d.join("views/notes.txt"), b"mine").unwrap();
    let r = Command::new("/bin/sh")
        .arg("-c")
        .arg("trap '' XFSZ; ulimit -f 8 && exec \"$0\" decode n.lfw -o views")
        .arg(env!("CARGO_BIN_EXE_lfw"))
        .current_dir(d)
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    let left: Vec<String> = std::fs::read_dir(d.join("views"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left, ["notes.txt"], "left in views/");
    // A view output that is a file, not a folder, is refused (was: "File
    // exists (os error 17)").
    std::fs::write(d.join("plain"), b"mine").unwrap();
    let r = lfw_cli(d, &["decode", "n.lfw", "-o", "plain", "--force"], None);
    refused(&r, &["plain", "is not a folder"]);
    assert_eq!(std::fs::read(d.join("plain")).unwrap(), b"mine");
}

/// A stream given as a path that is no regular file (a pipe, a device) is
/// read through the header check too: `/dev/zero` stops at the magic, a
/// FIFO that carries a stream decodes.
#[cfg(target_os = "linux")]
#[test]
fn streams_from_devices_and_pipes() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let bench = write_bench(d, BENCH);
    let (stream, _) = small_stream(d);
    let r = lfw_from(d, &["decode", "/dev/zero", "-o", "z.npy"], "/dev/null");
    refused(&r, &["bad magic"]);
    let r = lfw_from(d, &["info", "/dev/zero"], "/dev/null");
    refused(&r, &["bad magic"]);
    // Not a .lfw name: read as a light field, 6 bytes of magic.
    let r = lfw_from(
        d,
        &["render", "/dev/urandom", "--bench", &bench, "-o", "z.png"],
        "/dev/null",
    );
    refused(&r, &["not a light field"]);
    // A FIFO that carries a stream.
    let fifo = d.join("s.fifo");
    if !Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success())
    {
        eprintln!("SKIPPED the FIFO case: no mkfifo here");
        return;
    }
    let bytes = std::fs::read(&stream).unwrap();
    let f2 = fifo.clone();
    let writer = std::thread::spawn(move || {
        use std::io::Write;
        // Blocks until lfw opens the FIFO; a broken pipe fails the check below.
        let _ = std::fs::OpenOptions::new()
            .write(true)
            .open(&f2)
            .and_then(|mut f| f.write_all(&bytes));
    });
    let r = lfw_from(
        d,
        &["decode", fifo.to_str().unwrap(), "-o", "p.npy"],
        "/dev/null",
    );
    writer.join().unwrap();
    assert!(r.status.success(), "{}", stderr(&r));
    let a = lfw::field::open(d.join("p.npy").to_str().unwrap()).unwrap();
    let b = lfw::decode::Decoder::new(&std::fs::read(&stream).unwrap())
        .unwrap()
        .decode_field()
        .unwrap();
    assert_eq!(a.samples(), b.samples());
}

// ---------- item 3: a stream file rewritten while it is read ----------

/// Another program rewriting the input in place (truncate, then write, as
/// `cp` does) while `decode` and `render` read it: each run ends with an
/// exit code (a prefix decoded, or an error), never killed by a signal
/// (a mapped file that shrinks raises SIGBUS).
#[cfg(unix)]
#[test]
fn a_stream_rewritten_while_read_is_never_a_signal() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let t = tempfile::tempdir().unwrap();
    let d = t.path().to_path_buf();
    let bench = write_bench(&d, BENCH);
    let lf = common::field_u8([8, 8, 32, 32], 3, 13);
    let bytes = encode(
        &lf,
        &EncodeOptions {
            rate: Rate::Lossless,
            ..EncodeOptions::haar_tree()
        },
    )
    .unwrap()
    .bytes;
    let path = d.join("live.lfw");
    std::fs::write(&path, &bytes).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let writer = {
        let (stop, path, bytes) = (stop.clone(), path.clone(), bytes.clone());
        std::thread::spawn(move || {
            use std::io::Write;
            while !stop.load(Ordering::Relaxed) {
                if let Ok(mut f) = std::fs::File::create(&path) {
                    for part in bytes.chunks(4096) {
                        let _ = f.write_all(part);
                    }
                }
            }
        })
    };
    let p = path.to_str().unwrap();
    let mut codes = [0usize; 2];
    for i in 0..80 {
        let r = if i % 2 == 0 {
            lfw_cli(&d, &["decode", p, "-o", "o.npy", "--force"], None)
        } else {
            lfw_cli(
                &d,
                &["render", p, "--bench", &bench, "-o", "o.png", "--force"],
                None,
            )
        };
        match r.status.code() {
            Some(0) => codes[0] += 1,
            Some(2) => codes[1] += 1,
            other => {
                stop.store(true, Ordering::Relaxed);
                panic!("run {i}: exit {other:?} ({:?}): {}", r.status, stderr(&r));
            }
        }
    }
    stop.store(true, Ordering::Relaxed);
    writer.join().unwrap();
    eprintln!(
        "rewritten while read: {} succeeded, {} refused",
        codes[0], codes[1]
    );
}

/// A quality-layered stream (lfw §4.4) on standard input renders as the
/// same file does (it was refused, with a message about the library).
#[test]
fn layered_stream_renders_from_stdin() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let bench = write_bench(d, BENCH);
    let lf = field_u8([4, 4, 16, 16], 3, 17);
    let bytes = encode(
        &lf,
        &EncodeOptions {
            rate: Rate::Step(2.0),
            layers: 3,
            ..EncodeOptions::haar_tree()
        },
    )
    .unwrap()
    .bytes;
    std::fs::write(d.join("l.lfw"), &bytes).unwrap();
    let r = lfw_cli(
        d,
        &["render", "l.lfw", "--bench", &bench, "-o", "file.png"],
        None,
    );
    assert!(r.status.success(), "{}", stderr(&r));
    let r = lfw_cli(
        d,
        &["render", "-", "--bench", &bench, "-o", "pipe.png"],
        Some(&bytes),
    );
    assert!(r.status.success(), "{}", stderr(&r));
    assert_eq!(
        std::fs::read(d.join("file.png")).unwrap(),
        std::fs::read(d.join("pipe.png")).unwrap()
    );
}

/// A default (version 2, lfw §9) stream whose header is rewritten (CRC
/// and all) to claim 2^32 - 1 views: its planes and code-block tables are
/// refused against the budget before they are built (both aborted).
#[test]
fn huge_claims_of_version_2_streams_are_a_limit() {
    let t = tempfile::tempdir().unwrap();
    let bench = write_bench(t.path(), BENCH);
    // Four copies of one view: no per-view gains (lfw §3.7), whose table
    // could not hold 2^32 - 1 views and would be refused first.
    let Samples::U8(one) = field_u8([1, 1, 8, 8], 3, 3).samples().clone() else {
        unreachable!("u8 field")
    };
    let lf = LightField::new([2, 2, 8, 8], 3, Samples::U8(one.repeat(4))).unwrap();
    let mut b = encode(&lf, &EncodeOptions::default()).unwrap().bytes;
    let h = Header::parse(&b, &Limits::default()).unwrap();
    assert!(h.embedded() && h.view_gains.is_empty());
    let dims = [u32::MAX as usize, 1, 1, 1];
    for (k, &d) in dims.iter().enumerate() {
        b[16 + 4 * k..20 + 4 * k].copy_from_slice(&(d as u32).to_le_bytes());
    }
    b[39] = lfw::tree::Layout::new(dims).levels() as u8;
    common::reseal(&mut b, h.len);
    assert_eq!(Header::parse(&b, &Limits::default()).unwrap().dims, dims);
    std::fs::write(t.path().join("v2.lfw"), &b).unwrap();
    let m = ["--memory", "1G"];
    let r = lfw_cli(
        t.path(),
        &["decode", "v2.lfw", "-o", "o.npy", m[0], m[1]],
        None,
    );
    refused(&r, &["coefficient planes", "memory budget"]);
    let r = lfw_cli(t.path(), &["info", "v2.lfw", m[0], m[1]], None);
    refused(&r, &["code-block tables", "memory budget"]);
    let r = lfw_cli(
        t.path(),
        &[
            "render", "v2.lfw", "--bench", &bench, "-o", "r.png", m[0], m[1],
        ],
        None,
    );
    refused(&r, &["memory budget"]);
}

// ---------- item 7: layered streams with a gap, streams appended ----------

/// The chunks of `bytes` (a version 1 stream) as (offset, end, layer).
fn chunk_spans(bytes: &[u8]) -> Vec<(usize, usize, usize)> {
    lfw::stream::reader::scan(bytes, &Limits::default(), false)
        .unwrap()
        .chunks
        .iter()
        .map(|c| (c.offset as usize, c.end() as usize, c.header.layer))
        .collect()
}

/// A quality-layered stream with a whole layer cut out of the middle: strict
/// decode and render refuse it (both decoded it silently); `--salvage`
/// decodes the layers before the gap, as the prefix that holds them.
#[test]
fn a_layer_cut_from_the_middle_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let bench = write_bench(d, BENCH);
    let lf = field_u8([4, 4, 16, 16], 3, 21);
    let bytes = encode(
        &lf,
        &EncodeOptions {
            rate: Rate::Step(2.0),
            layers: 3,
            ..EncodeOptions::haar_tree()
        },
    )
    .unwrap()
    .bytes;
    let spans = chunk_spans(&bytes);
    let one: Vec<_> = spans.iter().filter(|s| s.2 == 1).collect();
    let (cut_from, cut_to) = (one[0].0, one[one.len() - 1].1);
    // The last chunk of layer 1 cut too: layer 1 is incomplete.
    let tail = one[one.len() - 1].0;
    for (name, lo, hi, what) in [
        ("gap.lfw", cut_from, cut_to, "missing"),
        ("short.lfw", tail, cut_to, "incomplete"),
    ] {
        let b = [&bytes[..lo], &bytes[hi..]].concat();
        std::fs::write(d.join(name), &b).unwrap();
        let r = lfw_cli(d, &["decode", name, "-o", "g.npy"], None);
        refused(&r, &["quality layer 2 follows layer 1", what, "--salvage"]);
        let r = lfw_cli(
            d,
            &["render", name, "--bench", &bench, "-o", "g.png", "--force"],
            None,
        );
        refused(&r, &["quality layer 2 follows layer 1"]);
    }
    // Salvage: what the prefix up to the gap decodes to.
    let r = lfw_cli(
        d,
        &["decode", "gap.lfw", "-o", "s.npy", "--salvage", "--force"],
        None,
    );
    assert!(r.status.success(), "{}", stderr(&r));
    let prefix = lfw::decode::Decoder::new(&bytes[..cut_from])
        .unwrap()
        .decode_field()
        .unwrap();
    let s = lfw::field::open(d.join("s.npy").to_str().unwrap()).unwrap();
    assert_eq!(s.samples(), prefix.samples());
}

/// A second stream appended to a valid one (version 1 tree, layered, and
/// version 2): strict decode and render refuse it with a message that says
/// so (they failed on a checksum, or, for version 2, accepted it
/// silently); `--salvage` decodes the first stream and reports the bytes
/// it ignored (it refused, "chunk out of order").
#[test]
fn a_stream_appended_to_another() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let bench = write_bench(d, BENCH);
    let lf = field_u8([4, 4, 16, 16], 3, 23);
    let streams = [
        ("tree", EncodeOptions::haar_tree()),
        (
            "layered",
            EncodeOptions {
                rate: Rate::Step(2.0),
                layers: 3,
                ..EncodeOptions::haar_tree()
            },
        ),
        ("v2", EncodeOptions::default()),
    ];
    for (name, opts) in streams {
        let one = encode(&lf, &opts).unwrap().bytes;
        for (tail, words) in [
            (one.clone(), &["another stream appended", "--salvage"][..]),
            (vec![0u8; 7], &["7 bytes after the end of the stream"][..]),
        ] {
            let two = [&one[..], &tail].concat();
            let f = format!("{name}-two.lfw");
            std::fs::write(d.join(&f), &two).unwrap();
            let r = lfw_cli(d, &["decode", &f, "-o", "t.npy", "--force"], None);
            refused(&r, words);
            let r = lfw_cli(
                d,
                &["render", &f, "--bench", &bench, "-o", "t.png", "--force"],
                None,
            );
            refused(&r, &["after the end of the stream"]);
            let r = lfw_cli(
                d,
                &["render", "-", "--bench", &bench, "-o", "t.png", "--force"],
                Some(&two),
            );
            refused(&r, &["after the end of the stream"]);
            let r = lfw_cli(
                d,
                &[
                    "render",
                    &f,
                    "--bench",
                    &bench,
                    "-o",
                    "t.png",
                    "--force",
                    "--salvage",
                ],
                None,
            );
            assert!(r.status.success(), "{name}: {}", stderr(&r));
            let note = format!("{} bytes after the end of the stream ignored", tail.len());
            assert!(stderr(&r).contains(&note), "{name}: {}", stderr(&r));
            let r = lfw_cli(
                d,
                &[
                    "decode",
                    &f,
                    "-o",
                    "t.npy",
                    "--salvage",
                    "--json",
                    "--force",
                ],
                None,
            );
            assert!(r.status.success(), "{name}: {}", stderr(&r));
            let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
            assert_eq!(
                j["trailing_bytes"].as_u64(),
                Some(tail.len() as u64),
                "{name}"
            );
            assert_eq!(j["bytes_used"].as_u64(), Some(one.len() as u64), "{name}");
            let got = lfw::field::open(d.join("t.npy").to_str().unwrap()).unwrap();
            let want = lfw::decode::Decoder::new(&one)
                .unwrap()
                .decode_field()
                .unwrap();
            assert_eq!(got.samples(), want.samples(), "{name}");
        }
    }
}

/// Messages name what a CLI user types, never a Rust type or Debug form.
#[test]
fn messages_name_no_rust_types() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let bench = write_bench(d, BENCH);
    let r = lfw_cli(
        d,
        &[
            "sequence",
            "synth:planes@2,2,8,8",
            "--bench",
            &bench,
            "--sweep",
            "0.f=1:2",
            "--frames",
            "2",
            "-o",
            "seq",
        ],
        None,
    );
    refused(
        &r,
        &["a transport element has no parameter 'f'", "v1, v2, v3"],
    );
    assert!(!stderr(&r).contains('{'), "{}", stderr(&r));
    // A layered stream cut short on stdin renders as the prefix it is.
    let lf = field_u8([4, 4, 16, 16], 3, 17);
    let bytes = encode(
        &lf,
        &EncodeOptions {
            rate: Rate::Step(2.0),
            layers: 3,
            ..EncodeOptions::haar_tree()
        },
    )
    .unwrap()
    .bytes;
    let r = lfw_cli(
        d,
        &["render", "-", "--bench", &bench, "-o", "p.png"],
        Some(&bytes[..bytes.len() - 40]),
    );
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(!stderr(&r).contains("lfw::"), "{}", stderr(&r));
}

// ---------- item 9: interrupts ----------

/// Sends `sig` (`INT`, `TERM`) to `child` with kill(1).
#[cfg(unix)]
fn send(child: &std::process::Child, sig: &str) {
    let ok = Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(child.id().to_string())
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{sig}");
}

/// The names in `dir` that start with `.` and end with `.tmp`, and those
/// one folder down.
fn temporaries(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with('.') && n.ends_with(".tmp") {
            out.push(n.clone());
        }
        if e.path().is_dir() {
            for f in std::fs::read_dir(e.path()).unwrap().flatten() {
                let m = f.file_name().to_string_lossy().into_owned();
                if m.starts_with('.') && m.ends_with(".tmp") {
                    out.push(format!("{n}/{m}"));
                }
            }
        }
    }
    out
}

/// Runs `lfw args` in `dir`; once `ready(dir)` holds (or after `after`),
/// sends `sig`; returns the exit status.
#[cfg(unix)]
fn interrupted(
    dir: &Path,
    args: &[&str],
    sig: &str,
    ready: impl Fn(&Path) -> bool,
    after: Duration,
) -> std::process::ExitStatus {
    let mut child = Command::new(env!("CARGO_BIN_EXE_lfw"))
        .current_dir(dir)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if ready(dir) || start.elapsed() > after {
            send(&child, sig);
            break;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    child.wait().unwrap()
}

/// SIGINT or SIGTERM during `encode`, `decode` or `render` removes the
/// `.NAME.PID.tmp` temporary (all left it behind) and leaves no output; a
/// decode to a folder writes it as a temporary folder renamed at the end,
/// so an interrupted one leaves neither folder.
#[cfg(target_os = "linux")]
#[test]
fn interrupts_leave_no_temporary_and_no_output() {
    use std::os::unix::process::ExitStatusExt;
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let bench = write_bench(d, BENCH);
    // A big synthetic encode, interrupted while it encodes.
    for sig in ["INT", "TERM"] {
        let s = interrupted(
            d,
            &[
                "encode",
                "synth:noise@8,8,256,256",
                "-o",
                "e.lfw",
                "--lossless",
            ],
            sig,
            |_| false,
            Duration::from_millis(300),
        );
        assert!(!s.success(), "{sig}: the encode ended before the signal");
        assert_eq!(s.signal(), Some(if sig == "INT" { 2 } else { 15 }), "{s:?}");
        assert!(!d.join("e.lfw").exists());
        assert_eq!(temporaries(d), Vec::<String>::new(), "{sig}");
    }
    // Started with SIGINT ignored (a background job of a script, nohup
    // for SIGHUP): it stays ignored, and the encode completes. Its stream
    // (64 views of 96 x 96 noise, which take a while to write) serves below.
    let mut child = Command::new("/bin/sh")
        .arg("-c")
        .arg("trap '' INT; exec \"$0\" encode synth:noise@8,8,96,96 -o n.lfw --lossless")
        .arg(env!("CARGO_BIN_EXE_lfw"))
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(100));
    assert!(
        child.try_wait().unwrap().is_none(),
        "finished before the signal"
    );
    send(&child, "INT");
    let s = child.wait().unwrap();
    assert!(s.success(), "an ignored SIGINT ended the encode: {s:?}");
    assert!(d.join("n.lfw").is_file());
    let temp_dir_has_views = |d: &Path| {
        std::fs::read_dir(d).unwrap().flatten().any(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.starts_with(".views.")
                && std::fs::read_dir(e.path()).is_ok_and(|mut r| r.next().is_some())
        })
    };
    let mut caught = 0;
    for sig in ["INT", "TERM"] {
        let s = interrupted(
            d,
            &["decode", "n.lfw", "-o", "views/"],
            sig,
            temp_dir_has_views,
            Duration::from_secs(30),
        );
        if s.success() {
            // It finished first: then the folder is whole.
            let n = std::fs::read_dir(d.join("views")).unwrap().count();
            assert_eq!(n, 64);
            std::fs::remove_dir_all(d.join("views")).unwrap();
        } else {
            caught += 1;
            assert!(!d.join("views").exists(), "{sig}: a partial folder");
        }
        assert_eq!(temporaries(d), Vec::<String>::new(), "{sig}");
    }
    eprintln!("decode to a folder: {caught} of 2 interrupted while writing views");
    // While the temporary file exists: .npy, render, encode. The signal may
    // come after the rename; then the output is whole.
    let temp_of = |name: &'static str| {
        move |d: &Path| {
            std::fs::read_dir(d).unwrap().flatten().any(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                n.starts_with(&format!(".{name}.")) && n.ends_with(".tmp")
            })
        }
    };
    let runs: [(&[&str], &str); 3] = [
        (&["decode", "n.lfw", "-o", "x.npy"], "x.npy"),
        (
            &["render", "n.lfw", "--bench", &bench, "-o", "r.png"],
            "r.png",
        ),
        (
            &[
                "encode",
                "synth:noise@8,8,128,128",
                "-o",
                "e.lfw",
                "--lossless",
            ],
            "e.lfw",
        ),
    ];
    for (args, out) in runs {
        let _ = std::fs::remove_file(d.join(out));
        let s = interrupted(d, args, "INT", temp_of(out), Duration::from_secs(30));
        assert_eq!(temporaries(d), Vec::<String>::new(), "{args:?}");
        assert!(s.success() || s.signal() == Some(2), "{args:?}: {s:?}");
        // Renamed before the signal was seen: then it is whole.
        let p = d.join(out);
        if p.exists() {
            let whole = match out {
                "x.npy" => lfw::field::open(p.to_str().unwrap()).is_ok(),
                "r.png" => image::open(&p).is_ok(),
                _ => lfw::decode::Decoder::new(&std::fs::read(&p).unwrap()).is_ok(),
            };
            assert!(whole, "{args:?}: {out} is not whole");
        }
    }
}
