//! Image formation (eqs. 17-18) on synthetic fields whose renders are known
//! in closed form. Run with `--nocapture` to see the measured numbers.

use lfw::field::{Geometry, LightField, RaySource, Samples};
use lfw::optics::{compose, Bench, Element};
use lfw::render::{render_f32, render_u8, Aa, Frame, Pair};

struct Lcg(u64);
impl Lcg {
    fn byte(&mut self) -> u8 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 56) as u8
    }
}

fn random_u8(dims: [usize; 4], ch: usize, seed: u64) -> LightField {
    let mut g = Lcg(seed);
    let n = dims.iter().product::<usize>() * ch;
    LightField::new(dims, ch, Samples::U8((0..n).map(|_| g.byte()).collect())).unwrap()
}

/// A field from a function of the world ray (x1, x2, d1, d2), one channel.
fn from_fn(dims: [usize; 4], geom: Geometry, f: impl Fn([f64; 4]) -> f64) -> LightField {
    let mut v = Vec::with_capacity(dims.iter().product());
    for a in 0..dims[0] {
        for b in 0..dims[1] {
            for c in 0..dims[2] {
                for d in 0..dims[3] {
                    let w = [
                        geom.coord(dims, 0, a as f64),
                        geom.coord(dims, 1, b as f64),
                        geom.coord(dims, 2, c as f64),
                        geom.coord(dims, 3, d as f64),
                    ];
                    v.push(f(w) as f32);
                }
            }
        }
    }
    LightField::new(dims, 1, Samples::F32(v))
        .unwrap()
        .with_geometry(geom)
        .unwrap()
}

/// A RaySource without the in-memory fast path (as a decoder would be).
struct Opaque<'a>(&'a LightField);
impl RaySource for Opaque<'_> {
    fn dims(&self) -> [usize; 4] {
        self.0.dims()
    }
    fn channels(&self) -> usize {
        self.0.channels()
    }
    fn geometry(&self) -> Geometry {
        self.0.geometry
    }
    fn sample(&self, idx: [usize; 4], out: &mut [f32]) {
        self.0.sample(idx, out)
    }
}

fn frame(elements: &[Element], w: usize, h: usize, pitch: f64) -> Frame {
    Frame::new(compose(elements).unwrap(), w, h, pitch)
}

fn render_image_u8(src: &dyn RaySource, fr: &Frame) -> Vec<u8> {
    let mut out = vec![0u8; fr.width * fr.height * src.channels()];
    render_u8(src, fr, &mut out).unwrap();
    out
}

fn render_image_f32(src: &dyn RaySource, fr: &Frame) -> Vec<f32> {
    let mut out = vec![0f32; fr.width * fr.height * src.channels()];
    render_f32(src, fr, &mut out).unwrap();
    out
}

#[test]
fn pinhole_on_the_centre_camera_reproduces_its_view_upright() {
    // 5x5 cameras of 32x48 pixels; square direction spacing 0.05.
    let dims = [5, 5, 32, 48];
    let geom = Geometry {
        lo: [-1.0, -1.0, -15.5 * 0.05, -23.5 * 0.05],
        hi: [1.0, 1.0, 15.5 * 0.05, 23.5 * 0.05],
    };
    let lf = random_u8(dims, 3, 11).with_geometry(geom).unwrap();
    // Lens f = 2 then transport 2: every ray passes x = 0 (the centre camera)
    // with slope -x/2; pixel pitch 0.1 puts each pixel on one sample centre.
    let mut fr = frame(
        &[
            Element::Lens { f: 2.0 },
            Element::Transport { v: [0.0, 0.0, 2.0] },
        ],
        48,
        32,
        0.1,
    );
    fr.flip = true;
    let view = |lf: &LightField| {
        let mut v = Vec::new();
        for y in 0..32 {
            for x in 0..48 {
                for c in 0..3 {
                    v.push(lf.get([2, 2, y, x], c) as u8);
                }
            }
        }
        v
    };
    let want = view(&lf);
    for aa in [Aa::None, Aa::Bilinear] {
        fr.aa = aa;
        let mut out = vec![0u8; 48 * 32 * 3];
        let st = render_u8(&lf, &fr, &mut out).unwrap();
        assert!(st.flipped);
        assert_eq!(st.sparse, Pair::Positions);
        assert_eq!(st.hits, 48 * 32);
        assert!(out == want, "{aa:?}: render differs from view (2,2)");
        // The generic RaySource path gives the same bytes.
        assert!(render_image_u8(&Opaque(&lf), &fr) == want, "{aa:?} opaque");
        // And f32 output the same values.
        let f = render_image_f32(&lf, &fr);
        assert!(f.iter().zip(&want).all(|(a, &b)| *a == b as f32));
    }
}

