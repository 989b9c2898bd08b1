//! Ray-space operators checked against plain geometry (eq. 7), physics and
//! numerical hard cases (issue 5). Run with `--nocapture` to see the tables.

use glam::{DVec3, DVec4};
use lfw::optics::{compose, Bench, Element, RayOp, MAX_ROTATION_DEG};

// ---------- independent 3D geometry ----------

/// A plane with an orthonormal frame (o, e1, e2, n).
#[derive(Clone, Copy)]
struct Plane {
    o: DVec3,
    e1: DVec3,
    e2: DVec3,
    n: DVec3,
}

const WORLD: Plane = Plane {
    o: DVec3::ZERO,
    e1: DVec3::X,
    e2: DVec3::Y,
    n: DVec3::Z,
};

/// W_Π(r): the world line of ray r on plane p (point, direction).
fn world_line(p: &Plane, r: DVec4) -> (DVec3, DVec3) {
    (p.o + r.x * p.e1 + r.y * p.e2, p.n + r.z * p.e1 + r.w * p.e2)
}

/// The ray coordinates on plane q of a world line (ray-plane intersection).
fn intersect(q: &Plane, (p, dir): (DVec3, DVec3)) -> DVec4 {
    let s = (q.o - p).dot(q.n) / dir.dot(q.n);
    let hit = p + s * dir;
    let dn = dir.dot(q.n);
    DVec4::new(
        (hit - q.o).dot(q.e1),
        (hit - q.o).dot(q.e2),
        dir.dot(q.e1) / dn,
        dir.dot(q.e2) / dn,
    )
}

/// The plane of R_axis^θ as lfw documents it: turned about e_axis so that the
/// normal tilts by θ toward the other basis vector.
fn rotated(axis: u8, theta: f64) -> Plane {
    let (s, c) = theta.sin_cos();
    match axis {
        1 => Plane {
            o: DVec3::ZERO,
            e1: DVec3::X,
            e2: DVec3::new(0.0, c, -s),
            n: DVec3::new(0.0, s, c),
        },
        _ => Plane {
            o: DVec3::ZERO,
            e1: DVec3::new(c, 0.0, -s),
            e2: DVec3::Y,
            n: DVec3::new(s, 0.0, c),
        },
    }
}

/// A small deterministic generator (no dependency on the code under test).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64) / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn ray(&mut self, xs: f64, ds: f64) -> DVec4 {
        DVec4::new(
            self.range(-xs, xs),
            self.range(-xs, xs),
            self.range(-ds, ds),
            self.range(-ds, ds),
        )
    }
}

fn max_abs(v: DVec4) -> f64 {
    v.abs().max_element()
}

// ---------- eq. 7 for the propagation operators ----------

#[test]
fn transport_satisfies_eq7_exactly() {
    let mut g = Lcg(1);
    let mut worst = 0.0f64;
    for _ in 0..2000 {
        let v = DVec3::new(g.range(-5.0, 5.0), g.range(-5.0, 5.0), g.range(-50.0, 50.0));
        let r = g.ray(3.0, 2.0);
        let target = Plane {
            o: WORLD.o + v,
            ..WORLD
        };
        let want = intersect(&target, world_line(&WORLD, r));
        let got = RayOp::transport(v).unwrap().apply(r);
        worst = worst.max(max_abs(got - want) / (1.0 + max_abs(want)));
    }
    eprintln!("transport vs ray-plane intersection: max relative error {worst:.2e}");
    assert!(worst < 1e-13, "{worst}");

    // The sign the paper prints in eq. 9 (+v1, +v2) misses the plane of
    // eq. 8 by 2 v: documented in lfw::optics, checked here.
    let v = DVec3::new(0.3, -0.2, 1.0);
    let r = DVec4::new(0.1, 0.2, 0.05, -0.1);
    let paper = DVec4::new(r.x + v.z * r.z + v.x, r.y + v.z * r.w + v.y, r.z, r.w);
    let want = intersect(&Plane { o: v, ..WORLD }, world_line(&WORLD, r));
    assert!((paper.x - want.x - 2.0 * v.x).abs() < 1e-15);
    assert!((paper.y - want.y - 2.0 * v.y).abs() < 1e-15);
}

