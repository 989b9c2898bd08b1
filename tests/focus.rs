//! Refocusing: `Bench::with_focus_depth`, `depth_of_disparity`, the numbers
//! in formats/benches/refocus.toml's comment, and `lfw render
//! --focus-disparity / --focus-depth` on a field whose content sits at one
//! known disparity.
use lfw::field::{Geometry, LightField, Samples};
use lfw::optics::{depth_of_disparity, Bench, Element};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn refocus_bench() -> Bench {
    Bench::from_path(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("formats/benches/refocus.toml"),
    )
    .unwrap()
}

fn image_distance(b: &Bench) -> f64 {
    match b.elements[0] {
        Element::Transport { v } => v[2],
        e => panic!("first element {e:?}"),
    }
}

#[test]
fn refocus_toml_comment_numbers_hold() {
    // "s = 1 focuses at infinity ...; s = 1.0224 focuses on disparity -1.5 px
    // and s = 0.9754 on +1.5 px for 512-pixel views of a 9x9 array."
    let dims = [9, 9, 512, 512];
    let g = Geometry::default_for(dims);
    let b = refocus_bench();
    let s = |d: f64| {
        image_distance(
            &b.with_focus_depth(depth_of_disparity(&g, dims, d).unwrap())
                .unwrap(),
        )
    };
    assert!((s(0.0) - 1.0).abs() < 1e-12, "{}", s(0.0));
    assert!((s(-1.5) - 1.0224).abs() < 5e-5, "{}", s(-1.5));
    assert!((s(1.5) - 0.9754).abs() < 5e-5, "{}", s(1.5));
    // Content in front of the array (z > 0) has negative disparity.
    assert!(depth_of_disparity(&g, dims, -1.5).unwrap() > 0.0);
    assert_eq!(depth_of_disparity(&g, dims, 0.0).unwrap(), f64::INFINITY);
}

#[test]
fn focus_depth_solves_the_conjugate_plane_and_refuses_what_it_cannot_do() {
    // s f / (s - f) = 3 + z beyond the lens: z = 1 needs s = 4/3.
    let b = refocus_bench().with_focus_depth(1.0).unwrap();
    assert!((image_distance(&b) - 4.0 / 3.0).abs() < 1e-12);
    // A bench that starts with a lens has no image distance to move.
    let mut p = Bench::from_path(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("formats/benches/perspective.toml"),
    )
    .unwrap();
    let e = p.with_focus_depth(1.0).unwrap_err().to_string();
    assert!(e.contains("first element must be a transport"), "{e}");
    // Free space only: nothing focuses.
    p.elements = vec![Element::Transport { v: [0.0, 0.0, 1.0] }];
    assert!(p.with_focus_depth(1.0).is_err());
    assert!(refocus_bench().with_focus_depth(f64::NAN).is_err());
}

/// `dims` views of a texture of three sinusoids (periods 7 to 11 pixels)
/// that moves `disparity` whole pixels per view step on both axes (view
/// `v + 1` at `p + disparity` shows what view `v` shows at `p`), gray u8.
fn sheared_waves(dims: [usize; 4], disparity: i64) -> LightField {
    let [n1, n2, n3, n4] = dims;
    let tau = std::f64::consts::TAU;
    let tex = |t1: f64, t2: f64| {
        128.0
            + 40.0 * (tau * t1 / 7.0).sin()
            + 40.0 * (tau * t2 / 9.0 + 1.0).sin()
            + 30.0 * (tau * (t1 + t2) / 11.0 + 2.0).sin()
    };
    let mut v = Vec::with_capacity(dims.iter().product());
    for i1 in 0..n1 {
        for i2 in 0..n2 {
            let o1 = -disparity * (i1 as i64 - (n1 / 2) as i64);
            let o2 = -disparity * (i2 as i64 - (n2 / 2) as i64);
            for p1 in 0..n3 {
                for p2 in 0..n4 {
                    let t = tex((o1 + p1 as i64) as f64, (o2 + p2 as i64) as f64);
                    v.push(t.round().clamp(0.0, 255.0) as u8);
                }
            }
        }
    }
    LightField::new(dims, 1, Samples::U8(v)).unwrap()
}