#[test]
fn orthographic_view_is_upright_and_unflipped() {
    let dims = [32, 48, 3, 3];
    let geom = Geometry {
        lo: [-15.5 * 0.1, -23.5 * 0.1, -1.0, -1.0],
        hi: [15.5 * 0.1, 23.5 * 0.1, 1.0, 1.0],
    };
    let lf = random_u8(dims, 1, 5).with_geometry(geom).unwrap();
    // M = T_(0,0,5): orthographic (eq. 18 remark); d = 0 rays are unchanged.
    let fr = frame(&[Element::Transport { v: [0.0, 0.0, 5.0] }], 48, 32, 0.1);
    let mut out = vec![0u8; 48 * 32];
    let st = render_u8(&lf, &fr, &mut out).unwrap();
    assert!(!st.flipped);
    for i in 0..32 {
        for j in 0..48 {
            assert_eq!(out[i * 48 + j] as f32, lf.get([i, j, 1, 1], 0), "({i},{j})");
        }
    }
}

#[test]
fn perspective_render_of_a_plane_is_upright() {
    // A plane at depth 2 whose lower half (+e1) and right half (+e2) are bright.
    let dims = [16, 16, 16, 16];
    let geom = Geometry::default_for(dims);
    let z = 2.0;
    let lf = from_fn(dims, geom, |w| {
        let u1 = w[0] + z * w[2];
        let u2 = w[1] + z * w[3];
        100.0 * (u1 > 0.0) as u8 as f64 + 10.0 * (u2 > 0.0) as u8 as f64
    });
    let b = Bench::from_path(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/formats/benches/perspective.toml"
    )))
    .unwrap()
    .with_pixels(32, 32)
    .unwrap();
    let fr = b.frame().unwrap();
    let img = render_image_f32(&lf, &fr);
    let at = |i: usize, j: usize| img[i * 32 + j];
    assert_eq!(at(28, 28), 110.0, "bottom right");
    assert_eq!(at(3, 28), 10.0, "top right");
    assert_eq!(at(28, 3), 100.0, "bottom left");
    assert_eq!(at(3, 3), 0.0, "top left");
}

#[test]
fn rays_outside_get_the_background_and_counts_are_exact() {
    // 8x8 positions of spacing 1, directions irrelevant (length 1).
    let dims = [8, 8, 1, 1];
    let geom = Geometry {
        lo: [-3.5, -3.5, 0.0, 0.0],
        hi: [3.5, 3.5, 0.0, 0.0],
    };
    let lf = random_u8(dims, 3, 3).with_geometry(geom).unwrap();
    // 16x16 pixels of pitch 1 centred: rows -7.5..7.5; hits where |x| < 4.
    let mut fr = frame(&[], 16, 16, 1.0);
    fr.background = [7.0, 8.0, 9.0, 0.0];
    let mut out = vec![0u8; 16 * 16 * 3];
    let st = render_u8(&lf, &fr, &mut out).unwrap();
    assert_eq!(st.hits, 64);
    assert_eq!(&out[..3], &[7, 8, 9]);
    assert_eq!(out[(8 * 16 + 8) * 3] as f32, lf.get([4, 4, 0, 0], 0));
    // Shift the field by 2 along e1: rows 6..14 hit (x1 - 2 in (-4, 4)).
    fr.op = compose(&[Element::Transport { v: [2.0, 0.0, 0.0] }]).unwrap();
    let st = render_u8(&lf, &fr, &mut out).unwrap();
    assert_eq!(st.hits, 64);
    assert_eq!(out[(5 * 16 + 8) * 3], 7);
    assert_eq!(out[(6 * 16 + 8) * 3] as f32, lf.get([0, 4, 0, 0], 0));
    // Everything outside: no hit, a clear message.
    fr.op = compose(&[Element::Transport {
        v: [100.0, 0.0, 0.0],
    }])
    .unwrap();
    let st = render_u8(&lf, &fr, &mut out).unwrap();
    assert_eq!(st.hits, 0);
    assert!(out.chunks(3).all(|p| p == [7, 8, 9]));
    let e = st.require_hits().unwrap_err().to_string();
    assert!(e.contains("no ray"), "{e}");
}

