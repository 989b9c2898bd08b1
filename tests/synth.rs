//! Synthetic scenes against values computed independently here: plain
//! geometry for the ray cast scenes, hand-computed values for the others.
use lfw::synth::{self, Scene};
use lfw::{Geometry, LightField, SampleType};

fn gen(name: &str, dims: [usize; 4], ty: SampleType) -> LightField {
    synth::generate(name, Some(dims), 0, ty, &|_| {}).unwrap()
}

fn rgb(lf: &LightField, idx: [usize; 4]) -> [f32; 3] {
    [lf.get(idx, 0), lf.get(idx, 1), lf.get(idx, 2)]
}

/// Asserts a u8 sample is the rounding of `255 * expect` (so within 0.5 of it).
fn assert_close(got: [f32; 3], expect: [f64; 3], what: &str) {
    for c in 0..3 {
        let e = 255.0 * expect[c];
        assert!(
            (got[c] as f64 - e).abs() <= 0.5 + 1e-3,
            "{what}: channel {c} is {}, expected about {e}",
            got[c]
        );
    }
}

/// Reports `(o, d)` of each ray as the radiance, to check which ray a sample gets.
struct RayProbe;
impl Scene for RayProbe {
    fn channels(&self) -> usize {
        4
    }
    fn radiance(&self, o: [f64; 3], d: [f64; 3], out: &mut [f32]) {
        assert_eq!(o[2], 0.0);
        assert_eq!(d[2], 1.0);
        out[..4].copy_from_slice(&[o[0] as f32, o[1] as f32, d[0] as f32, d[1] as f32]);
    }
}

#[test]
fn each_sample_gets_the_ray_through_its_plane_point_with_its_slopes() {
    let dims = [3, 5, 4, 2];
    let g = Geometry {
        lo: [-1.0, -2.0, -0.5, 0.25],
        hi: [1.0, 2.0, 1.0, 0.75],
    };
    let lf = synth::sample_field_as(&RayProbe, dims, g, SampleType::F32, &|_| {}).unwrap();
    assert_eq!(lf.geometry, g);
    // Sample (2, 1, 3, 0): x1 = 1, x2 = -2 + 1 * 4/4 = -1, d1 = -0.5 + 3 * 1.5/3 = 1, d2 = 0.25.
    let mut out = [0.0; 4];
    lfw::RaySource::sample(&lf, [2, 1, 3, 0], &mut out);
    assert_eq!(out, [1.0, -1.0, 1.0, 0.25]);
    lfw::RaySource::sample(&lf, [0, 4, 1, 1], &mut out);
    assert_eq!(out, [-1.0, 2.0, 0.0, 0.75]);
}

#[test]
fn planes_checker_point_is_seen_by_every_camera() {
    // Default geometry at 9 x 9 x 65 x 65: cameras at -1 + 0.25 i, slopes
    // at -1 + j / 32. The point P = (1.25, -1.75, 4) lies on the nearest
    // plane (z = 4, x in [-0.5, 3], y in [-3, 0.5]); camera x sees it at
    // slope (P - x) / 4, i.e. at j = 32 + 8 (P - x), an integer here.
    let lf = synth::by_name("planes", Some([9, 9, 65, 65]), 0).unwrap();
    assert_eq!(lf.geometry, Geometry::default_for([9, 9, 65, 65]));
    // floor(1.25 / 0.5) + floor(-1.75 / 0.5) = 2 - 4 is even: orange
    // (0.92, 0.52, 0.12) * 255 = (234.6, 132.6, 30.6) -> (235, 133, 31).
    for i1 in 0..9 {
        for i2 in 0..9 {
            let (x1, x2) = (-1.0 + 0.25 * i1 as f64, -1.0 + 0.25 * i2 as f64);
            let j3 = 32.0 + 8.0 * (1.25 - x1);
            let j4 = 32.0 + 8.0 * (-1.75 - x2);
            assert_eq!(j3.fract(), 0.0);
            let idx = [i1, i2, j3 as usize, j4 as usize];
            assert_eq!(rgb(&lf, idx), [235.0, 133.0, 31.0], "camera {i1},{i2}");
        }
    }
    // The neighbouring square of the same plane, (1.25, -2.25): odd, dark blue.
    let idx = [
        4,
        4,
        (32.0 + 8.0 * 1.25) as usize,
        (32.0 + 8.0 * -2.25) as usize,
    ];
    assert_eq!(rgb(&lf, idx), [31.0, 31.0, 107.0]);
}

