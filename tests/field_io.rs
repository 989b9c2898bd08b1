//! Importers and exporters: bit-exact round trips on generated data, the
//! view importers on the real fields of `../shared/data`, and bad inputs.
use lfw::field::{self, npy, views, Geometry, LightField, Samples};
use std::path::{Path, PathBuf};

/// `../shared/data/<name>` from the crate root (or one level further up, for
/// worktrees nested in a folder beside `shared/`), if present.
fn shared_data(name: &str) -> Option<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    ["../shared/data", "../../shared/data"]
        .iter()
        .map(|d| root.join(d).join(name))
        .find(|p| p.is_dir())
}

/// A field whose values are a fixed scramble of their index, covering the
/// type's full range.
fn field(dims: [usize; 4], channels: usize, ty: lfw::SampleType) -> LightField {
    let n: usize = dims.iter().product::<usize>() * channels;
    let idx = (0..n as u64).map(|i| i.wrapping_mul(2654435761) >> 7);
    let samples = match ty {
        lfw::SampleType::U8 => Samples::U8(idx.map(|v| v as u8).collect()),
        lfw::SampleType::U16 => Samples::U16(idx.map(|v| v as u16).collect()),
        lfw::SampleType::F32 => {
            Samples::F32(idx.map(|v| (v % 100_003) as f32 / 7919.0 - 3.5).collect())
        }
    };
    LightField::new(dims, channels, samples).unwrap()
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

#[test]
fn npy_round_trips_bit_exact_for_every_type_with_and_without_channels() {
    let d = tmp();
    for ty in [
        lfw::SampleType::U8,
        lfw::SampleType::U16,
        lfw::SampleType::F32,
    ] {
        for channels in [1, 3, 4] {
            let lf = field([3, 2, 5, 7], channels, ty);
            let p = d.path().join(format!("{ty:?}{channels}.npy"));
            field::save_npy(&lf, &p, false).unwrap();
            let back = field::open(p.to_str().unwrap()).unwrap();
            assert_eq!(back, lf, "{ty:?} x {channels}");
            // A second save needs force.
            assert!(matches!(
                field::save_npy(&lf, &p, false),
                Err(lfw::Error::Exists(_))
            ));
            field::save_npy(&lf, &p, true).unwrap();
        }
    }
}

#[test]
fn npy_layout_matches_numpy_written_by_hand() {
    // What `np.save(f, np.arange(12, dtype='<u2').reshape(1, 2, 2, 1, 3))`
    // writes: the header below (NumPy pads to a multiple of 64 bytes) and
    // the values in C order.
    let header = "{'descr': '<u2', 'fortran_order': False, 'shape': (1, 2, 2, 1, 3), }";
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    // 10 bytes of preamble + 68 of dict + '\n' = 79, padded to 128: the
    // header field is 118 bytes.
    assert_eq!(header.len(), 68);
    let mut h = header.to_string();
    while h.len() < 117 {
        h.push(' ');
    }
    h.push('\n');
    bytes.extend_from_slice(&(h.len() as u16).to_le_bytes());
    bytes.extend_from_slice(h.as_bytes());
    for v in 0u16..12 {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    let lf = npy::parse(&bytes).unwrap();
    assert_eq!(lf.dims(), [1, 2, 2, 1]);
    assert_eq!(lf.channels(), 3);
    // Element (0, 1, 0, 0, 2) of the arange is 1*6 + 0*3 + 0*3 + 2 = 8.
    assert_eq!(lf.get([0, 1, 0, 0], 2), 8.0);
    // And our writer produces exactly these bytes.
    let mut out = Vec::new();
    npy::write(&lf, &mut out).unwrap();
    assert_eq!(out, bytes);
}

#[test]
fn npy_geometry_sidecar_round_trips_and_default_removes_it() {
    let d = tmp();
    let p = d.path().join("g.npy");
    let lf = field([2, 2, 3, 3], 1, lfw::SampleType::U8);
    let g = Geometry {
        lo: [-0.5, -0.25, -1.75, -2.0],
        hi: [0.5, 0.25, 1.75, 2.0],
    };
    let lf2 = lf.clone().with_geometry(g).unwrap();
    field::save_npy(&lf2, &p, false).unwrap();
    assert!(npy::geometry_sidecar(&p).exists());
    assert_eq!(field::open(p.to_str().unwrap()).unwrap().geometry, g);
    field::save_npy(&lf, &p, true).unwrap();
    assert!(!npy::geometry_sidecar(&p).exists());
    assert_eq!(
        field::open(p.to_str().unwrap()).unwrap().geometry,
        Geometry::default_for([2, 2, 3, 3])
    );
}

#[test]
fn view_folders_round_trip_bit_exact_8_and_16_bit() {
    let d = tmp();
    for ty in [lfw::SampleType::U8, lfw::SampleType::U16] {
        for channels in [1, 3, 4] {
            // Odd sizes, and a non-square grid and view.
            let lf = field([3, 5, 7, 4], channels, ty);
            let dir = d.path().join(format!("{ty:?}{channels}"));
            field::export_views(&lf, &dir, false).unwrap();
            assert!(dir.join("view_02_04.png").exists());
            let back = field::open(dir.to_str().unwrap()).unwrap();
            assert_eq!(back, lf, "{ty:?} x {channels}");
            assert!(matches!(
                field::export_views(&lf, &dir, false),
                Err(lfw::Error::Exists(_))
            ));
            field::export_views(&lf, &dir, true).unwrap();
        }
    }
}

#[test]
fn view_names_widen_past_100_views_per_row() {
    assert_eq!(views::view_name([9, 9, 1, 1], 3, 8), "view_03_08.png");
    assert_eq!(views::view_name([128, 9, 1, 1], 3, 8), "view_003_08.png");
}

#[test]
fn stanford_and_hci_namings_import_like_the_view_grid() {
    let d = tmp();
    let lf = field([9, 9, 3, 5], 3, lfw::SampleType::U8);
    let src = d.path().join("src");
    field::export_views(&lf, &src, false).unwrap();
    let stanford = d.path().join("stanford");
    let hci = d.path().join("hci");
    std::fs::create_dir_all(&stanford).unwrap();
    std::fs::create_dir_all(&hci).unwrap();
    for r in 0..9 {
        for c in 0..9 {
            let from = src.join(format!("view_{r:02}_{c:02}.png"));
            let s = format!("out_{r:02}_{c:02}_-{}.5_{}.25.png", 700 + r, 1000 + c);
            std::fs::copy(&from, stanford.join(s)).unwrap();
            let h = format!("input_Cam{:03}.png", r * 9 + c);
            std::fs::copy(&from, hci.join(h)).unwrap();
        }
    }
    // Unrelated files are ignored.
    std::fs::write(hci.join("parameters.cfg"), "x").unwrap();
    std::fs::write(hci.join("gt_disp_lowres.pfm"), "x").unwrap();
    assert_eq!(field::open(stanford.to_str().unwrap()).unwrap(), lf);
    assert_eq!(field::open(hci.to_str().unwrap()).unwrap(), lf);
}

#[test]
fn view_import_reads_pngs_written_independently() {
    // PNGs written by the image crate directly, not by our exporter.
    let d = tmp();
    for r in 0..2u32 {
        for c in 0..3u32 {
            let img = image::RgbImage::from_fn(4, 2, |x, y| {
                image::Rgb([(r * 100 + c * 10 + x) as u8, y as u8, 200])
            });
            img.save(d.path().join(format!("view_{r:02}_{c:02}.png")))
                .unwrap();
        }
    }
    let lf = field::open(d.path().to_str().unwrap()).unwrap();
    assert_eq!(lf.dims(), [2, 3, 2, 4]);
    assert_eq!(lf.channels(), 3);
    // Camera row 1, column 2, pixel row 1, column 3: R = 100 + 20 + 3, G = 1.
    assert_eq!(lf.get([1, 2, 1, 3], 0), 123.0);
    assert_eq!(lf.get([1, 2, 1, 3], 1), 1.0);
    assert_eq!(lf.get([1, 2, 1, 3], 2), 200.0);
    // A 16-bit gray view keeps its values.
    let d16 = tmp();
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(3, 1, |x, _| {
        image::Luma([[0u16, 1234, 65535][x as usize]])
    });
    img.save(d16.path().join("view_00_00.png")).unwrap();
    let lf = field::open(d16.path().to_str().unwrap()).unwrap();
    assert_eq!(lf.samples(), &Samples::U16(vec![0, 1234, 65535]));
}

#[test]
fn single_view_export_writes_the_right_view() {
    let d = tmp();
    let lf = field([2, 3, 4, 5], 3, lfw::SampleType::U8);
    let p = d.path().join("one.png");
    field::export_view(&lf, 1, 2, &p).unwrap();
    let img = image::open(&p).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (5, 4));
    for y in 0..4 {
        for x in 0..5 {
            for c in 0..3 {
                assert_eq!(
                    img.get_pixel(x, y)[c] as f32,
                    lf.get([1, 2, y as usize, x as usize], c)
                );
            }
        }
    }
    assert!(field::export_view(&lf, 2, 0, &p).is_err());
}

fn err_of(dir: &Path) -> String {
    field::open(dir.to_str().unwrap()).unwrap_err().to_string()
}

#[test]
fn bad_view_folders_give_errors_naming_the_file() {
    let d = tmp();
    let lf = field([3, 3, 4, 4], 3, lfw::SampleType::U8);
    let fresh = |name: &str| {
        let dir = d.path().join(name);
        field::export_views(&lf, &dir, false).unwrap();
        dir
    };

    let dir = fresh("missing");
    std::fs::remove_file(dir.join("view_01_02.png")).unwrap();
    let e = err_of(&dir);
    assert!(e.contains("view_01_02.png") && e.contains("missing"), "{e}");

    // A missing corner makes the grid non-rectangular: also reported by name.
    let dir = fresh("corner");
    std::fs::remove_file(dir.join("view_02_02.png")).unwrap();
    std::fs::copy(dir.join("view_00_00.png"), dir.join("view_03_00.png")).unwrap();
    let e = err_of(&dir);
    assert!(e.contains("view_02_02.png"), "{e}");

    let dir = fresh("mixed");
    image::RgbImage::new(5, 4)
        .save(dir.join("view_02_01.png"))
        .unwrap();
    let e = err_of(&dir);
    assert!(e.contains("view_02_01.png") && e.contains("5x4"), "{e}");

    let dir = fresh("channels");
    image::GrayImage::new(4, 4)
        .save(dir.join("view_00_01.png"))
        .unwrap();
    let e = err_of(&dir);
    assert!(e.contains("view_00_01.png"), "{e}");

    let dir = fresh("truncated");
    let p = dir.join("view_01_01.png");
    let bytes = std::fs::read(&p).unwrap();
    for cut in [8, bytes.len() / 2, bytes.len() - 13] {
        std::fs::write(&p, &bytes[..cut]).unwrap();
        let e = err_of(&dir);
        assert!(e.contains("view_01_01.png"), "cut {cut}: {e}");
    }

    let dir = fresh("naming");
    std::fs::copy(dir.join("view_00_00.png"), dir.join("input_Cam000.png")).unwrap();
    assert!(err_of(&dir).contains("naming"));

    let dir = fresh("duplicate");
    std::fs::copy(dir.join("view_00_00.png"), dir.join("view_0_0.png")).unwrap();
    assert!(err_of(&dir).contains("same grid position"));

    let empty = d.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert!(err_of(&empty).contains("no view files"));

    // HCI: a camera index beyond the 9x9 grid, and a missing camera.
    let hci = d.path().join("hci");
    std::fs::create_dir_all(&hci).unwrap();
    std::fs::copy(
        fresh("h").join("view_00_00.png"),
        hci.join("input_Cam000.png"),
    )
    .unwrap();
    let e = err_of(&hci);
    assert!(e.contains("input_Cam001.png"), "{e}");
    std::fs::copy(hci.join("input_Cam000.png"), hci.join("input_Cam081.png")).unwrap();
    assert!(err_of(&hci).contains("outside"));
}

#[test]
fn bad_npy_and_specs_give_errors() {
    let d = tmp();
    let lf = field([2, 2, 3, 3], 3, lfw::SampleType::U16);
    let p = d.path().join("t.npy");
    field::save_npy(&lf, &p, false).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    for cut in [0, 5, 9, 40, 64, bytes.len() - 1] {
        std::fs::write(&p, &bytes[..cut]).unwrap();
        assert!(field::open(p.to_str().unwrap()).is_err(), "cut {cut}");
    }
    // A zero-sized axis.
    let h = "{'descr': '|u1', 'fortran_order': False, 'shape': (2, 0, 3, 3), }";
    let mut z = b"\x93NUMPY\x01\x00".to_vec();
    z.extend_from_slice(&(h.len() as u16).to_le_bytes());
    z.extend_from_slice(h.as_bytes());
    std::fs::write(&p, &z).unwrap();
    let e = field::open(p.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("zero"), "{e}");
    // A NaN sample in a float file.
    let h = "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1, 1, 2), }";
    let mut f = b"\x93NUMPY\x01\x00".to_vec();
    f.extend_from_slice(&(h.len() as u16).to_le_bytes());
    f.extend_from_slice(h.as_bytes());
    f.extend_from_slice(&1.0f32.to_le_bytes());
    f.extend_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&p, &f).unwrap();
    let e = field::open(p.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("not finite"), "{e}");
    // A hostile geometry sidecar.
    field::save_npy(&lf, &p, true).unwrap();
    std::fs::write(
        npy::geometry_sidecar(&p),
        r#"{"lo":[0,0,0,0],"hi":[0,0,0,0]}"#,
    )
    .unwrap();
    assert!(field::open(p.to_str().unwrap()).is_err());
    std::fs::write(npy::geometry_sidecar(&p), "{").unwrap();
    assert!(field::open(p.to_str().unwrap()).is_err());
    std::fs::remove_file(npy::geometry_sidecar(&p)).unwrap();
    // Not a light field at all, or not there.
    std::fs::write(&p, b"hello").unwrap();
    assert!(field::open(p.to_str().unwrap()).is_err());
    assert!(field::open(d.path().join("nope.npy").to_str().unwrap()).is_err());
    assert!(field::open("synth:planes@9,0,4,4").is_err());
    assert!(field::open("synth:planes@9,9,4").is_err());
    assert!(field::open("synth:nosuchscene").is_err());
}