#[test]
fn degenerate_frames_are_clear_errors() {
    let lf = random_u8([2, 2, 2, 2], 1, 1);
    let mut out = vec![0u8; 16];
    for (w, h, p) in [
        (0, 4, 0.1),
        (4, 0, 0.1),
        (4, 4, 0.0),
        (4, 4, -1.0),
        (4, 4, f64::NAN),
    ] {
        let fr = frame(&[], w, h, p);
        let e = render_u8(&lf, &fr, &mut out).unwrap_err().to_string();
        assert!(e.contains("zero size") || e.contains("finite"), "{e}");
    }
    let fr = frame(&[], 5, 5, 0.1);
    assert!(render_u8(&lf, &fr, &mut out).is_err(), "buffer too small");
    let mut fr = frame(&[], 4, 4, 0.1);
    fr.geometry = Some(Geometry {
        lo: [0.0; 4],
        hi: [0.0; 4],
    });
    assert!(
        render_u8(&lf, &fr, &mut out).is_err(),
        "zero-extent geometry"
    );
}

#[test]
fn extreme_optics_never_produce_nan() {
    let lf = random_u8([4, 4, 8, 8], 3, 9);
    let cases: Vec<Vec<Element>> = vec![
        vec![
            Element::Lens { f: 1.0 },
            Element::Transport { v: [0.0, 0.0, 3.0] },
            Element::Rotate {
                axis: 1,
                degrees: 89.89,
            },
        ],
        vec![
            Element::Rotate {
                axis: 2,
                degrees: -89.9,
            },
            Element::Transport { v: [0.0, 0.0, 1e6] },
        ],
        vec![
            Element::Lens { f: 1e-150 },
            Element::Transport {
                v: [0.0, 0.0, 1e150],
            },
        ],
        vec![Element::Lens { f: 1e300 }],
    ];
    for (k, c) in cases.iter().enumerate() {
        for aa in [Aa::None, Aa::Bilinear] {
            let mut fr = frame(c, 16, 16, 0.1);
            fr.aa = aa;
            fr.background = [1.5, 2.5, 3.5, 0.0];
            fr.aperture = 0.2;
            fr.aperture_samples = 8;
            let img = render_image_f32(&lf, &fr);
            assert!(img.iter().all(|v| v.is_finite()), "case {k}");
            fr.aperture = 0.0;
            let img = render_image_f32(&lf, &fr);
            assert!(img.iter().all(|v| v.is_finite()), "case {k}");
        }
    }
}

#[test]
fn bilinear_interpolates_the_sparse_pair_and_nearest_does_not() {
    // Positions sparse (3x3 vs 16x16): L linear in the position.
    let dims = [3, 3, 16, 16];
    let geom = Geometry::default_for(dims);
    let lin = |a: f64, b: f64| 50.0 + 40.0 * a + 20.0 * b;
    let lf = from_fn(dims, geom, |w| lin(w[0], w[1]));
    let mut fr = frame(&[], 20, 20, 0.1); // x in [-0.95, 0.95], d = 0
    let (mut e_nn, mut e_bl) = (0.0f32, 0.0f32);
    for aa in [Aa::None, Aa::Bilinear] {
        fr.aa = aa;
        let img = render_image_f32(&lf, &fr);
        for i in 0..20 {
            for j in 0..20 {
                let want = lin(-0.95 + 0.1 * i as f64, -0.95 + 0.1 * j as f64) as f32;
                let e = (img[i * 20 + j] - want).abs();
                match aa {
                    Aa::None => e_nn = e_nn.max(e),
                    Aa::Bilinear => e_bl = e_bl.max(e),
                }
            }
        }
    }
    eprintln!("positions sparse, L linear in x: max error NN {e_nn:.3}, bilinear {e_bl:.2e}");
    assert!(e_bl < 1e-3, "{e_bl}");
    assert!(e_nn > 10.0, "{e_nn}");

    // Directions sparse (16x16 vs 3x3): L linear in the direction, rays
    // through x = 0 with slope -x/f.
    let dims = [16, 16, 3, 3];
    let geom = Geometry::default_for(dims);
    let lf = from_fn(dims, geom, |w| lin(w[2], w[3]));
    let mut fr = frame(
        &[
            Element::Lens { f: 1.0 },
            Element::Transport { v: [0.0, 0.0, 1.0] },
        ],
        20,
        20,
        0.1,
    );
    fr.aa = Aa::Bilinear;
    fr.flip = true;
    let mut out = vec![0f32; 400];
    let st = render_f32(&lf, &fr, &mut out).unwrap();
    assert_eq!(st.sparse, Pair::Directions);
    for i in 0..20 {
        for j in 0..20 {
            // Flipped reading: row i looks along slope +(-0.95 + 0.1 i).
            let want = lin(-0.95 + 0.1 * i as f64, -0.95 + 0.1 * j as f64) as f32;
            assert!((out[i * 20 + j] - want).abs() < 1e-3, "({i},{j})");
        }
    }
}