#[test]
fn planes_disk_centre_background_and_far_plane() {
    // 57 direction samples: slopes -1 + j / 28. The disk (z = 7) centre
    // (-1.5, 2) is at j = 28 + 4 (P - x) from camera x; at z = 4 those
    // rays have y = x2 + (2 - x2) * 4/7 >= 0.71, beside the nearest plane.
    // The rings are colour b = (0.8, 0.12, 0.12) -> (204, 31, 31) there.
    let lf = synth::by_name("planes", Some([9, 9, 57, 57]), 0).unwrap();
    for i1 in 0..9 {
        for i2 in 0..9 {
            let (x1, x2) = (-1.0 + 0.25 * i1 as f64, -1.0 + 0.25 * i2 as f64);
            let idx = [
                i1,
                i2,
                (28.0 + 4.0 * (-1.5 - x1)) as usize,
                (28.0 + 4.0 * (2.0 - x2)) as usize,
            ];
            assert_eq!(rgb(&lf, idx), [204.0, 31.0, 31.0], "camera {i1},{i2}");
        }
    }

    let lf = synth::by_name("planes", Some([9, 9, 65, 65]), 0).unwrap();
    // Centre camera (0, 0), slope (-1, 0): at z = 4, 7, 12 it is at x = -4,
    // -7, -12, outside every object, so it sees the sky at
    // u = -1/sqrt(2): t = (u + 1) / 2, colour a + (b - a) t.
    let t = (1.0 - 1.0 / 2f64.sqrt()) / 2.0;
    let (a, b) = ([0.72, 0.86, 1.0], [0.12, 0.32, 0.12]);
    let sky = [0, 1, 2].map(|c| a[c] + (b[c] - a[c]) * t);
    assert_close(rgb(&lf, [4, 4, 0, 32]), sky, "sky");
    // Slope (-0.5, 0): (-2, 0) at z = 4 (above the nearest plane), (-3.5, 0)
    // at z = 7 (2.83 from the disk centre, outside radius 2.5), and (-6, 0)
    // on the far plane, whose waves of period 2 are there
    // (0.5 + 0.4 sin(-6 pi), 0.5 + 0.4 sin 0, 0.5 + 0.4 cos(-6 pi)) = (0.5, 0.5, 0.9).
    assert_close(rgb(&lf, [4, 4, 16, 32]), [0.5, 0.5, 0.9], "far plane");
}

/// The independent ray-sphere intersection for the paper test.
fn sphere_hit(o: [f64; 3], d: [f64; 3], c: [f64; 3], r: f64) -> Option<f64> {
    let oc = [o[0] - c[0], o[1] - c[1], o[2] - c[2]];
    let a = d.iter().map(|x| x * x).sum::<f64>();
    let b = 2.0 * (0..3).map(|k| oc[k] * d[k]).sum::<f64>();
    let cc = oc.iter().map(|x| x * x).sum::<f64>() - r * r;
    let disc = b * b - 4.0 * a * cc;
    (disc >= 0.0).then(|| (-b - disc.sqrt()) / (2.0 * a))
}

