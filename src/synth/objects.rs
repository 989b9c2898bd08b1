//! Scenes made of simple objects (fronto-parallel rectangles and disks,
//! spheres) with procedural textures in front of a background, ray cast
//! exactly in the 3D world frame of the crate docs.

use super::Scene;
use std::f64::consts::TAU;

/// A procedural RGB texture over 2D coordinates `(u, v)`; values in `[0, 1]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Texture {
    /// One colour.
    Flat([f32; 3]),
    /// Squares of side `period`: colour `a` where `floor(u/period) + floor(v/period)`
    /// is even, `b` where it is odd.
    Checker {
        /// Side of one square.
        period: f64,
        /// Colour of the "even" squares (such as `[0, period)^2`).
        a: [f32; 3],
        /// Colour of the "odd" squares.
        b: [f32; 3],
    },
    /// Concentric rings: `a + (b - a) * (0.5 + 0.5 cos(2 pi r / period))`,
    /// `r` the distance of `(u, v)` from `centre` (colour `b` at the centre).
    Rings {
        /// Centre of the rings.
        centre: [f64; 2],
        /// Distance between rings.
        period: f64,
        /// Colour between rings.
        a: [f32; 3],
        /// Colour on the rings.
        b: [f32; 3],
    },
    /// Smooth colour waves: red `0.5 + 0.4 sin(2 pi u / period)`, green
    /// `0.5 + 0.4 sin(2 pi v / period)`, blue `0.5 + 0.4 cos(2 pi (u + v) / period)`.
    Waves {
        /// Wavelength.
        period: f64,
    },
    /// A linear blend along `u`: `a` at `u <= -1`, `b` at `u >= 1`, linear between.
    Gradient {
        /// Colour at `u = -1` (and below).
        a: [f32; 3],
        /// Colour at `u = 1` (and above).
        b: [f32; 3],
    },
}

fn lerp(a: [f32; 3], b: [f32; 3], t: f64) -> [f32; 3] {
    let t = t as f32;
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

impl Texture {
    /// The colour at `(u, v)`.
    #[inline]
    pub fn at(&self, u: f64, v: f64) -> [f32; 3] {
        match *self {
            Texture::Flat(c) => c,
            Texture::Checker { period, a, b } => {
                // Integer parity: f64 rem_euclid is a libm fmod call per ray.
                let k = (u / period).floor() as i64 + (v / period).floor() as i64;
                if k & 1 == 0 {
                    a
                } else {
                    b
                }
            }
            Texture::Rings {
                centre,
                period,
                a,
                b,
            } => {
                let r = (u - centre[0]).hypot(v - centre[1]);
                lerp(a, b, 0.5 + 0.5 * (TAU * r / period).cos())
            }
            Texture::Waves { period } => {
                let w = |x: f64| 0.5 + 0.4 * x;
                [
                    w((TAU * u / period).sin()) as f32,
                    w((TAU * v / period).sin()) as f32,
                    w((TAU * (u + v) / period).cos()) as f32,
                ]
            }
            Texture::Gradient { a, b } => lerp(a, b, (u.clamp(-1.0, 1.0) + 1.0) / 2.0),
        }
    }
}

/// The geometric part of an [`Object`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// The rectangle `lo[0] <= x <= hi[0]`, `lo[1] <= y <= hi[1]` of the
    /// plane `z` (parallel to the sampling plane). Textured at `(u, v) = (x, y)`.
    Rect {
        /// Depth of the plane.
        z: f64,
        /// Smallest `(x, y)`.
        lo: [f64; 2],
        /// Largest `(x, y)`.
        hi: [f64; 2],
    },
    /// The disk of `radius` around `(centre[0], centre[1])` in the plane `z`.
    /// Textured at `(u, v) = (x, y)`.
    Disk {
        /// Depth of the plane.
        z: f64,
        /// Centre `(x, y)`.
        centre: [f64; 2],
        /// Radius.
        radius: f64,
    },
    /// A sphere, textured at `(u, v) = (radius * longitude, radius * latitude)`
    /// with longitude `atan2(y - cy, x - cx)` and latitude `asin((z - cz) / radius)`
    /// of the hit point (radians).
    Sphere {
        /// Centre `(x, y, z)`.
        centre: [f64; 3],
        /// Radius.
        radius: f64,
    },
}