#[test]
fn rendering_is_deterministic_across_thread_counts() {
    let lf = random_u8([6, 6, 24, 24], 3, 21);
    let b = Bench::from_path(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/formats/benches/refocus.toml"
    )))
    .unwrap()
    .with_pixels(40, 30)
    .unwrap();
    let fr = b.frame().unwrap();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let three = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    let a = one.install(|| render_image_f32(&lf, &fr));
    let c = three.install(|| render_image_f32(&lf, &fr));
    assert!(a.iter().zip(&c).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert_eq!(render_image_f32(&Opaque(&lf), &fr), a);
}

/// J1 by its power series (enough terms for arguments below 5).
fn bessel_j1(x: f64) -> f64 {
    let mut term = x / 2.0;
    let mut sum = term;
    for k in 1..30 {
        term *= -(x * x / 4.0) / (k as f64 * (k + 1) as f64);
        sum += term;
    }
    sum
}

fn std_dev(v: &[f32]) -> f64 {
    let m = v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
    (v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn aperture_keeps_the_focal_plane_sharp_and_blurs_others() {
    // Sensor at s = 4/3 before a lens f = 1, light field plane 3 beyond it:
    // the plane conjugate to the sensor lies s f / (s - f) = 4 beyond the
    // lens, i.e. at depth 1 beyond the light field plane.
    let dims = [32, 32, 32, 32];
    let geom = Geometry {
        lo: [-1.0, -1.0, -0.5, -0.5],
        hi: [1.0, 1.0, 0.5, 0.5],
    };
    let lambda = 0.4;
    let plane = |z: f64| {
        from_fn(dims, geom, move |w| {
            0.5 + 0.5 * (2.0 * std::f64::consts::PI * (w[0] + z * w[2]) / lambda).sin()
        })
    };
    let mut fr = frame(
        &[
            Element::Transport {
                v: [0.0, 0.0, 4.0 / 3.0],
            },
            Element::Lens { f: 1.0 },
            Element::Transport { v: [0.0, 0.0, 3.0] },
        ],
        48,
        48,
        0.7 / 48.0,
    );
    fr.aa = Aa::Bilinear;
    let a = 0.3;
    let contrast = |lf: &LightField, fr: &Frame| {
        let mut out = vec![0f32; 48 * 48];
        let st = render_f32(lf, fr, &mut out).unwrap();
        assert_eq!(st.hits, 48 * 48);
        std_dev(&out)
    };
    // In focus (depth 1): the bundle of a pixel meets the plane in one point.
    let sharp = plane(1.0);
    let pin = contrast(&sharp, &fr);
    fr.aperture = a;
    fr.aperture_samples = 64;
    let ap = contrast(&sharp, &fr);
    // Out of focus (depth 3): a pixel's bundle covers a disk of radius
    // |s + w (1 - s/f)| a = (2/3) a on the plane (w = 6 beyond the lens);
    // a uniform disk of radius ρ scales a sinusoid of wavenumber k by
    // 2 J1(kρ) / (kρ).
    let blurred = plane(3.0);
    fr.aperture = 0.0;
    let pin_b = contrast(&blurred, &fr);
    fr.aperture = a;
    let ap_b = contrast(&blurred, &fr);
    let k_rho = 2.0 * std::f64::consts::PI / lambda * (2.0 / 3.0) * a;
    let predicted = 2.0 * bessel_j1(k_rho) / k_rho;
    eprintln!(
        "aperture {a}, 64 rays: contrast in focus {:.3}, out of focus {:.3} (uniform-disk \
         prediction {predicted:.3})",
        ap / pin,
        ap_b / pin_b
    );
    assert!(ap / pin > 0.9, "in focus: {}", ap / pin);
    assert!(
        (ap_b / pin_b - predicted).abs() < 0.1,
        "out of focus: {}",
        ap_b / pin_b
    );
}

// ---------- against exact ray casting of the scene (lfw::synth) ----------

use lfw::render::pixel_ray;
use lfw::synth::{planes, sample_field, Scene};

/// The image ray-cast straight from the scene through the frame's camera
/// (no light field in between), u8 as synth stores samples.
fn ray_cast(scene: &impl Scene, fr: &Frame) -> Vec<u8> {
    let mut out = Vec::with_capacity(fr.width * fr.height * 3);
    let mut v = [0f32; 3];
    for i in 0..fr.height {
        for j in 0..fr.width {
            let r = pixel_ray(fr, i, j, [0.0, 0.0]);
            scene.radiance([r.x, r.y, 0.0], [r.z, r.w, 1.0], &mut v);
            out.extend(
                v.iter()
                    .map(|&x| (x * 255.0).round().clamp(0.0, 255.0) as u8),
            );
        }
    }
    out
}

fn psnr_u8(a: &[u8], b: &[u8]) -> f64 {
    let mse = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    lfw::metrics::psnr(mse, 255.0)
}

fn perspective(w: usize, h: usize) -> Bench {
    Bench::from_path(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/formats/benches/perspective.toml"
    )))
    .unwrap()
    .with_pixels(w, h)
    .unwrap()
}

