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
    let _ = std::fs::remove_dir_all(&out);
}