#[test]
fn rotation_is_exact_for_axial_rays_and_paraxial_otherwise() {
    // Rays with d = 0 (the image-plane rays of eq. 18): exact at any angle.
    for axis in [1u8, 2] {
        for deg in [-80.0, -30.0, -1.0, 0.5, 10.0, 45.0, 89.0] {
            let th = f64::to_radians(deg);
            let op = RayOp::rotation(axis, th).unwrap();
            for k in 0..21 {
                let x = -1.0 + 0.1 * k as f64;
                let r = DVec4::new(x, -0.7 * x, 0.0, 0.0);
                let want = intersect(&rotated(axis, th), world_line(&WORLD, r));
                let got = op.apply(r);
                let tol = 1e-13 * (1.0 + max_abs(want));
                assert!(
                    max_abs(got - want) < tol,
                    "axis {axis} {deg} deg: {got} vs {want}"
                );
            }
        }
    }

    // Paraxial error table: |x| <= 1, |d| <= dmax, both axes.
    eprintln!("rotation R_j (eq. 11) vs exact intersection, rays |x|<=1:");
    eprintln!("  deg   |d|<=0.01: max|dx|  max|dd|    |d|<=0.1: max|dx|  max|dd|");
    let grid = |dmax: f64, th: f64, axis: u8| {
        let op = RayOp::rotation(axis, th).unwrap();
        let (mut ex, mut ed) = (0.0f64, 0.0f64);
        for a in 0..5 {
            for b in 0..5 {
                for c in 0..5 {
                    for e in 0..5 {
                        let t = |k: i32| (k as f64 - 2.0) / 2.0;
                        let r = DVec4::new(t(a), t(b), dmax * t(c), dmax * t(e));
                        let want = intersect(&rotated(axis, th), world_line(&WORLD, r));
                        let d = op.apply(r) - want;
                        ex = ex.max(d.x.abs().max(d.y.abs()));
                        ed = ed.max(d.z.abs().max(d.w.abs()));
                    }
                }
            }
        }
        (ex, ed)
    };
    let mut prev = 0.0;
    for deg in [0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 45.0, 60.0, 75.0, 85.0] {
        let th = f64::to_radians(deg);
        let (ex1, ed1) = grid(0.01, th, 1);
        let (ex2, ed2) = grid(0.1, th, 1);
        let (ex2b, ed2b) = grid(0.1, th, 2);
        // The two axes are mirror images of each other.
        assert!((ex2 - ex2b).abs() < 1e-12 && (ed2 - ed2b).abs() < 1e-12);
        eprintln!("  {deg:4.1}      {ex1:9.2e} {ed1:9.2e}         {ex2:9.2e} {ed2:9.2e}");
        assert!(ex2 >= prev, "error must grow with the angle");
        prev = ex2;
        // Leading term of the position error: x2 d1 tan θ (the ray meets the
        // tilted plane a distance ~x2 tan θ away from Π).
        if deg <= 10.0 {
            let lead = 0.1 * th.tan();
            assert!(
                ex2 < 1.3 * lead && ex2 > 0.7 * lead,
                "{deg}: {ex2} vs {lead}"
            );
        }
    }
    // First order in θ: halving the angle halves the error.
    let r1 = grid(0.1, 1f64.to_radians(), 1).0 / grid(0.1, 0.5f64.to_radians(), 1).0;
    assert!((r1 - 2.0).abs() < 0.05, "{r1}");
}

// ---------- lenses and interfaces: physics ----------

#[test]
fn thin_lens_then_f_focuses_parallel_rays() {
    for f in [0.25, 1.0, 3.7, 100.0, -2.0] {
        let m = compose(&[Element::Lens { f }, Element::Transport { v: [0.0, 0.0, f] }]).unwrap();
        for k in 0..41 {
            let x = -2.0 + 0.1 * k as f64;
            let out = m.apply(DVec4::new(x, -0.5 * x, 0.0, 0.0));
            assert!(out.x.abs() < 1e-12 && out.y.abs() < 1e-12, "f {f}: {out}");
        }
        // Fig. 3, r5: a ray through the front focal point leaves parallel.
        let lens = RayOp::thin_lens(f).unwrap();
        let out = lens.apply(DVec4::new(0.3, -0.4, 0.3 / f, -0.4 / f));
        assert!(out.z.abs() < 1e-15 && out.w.abs() < 1e-15);
    }
}