#[test]
fn planes_scene_renders_match_ray_casting() {
    // Camera array layout: 9x9 positions (sparse), 256x256 directions.
    let dims = [9, 9, 256, 256];
    let lf = sample_field(&planes(), dims, Geometry::default_for(dims)).unwrap();

    // At the centre camera (pixel centres on sample centres) the render is
    // the ray cast itself, and the interpolation cannot matter.
    let mut fr = frame(
        &[
            Element::Lens { f: 1.0 },
            Element::Transport { v: [0.0, 0.0, 1.0] },
        ],
        256,
        256,
        2.0 / 255.0,
    );
    fr.flip = true;
    let cast = ray_cast(&planes(), &fr);
    let nn = render_image_u8(&lf, &fr);
    fr.aa = Aa::Bilinear;
    let bl = render_image_u8(&lf, &fr);
    assert!(nn == bl, "weights are 0 on sample centres");
    let differ = nn.iter().zip(&cast).filter(|(a, b)| a != b).count();
    eprintln!(
        "planes, centre camera: {differ} of {} values differ from the ray cast",
        nn.len()
    );
    assert!(differ * 1000 < nn.len(), "{differ}");

    // A novel view 2 units behind the array (eq. 19): every pixel's ray
    // crosses the sampling plane between cameras, so bilinear blending
    // across cameras beats picking the nearest one.
    let b = perspective(256, 256);
    let mut fr = b.frame().unwrap();
    let cast = ray_cast(&planes(), &fr);
    fr.aa = Aa::None;
    let p_nn = psnr_u8(&render_image_u8(&lf, &fr), &cast);
    fr.aa = Aa::Bilinear;
    let p_bl = psnr_u8(&render_image_u8(&lf, &fr), &cast);
    eprintln!("planes 9x9x256x256, perspective.toml vs ray cast: PSNR NN {p_nn:.2} dB, bilinear(x) {p_bl:.2} dB");
    assert!(p_bl > p_nn + 0.5, "{p_bl} vs {p_nn}");
    assert!(p_nn > 10.0, "{p_nn}");

    // The other balance (directions sparse, as the paper's 128^2 x 64^2):
    // 64x64 positions, 16x16 directions; bilinear now acts on d.
    let dims = [64, 64, 16, 16];
    let lf = sample_field(&planes(), dims, Geometry::default_for(dims)).unwrap();
    fr.aa = Aa::None;
    let p_nn2 = psnr_u8(&render_image_u8(&lf, &fr), &cast);
    fr.aa = Aa::Bilinear;
    let mut out = vec![0u8; 256 * 256 * 3];
    let st = render_u8(&lf, &fr, &mut out).unwrap();
    assert_eq!(st.sparse, Pair::Directions);
    let p_bl2 = psnr_u8(&out, &cast);
    eprintln!("planes 64x64x16x16, perspective.toml vs ray cast: PSNR NN {p_nn2:.2} dB, bilinear(d) {p_bl2:.2} dB");
    assert!(p_bl2 > p_nn2 + 0.5, "{p_bl2} vs {p_nn2}");
}

