//! The `lfw` binary when the reader of its standard output goes away early
//! (`lfw decode ... | head -c 100`): it ends quietly with status 0, no panic.
mod common;

use std::io::Write;
use std::path::Path;
use std::process::{Command, Output, Stdio};

/// Runs `lfw args` with `input` on stdin and the read end of its stdout
/// closed before the input is sent: the command only writes its report
/// after it has read all of stdin, so every write to stdout meets EPIPE.
fn with_stdout_closed(dir: &Path, args: &[&str], input: &[u8]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_lfw"))
        .current_dir(dir)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let mut stdin = child.stdin.take().unwrap();
    stdin.write_all(input).unwrap();
    drop(stdin);
    child.wait_with_output().unwrap()
}

#[test]
fn a_closed_stdout_ends_decode_quietly() {
    let d = tempfile::tempdir().unwrap();
    let o = common::lfw_cli(
        d.path(),
        &[
            "encode",
            "synth:paper@4,4,16,16",
            "-o",
            "s.lfw",
            "--step",
            "4",
        ],
        None,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(d.path().join("s.lfw")).unwrap();

    for (out, json) in [("a.npy", false), ("b.npy", true)] {
        let mut args = vec!["decode", "-", "-o", out];
        if json {
            args.push("--json");
        }
        let o = with_stdout_closed(d.path(), &args, &bytes);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "json {json}: {err}");
        assert!(err.is_empty(), "json {json}: unexpected stderr {err}");
        assert_eq!(o.status.code(), Some(0), "json {json}: {err}");
        // The work itself was done before the report met the closed pipe.
        let npy = std::fs::read(d.path().join(out)).unwrap();
        assert_eq!(&npy[..6], b"\x93NUMPY");
    }
}