#[test]
fn glass_slab_shifts_but_does_not_tilt() {
    let (n, w) = (1.5, 0.2);
    let slab = compose(&[
        Element::Planar { n1: 1.0, n2: n },
        Element::Transport { v: [0.0, 0.0, w] },
        Element::Planar { n1: n, n2: 1.0 },
    ])
    .unwrap();
    eprintln!("glass slab n=1.5 w=0.2: paraxial shift vs exact Snell");
    for d in [0.0, 0.01, 0.1, 0.3] {
        let r = DVec4::new(0.2, -0.1, d, -d);
        let out = slab.apply(r);
        assert!((out.z - r.z).abs() < 1e-15 && (out.w - r.w).abs() < 1e-15);
        // Shift w tan(θ_glass); exact Snell: sin θ_glass = sin θ / n.
        let exact = w * ((d.atan().sin() / n).asin()).tan();
        let shift = out.x - r.x;
        eprintln!("  d={d:4.2}: shift {shift:.6e}, exact {exact:.6e}");
        // Paraxial: error third order in d.
        assert!((shift - exact).abs() <= w * d.powi(3) + 1e-16, "{d}");
        assert!((shift - w * d / n).abs() < 1e-15);
    }
}

#[test]
fn curved_interface_matches_exact_refraction_at_a_sphere() {
    // Sphere of radius R, vertex at the plane, centre at +R n; a ray parallel
    // to the axis at height y, refracted by the vector form of Snell's law.
    let (n1, n2, big_r) = (1.0, 1.5, 2.0);
    let op = RayOp::curved(n1, n2, big_r).unwrap();
    for y in [1e-3, 1e-2, 0.05] {
        let z = big_r - (big_r * big_r - y * y).sqrt();
        let p = DVec3::new(y, 0.0, z);
        let normal = (p - DVec3::new(0.0, 0.0, big_r)).normalize(); // toward the incoming ray
        let i = DVec3::Z;
        let eta = n1 / n2;
        let cos_i = -normal.dot(i);
        let cos_t = (1.0 - eta * eta * (1.0 - cos_i * cos_i)).sqrt();
        let t = eta * i + (eta * cos_i - cos_t) * normal;
        let exact = t.x / t.z;
        let para = op.apply(DVec4::new(y, 0.0, 0.0, 0.0)).z;
        assert!(para < 0.0, "r > 0 with n2 > n1 converges");
        let rel = (para - exact).abs() / exact.abs();
        assert!(rel < 2.0 * (y / big_r).powi(2), "y {y}: {para} vs {exact}");
    }
}

#[test]
fn two_curved_interfaces_obey_the_lensmaker_equation() {
    let (n, r) = (1.5, 0.8);
    let lens = compose(&[
        Element::Curved { n1: 1.0, n2: n, r },
        Element::Curved {
            n1: n,
            n2: 1.0,
            r: -r,
        },
    ])
    .unwrap();
    // 1/f = (n - 1)(1/R1 - 1/R2) with R1 = r, R2 = -r.
    let f = 1.0 / ((n - 1.0) * (2.0 / r));
    let h = RayOp::thin_lens(f).unwrap();
    let m = lens.matrix5();
    let e = h.matrix5();
    for i in 0..5 {
        for j in 0..5 {
            assert!((m[i][j] - e[i][j]).abs() < 1e-15, "({i},{j})");
        }
    }
}

#[test]
fn determinants() {
    let one = |op: RayOp| (op.det() - 1.0).abs();
    for f in [0.01, 1.0, -7.0, 1e6] {
        assert!(one(RayOp::thin_lens(f).unwrap()) < 1e-15);
    }
    for v in [[0.0, 0.0, 1.0], [3.0, -2.0, 1e4], [0.0, 0.0, -1e-6]] {
        assert!(one(RayOp::transport(DVec3::from_array(v)).unwrap()) < 1e-15);
    }
    let d = compose(&[
        Element::Lens { f: 2.0 },
        Element::Transport { v: [0.0, 0.0, 5.0] },
        Element::Lens { f: -1.0 },
    ])
    .unwrap()
    .det();
    assert!((d - 1.0).abs() < 1e-14);
    // Interfaces scale directions by n1/n2 on two axes; rotations stretch x.
    let p = RayOp::planar(1.0, 1.5).unwrap().det();
    assert!((p - (1.0f64 / 1.5).powi(2)).abs() < 1e-15);
    let c = RayOp::curved(1.0, 1.5, 0.3).unwrap().det();
    assert!((c - (1.0f64 / 1.5).powi(2)).abs() < 1e-15);
    let th = 0.3f64;
    assert!((RayOp::rotation(1, th).unwrap().det() - 1.0 / th.cos()).abs() < 1e-15);
}