fn data_dir(name: &str) -> Option<std::path::PathBuf> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    // ../shared/data from the project root; ../../shared/data from a worktree.
    [root.join("../shared/data"), root.join("../../shared/data")]
        .into_iter()
        .map(|d| d.join(name))
        .find(|p| p.is_dir())
}

#[test]
fn hci_antinous_centre_camera_is_reproduced_exactly() {
    let Some(dir) = data_dir("hci-antinous") else {
        eprintln!("SKIP: ../shared/data/hci-antinous not found");
        return;
    };
    let lf = lfw::field::open(dir.to_str().unwrap()).unwrap();
    assert_eq!(lf.dims(), [9, 9, 512, 512]);
    let mut fr = frame(
        &[
            Element::Lens { f: 1.0 },
            Element::Transport { v: [0.0, 0.0, 1.0] },
        ],
        512,
        512,
        2.0 / 511.0,
    );
    fr.flip = true;
    let centre: Vec<u8> = (0..512)
        .flat_map(|y| (0..512).flat_map(move |x| (0..3).map(move |c| (y, x, c))))
        .map(|(y, x, c)| lf.get([4, 4, y, x], c) as u8)
        .collect();
    for aa in [Aa::None, Aa::Bilinear] {
        fr.aa = aa;
        assert!(render_image_u8(&lf, &fr) == centre, "{aa:?}");
    }
}

#[test]
fn stream_source_renders_like_the_field_and_prefixes_degrade() {
    use lfw::decode::Decoder;
    use lfw::stream::{encode, EncodeOptions, Rate};
    let dims = [8, 8, 16, 16];
    let lf = sample_field(&planes(), dims, Geometry::default_for(dims)).unwrap();
    let opts = EncodeOptions {
        rate: Rate::Lossless,
        chunk_nodes: 16,
        ..EncodeOptions::haar_tree()
    };
    let enc = encode(&lf, &opts).unwrap();
    let mut fr = perspective(48, 48).frame().unwrap();
    for aa in [Aa::None, Aa::Bilinear] {
        fr.aa = aa;
        let direct = render_image_f32(&lf, &fr);
        let dec = Decoder::new(&enc.bytes).unwrap();
        let streamed = render_image_f32(&dec, &fr);
        let worst = direct
            .iter()
            .zip(&streamed)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst < 1e-3,
            "{aa:?}: lossless stream render differs by {worst}"
        );
    }
    // A prefix renders (missing nodes contribute zero) and is further from the field.
    fr.aa = Aa::None;
    let direct = render_image_u8(&lf, &fr);
    let half = Decoder::new(&enc.bytes[..enc.bytes.len() / 2]).unwrap();
    assert!(half.usage().bytes < enc.bytes.len() as u64);
    let p_half = psnr_u8(&render_image_u8(&half, &fr), &direct);
    eprintln!("lossless stream: full render exact; half-prefix render PSNR {p_half:.2} dB");
    assert!(p_half.is_finite() && p_half > 5.0);
}

/// Every pixel of a nearest render against the nearest sample of its own
/// ray, evaluated alone in f64 (no row loop, no fixed point, no reuse of
/// a previous row). Pixels whose ray lies within 1e-6 of a rounding
/// boundary are skipped; returns how many were compared.
fn check_nearest_per_pixel(lf: &LightField, fr: &Frame) -> usize {
    let out = render_image_u8(lf, fr);
    let dims = lf.dims();
    let geom = lf.geometry;
    let ch = lf.channels();
    let mut compared = 0;
    for i in 0..fr.height {
        for j in 0..fr.width {
            let v = lfw::render::pixel_ray(fr, i, j, [0.0, 0.0]).to_array();
            let t: Vec<f64> = (0..4)
                .map(|k| (v[k] - geom.lo[k]) / geom.spacing(dims, k))
                .collect();
            if t.iter()
                .any(|&x| ((x + 0.5).fract() - 0.5).abs() > 0.5 - 1e-6)
            {
                continue;
            }
            let idx: Vec<i64> = t.iter().map(|&x| (x + 0.5).floor() as i64).collect();
            let px = &out[(i * fr.width + j) * ch..][..ch];
            if (0..4).all(|k| idx[k] >= 0 && idx[k] < dims[k] as i64) {
                let mut want = vec![0f32; ch];
                lf.sample(std::array::from_fn(|k| idx[k] as usize), &mut want);
                let want: Vec<u8> = want.iter().map(|&x| x as u8).collect();
                assert_eq!(px, &want[..], "pixel ({i}, {j}) ray {v:?}");
            } else {
                assert!(px.iter().all(|&x| x == 0), "pixel ({i}, {j}) misses");
            }
            compared += 1;
        }
    }
    compared
}

