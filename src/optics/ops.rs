//! The operators of paper section 3 as affine maps of ray space, and their composition.
//!
//! See the module docs of [`crate::optics`] for the direction of the maps
//! and the sign conventions.

use crate::error::{Error, Result};
use glam::{DMat4, DVec3, DVec4};

/// Largest rotation angle, in degrees, that [`RayOp::rotation`] accepts.
/// Beyond it `1 / cos θ` exceeds about 573 and the paraxial matrix is
/// meaningless; at 90 degrees it is unbounded.
pub const MAX_ROTATION_DEG: f64 = 89.9;

/// An affine map of ray space `(x1, x2, d1, d2) -> lin * r + off`: the 5x5
/// homogeneous matrix `[[lin, off], [0, 1]]` of the paper, split into its
/// linear part and its offset column.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayOp {
    /// The upper-left 4x4 block (acts on `x1, x2, d1, d2`).
    pub lin: DMat4,
    /// The last column, rows 1-4 (the constant part).
    pub off: DVec4,
}

/// A 4x4 matrix from its rows (glam stores columns).
fn from_rows(rows: [[f64; 4]; 4]) -> DMat4 {
    DMat4::from_cols_array_2d(&rows).transpose()
}

fn finite(what: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::param(format!("{what} must be finite, got {v}")))
    }
}

impl RayOp {
    /// The identity map.
    pub const IDENTITY: RayOp = RayOp {
        lin: DMat4::IDENTITY,
        off: DVec4::ZERO,
    };

    /// Transport `T_v` (eq. 9) to the parallel plane with origin
    /// `o + v1 e1 + v2 e2 + v3 n`: `x' = x + v3 d - (v1, v2)`, `d' = d`.
    /// (The paper prints `+v1, +v2`; see the module docs.)
    pub fn transport(v: DVec3) -> Result<RayOp> {
        for (k, c) in v.to_array().iter().enumerate() {
            finite(&format!("transport v{}", k + 1), *c)?;
        }
        Ok(RayOp {
            lin: from_rows([
                [1.0, 0.0, v.z, 0.0],
                [0.0, 1.0, 0.0, v.z],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ]),
            off: DVec4::new(-v.x, -v.y, 0.0, 0.0),
        })
    }

    /// Rotation `R_axis^θ` (eq. 11), `axis` 1 or 2, `theta` in radians: to
    /// the plane turned about `e_axis` so that its normal tilts by `θ` toward
    /// the other basis vector. Paraxial; `|θ|` up to [`MAX_ROTATION_DEG`].
    pub fn rotation(axis: u8, theta: f64) -> Result<RayOp> {
        finite("rotation angle", theta)?;
        if theta.abs() > MAX_ROTATION_DEG.to_radians() {
            return Err(Error::param(format!(
                "rotation of {:.4} degrees: |angle| must be at most {MAX_ROTATION_DEG} \
                 (at 90 degrees the rotated plane contains the optical axis)",
                theta.to_degrees()
            )));
        }
        let (s, c) = theta.sin_cos();
        let (inv_cos, tan) = (1.0 / c, s / c);
        let k = match axis {
            1 => 1, // rotation about e1 acts on the x2/d2 pair
            2 => 0,
            _ => {
                return Err(Error::param(format!(
                    "rotation axis must be 1 or 2, got {axis}"
                )))
            }
        };
        let mut rows = DMat4::IDENTITY.to_cols_array_2d(); // symmetric: rows = cols
        rows[k][k] = inv_cos;
        let mut off = [0.0; 4];
        off[k + 2] = -tan;
        Ok(RayOp {
            lin: from_rows(rows),
            off: DVec4::from_array(off),
        })
    }