// ---------- limits and degenerate parameters ----------

#[test]
fn limits_of_focal_length_radius_and_indices() {
    // n1 = n2: the identity, and dropped from a composition.
    assert!(RayOp::planar(1.33, 1.33).unwrap().is_identity());
    assert!(RayOp::curved(1.33, 1.33, 0.5).unwrap().is_identity());
    assert!(compose(&[Element::Planar { n1: 1.2, n2: 1.2 }])
        .unwrap()
        .is_identity());

    // r -> inf: the curved interface tends to the planar one, |C - P| = |n1/n2 - 1| / r.
    let p = RayOp::planar(1.0, 1.5).unwrap().matrix5();
    for r in [1e2, 1e6, 1e12, 1e300] {
        let c = RayOp::curved(1.0, 1.5, r).unwrap().matrix5();
        let diff = (0..5)
            .flat_map(|i| (0..5).map(move |j| (i, j)))
            .map(|(i, j)| (c[i][j] - p[i][j]).abs())
            .fold(0.0, f64::max);
        let want = (1.0 / 1.5 - 1.0f64).abs() / r;
        assert!((diff - want).abs() <= 1e-15 * want, "r {r}: {diff}");
    }
    assert!(RayOp::curved(1.0, 1.5, f64::INFINITY).is_err());
    assert!(RayOp::curved(1.0, 1.5, 0.0).is_err());
    assert!(RayOp::planar(0.0, 1.5).is_err());
    assert!(RayOp::planar(1.0, -1.5).is_err());
    assert!(RayOp::planar(1.0, f64::NAN).is_err());

    // f -> inf: the lens tends to the identity (power 1/f).
    for f in [1e3, 1e100, 1e300] {
        let m = RayOp::thin_lens(f).unwrap().matrix5();
        assert_eq!(m[2][0], -1.0 / f);
        assert!(m[2][0].abs() <= 1.0 / f);
    }
    assert!(RayOp::thin_lens(f64::INFINITY).is_err());
    assert!(RayOp::thin_lens(f64::NAN).is_err());
    // f -> 0: f = 0 and subnormal f (power overflows) are rejected; a tiny
    // normal f is accepted, but a chain that overflows is a clear error.
    assert!(RayOp::thin_lens(0.0).is_err());
    assert!(RayOp::thin_lens(1e-310).is_err());
    assert!(RayOp::thin_lens(1e-300).is_ok());
    let err = compose(&[
        Element::Lens { f: 1e-300 },
        Element::Transport {
            v: [0.0, 0.0, 1e10],
        },
    ])
    .unwrap_err();
    assert!(err.to_string().contains("overflow"), "{err}");
}

#[test]
fn rotation_near_90_degrees_is_bounded_or_rejected() {
    let m = RayOp::rotation(1, MAX_ROTATION_DEG.to_radians()).unwrap();
    assert!(m.is_finite());
    assert!(m.matrix5()[1][1] < 600.0);
    for deg in [90.0, -90.0, 89.95, 270.0, f64::NAN] {
        let e = compose(&[Element::Rotate {
            axis: 2,
            degrees: deg,
        }]);
        assert!(e.is_err(), "{deg}");
    }
    let e = compose(&[Element::Rotate {
        axis: 1,
        degrees: 90.0,
    }])
    .unwrap_err()
    .to_string();
    assert!(e.contains("at most"), "{e}");
    assert!(compose(&[Element::Rotate {
        axis: 3,
        degrees: 1.0
    }])
    .is_err());
}

// ---------- long chains ----------

