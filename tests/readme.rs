//! The README's tour of the command line, run as written: every ```` ```sh ````
//! block of its "A tour of the command line" section, in order, in one bash
//! process started from the repository root, against the `lfw` binary this
//! test builds. The README cannot drift from the CLI.
//!
//! Two things differ from a reader's paste, both printed on stderr:
//!
//! - `cargo ...` lines are skipped (cargo built the binary already), and the
//!   built binary's folder goes first on `PATH`;
//! - `$DATA` points to small synthetic stand-ins for `../shared/data`
//!   (`hci-antinous` as 9 x 9 views of 64 x 64, `lytro-flowers1` as 10 x 10
//!   of 32 x 32, both `view_RR_CC.png` folders), so the test runs in seconds
//!   with or without the real data. `LFW_README_REAL_DATA=1` uses the real
//!   folder instead (minutes; skipped with a message when it is absent).
//!
//! `mktemp -d` makes the scratch folder inside the test's own temporary
//! folder (`TMPDIR`), which is removed afterwards.
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The ```` ```sh ```` blocks of the README section titled `title`, as lines.
fn sh_blocks(readme: &str, title: &str) -> Vec<Vec<String>> {
    let start = readme
        .find(&format!("\n## {title}\n"))
        .unwrap_or_else(|| panic!("README has no section '## {title}'"));
    let rest = &readme[start + 1..];
    let end = rest[3..].find("\n## ").map_or(rest.len(), |e| e + 3);
    let section = &rest[..end];
    let mut blocks = Vec::new();
    let mut cur: Option<Vec<String>> = None;
    for line in section.lines() {
        match (&mut cur, line.trim_end()) {
            (None, "```sh") => cur = Some(Vec::new()),
            (Some(_), "```") => blocks.push(cur.take().unwrap()),
            (Some(b), l) => b.push(l.to_string()),
            (None, _) => {}
        }
    }
    assert!(cur.is_none(), "unclosed code block in '## {title}'");
    blocks
}

/// A single-quoted bash word.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn lfw(args: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_lfw"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "lfw {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Synthetic `hci-antinous` and `lytro-flowers1` view folders under `dir`.
fn stand_ins(dir: &Path) {
    for (name, spec) in [
        ("hci-antinous", "synth:planes@9,9,64,64"),
        ("lytro-flowers1", "synth:planes@10,10,32,32"),
    ] {
        let out = dir.join(name);
        lfw(&["view", spec, "-o", out.to_str().unwrap()]);
    }
}

#[test]
fn readme_tour_runs_in_order_from_a_scratch_folder() {
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let blocks = sh_blocks(&readme, "A tour of the command line");
    assert!(blocks.len() >= 3, "the tour has {} sh blocks", blocks.len());

    let tmp = tempfile::tempdir().unwrap();
    let data = if std::env::var_os("LFW_README_REAL_DATA").is_some() {
        let real = repo().join("../shared/data");
        if !real.join("hci-antinous").is_dir() || !real.join("lytro-flowers1").is_dir() {
            eprintln!(
                "readme: skipped: LFW_README_REAL_DATA is set but {} lacks hci-antinous or lytro-flowers1",
                real.display()
            );
            return;
        }
        real
    } else {
        let d = tmp.path().join("data");
        stand_ins(&d);
        d
    };
    let bin = Path::new(env!("CARGO_BIN_EXE_lfw")).parent().unwrap();
    let pwd_file = tmp.path().join("pwd-at-end");

    let mut script = String::from(
        "set -eo pipefail\ntrap 'echo \"README line failed: $BASH_COMMAND\" >&2' ERR\n",
    );
    let mut commands = 0;
    for (i, block) in blocks.iter().enumerate() {
        for line in block {
            let t = line.trim_start();
            if t.starts_with("cargo ") {
                eprintln!("readme: skipped (cargo built lfw for this test): {t}");
                continue;
            }
            if !t.is_empty() && !t.starts_with('#') {
                commands += 1;
            }
            script.push_str(line);
            script.push('\n');
        }
        if i == 0 {
            // After the setup block: this test's binary and the stand-ins.
            script.push_str(&format!(
                "export PATH={}:\"$PATH\" DATA={}\n",
                quote(bin.to_str().unwrap()),
                quote(data.to_str().unwrap())
            ));
        }
    }
    script.push_str(&format!("pwd > {}\n", quote(pwd_file.to_str().unwrap())));
    assert!(commands >= 20, "the tour has only {commands} commands");

    let o = Command::new("bash")
        .arg("-c")
        .arg(&script)
        .current_dir(repo())
        .env("TMPDIR", tmp.path())
        .stdin(std::process::Stdio::null())
        .output()
        .expect("run bash");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "the README tour failed:\n{}",
        err.lines()
            .rev()
            .take(15)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect::<Vec<_>>()
            .join("\n")
    );

    // It ran in a scratch folder inside TMPDIR, not in the repository.
    let end = PathBuf::from(std::fs::read_to_string(&pwd_file).unwrap().trim());
    assert!(
        end.starts_with(tmp.path()) && end != tmp.path(),
        "the tour ended in {}, not in a scratch folder",
        end.display()
    );
    // Every output the tour names at its end is there.
    for f in [
        "planes.npy",
        "paper.lfw",
        "antinous.lfw",
        "antinous-prefix.npy",
        "antinous.npy",
        "salvaged.npy",
        "piped.png",
        "frames/frame_0030.png",
    ] {
        assert!(end.join(f).exists(), "the tour did not make {f}");
    }
    assert!(
        end.join("prefixes").is_dir(),
        "the tour did not make prefixes/"
    );
}

#[test]
fn section_extraction_finds_blocks_and_stops_at_the_next_section() {
    let md = "# t\n\n## A\n\n```sh\na1\n```\n\ntext\n\n```rust\nno\n```\n\n```sh\na2\n# c\n```\n\n## B\n\n```sh\nb\n```\n";
    assert_eq!(
        sh_blocks(md, "A"),
        vec![
            vec!["a1".to_string()],
            vec!["a2".to_string(), "# c".to_string()]
        ]
    );
    assert_eq!(sh_blocks(md, "B"), vec![vec!["b".to_string()]]);
}

#[test]
fn readme_starts_with_the_demo_and_the_tests() {
    // The first commands a newcomer pastes: the demo, then every test.
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let first = readme.find("```sh\n").expect("README has no sh block");
    let block = &readme[first + 6..];
    let block = &block[..block.find("```").unwrap()];
    assert_eq!(
        block,
        "cargo run --release -- demo\ncargo test --workspace\n"
    );
    assert!(
        !readme[..first].contains("```"),
        "a code block comes before the demo"
    );
}