    /// Planar interface `P_{n1,n2}` (eq. 13): `d' = (n1 / n2) d`.
    pub fn planar(n1: f64, n2: f64) -> Result<RayOp> {
        let q = index_ratio(n1, n2)?;
        Ok(RayOp {
            lin: from_rows([
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, q, 0.0],
                [0.0, 0.0, 0.0, q],
            ]),
            off: DVec4::ZERO,
        })
    }

    /// Curved interface `C_{n1,n2,r}` (eq. 14): `d' = (n1/n2 - 1) x / r + (n1/n2) d`.
    /// `r > 0`: centre of curvature on the `+n` side. `r` must be finite and
    /// non-zero (a planar interface is [`RayOp::planar`]).
    pub fn curved(n1: f64, n2: f64, r: f64) -> Result<RayOp> {
        let q = index_ratio(n1, n2)?;
        finite("radius of curvature", r)?;
        if r == 0.0 {
            return Err(Error::param("radius of curvature must not be 0"));
        }
        let p = (q - 1.0) / r;
        Ok(RayOp {
            lin: from_rows([
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [p, 0.0, q, 0.0],
                [0.0, p, 0.0, q],
            ]),
            off: DVec4::ZERO,
        })
    }

    /// Thin lens `H_f` (eq. 15): `d' = d - x / f`. `f` finite and non-zero;
    /// `f < 0` diverges.
    pub fn thin_lens(f: f64) -> Result<RayOp> {
        finite("focal length", f)?;
        if f == 0.0 {
            return Err(Error::param("focal length must not be 0"));
        }
        let p = -1.0 / f;
        if !p.is_finite() {
            return Err(Error::param(format!("focal length {f} is too small")));
        }
        Ok(RayOp {
            lin: from_rows([
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [p, 0.0, 1.0, 0.0],
                [0.0, p, 0.0, 1.0],
            ]),
            off: DVec4::ZERO,
        })
    }

    /// `next ∘ self`: first `self`, then `next` (the 5x5 product `next * self`).
    pub fn then(&self, next: &RayOp) -> RayOp {
        RayOp {
            lin: next.lin * self.lin,
            off: next.lin * self.off + next.off,
        }
    }

    /// Maps a ray `(x1, x2, d1, d2)`.
    #[inline]
    pub fn apply(&self, r: DVec4) -> DVec4 {
        self.lin * r + self.off
    }

    /// The full 5x5 homogeneous matrix, row-major.
    pub fn matrix5(&self) -> [[f64; 5]; 5] {
        let mut m = [[0.0; 5]; 5];
        for (i, row) in m.iter_mut().enumerate().take(4) {
            for (j, v) in row.iter_mut().enumerate().take(4) {
                *v = self.lin.col(j)[i];
            }
            row[4] = self.off[i];
        }
        m[4][4] = 1.0;
        m
    }

    /// Determinant of the 5x5 matrix (that of the linear part).
    pub fn det(&self) -> f64 {
        self.lin.determinant()
    }

    /// True when the map is exactly the identity.
    pub fn is_identity(&self) -> bool {
        *self == RayOp::IDENTITY
    }

    /// True when every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.lin.is_finite() && self.off.is_finite()
    }
}

fn index_ratio(n1: f64, n2: f64) -> Result<f64> {
    for (name, n) in [("n1", n1), ("n2", n2)] {
        if !(n.is_finite() && n > 0.0) {
            return Err(Error::param(format!(
                "refractive index {name} must be finite and > 0, got {n}"
            )));
        }
    }
    Ok(n1 / n2)
}

/// One element of an optical bench, in the units of the bench file
/// (world units; rotation angles in degrees).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Element {
    /// Transport `T_v` (eq. 9) by `v = [v1, v2, v3]` (in-plane shift, then distance along `n`).
    Transport {
        /// The offset of the next plane's origin in the current frame.
        v: [f64; 3],
    },
    /// Rotation `R_axis^θ` (eq. 11) about `e1` (`axis = 1`) or `e2` (`axis = 2`).
    Rotate {
        /// 1 or 2.
        axis: u8,
        /// The angle in degrees; the normal tilts toward the other basis vector.
        degrees: f64,
    },
    /// Planar interface `P_{n1,n2}` (eq. 13).
    Planar {
        /// Refractive index before (image side).
        n1: f64,
        /// Refractive index after.
        n2: f64,
    },
    /// Curved interface `C_{n1,n2,r}` (eq. 14).
    Curved {
        /// Refractive index before (image side).
        n1: f64,
        /// Refractive index after.
        n2: f64,
        /// Radius of curvature; `> 0`: centre on the far side.
        r: f64,
    },
    /// Thin lens `H_f` (eq. 15).
    Lens {
        /// Focal length.
        f: f64,
    },
}