fn random_chain(g: &mut Lcg, n: usize) -> Vec<Element> {
    (0..n)
        .map(|i| match i % 5 {
            0 | 2 => Element::Transport {
                v: [
                    g.range(-0.01, 0.01),
                    g.range(-0.01, 0.01),
                    g.range(0.5, 1.5),
                ],
            },
            1 => Element::Lens {
                f: g.range(0.7, 1.5),
            },
            3 => Element::Rotate {
                axis: 1 + (i % 2) as u8,
                degrees: g.range(-2.0, 2.0),
            },
            _ => Element::Lens {
                f: -g.range(2.0, 4.0),
            },
        })
        .collect()
}

fn op_max(m: &RayOp) -> f64 {
    m.matrix5()
        .iter()
        .flatten()
        .map(|x| x.abs())
        .fold(0.0, f64::max)
}

#[test]
fn chain_of_1000_composed_vs_one_by_one_and_associativity() {
    let mut g = Lcg(7);
    let chain = random_chain(&mut g, 1000);
    let m = compose(&chain).unwrap();
    let ops: Vec<RayOp> = chain.iter().map(|e| e.op().unwrap()).collect();
    let eps = f64::EPSILON;
    let (mut worst_rel, mut worst_bound) = (0.0f64, 0.0f64);
    for _ in 0..200 {
        let r = g.ray(1.0, 0.2);
        let (mut seq, mut abs_bound) = (r, r.abs());
        for op in &ops {
            seq = op.apply(seq);
            // |E| |r|: the magnitude the rounding errors scale with.
            abs_bound = op.lin.abs() * abs_bound + op.off.abs();
        }
        let got = m.apply(r);
        let err = max_abs(got - seq);
        worst_rel = worst_rel.max(err / max_abs(seq));
        worst_bound = worst_bound.max(err / (eps * abs_bound.max_element()));
    }
    eprintln!(
        "1000-element chain (max |M| entry {:.2e}): composed vs one by one: max relative \
         error {worst_rel:.2e}, max error / (eps |E|..|E||r|) = {worst_bound:.1e}",
        op_max(&m)
    );
    assert!(worst_rel < 1e-9, "{worst_rel}");
    assert!(worst_bound < 2000.0, "{worst_bound}");

    // Associativity: different groupings agree to 1e-12 of the largest entry.
    let halves = compose(&chain[..500])
        .unwrap()
        .then(&compose(&chain[500..]).unwrap());
    let mut tens = RayOp::IDENTITY;
    for c in chain.chunks(10) {
        tens = tens.then(&compose(c).unwrap());
    }
    let mut right = RayOp::IDENTITY;
    for op in ops.iter().rev() {
        right = op.then(&right);
    }
    let scale = op_max(&m);
    for (name, other) in [("halves", halves), ("tens", tens), ("right fold", right)] {
        let a = m.matrix5();
        let b = other.matrix5();
        let d = (0..25)
            .map(|k| (a[k / 5][k % 5] - b[k / 5][k % 5]).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "  associativity ({name}): max entry difference / max entry {:.2e}",
            d / scale
        );
        assert!(d <= 1e-12 * scale, "{name}: {d}");
    }
}

/// Double-double numbers for an independent high-precision reference.
#[derive(Clone, Copy, Debug)]
struct Dd(f64, f64);
impl Dd {
    fn new(x: f64) -> Dd {
        Dd(x, 0.0)
    }
    fn add(self, o: Dd) -> Dd {
        let s = self.0 + o.0;
        let bb = s - self.0;
        let e = (self.0 - (s - bb)) + (o.0 - bb) + self.1 + o.1;
        let h = s + e;
        Dd(h, e - (h - s))
    }
    fn mul(self, o: Dd) -> Dd {
        let p = self.0 * o.0;
        let e = self.0.mul_add(o.0, -p) + self.0 * o.1 + self.1 * o.0;
        let h = p + e;
        Dd(h, e - (h - p))
    }
    fn recip(x: f64) -> Dd {
        let q = 1.0 / x;
        let r = (-q).mul_add(x, 1.0);
        Dd::new(q).add(Dd::new(r / x))
    }
    fn f(self) -> f64 {
        self.0 + self.1
    }
}