#[test]
fn real_view_grids_import_with_the_right_size_and_pixels() {
    let Some(dir) = shared_data("hci-antinous") else {
        eprintln!("skipping: ../shared/data/hci-antinous not found");
        return;
    };
    let lf = field::open(dir.to_str().unwrap()).unwrap();
    assert_eq!(lf.dims(), [9, 9, 512, 512]);
    assert_eq!(lf.channels(), 3);
    assert_eq!(lf.sample_type(), lfw::SampleType::U8);
    // One pixel against the image crate's own decode of that one file:
    // camera row 2, column 6, pixel row 300, column 41.
    let img = image::open(dir.join("view_02_06.png")).unwrap().to_rgb8();
    let px = img.get_pixel(41, 300);
    for c in 0..3 {
        assert_eq!(lf.get([2, 6, 300, 41], c), px[c] as f32);
    }

    // The same files under HCI names (links, not copies) give the same field.
    let d = tmp();
    for r in 0..9 {
        for c in 0..9 {
            let from = dir.join(format!("view_{r:02}_{c:02}.png"));
            let to = d.path().join(format!("input_Cam{:03}.png", r * 9 + c));
            #[cfg(unix)]
            std::os::unix::fs::symlink(&from, &to).unwrap();
            #[cfg(not(unix))]
            std::fs::copy(&from, &to).unwrap();
        }
    }
    let hci = field::open(d.path().to_str().unwrap()).unwrap();
    assert!(hci == lf, "HCI naming gave a different field");

    if let Some(dir) = shared_data("lytro-flowers1") {
        let lf = field::open(dir.to_str().unwrap()).unwrap();
        assert_eq!(lf.dims(), [10, 10, 256, 256]);
        let img = image::open(dir.join("view_09_00.png")).unwrap().to_rgb8();
        assert_eq!(lf.get([9, 0, 255, 17], 1), img.get_pixel(17, 255)[1] as f32);
    }
}