impl Element {
    /// The element's ray-space map, validating its parameters.
    pub fn op(&self) -> Result<RayOp> {
        match *self {
            Element::Transport { v } => RayOp::transport(DVec3::from_array(v)),
            Element::Rotate { axis, degrees } => {
                RayOp::rotation(axis, finite("rotation angle", degrees)?.to_radians())
            }
            Element::Planar { n1, n2 } => RayOp::planar(n1, n2),
            Element::Curved { n1, n2, r } => RayOp::curved(n1, n2, r),
            Element::Lens { f } => RayOp::thin_lens(f),
        }
    }

    /// The element's `type` as a bench file writes it (`transport`,
    /// `rotate`, `planar`, `curved`, `lens`), for messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Element::Transport { .. } => "transport",
            Element::Rotate { .. } => "rotate",
            Element::Planar { .. } => "planar",
            Element::Curved { .. } => "curved",
            Element::Lens { .. } => "lens",
        }
    }

    /// Sets one named parameter (`v1`, `v2`, `v3`, `degrees`, `n1`, `n2`,
    /// `r`, `f`), for sweeps. The value is validated when the element is used.
    pub fn set_param(&mut self, name: &str, value: f64) -> Result<()> {
        let slot = match (self, name) {
            (Element::Transport { v }, "v1") => &mut v[0],
            (Element::Transport { v }, "v2") => &mut v[1],
            (Element::Transport { v }, "v3") => &mut v[2],
            (Element::Rotate { degrees, .. }, "degrees") => degrees,
            (Element::Planar { n1, .. }, "n1") | (Element::Curved { n1, .. }, "n1") => n1,
            (Element::Planar { n2, .. }, "n2") | (Element::Curved { n2, .. }, "n2") => n2,
            (Element::Curved { r, .. }, "r") => r,
            (Element::Lens { f }, "f") => f,
            (e, _) => {
                let names = match e {
                    Element::Transport { .. } => "v1, v2, v3",
                    Element::Rotate { .. } => "degrees",
                    Element::Planar { .. } => "n1, n2",
                    Element::Curved { .. } => "n1, n2, r",
                    Element::Lens { .. } => "f",
                };
                return Err(Error::param(format!(
                    "a {} element has no parameter '{name}' (it has {names})",
                    e.kind()
                )));
            }
        };
        *slot = value;
        Ok(())
    }
}

/// Composes elements listed in the order a ray traced from the image plane
/// meets them: the result maps image-plane rays to light-field-plane rays.
///
/// Exact identities are dropped; consecutive transports are summed with
/// Neumaier's compensated summation before being multiplied in (they
/// commute and add). Fails on an invalid element or when the product
/// overflows (e.g. a lens of focal length 1e-300 followed by a long
/// transport).
pub fn compose(elements: &[Element]) -> Result<RayOp> {
    let mut m = RayOp::IDENTITY;
    let mut i = 0;
    while i < elements.len() {
        let op = if let Element::Transport { .. } = elements[i] {
            let mut acc = [Neumaier::default(); 3];
            while let Some(Element::Transport { v }) = elements.get(i) {
                RayOp::transport(DVec3::from_array(*v))?; // validates
                for k in 0..3 {
                    acc[k].add(v[k]);
                }
                i += 1;
            }
            RayOp::transport(DVec3::new(acc[0].sum(), acc[1].sum(), acc[2].sum()))?
        } else {
            let op = elements[i].op()?;
            i += 1;
            op
        };
        if !op.is_identity() {
            m = m.then(&op);
        }
    }
    if !m.is_finite() {
        return Err(Error::param(
            "the composed optics overflow (an element is too strong or a distance too large)",
        ));
    }
    Ok(m)
}

/// Neumaier's variant of Kahan summation.
#[derive(Clone, Copy, Default)]
struct Neumaier {
    s: f64,
    c: f64,
}

impl Neumaier {
    fn add(&mut self, x: f64) {
        let t = self.s + x;
        if self.s.abs() >= x.abs() {
            self.c += (self.s - t) + x;
        } else {
            self.c += (x - t) + self.s;
        }
        self.s = t;
    }
    fn sum(&self) -> f64 {
        self.s + self.c
    }
}