#[test]
fn paper_geometry_spans_120_degrees_and_its_sphere_is_where_it_should_be() {
    assert_eq!(synth::default_dims("paper"), Some([128, 128, 64, 64]));
    let tan60 = 60f64.to_radians().tan();
    let dims = [3, 3, 33, 33];
    let lf = synth::by_name("paper", Some(dims), 0).unwrap();
    for k in 2..4 {
        assert!((lf.geometry.lo[k] + tan60).abs() < 1e-12);
        assert!((lf.geometry.hi[k] - tan60).abs() < 1e-12);
        assert!((lf.geometry.hi[k].atan() - lf.geometry.lo[k].atan()).to_degrees() - 120.0 < 1e-9);
    }
    // Every ray that meets the sphere (centre (1, 1.5, 5.5), radius 1)
    // before anything else, and clearly inside a checker square of side
    // 0.4 in (longitude, latitude) * radius, has that square's colour.
    let (centre, r) = ([1.0, 1.5, 5.5], 1.0);
    let mut checked = 0;
    for i1 in 0..3 {
        for i2 in 0..3 {
            let o = [-1.0 + i1 as f64, -1.0 + i2 as f64, 0.0];
            for j3 in 0..33 {
                for j4 in 0..33 {
                    let d = [
                        tan60 * (-1.0 + j3 as f64 / 16.0),
                        tan60 * (-1.0 + j4 as f64 / 16.0),
                        1.0,
                    ];
                    let Some(t) = sphere_hit(o, d, centre, r) else {
                        continue;
                    };
                    // The only object in front of the sphere is the z = 4 rectangle.
                    let (y1, y2) = (o[0] + 4.0 * d[0], o[1] + 4.0 * d[1]);
                    if (-0.5..=3.0).contains(&y1) && (-3.0..=0.5).contains(&y2) {
                        continue;
                    }
                    let p = [o[0] + t * d[0], o[1] + t * d[1], t];
                    let u = (p[1] - centre[1]).atan2(p[0] - centre[0]) / 0.4;
                    let v = ((p[2] - centre[2]) / r).asin() / 0.4;
                    let edge = |x: f64| (x - x.round()).abs() < 0.05;
                    if edge(u) || edge(v) {
                        continue;
                    }
                    let even = (u.floor() + v.floor()).rem_euclid(2.0) == 0.0;
                    let expect = if even {
                        [242.0, 217.0, 51.0]
                    } else {
                        [102.0, 31.0, 133.0]
                    };
                    assert_eq!(rgb(&lf, [i1, i2, j3, j4]), expect, "{i1} {i2} {j3} {j4}");
                    checked += 1;
                }
            }
        }
    }
    assert!(checked >= 20, "only {checked} sphere rays checked");
}

#[test]
fn constant_impulse_checker_are_what_they_say() {
    let lf = gen("constant", [2, 3, 4, 5], SampleType::U8);
    assert!(lf
        .samples()
        .to_f32()
        .chunks(3)
        .all(|p| p == [51.0, 102.0, 204.0]));
    let lf = gen("constant", [2, 3, 4, 5], SampleType::U16);
    assert!(lf
        .samples()
        .to_f32()
        .chunks(3)
        .all(|p| p == [13107.0, 26214.0, 52428.0]));

    // Impulse at (N/2 per axis) = (1, 2, 2, 3) for dims (3, 4, 5, 6).
    let lf = gen("impulse", [3, 4, 5, 6], SampleType::U16);
    let v = lf.samples().to_f32();
    assert_eq!(v.iter().sum::<f32>(), 3.0 * 65535.0);
    assert_eq!(rgb(&lf, [1, 2, 2, 3]), [65535.0; 3]);

    let dims = [3, 4, 5, 6];
    let lf = gen("checker", dims, SampleType::U8);
    for i1 in 0..3 {
        for i2 in 0..4 {
            for i3 in 0..5 {
                for i4 in 0..6 {
                    let e = if (i1 + i2 + i3 + i4) % 2 == 1 {
                        255.0
                    } else {
                        0.0
                    };
                    assert_eq!(rgb(&lf, [i1, i2, i3, i4]), [e; 3]);
                }
            }
        }
    }
    let lf = gen("checker", [1, 1, 2, 2], SampleType::F32);
    assert_eq!(
        lf.samples().to_f32(),
        [0., 0., 0., 1., 1., 1., 1., 1., 1., 0., 0., 0.]
    );
}

