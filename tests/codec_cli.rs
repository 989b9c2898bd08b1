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

/// No Rust Debug spelling in text output: no `[..]` arrays, no enum
/// variant names.
fn assert_human(text: &str, what: &str) {
    for bad in [
        "[",
        "LossyWeighted",
        "Lossless ",
        "Ycbcr601",
        "YcocgR",
        "Orthonormal",
        "Haar",
        "Cdf53",
        "Cdf97",
        "U8",
        "U16",
        "F32",
        "Range",
        "Zstd",
    ] {
        assert!(!text.contains(bad), "{what} prints '{bad}':\n{text}");
    }
}

#[test]
fn text_output_is_for_people_and_says_what_it_rounded() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    let src = "synth:planes@4,4,16,16";
    // Compensated (the rounding note), and layered (the node counts).
    let (ok, out, err) = lfw(&[
        "encode",
        src,
        "-o",
        &p("d.lfw"),
        "--wavelet",
        "cdf53,cdf97",
        "--disparity",
        "0.7,0.65",
        "--layers",
        "3",
        // Layers of trees are a version 1 feature (lfw §4.4).
        "--coder",
        "range",
    ]);
    assert!(ok, "{err}");
    assert_human(&out, "encode");
    assert!(
        err.contains("--disparity 0.7 (x1) is rounded to 0.75")
            && err.contains("--disparity 0.65 (x2) is rounded to 0.625"),
        "{err}"
    );
    assert!(out.contains("disparity      x1 0.75, x2 0.625"), "{out}");
    // Summed over 3 layers, against 3 full trees, never "N of M" with N > M.
    let line = out.lines().find(|l| l.starts_with("nodes")).unwrap();
    assert!(line.contains("kept over 3 layers, of 3 x "), "{line}");
    let (ok, out, err) = lfw(&["info", &p("d.lfw")]);
    assert!(ok, "{err}");
    assert_human(&out, "info");
    for want in [
        "lossy, steps weighted per subband",
        "BT.601 YCbCr",
        "cdf53 on the camera axes (x1, x2), cdf97 on the pixels (d1, d2)",
        "4 x 4 views of 16 x 16 pixels, 3 channels, 8-bit",
        "of 3 x full",
    ] {
        assert!(out.contains(want), "info lacks '{want}':\n{out}");
    }
    // Nodes never exceed the full count in info's table either.
    let table = out.split("coefficients\n").nth(1).unwrap();
    for row in table.lines() {
        let v: Vec<u64> = row.split_whitespace().map(|x| x.parse().unwrap()).collect();
        assert!(v[2] <= v[3], "{row}");
    }
    // A stream of the default coder reads as plainly.
    let (ok, _, err) = lfw(&["encode", src, "-o", &p("v.lfw")]);
    assert!(ok, "{err}");
    let (ok, out, err) = lfw(&["info", &p("v.lfw")]);
    assert!(ok, "{err}");
    assert_human(&out, "info");
    assert!(out.contains("4 x 4 views of 16 x 16 pixels"), "{out}");
    // Exact values get no note.
    let (ok, _, err) = lfw(&[
        "encode",
        src,
        "-o",
        &p("e.lfw"),
        "--wavelet",
        "cdf53",
        "--disparity",
        "-0.625",
    ]);
    assert!(ok, "{err}");
    assert!(!err.contains("rounded"), "{err}");
    // Lossless: reversible colour, named as such.
    let (ok, _, err) = lfw(&[
        "encode",
        src,
        "-o",
        &p("l.lfw"),
        "--lossless",
        "--wavelet",
        "cdf53",
    ]);
    assert!(ok, "{err}");
    let (ok, out, err) = lfw(&["info", &p("l.lfw")]);
    assert!(ok, "{err}");
    assert_human(&out, "info");
    assert!(out.contains("lossless") && out.contains("YCoCg-R"), "{out}");
}

#[test]
fn encode_help_names_the_default_wavelet_and_coder() {
    let (ok, out, err) = lfw(&["encode", "--help"]);
    assert!(ok, "{err}");
    let d = lfw::stream::EncodeOptions::default();
    let name = |v: serde_json::Value| v.as_str().unwrap().to_string();
    let w = |w: lfw::transform::Wavelet| name(serde_json::to_value(w).unwrap());
    let wavelet = if d.wavelets[0] == d.wavelets[1] {
        w(d.wavelets[0])
    } else {
        format!("{},{}", w(d.wavelets[0]), w(d.wavelets[1]))
    };
    let coder = name(serde_json::to_value(d.coder).unwrap());
    let help = |flag: &str| {
        let at = out
            .find(&format!("--{flag} <"))
            .unwrap_or_else(|| panic!("no --{flag}: {out}"));
        let rest = &out[at..];
        let end = rest[2..].find("\n  -").map_or(rest.len(), |e| e + 2);
        rest[..end].to_string()
    };
    let wh = help("wavelet");
    assert!(
        wh.contains("Default") && wh.contains(&format!("`{wavelet}`")),
        "{wh}"
    );
    let ch = help("coder");
    assert!(ch.contains(&format!("`{coder}` (the default")), "{ch}");
}
