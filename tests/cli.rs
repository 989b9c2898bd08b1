//! The `lfw` binary: synth, compare, view, exit codes and --force.
use std::path::Path;
use std::process::{Command, Output};

fn lfw(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lfw"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn synth_then_compare_with_itself_is_infinite_psnr_and_zero_error() {
    let d = tempfile::tempdir().unwrap();
    let o = lfw(
        d.path(),
        &["synth", "planes", "--dims", "9,9,256,256", "-o", "p.npy"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("9x9x256x256"));
    let o = lfw(d.path(), &["compare", "p.npy", "p.npy", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert_eq!(j["psnr_rgb"], "inf");
    assert_eq!(j["psnr_y"], "inf");
    assert_eq!(j["psnr_yuv"], "inf");
    assert_eq!(j["mse"], 0.0);
    assert_eq!(j["max_abs_error"], 0.0);

    let o = lfw(d.path(), &["compare", "p.npy", "p.npy"]);
    let text = stdout(&o);
    assert!(text.contains("psnr_rgb       inf dB"), "{text}");
    assert!(text.contains("max_abs_error  0"), "{text}");
}

#[test]
fn view_grid_export_reimports_as_the_same_field_and_a_noisy_copy_is_finite() {
    let d = tempfile::tempdir().unwrap();
    let o = lfw(
        d.path(),
        &[
            "synth", "noise", "--dims", "3,2,8,5", "--seed", "3", "-o", "n.npy",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = lfw(d.path(), &["view", "n.npy", "-o", "views", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert_eq!(j["views"], 6);
    assert!(d.path().join("views/view_02_01.png").exists());
    let o = lfw(
        d.path(),
        &["compare", "n.npy", "views", "--json", "--per-view"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert_eq!(j["psnr_rgb"], "inf");
    assert_eq!(j["views"].as_array().unwrap().len(), 6);

    // Another seed: a finite PSNR, and a max error no larger than 255.
    let o = lfw(
        d.path(),
        &["compare", "n.npy", "synth:noise@3,2,8,5:seed=4", "--json"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    let p = j["psnr_rgb"].as_f64().unwrap();
    // Two independent uniform u8 fields: MSE about 2 * 255^2 / 12, PSNR about 7.8 dB.
    assert!((5.0..11.0).contains(&p), "{p}");
    assert!(j["max_abs_error"].as_f64().unwrap() <= 255.0);

    // --centre is camera (N1/2, N2/2) = (1, 1).
    let o = lfw(d.path(), &["view", "n.npy", "--centre", "-o", "c.png"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = image::open(d.path().join("c.png")).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (5, 8));
    let lf = lfw::field::open(d.path().join("n.npy").to_str().unwrap()).unwrap();
    assert_eq!(img.get_pixel(4, 7)[2] as f32, lf.get([1, 1, 7, 4], 2));
}

#[test]
fn existing_outputs_need_force_and_bad_input_exits_2() {
    let d = tempfile::tempdir().unwrap();
    let args = ["synth", "constant", "--dims", "1,1,2,2", "-o", "c.npy"];
    assert!(lfw(d.path(), &args).status.success());
    let o = lfw(d.path(), &args);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("exists"), "{}", stderr(&o));
    let mut forced = args.to_vec();
    forced.push("--force");
    assert!(lfw(d.path(), &forced).status.success());

    assert!(lfw(d.path(), &["view", "c.npy", "--centre", "-o", "c.png"])
        .status
        .success());
    let o = lfw(d.path(), &["view", "c.npy", "--centre", "-o", "c.png"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(lfw(d.path(), &["view", "c.npy", "-o", "v"])
        .status
        .success());
    assert_eq!(
        lfw(d.path(), &["view", "c.npy", "-o", "v"]).status.code(),
        Some(2)
    );

    for bad in [
        &["compare", "missing.npy", "c.npy"][..],
        &["compare", "c.npy", "synth:constant@1,1,2,3"],
        &["synth", "teapot", "-o", "t.npy"],
        &["synth", "planes", "--dims", "9,0,4,4", "-o", "t.npy"],
        &["synth", "planes", "-o", "t.png"],
        &["view", "c.npy", "--at", "5,5", "-o", "x.png"],
    ] {
        let o = lfw(d.path(), bad);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
        assert!(!stderr(&o).is_empty());
    }
    // Our own errors are one line.
    let o = lfw(d.path(), &["compare", "missing.npy", "c.npy"]);
    assert_eq!(stderr(&o).trim().lines().count(), 1, "{}", stderr(&o));
    assert!(!d.path().join("t.npy").exists());
}

#[test]
fn help_explains_every_command_with_an_example() {
    let d = tempfile::tempdir().unwrap();
    for cmd in ["synth", "compare", "view"] {
        let o = lfw(d.path(), &[cmd, "--help"]);
        assert!(o.status.success());
        assert!(stdout(&o).contains("Example"), "{cmd}");
        assert!(stdout(&o).contains(&format!("lfw {cmd} ")), "{cmd}");
    }
}

#[test]
fn completions_cover_every_command_and_flag() {
    let d = tempfile::tempdir().unwrap();
    let o = lfw(d.path(), &["completions", "bash"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = stdout(&o);
    assert!(s.contains("_lfw()"), "not a bash completion function");
    for word in [
        "render",
        "encode",
        "completions",
        "--focus-disparity",
        "--focus-depth",
        "--lossless",
        "--salvage",
    ] {
        assert!(s.contains(word), "bash completions lack {word}");
    }
    for shell in ["zsh", "fish", "elvish", "powershell"] {
        let o = lfw(d.path(), &["completions", shell]);
        assert!(o.status.success(), "{shell}: {}", stderr(&o));
        assert!(stdout(&o).contains("focus-disparity"), "{shell}");
    }
    let o = lfw(d.path(), &["completions", "tcsh"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("invalid value 'tcsh'"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn demo_prefix_renders_like_a_fresh_file_of_its_size() {
    let d = tempfile::tempdir().unwrap();
    let o = lfw(
        d.path(),
        &[
            "demo",
            "synth:planes@5,5,64,64",
            "--size",
            "96",
            "-o",
            "out",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    let rows = rows.as_array().unwrap();
    let row = |what: &str| {
        rows.iter()
            .find(|r| r["what"].as_str().unwrap().contains(what))
            .unwrap_or_else(|| panic!("no row {what:?} in {rows:?}"))
    };
    let db = |what: &str| row(what)["psnr_db"].as_f64().unwrap();
    let (whole, prefix, fresh) = (db("whole stream"), db("prefix"), db("fresh encode"));
    // The fresh file has the prefix's bytes (the budget is met within 1%).
    let bytes = |what: &str| row(what)["bytes"].as_u64().unwrap() as f64;
    let (pb, fb) = (bytes("prefix"), bytes("fresh encode"));
    assert!(
        (fb - pb).abs() <= 0.02 * pb,
        "fresh {fb} bytes, prefix {pb}"
    );
    // A prefix is a small file, not a broken one (render PSNR in RGB).
    assert!(
        prefix >= fresh - 1.0,
        "prefix {prefix:.2} dB, fresh encode {fresh:.2} dB"
    );
    assert!(
        whole > prefix + 3.0,
        "whole {whole:.2} dB, prefix {prefix:.2} dB"
    );
    for f in [
        "scene.lfw",
        "direct.png",
        "stream.png",
        "prefix.png",
        "fresh.png",
    ] {
        assert!(d.path().join("out").join(f).is_file(), "{f} not written");
    }
}
