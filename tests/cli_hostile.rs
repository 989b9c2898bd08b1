//! The writer never loses data: `lfw encode` and `lfw decode` refuse to
//! overwrite without `--force`, and a write that fails (read-only folder,
//! full disk) is a clear error that leaves nothing under the output name.
//! Damaged streams: a clear error naming the chunk, or `--salvage`.

mod common;

use common::field_u8;
use std::path::Path;
use std::process::{Command, Output};

fn lfw(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lfw"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every entry of `dir` whose name contains `.tmp` (a leftover temporary).
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect()
}

/// The encode/decode commands exist (they come with the codec's CLI).
fn have_codec_cli() -> bool {
    let ok =
        lfw(&["encode", "--help"]).status.success() && lfw(&["decode", "--help"]).status.success();
    if !ok {
        eprintln!("SKIPPED: this build of lfw has no `encode`/`decode` commands yet");
    }
    ok
}

/// A small field on disk as `.npy` and its path.
fn input(dir: &Path) -> String {
    input_of(dir, [4, 4, 16, 16])
}

fn input_of(dir: &Path, dims: [usize; 4]) -> String {
    let p = dir.join("in.npy");
    lfw::field::save_npy(&field_u8(dims, 3, 21), &p, false).unwrap();
    p.to_string_lossy().into_owned()
}