#[test]
fn huge_distances_with_tiny_offsets() {
    // Pure transports: 1e6, 1e-6, -1e6 must leave exactly the 1e-6.
    let m = compose(&[
        Element::Transport { v: [0.0, 0.0, 1e6] },
        Element::Transport {
            v: [1e-6, 0.0, 1e-6],
        },
        Element::Transport {
            v: [0.0, 0.0, -1e6],
        },
    ])
    .unwrap();
    assert_eq!(m.matrix5()[0][2], 1e-6);
    assert_eq!(m.matrix5()[0][4], -1e-6);
    let out = m.apply(DVec4::new(1e-6, 0.0, 1.0, 0.0));
    assert!(
        (out.x - 1e-6).abs() <= 1e-6 * 4.0 * f64::EPSILON,
        "{}",
        out.x
    );

    // Mixed chain: far transports, weak lenses, micro offsets; reference in
    // double-double arithmetic from the textbook matrices.
    let chain = [
        Element::Transport {
            v: [1e-6, -1e-6, 1e6],
        },
        Element::Lens { f: 1e6 },
        Element::Transport {
            v: [0.0, 0.0, 1e-6],
        },
        Element::Lens { f: -1e6 },
        Element::Transport {
            v: [-1e-6, 0.0, -1e6],
        },
        Element::Lens { f: 2e6 },
        Element::Transport {
            v: [0.0, 1e-6, 1e6],
        },
    ];
    let m = compose(&chain).unwrap();
    let mut worst_abs = 0.0f64;
    let mut worst_ratio = 0.0f64;
    for k in 0..50 {
        let t = k as f64 / 49.0 - 0.5;
        let r = DVec4::new(1e-6 * t, -3e-6 * t, 1e-6 * (t + 0.1), 2e-7 * t);
        let mut x = [Dd::new(r.x), Dd::new(r.y)];
        let mut d = [Dd::new(r.z), Dd::new(r.w)];
        let mut bound = [r.x.abs(), r.y.abs(), r.z.abs(), r.w.abs()];
        for e in &chain {
            match *e {
                Element::Transport { v } => {
                    for a in 0..2 {
                        x[a] = x[a].add(Dd::new(v[2]).mul(d[a])).add(Dd::new(-v[a]));
                        bound[a] += v[2].abs() * bound[a + 2] + v[a].abs();
                    }
                }
                Element::Lens { f } => {
                    for a in 0..2 {
                        d[a] = d[a].add(Dd::recip(-f).mul(x[a]));
                        bound[a + 2] += bound[a] / f.abs();
                    }
                }
                _ => unreachable!(),
            }
        }
        let got = m.apply(r);
        let want = [x[0].f(), x[1].f(), d[0].f(), d[1].f()];
        for a in 0..4 {
            let err = (got[a] - want[a]).abs();
            worst_abs = worst_abs.max(err);
            worst_ratio = worst_ratio.max(err / (f64::EPSILON * bound[a]));
        }
    }
    eprintln!(
        "1e6/1e-6 chain: max abs error {worst_abs:.2e}, max error / (eps |E|..|E||r|) = {worst_ratio:.1}"
    );
    // Stated bound: error <= 16 eps |E_n|...|E_1| |r| (7 elements).
    assert!(worst_ratio <= 16.0, "{worst_ratio}");
}

// ---------- bench files ----------

const PERSPECTIVE: &str = r#"
[camera]
pixels = [64, 48]
height = 1.0

[[element]]
type = "lens"
f = 1.0

[[element]]
type = "transport"
v = [0, 0, 3]
"#;

#[test]
fn bench_parses_and_composes_eq19() {
    let b = Bench::from_toml_str(PERSPECTIVE).unwrap();
    let fr = b.frame().unwrap();
    assert_eq!((fr.width, fr.height), (64, 48));
    assert!((fr.pixel_pitch - 1.0 / 48.0).abs() < 1e-15);
    // T_(0,0,3) H_1 by hand: x' = x + 3 (d - x) = -2x + 3d, d' = d - x.
    let m = fr.op.matrix5();
    let want = [
        [-2.0, 0.0, 3.0, 0.0, 0.0],
        [0.0, -2.0, 0.0, 3.0, 0.0],
        [-1.0, 0.0, 1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 1.0],
    ];
    assert_eq!(m, want);
}