#[test]
fn nearest_renders_read_each_pixels_own_sample() {
    // The frame samples the positions four times more finely than the field
    // does, so most rows repeat the row above them: the renderer copies
    // those, and every pixel must still hold its own ray's sample.
    let lf = random_u8([12, 12, 20, 20], 3, 5);
    let mut fr = perspective(48, 40).frame().unwrap();
    fr.aa = Aa::None;
    let out = render_image_u8(&lf, &fr);
    let row = fr.width * 3;
    let repeats = (1..fr.height)
        .filter(|&i| out[i * row..][..row] == out[(i - 1) * row..][..row])
        .count();
    assert!(repeats > fr.height / 2, "{repeats} repeated rows");
    let n = check_nearest_per_pixel(&lf, &fr);
    assert!(n > fr.width * fr.height * 9 / 10, "{n} pixels compared");
    // Turned cameras (no row repeats the previous one exactly) and a
    // camera that misses part of the field.
    for (bench, degrees) in [("orbit", 10.0), ("orbit", -25.0)] {
        let b = Bench::from_path(std::path::Path::new(&format!(
            "{}/formats/benches/{bench}.toml",
            env!("CARGO_MANIFEST_DIR")
        )))
        .unwrap()
        .with_pixels(48, 40)
        .unwrap()
        .with_param(2, "degrees", degrees)
        .unwrap();
        let mut fr = b.frame().unwrap();
        fr.aa = Aa::None;
        let n = check_nearest_per_pixel(&lf, &fr);
        assert!(n > fr.width * fr.height * 9 / 10, "{bench} {degrees}: {n}");
    }
}

/// Every pixel of a bilinear render against its own ray's mix, evaluated
/// alone in f64: nearest on the dense pair, and on the sparse pair the two
/// samples around the ray clamped into the field (lfw::render's
/// convention). Pixels within 1e-6 of a rounding boundary are skipped;
/// returns how many were compared and how many of those hit.
fn check_bilinear_per_pixel(lf: &LightField, fr: &Frame) -> (usize, usize) {
    let out = render_image_u8(lf, fr);
    let dims = lf.dims();
    let geom = lf.geometry;
    let ch = lf.channels();
    let sparse = if dims[0] * dims[1] < dims[2] * dims[3] {
        [0, 1]
    } else {
        [2, 3]
    };
    let (mut compared, mut hit) = (0, 0);
    for i in 0..fr.height {
        for j in 0..fr.width {
            let v = lfw::render::pixel_ray(fr, i, j, [0.0, 0.0]).to_array();
            let t: Vec<f64> = (0..4)
                .map(|k| match dims[k] {
                    1 => 0.0,
                    _ => (v[k] - geom.lo[k]) / geom.spacing(dims, k),
                })
                .collect();
            let edge = |x: f64| {
                let f = (x + 0.5).rem_euclid(1.0);
                !(1e-6..=1.0 - 1e-6).contains(&f)
            };
            if t.iter().any(|&x| edge(x)) {
                continue;
            }
            compared += 1;
            let near: Vec<i64> = t.iter().map(|&x| (x + 0.5).floor() as i64).collect();
            let px = &out[(i * fr.width + j) * ch..][..ch];
            if !(0..4).all(|k| near[k] >= 0 && near[k] < dims[k] as i64) {
                assert!(px.iter().all(|&x| x == 0), "pixel ({i}, {j}) misses");
                continue;
            }
            hit += 1;
            let mut idx: [usize; 4] = std::array::from_fn(|k| near[k] as usize);
            let mut w = [0.0; 2];
            for (s, &k) in sparse.iter().enumerate() {
                let last = dims[k] - 1;
                let tc = t[k].clamp(0.0, last as f64);
                let lo = (tc.floor() as usize).min(last.saturating_sub(1));
                idx[k] = lo;
                w[s] = tc - lo as f64;
            }
            let mut want = vec![0f64; ch];
            for (da, wa) in [(0, 1.0 - w[0]), (1, w[0])] {
                for (db, wb) in [(0, 1.0 - w[1]), (1, w[1])] {
                    let mut q = idx;
                    q[sparse[0]] = (q[sparse[0]] + da).min(dims[sparse[0]] - 1);
                    q[sparse[1]] = (q[sparse[1]] + db).min(dims[sparse[1]] - 1);
                    let mut s = vec![0f32; ch];
                    lf.sample(q, &mut s);
                    for c in 0..ch {
                        want[c] += wa * wb * s[c] as f64;
                    }
                }
            }
            for c in 0..ch {
                let e = (px[c] as f64 - want[c]).abs();
                assert!(
                    e <= 0.6,
                    "pixel ({i}, {j}) channel {c}: {} against {:.3}",
                    px[c],
                    want[c]
                );
            }
        }
    }
    (compared, hit)
}