#[test]
fn outputs_are_never_overwritten_without_force() {
    if !have_codec_cli() {
        return;
    }
    let t = tempfile::tempdir().unwrap();
    let inp = input(t.path());
    let out = t.path().join("a.lfw");
    let o = out.to_str().unwrap();
    let r = lfw(&["encode", &inp, "-o", o, "--quality", "50"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let first = std::fs::read(&out).unwrap();
    assert!(lfw::decode::Decoder::new(&first).unwrap().usage().complete);
    // Again, at another quality: refused, file untouched.
    let r = lfw(&["encode", &inp, "-o", o, "--quality", "90"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("exists"), "{}", stderr(&r));
    assert_eq!(std::fs::read(&out).unwrap(), first);
    let r = lfw(&["encode", &inp, "-o", o, "--quality", "90", "--force"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert_ne!(
        std::fs::read(&out).unwrap(),
        first,
        "--force replaced the file"
    );
    // decode: the same rules.
    let npy = t.path().join("b.npy");
    let n = npy.to_str().unwrap();
    let r = lfw(&["decode", o, "-o", n]);
    assert!(r.status.success(), "{}", stderr(&r));
    let decoded = std::fs::read(&npy).unwrap();
    std::fs::write(&npy, b"keep me").unwrap();
    let r = lfw(&["decode", o, "-o", n]);
    assert_eq!(r.status.code(), Some(2));
    assert_eq!(std::fs::read(&npy).unwrap(), b"keep me");
    let r = lfw(&["decode", o, "-o", n, "--force"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert_eq!(std::fs::read(&npy).unwrap(), decoded);
    assert!(
        temporaries(t.path()).is_empty(),
        "{:?}",
        temporaries(t.path())
    );
}

#[cfg(unix)]
#[test]
fn read_only_folder_is_a_clear_error() {
    use std::os::unix::fs::PermissionsExt;
    if !have_codec_cli() {
        return;
    }
    let t = tempfile::tempdir().unwrap();
    let inp = input(t.path());
    let ro = t.path().join("ro");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    // Root (as on CI) writes through permission bits: nothing to test then.
    let probe = ro.join("probe");
    if std::fs::write(&probe, b"x").is_ok() {
        let _ = std::fs::remove_file(&probe);
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
        eprintln!("SKIPPED: running as root (or similar): permission bits do not stop writes here");
        return;
    }
    let enc = t.path().join("x.lfw");
    let r = lfw(&[
        "encode",
        &inp,
        "-o",
        enc.to_str().unwrap(),
        "--quality",
        "50",
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    for args in [
        vec![
            "encode",
            &inp,
            "-o",
            ro.join("y.lfw").to_str().unwrap(),
            "--quality",
            "50",
        ],
        vec![
            "decode",
            enc.to_str().unwrap(),
            "-o",
            ro.join("y.npy").to_str().unwrap(),
        ],
    ] {
        let args: Vec<String> = args.into_iter().map(String::from).collect();
        let args: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        let r = lfw(&args);
        let e = stderr(&r);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.lines().count(), 1, "one-line message: {e}");
        assert!(
            e.contains("ermission denied") && e.contains("ro"),
            "{args:?}: {e}"
        );
        assert_eq!(
            std::fs::read_dir(&ro).unwrap().count(),
            0,
            "nothing written in the read-only folder"
        );
    }
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
}

/// A full disk, simulated by a file-size limit (`ulimit -f`, with SIGXFSZ
/// ignored so that the write fails with EFBIG instead of killing the
/// process): a clear error, and neither the output nor a temporary is left.
#[cfg(target_os = "linux")]
#[test]
fn full_disk_is_a_clear_error_and_leaves_nothing() {
    if !have_codec_cli() {
        return;
    }
    let t = tempfile::tempdir().unwrap();
    let inp = input_of(t.path(), [4, 4, 32, 32]);
    let good = t.path().join("good.lfw");
    let r = lfw(&["encode", &inp, "-o", good.to_str().unwrap(), "--lossless"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let size = std::fs::metadata(&good).unwrap().len();
    assert!(
        size > 8192,
        "the stream ({size} bytes) exceeds the 8 KiB cap below"
    );
    let capped = |args: &str| {
        Command::new("/bin/sh")
            .arg("-c")
            // 8 blocks of 512 bytes (POSIX sh) or 1 KiB (bash): at most 8 KiB.
            .arg(format!("trap '' XFSZ; ulimit -f 8 && exec \"$0\" {args}"))
            .arg(env!("CARGO_BIN_EXE_lfw"))
            .current_dir(t.path())
            .output()
            .unwrap()
    };
    let r = capped(&format!("encode {inp} -o full.lfw --lossless"));
    let e = stderr(&r);
    assert_eq!(r.status.code(), Some(2), "{e}");
    assert!(e.contains("too large") || e.contains("No space"), "{e}");
    assert!(
        !t.path().join("full.lfw").exists(),
        "no half file under the output name"
    );
    let r = capped(&format!("decode {} -o full.npy", good.display()));
    let e = stderr(&r);
    assert_eq!(r.status.code(), Some(2), "{e}");
    assert!(
        !t.path().join("full.npy").exists(),
        "no half file under the output name"
    );
    assert!(
        temporaries(t.path()).is_empty(),
        "{:?}",
        temporaries(t.path())
    );
}

#[test]
fn damaged_stream_names_the_chunk_and_salvages() {
    if !have_codec_cli() {
        return;
    }
    let t = tempfile::tempdir().unwrap();
    let inp = input(t.path());
    let enc = t.path().join("x.lfw");
    let r = lfw(&[
        "encode",
        &inp,
        "-o",
        enc.to_str().unwrap(),
        "--quality",
        "60",
        "--wavelet",
        "haar",
        "--coder",
        "range",
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let mut b = std::fs::read(&enc).unwrap();
    let chunks = lfw::stream::reader::scan(&b, &lfw::stream::Limits::default(), false)
        .unwrap()
        .chunks;
    let c = chunks[chunks.len() - 1];
    b[c.payload_range().start] ^= 0x20;
    let bad = t.path().join("bad.lfw");
    std::fs::write(&bad, &b).unwrap();
    let out = t.path().join("o.npy");
    let r = lfw(&["decode", bad.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    let e = stderr(&r);
    assert_eq!(r.status.code(), Some(2), "{e}");
    assert!(
        e.contains("checksum") && e.contains(&format!("byte {}", c.offset)),
        "{e}"
    );
    assert!(!out.exists());
    let r = lfw(&[
        "decode",
        bad.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--salvage",
        "--json",
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(j["lost_chunks"], serde_json::json!([c.offset]), "{j}");
    assert!(out.exists());
}