#[test]
fn bench_rejects_nan_inf_and_nonsense() {
    let bad = [
        PERSPECTIVE.replace("f = 1.0", "f = nan"),
        PERSPECTIVE.replace("f = 1.0", "f = inf"),
        PERSPECTIVE.replace("f = 1.0", "f = -inf"),
        PERSPECTIVE.replace("v = [0, 0, 3]", "v = [0, 0, inf]"),
        PERSPECTIVE.replace("v = [0, 0, 3]", "v = [nan, 0, 3]"),
        PERSPECTIVE.replace("height = 1.0", "height = nan"),
        PERSPECTIVE.replace("height = 1.0", "height = inf"),
        PERSPECTIVE.replace("height = 1.0", "height = 0.0"),
        PERSPECTIVE.replace("pixels = [64, 48]", "pixels = [0, 48]"),
        PERSPECTIVE.replace("pixels = [64, 48]", "pixels = [100000, 100000]"),
        PERSPECTIVE.replace("pixels = [64, 48]", "pixels = [-3, 48]"),
        format!("{PERSPECTIVE}\n[sampling]\naperture = inf\n"),
        format!("{PERSPECTIVE}\n[sampling]\naperture = -0.1\n"),
        format!("{PERSPECTIVE}\n[sampling]\nbackground = [nan]\n"),
        format!("{PERSPECTIVE}\n[sampling]\naa = \"trilinear\"\n"),
        format!("{PERSPECTIVE}\n[field]\nlo = [0,0,0,nan]\nhi = [1,1,1,1]\n"),
        format!("{PERSPECTIVE}\n[[element]]\ntype = \"rotate\"\naxis = 1\ndegrees = 90\n"),
        format!("{PERSPECTIVE}\n[[element]]\ntype = \"mirror\"\n"),
        format!("{PERSPECTIVE}\n[[element]]\ntype = \"lens\"\nf = 1\nextra = 2\n"),
        PERSPECTIVE.replace("[camera]", "[kamera]"),
    ];
    for (i, text) in bad.iter().enumerate() {
        let r = Bench::from_toml_str(text);
        assert!(r.is_err(), "case {i} accepted:\n{text}");
        let msg = r.unwrap_err().to_string();
        assert!(!msg.is_empty());
        if text.contains("nan") || text.contains("inf") {
            assert!(
                msg.contains("finite") || msg.contains("NaN") || msg.contains("inf"),
                "case {i}: {msg}"
            );
        }
    }
}

#[test]
fn shipped_benches_parse_and_behave() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/formats/benches");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let b = Bench::from_path(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            b.frame().unwrap();
            names.push(p.file_stem().unwrap().to_string_lossy().into_owned());
        }
    }
    names.sort();
    for want in [
        "ball-lens",
        "glass-slab",
        "orbit",
        "perspective",
        "refocus",
        "two-lens",
    ] {
        assert!(
            names.iter().any(|n| n == want),
            "missing {want}.toml in {names:?}"
        );
    }
    let load = |n: &str| Bench::from_path(&std::path::Path::new(dir).join(format!("{n}.toml")));
    // The slab bench equals the perspective bench plus a pure lateral shift
    // of slope-dependent size: same direction map.
    let slab = load("glass-slab").unwrap().frame().unwrap().op.matrix5();
    let persp = load("perspective").unwrap().frame().unwrap().op.matrix5();
    for i in 2..4 {
        for j in 0..5 {
            assert!((slab[i][j] - persp[i][j]).abs() < 1e-15);
        }
    }
    // ... and positions -1.8x instead of -2x (the slab shortens the path by 0.2).
    assert!((slab[0][0] + 1.8).abs() < 1e-15 && (persp[0][0] + 2.0).abs() < 1e-15);
    // The sweep hook changes exactly one parameter.
    let orbit = load("orbit").unwrap();
    let idx = orbit
        .elements
        .iter()
        .position(|e| matches!(e, Element::Rotate { .. }))
        .unwrap();
    let moved = orbit.with_param(idx, "degrees", 12.5).unwrap();
    assert_eq!(
        moved.elements[idx],
        Element::Rotate {
            axis: match orbit.elements[idx] {
                Element::Rotate { axis, .. } => axis,
                _ => unreachable!(),
            },
            degrees: 12.5
        }
    );
    assert!(orbit.with_param(idx, "f", 1.0).is_err());
    assert!(orbit.with_param(99, "degrees", 1.0).is_err());
}
