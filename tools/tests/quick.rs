//! Runs `lfw-bench --quick --tiny` and checks that what it writes is well
//! formed: the JSON parses, every speed row carries an error figure, the
//! report and the plots are there. Not that anything is fast.

use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

/// Speed keys: a row holding one of these must also hold `error`.
const SPEED_KEYS: [&str; 6] = ["fps", "qps", "encode_mb_s", "decode_mb_s", "open", "query"];

fn check_error(e: &Value, at: &str) {
    let psnr = &e["psnr_db"];
    let max = e["max_abs_error"]
        .as_f64()
        .unwrap_or_else(|| panic!("{at}: error without max_abs_error: {e}"));
    assert!(max.is_finite() && max >= 0.0, "{at}: max error {max}");
    match psnr.as_f64() {
        Some(p) => assert!(
            p.is_finite() && p > 0.0 && max > 0.0,
            "{at}: psnr {p}, max {max}"
        ),
        // No PSNR means the two agree exactly.
        None => assert!(psnr.is_null() && max == 0.0, "{at}: psnr {psnr}, max {max}"),
    }
}

fn check_positive(v: &Value, at: &str) {
    let m = v["median"].as_f64().or_else(|| v["median_s"].as_f64());
    let m = m.unwrap_or_else(|| panic!("{at}: speed without a median: {v}"));
    assert!(m.is_finite() && m > 0.0, "{at}: median {m}");
}

/// Walks every object; returns how many speed rows it checked.
fn walk(v: &Value, at: &str) -> usize {
    match v {
        Value::Object(map) => {
            let mut n = 0;
            let speeds: Vec<&str> = SPEED_KEYS
                .iter()
                .copied()
                .filter(|k| map.contains_key(*k))
                .collect();
            if !speeds.is_empty() {
                let e = map.get("error").unwrap_or_else(|| {
                    panic!("{at}: speed row {speeds:?} without an error figure")
                });
                check_error(e, at);
                for k in speeds {
                    check_positive(&map[k], &format!("{at}.{k}"));
                }
                n += 1;
            }
            for (k, x) in map {
                n += walk(x, &format!("{at}.{k}"));
            }
            n
        }
        Value::Array(a) => a
            .iter()
            .enumerate()
            .map(|(i, x)| walk(x, &format!("{at}[{i}]")))
            .sum(),
        _ => 0,
    }
}

#[test]
fn quick_tiny_run_writes_well_formed_results() {
    let out: PathBuf = std::env::temp_dir().join(format!("lfw-bench-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let st = Command::new(env!("CARGO_BIN_EXE_lfw-bench"))
        .args(["--quick", "--tiny", "--out"])
        .arg(&out)
        .output()
        .expect("run lfw-bench");
    assert!(
        st.status.success(),
        "lfw-bench failed: {}",
        String::from_utf8_lossy(&st.stderr)
    );

    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap())
            .expect("results.json parses");
    assert!(json["machine"]["cores"].as_u64().unwrap() >= 1);
    assert!(!json["machine"]["cpu"].as_str().unwrap().is_empty());

    // Table 1: every source with and without AA at the table size.
    let rows = json["render"]["rows"].as_array().unwrap();
    let side = rows[0]["side"].as_u64().unwrap();
    for src in [
        "direct",
        "stream-walk",
        "stream-cache",
        "stream-cache-first",
    ] {
        for aa in ["none", "bilinear"] {
            assert!(
                rows.iter()
                    .any(|r| r["side"] == side && r["source"] == src && r["aa"] == aa),
                "Table 1 lacks {src}/{aa}"
            );
        }
    }
    // The reference frame is the direct bilinear render: it must compare exact.
    let refr = rows
        .iter()
        .find(|r| r["side"] == side && r["source"] == "direct" && r["aa"] == "bilinear")
        .unwrap();
    assert!(refr["error"]["psnr_db"].is_null());

    for sec in ["codec", "queries", "progressive", "scaling"] {
        assert!(
            !json[sec].as_array().unwrap().is_empty(),
            "section {sec} is empty"
        );
    }
    let speed_rows = walk(&json, "$");
    let expected = rows.len()
        + json["render"]["prefix_rows"].as_array().unwrap().len()
        + ["codec", "queries", "progressive", "scaling"]
            .iter()
            .map(|s| json[*s].as_array().unwrap().len())
            .sum::<usize>();
    assert_eq!(
        speed_rows, expected,
        "every row is a speed row with an error figure"
    );

    let md = std::fs::read_to_string(out.join("RESULTS.md")).unwrap();
    for needle in [
        "Table 1",
        "417",
        "228",
        "Codec throughput",
        "Point queries",
        "Scaling",
        "Commit",
    ] {
        assert!(md.contains(needle), "RESULTS.md lacks '{needle}'");
    }
    for svg in [
        "psnr_vs_bpp.svg",
        "fps_vs_psnr.svg",
        "queries_vs_psnr.svg",
        "scaling.svg",
        "progressive.svg",
    ] {
        let s = std::fs::read_to_string(out.join(svg)).unwrap();
        assert!(
            s.starts_with("<svg") && s.trim_end().ends_with("</svg>"),
            "{svg} is not an SVG document"
        );
        assert!(
            s.contains("<polyline") || s.contains("<circle"),
            "{svg} draws nothing"
        );
    }

    // A second run into the same folder refuses before measuring, exit 2,
    // one line, and leaves the report as it was.
    let before = std::fs::read(out.join("results.json")).unwrap();
    let again = Command::new(env!("CARGO_BIN_EXE_lfw-bench"))
        .args(["--quick", "--tiny", "--out"])
        .arg(&out)
        .output()
        .expect("run lfw-bench");
    let err = String::from_utf8_lossy(&again.stderr);
    assert_eq!(again.status.code(), Some(2), "{err}");
    assert!(err.contains("exists (use --force"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert_eq!(std::fs::read(out.join("results.json")).unwrap(), before);
    // What the first run printed is exactly what it wrote.
    let printed: Vec<String> = String::from_utf8_lossy(&st.stdout)
        .lines()
        .map(|l| {
            let p = PathBuf::from(l.trim());
            p.file_name().unwrap().to_string_lossy().into_owned()
        })
        .collect();
    let mut listed: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    listed.sort();
    let mut printed_sorted = printed.clone();
    printed_sorted.sort();
    assert_eq!(printed_sorted, listed, "files written vs printed");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn default_output_is_out_not_docs() {
    // Refusal is checked before any measurement, so this is instant: a
    // folder holding a results.json is refused, whatever else it holds.
    let d = tempfile_dir("default-out");
    std::fs::create_dir_all(d.join("out")).unwrap();
    std::fs::write(d.join("out/results.json"), "{}").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_lfw-bench"))
        .current_dir(&d)
        .args(["--tiny"])
        .output()
        .expect("run lfw-bench");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("out/results.json exists"), "{err}");
    assert_eq!(
        std::fs::read_to_string(d.join("out/results.json")).unwrap(),
        "{}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

fn tempfile_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfw-bench-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