#[test]
fn bilinear_renders_mix_each_pixels_own_quad() {
    // Random bytes: a wrong corner or weight shows at once. Level cameras
    // (every index moves along rows or along columns, which the renderer
    // tabulates per column) and turned ones; a field narrower than the
    // frame (rows and columns that miss); an axis of one sample in the
    // sparse pair; both pairs sparse in turn.
    let narrow = Geometry {
        lo: [-0.6, -0.7, -0.4, -0.3],
        hi: [0.5, 0.6, 0.35, 0.45],
    };
    let fields = [
        random_u8([12, 12, 20, 20], 3, 5),
        random_u8([12, 12, 20, 20], 3, 6)
            .with_geometry(narrow)
            .unwrap(),
        random_u8([1, 7, 20, 20], 2, 7),
        random_u8([30, 26, 5, 6], 1, 8),
    ];
    let benches = [("perspective", 0.0), ("orbit", 10.0), ("orbit", -25.0)];
    for (f, lf) in fields.iter().enumerate() {
        let mut misses = 0;
        for (bench, degrees) in benches {
            let mut b = Bench::from_path(std::path::Path::new(&format!(
                "{}/formats/benches/{bench}.toml",
                env!("CARGO_MANIFEST_DIR")
            )))
            .unwrap()
            .with_pixels(48, 40)
            .unwrap();
            if bench == "orbit" {
                b = b.with_param(2, "degrees", degrees).unwrap();
            }
            let mut fr = b.frame().unwrap();
            fr.aa = Aa::Bilinear;
            let (n, hit) = check_bilinear_per_pixel(lf, &fr);
            assert!(
                n > fr.width * fr.height * 9 / 10,
                "field {f} {bench} {degrees}: {n}"
            );
            assert!(hit > n / 8, "field {f} {bench} {degrees}: {hit} of {n} hit");
            misses += n - hit;
        }
        if f == 1 {
            assert!(
                misses > 100,
                "the narrow field is missed by {misses} pixels"
            );
        }
    }
}

/// A default stream renders its first frame from what it decodes for it
/// and later frames from the whole field once that is decoded: every frame
/// is the render of the decoded field, through the decoder and through
/// `lfw::open`'s memory map alike.
#[test]
fn later_stream_frames_render_the_decoded_field() {
    use lfw::decode::Decoder;
    use lfw::stream::{encode, EncodeOptions, Rate};
    let dims = [5, 5, 48, 40];
    let lf = sample_field(&planes(), dims, Geometry::default_for(dims)).unwrap();
    let opts = EncodeOptions {
        rate: Rate::Bpp(1.0),
        ..EncodeOptions::default()
    };
    let enc = encode(&lf, &opts).unwrap();
    let decoded = Decoder::new(&enc.bytes).unwrap().decode_field().unwrap();
    let dir = std::env::temp_dir().join(format!("lfw-render-later-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("s.lfw");
    std::fs::write(&path, &enc.bytes).unwrap();
    for aa in [Aa::None, Aa::Bilinear] {
        let mut fr = perspective(40, 36).frame().unwrap();
        fr.aa = aa;
        let want = render_image_u8(&decoded, &fr);
        let dec = Decoder::new(&enc.bytes).unwrap();
        let opened = lfw::open(&path).unwrap();
        for src in [&dec as &dyn RaySource, &opened] {
            // The whole field's footprint: the first frame decodes it all.
            for k in 0..3 {
                assert_eq!(render_image_u8(src, &fr), want, "{aa:?} frame {k}");
            }
            assert!(src.as_light_field().is_some(), "{aa:?}: the field is kept");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
