//! The `lfw encode`, `lfw decode` and `lfw info` commands, end to end.
use std::process::Command;

fn lfw(args: &[&str]) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_lfw"))
        .args(args)
        .output()
        .expect("run lfw");
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn json(s: &str) -> serde_json::Value {
    serde_json::from_str(s.trim()).unwrap_or_else(|e| panic!("{e}: {s}"))
}

#[test]
fn encode_decode_info_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    let src = "synth:noise@3,4,9,10";
    // Lossless: the decoded .npy equals the source bit for bit.
    let (ok, out, err) = lfw(&["encode", src, "-o", &p("l.lfw"), "--lossless", "--json"]);
    assert!(ok, "{err}");
    let e = json(&out);
    let bytes = e["bytes"].as_u64().unwrap();
    assert_eq!(bytes, std::fs::metadata(p("l.lfw")).unwrap().len());
    assert!(
        (e["bpp"].as_f64().unwrap() - 8.0 * bytes as f64 / (3 * 4 * 9 * 10) as f64).abs() < 1e-9
    );
    assert!(e["seconds"].as_f64().is_some() && e["step"].as_f64() == Some(1.0));
    let (ok, out, err) = lfw(&["decode", &p("l.lfw"), "-o", &p("l.npy"), "--json"]);
    assert!(ok, "{err}");
    assert_eq!(json(&out)["bytes_used"].as_u64(), Some(bytes));
    let a = lfw::field::open(&p("l.npy")).unwrap();
    let b = lfw::field::open(src).unwrap();
    assert_eq!(a.samples(), b.samples());
    // No overwrite without --force, exit code 2 and one line.
    let o = Command::new(env!("CARGO_BIN_EXE_lfw"))
        .args(["encode", src, "-o", &p("l.lfw"), "--lossless"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("exists"));
    // A prefix decodes and says how much it used.
    let (ok, out, err) = lfw(&[
        "decode",
        &p("l.lfw"),
        "-o",
        &p("pre.npy"),
        "--bytes",
        "600",
        "--json",
    ]);
    assert!(ok, "{err}");
    let d = json(&out);
    assert!(d["bytes_used"].as_u64().unwrap() <= 600 && d["complete"] == false);
    // Shorter than the header: a clear error.
    let (ok, _, err) = lfw(&["decode", &p("l.lfw"), "-o", &p("x.npy"), "--bytes", "100"]);
    assert!(!ok && err.contains("truncated"), "{err}");
    // info: levels add up to the stream.
    let (ok, out, err) = lfw(&["info", &p("l.lfw"), "--json"]);
    assert!(ok, "{err}");
    let i = json(&out);
    let lv = i["levels"].as_array().unwrap();
    let sum: u64 = lv.iter().map(|l| l["bytes"].as_u64().unwrap()).sum();
    let tables = i["table_bytes"].as_u64().unwrap_or(0);
    assert_eq!(sum + tables + i["header"]["len"].as_u64().unwrap(), bytes);
    let nodes: u64 = lv.iter().map(|l| l["nodes"].as_u64().unwrap()).sum();
    assert_eq!(nodes, i["header"]["total_nodes"].as_u64().unwrap());
    // A rate target: the achieved bpp is reported and below the target.
    let (ok, out, err) = lfw(&["encode", src, "-o", &p("b.lfw"), "--bpp", "2", "--json"]);
    assert!(ok, "{err}");
    let bpp = json(&out)["bpp"].as_f64().unwrap();
    assert!(bpp <= 2.0 && bpp > 0.5, "{bpp}");
}