fn lfw(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lfw"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

/// Mean squared difference of two gray PNGs over their centre half.
fn mse(a: &Path, b: &Path) -> f64 {
    let (a, b) = (
        image::open(a).unwrap().to_luma8(),
        image::open(b).unwrap().to_luma8(),
    );
    let (w, h) = a.dimensions();
    assert_eq!((w, h), b.dimensions());
    let mut e = 0.0;
    let mut n = 0.0;
    for y in h / 4..3 * h / 4 {
        for x in w / 4..3 * w / 4 {
            e += (a.get_pixel(x, y)[0] as f64 - b.get_pixel(x, y)[0] as f64).powi(2);
            n += 1.0;
        }
    }
    e / n
}

#[test]
fn render_focused_at_the_content_disparity_is_sharper_than_at_the_opposite_sign() {
    let t = tempfile::tempdir().unwrap();
    let bench = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("formats/benches/refocus.toml");
    let bench = bench.to_str().unwrap();
    for disparity in [2i64, -2] {
        let npy = t.path().join(format!("d{disparity}.npy"));
        lfw::field::save_npy(&sheared_waves([9, 9, 96, 96], disparity), &npy, false).unwrap();
        let render = |name: &str, extra: &[&str]| {
            let out = t.path().join(name);
            let mut args = vec![
                "render",
                npy.to_str().unwrap(),
                "--bench",
                bench,
                "--size",
                "64x64",
                "--aperture-samples",
                "64",
                "-o",
                out.to_str().unwrap(),
            ];
            args.extend_from_slice(extra);
            let o = lfw(t.path(), &args);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            (out, String::from_utf8_lossy(&o.stderr).into_owned())
        };
        let d = disparity.to_string();
        let wrong = (-disparity).to_string();
        // Each against its ground truth: the pinhole image of the same
        // bench (the same image distance, so the same magnification), which
        // is sharp at every depth.
        let blur = |name: &str, focus: &[&str]| {
            let (img, msg) = render(&format!("{name}{d}.png"), focus);
            let mut pinhole = focus.to_vec();
            pinhole.extend_from_slice(&["--aperture", "0"]);
            let (pin, note) = render(&format!("{name}{d}-pinhole.png"), &pinhole);
            assert!(note.contains("note: the bench is a pinhole"), "{note}");
            (mse(&img, &pin), msg)
        };
        let (er, msg) = blur("right", &["--focus-disparity", &d]);
        assert!(msg.contains("focused at disparity"), "{msg}");
        assert!(
            msg.contains("loaded in") && msg.contains("rendered in"),
            "{msg}"
        );
        let (ew, _) = blur("wrong", &["--focus-disparity", &wrong]);
        let (ei, msg) = blur("inf", &["--focus-depth", "inf"]);
        assert!(msg.contains("focused at infinity"), "{msg}");
        eprintln!("disparity {d}: MSE vs pinhole: focused {er}, opposite sign {ew}, infinity {ei}");
        // The aperture blurs the waves away unless it focuses on their plane.
        assert!(
            4.0 * er < ew,
            "disparity {d}: focused {er}, opposite sign {ew}"
        );
        assert!(
            2.0 * er < ei,
            "disparity {d}: focused {er}, at infinity {ei}"
        );

        // The same focus as a depth gives the same image, byte for byte.
        let g = Geometry::default_for([9, 9, 96, 96]);
        let z = depth_of_disparity(&g, [9, 9, 96, 96], disparity as f64).unwrap();
        let (by_depth, _) = render(
            &format!("depth{d}.png"),
            &["--focus-depth", &format!("{z:?}")],
        );
        assert_eq!(
            image::open(&by_depth).unwrap().to_luma8(),
            image::open(t.path().join(format!("right{d}.png")))
                .unwrap()
                .to_luma8(),
            "disparity {d} = depth {z}"
        );
    }
    // One focus flag at a time; a one-line error with exit code 2.
    let npy = t.path().join("d2.npy");
    let o = lfw(
        t.path(),
        &[
            "render",
            npy.to_str().unwrap(),
            "--bench",
            bench,
            "--focus-disparity",
            "1",
            "--focus-depth",
            "3",
            "-o",
            "x.png",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    let perspective =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("formats/benches/perspective.toml");
    let o = lfw(
        t.path(),
        &[
            "render",
            npy.to_str().unwrap(),
            "--bench",
            perspective.to_str().unwrap(),
            "--focus-disparity",
            "1",
            "-o",
            "x.png",
        ],
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    assert!(e.contains("first element must be a transport"), "{e}");
    assert!(!t.path().join("x.png").exists());
}