impl Shape {
    /// The smallest `t > 0` where `origin + t dir` hits the shape, with the
    /// texture coordinates of the hit.
    #[inline]
    pub fn hit(&self, o: [f64; 3], d: [f64; 3]) -> Option<(f64, f64, f64)> {
        match *self {
            Shape::Rect { z, lo, hi } => {
                let (t, x, y) = plane_hit(z, o, d)?;
                (x >= lo[0] && x <= hi[0] && y >= lo[1] && y <= hi[1]).then_some((t, x, y))
            }
            Shape::Disk { z, centre, radius } => {
                let (t, x, y) = plane_hit(z, o, d)?;
                let (dx, dy) = (x - centre[0], y - centre[1]);
                (dx * dx + dy * dy <= radius * radius).then_some((t, x, y))
            }
            Shape::Sphere { centre, radius } => {
                // |o + t d - c|^2 = r^2, solved in the stable form.
                let oc = [o[0] - centre[0], o[1] - centre[1], o[2] - centre[2]];
                let a = dot(d, d);
                let b = dot(oc, d);
                let c = dot(oc, oc) - radius * radius;
                let disc = b * b - a * c;
                if disc < 0.0 || a == 0.0 {
                    return None;
                }
                let sq = disc.sqrt();
                let q = if b > 0.0 { -b - sq } else { -b + sq };
                let (t0, t1) = if q == 0.0 {
                    (0.0, 0.0)
                } else {
                    let (r0, r1) = (q / a, c / q);
                    (r0.min(r1), r0.max(r1))
                };
                let t = if t0 > 0.0 {
                    t0
                } else if t1 > 0.0 {
                    t1
                } else {
                    return None;
                };
                let p = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
                let lon = (p[1] - centre[1]).atan2(p[0] - centre[0]);
                let lat = ((p[2] - centre[2]) / radius).clamp(-1.0, 1.0).asin();
                Some((t, radius * lon, radius * lat))
            }
        }
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Where the ray meets the plane `z` ahead of its origin: `(t, x, y)`.
#[inline]
fn plane_hit(z: f64, o: [f64; 3], d: [f64; 3]) -> Option<(f64, f64, f64)> {
    if d[2] == 0.0 {
        return None;
    }
    let t = (z - o[2]) / d[2];
    (t > 0.0).then(|| (t, o[0] + t * d[0], o[1] + t * d[1]))
}

/// A textured shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Object {
    /// Where it is.
    pub shape: Shape,
    /// What it looks like.
    pub texture: Texture,
}

/// Opaque objects in front of a background at infinity. A ray takes the
/// colour of the nearest object it hits (`t > 0`), otherwise the
/// background's texture at `(u, v) = (dx, dy) / |dir|`, which depends on
/// the direction only.
#[derive(Clone, Debug, PartialEq)]
pub struct Objects {
    /// The objects; order does not matter (occlusion is by distance).
    pub objects: Vec<Object>,
    /// Seen where no object is hit.
    pub background: Texture,
}

impl Scene for Objects {
    fn channels(&self) -> usize {
        3
    }

    #[inline]
    fn radiance(&self, origin: [f64; 3], dir: [f64; 3], out: &mut [f32]) {
        let mut best = f64::INFINITY;
        let mut colour = None;
        for ob in &self.objects {
            if let Some((t, u, v)) = ob.shape.hit(origin, dir) {
                if t < best {
                    best = t;
                    colour = Some((ob.texture, u, v));
                }
            }
        }
        let c = match colour {
            Some((tex, u, v)) => tex.at(u, v),
            None => {
                let n = dot(dir, dir).sqrt();
                if n > 0.0 {
                    self.background.at(dir[0] / n, dir[1] / n)
                } else {
                    self.background.at(0.0, 0.0)
                }
            }
        };
        out[..3].copy_from_slice(&c);
    }
}

/// Background of both built-in scenes: a vertical sky gradient, light blue `(0.72, 0.86, 1)`
/// looking up (`dx / |dir| = -1`, since `e1` points down) to dark green
/// `(0.12, 0.32, 0.12)` looking down (`+1`).
pub const SKY: Texture = Texture::Gradient {
    a: [0.72, 0.86, 1.0],
    b: [0.12, 0.32, 0.12],
};

/// The `planes` scene, sized for the default geometry (camera plane
/// `[-1, 1]^2`, slopes `[-1, 1]`), nearest first:
///
/// 1. rectangle `z = 4`, `x in [-0.5, 3]`, `y in [-3, 0.5]`: checker of
///    side 0.5, orange `(0.92, 0.52, 0.12)` / dark blue `(0.12, 0.12, 0.42)`;
/// 2. disk `z = 7`, centre `(-1.5, 2)`, radius 2.5: rings of period 0.6
///    around the disk centre, white `(1, 1, 1)` / red `(0.8, 0.12, 0.12)`;
/// 3. rectangle `z = 12`, `x in [-9, 6]`, `y in [-10, 10]`: waves of period 2;
///
/// before the [`SKY`] background (seen above and below rectangle 3).
/// At 9 x 9 x 256 x 256 the planes move by about 8, 4.6 and 2.7 pixels per
/// camera step.
pub fn planes() -> Objects {
    Objects {
        objects: vec![
            Object {
                shape: Shape::Rect {
                    z: 4.0,
                    lo: [-0.5, -3.0],
                    hi: [3.0, 0.5],
                },
                texture: Texture::Checker {
                    period: 0.5,
                    a: [0.92, 0.52, 0.12],
                    b: [0.12, 0.12, 0.42],
                },
            },
            Object {
                shape: Shape::Disk {
                    z: 7.0,
                    centre: [-1.5, 2.0],
                    radius: 2.5,
                },
                texture: Texture::Rings {
                    centre: [-1.5, 2.0],
                    period: 0.6,
                    a: [1.0, 1.0, 1.0],
                    b: [0.8, 0.12, 0.12],
                },
            },
            Object {
                shape: Shape::Rect {
                    z: 12.0,
                    lo: [-9.0, -10.0],
                    hi: [6.0, 10.0],
                },
                texture: Texture::Waves { period: 2.0 },
            },
        ],
        background: SKY,
    }
}

/// The `paper` scene (for the paper's 128^2 x 64^2 field with slopes up to
/// `tan 60`): the [`planes`] objects plus a sphere of radius 1 at
/// `(1, 1.5, 5.5)` with a checker of side 0.4, yellow `(0.95, 0.85, 0.2)` /
/// purple `(0.4, 0.12, 0.52)`.
pub fn paper() -> Objects {
    let mut s = planes();
    s.objects.push(Object {
        shape: Shape::Sphere {
            centre: [1.0, 1.5, 5.5],
            radius: 1.0,
        },
        texture: Texture::Checker {
            period: 0.4,
            a: [0.95, 0.85, 0.2],
            b: [0.4, 0.12, 0.52],
        },
    });
    s
}