/// splitmix64 as published (Steele, Lea & Flood), run sequentially.
struct SplitMix(u64);
impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }
}

#[test]
fn noise_is_splitmix64_in_sample_order_and_seeded() {
    // The first output of splitmix64 from state 0 is 0xE220A8397B1DCDAF.
    assert_eq!(SplitMix(0).next(), 0xE220_A839_7B1D_CDAF);
    let dims = [2, 3, 4, 5];
    let lf = synth::generate("noise", Some(dims), 7, SampleType::U16, &|_| {}).unwrap();
    let mut g = SplitMix(7);
    for (i, v) in lf.samples().to_f32().iter().enumerate() {
        assert_eq!(*v, (g.next() >> 48) as f32, "value {i}");
    }
    let a = synth::by_name("noise", Some(dims), 7).unwrap();
    let mut g = SplitMix(7);
    assert!(a
        .samples()
        .to_f32()
        .iter()
        .all(|&v| v == (g.next() >> 56) as f32));
    assert_eq!(a, synth::by_name("noise", Some(dims), 7).unwrap());
    assert_ne!(a, synth::by_name("noise", Some(dims), 8).unwrap());
    let f = synth::generate("noise", Some(dims), 7, SampleType::F32, &|_| {}).unwrap();
    assert!(f
        .samples()
        .to_f32()
        .iter()
        .all(|&v| (0.0..1.0).contains(&v)));
}

#[test]
fn ramp_spans_the_full_range() {
    let dims = [3, 1, 5, 9];
    for (ty, peak) in [(SampleType::U8, 255f64), (SampleType::U16, 65535.0)] {
        let lf = gen("ramp", dims, ty);
        assert_eq!(rgb(&lf, [0, 0, 0, 0]), [0.0; 3]);
        assert_eq!(rgb(&lf, [2, 0, 4, 8]), [peak as f32; 3]);
        for i1 in 0..3 {
            for i3 in 0..5 {
                for i4 in 0..9 {
                    // Mean of i/(N-1) over the three axes with N > 1.
                    let f = (i1 as f64 / 2.0 + i3 as f64 / 4.0 + i4 as f64 / 8.0) / 3.0;
                    let got = lf.get([i1, 0, i3, i4], 1) as f64;
                    assert!((got - peak * f).abs() <= 0.5 + 1e-6, "{i1} {i3} {i4}");
                }
            }
        }
    }
}

#[test]
fn bad_requests_are_errors() {
    assert!(synth::by_name("planes", Some([9, 0, 4, 4]), 0).is_err());
    assert!(synth::by_name("teapot", None, 0).is_err());
    assert!(synth::by_name("ramp", Some([1 << 20, 1 << 20, 1 << 20, 1]), 0).is_err());
    let g = Geometry {
        lo: [0.0; 4],
        hi: [0.0; 4],
    };
    assert!(synth::sample_field(&synth::planes(), [2, 2, 2, 2], g).is_err());
    // Every scene has default dims, and synth: specs reach them.
    for s in synth::SCENES {
        assert!(synth::default_dims(s).is_some());
    }
    let lf = lfw::field::open("synth:noise@2,2,3,3:seed=5:type=u16").unwrap();
    assert_eq!(lf.sample_type(), SampleType::U16);
    assert_eq!(
        lf,
        synth::generate("noise", Some([2, 2, 3, 3]), 5, SampleType::U16, &|_| {}).unwrap()
    );
    assert!(lfw::field::open("synth:noise@2,2,3,3:colour=red").is_err());
}
