//! Ray-space operators of matrix optics (paper section 3) and optical bench descriptions.
//!
//! ## Which way the matrices map
//!
//! Every operator maps the ray space of one plane to the ray space of the
//! next plane *a ray traced from the image plane meets*. A chain of elements
//! is therefore listed from the image plane `Γ` outward, and its composition
//! `M = E_n ... E_2 E_1` maps `R_Γ -> R_Π`, image plane to light field plane,
//! exactly as eq. 18 uses it: `I(x) = L(M [x, 0, 1])`. The paper's
//! perspective camera (eq. 19), `M = T_v H_f`, is the list `[lens f,
//! transport (0, 0, t)]`. All signs below are with respect to this tracing
//! direction, which is `+n` of each plane. Lines in ray space are unoriented,
//! so the same matrix also describes light travelling the other way.
//!
//! ## Conventions checked against plain geometry (tests/optics.rs)
//!
//! A ray `r = [x1, x2, d1, d2, 1]` on a plane crosses it at `o + x1 e1 + x2 e2`
//! with direction `n + d1 e1 + d2 e2` (see the crate docs). The defining
//! property of a propagation operator is eq. 7, `W_Π(r) = W_Π'(P r)`.
//!
//! - **Transport** `T_v` (eq. 9) maps to the parallel plane with origin
//!   `o + v1 e1 + v2 e2 + v3 n`. Eq. 7 then gives `x' = x + v3 d - (v1, v2)`:
//!   the in-plane part of `v` enters with a *minus* sign. The paper prints
//!   `+v1, +v2`, which satisfies eq. 7 only for the plane at `o - v1 e1 - v2 e2
//!   + v3 n`; lfw keeps the geometric meaning of `v` (eq. 8) and the sign that
//!   follows from it. For `v = (0, 0, t)`, as in eq. 19, both agree.
//! - **Rotation** `R_j^θ` (eq. 11) maps to the plane turned about `e_j`
//!   through `o` so that its normal tilts by `θ` toward the *other* basis
//!   vector: for `R_1^θ`, `n' = cos θ n + sin θ e2`; for `R_2^θ`,
//!   `n' = cos θ n + sin θ e1`. With this sense the paper's matrix holds as
//!   printed (`x2' = x2 / cos θ`, `d2' = d2 - tan θ` for `R_1`, and the
//!   same on axis 1 for `R_2`). In right-hand terms `R_1^θ` is a rotation by
//!   `-θ` about `e1` and `R_2^θ` a rotation by `+θ` about `e2`. The matrix
//!   is exact for rays with `d = 0` and first-order (paraxial) otherwise;
//!   its error against exact ray-plane intersection is measured in the tests.
//!   `|θ|` is limited to [`MAX_ROTATION_DEG`]: at 90 degrees the new plane
//!   contains the old normal and `1 / cos θ` is unbounded.
//! - **Planar interface** `P_{n1,n2}` (eq. 13): `d' = (n1/n2) d`, Snell's law
//!   to first order, from index `n1` (before, image side) to `n2` (after).
//! - **Curved interface** `C_{n1,n2,r}` (eq. 14): `d' = (n1/n2 - 1) x / r +
//!   (n1/n2) d`. `r > 0` puts the centre of curvature on the `+n` side (the
//!   surface bulges toward the image plane: convex as seen by the traced
//!   ray), the textbook paraxial refraction matrix in slope coordinates.
//!   Two of them with `r` and `-r` make a thin lens of the lensmaker's power
//!   `(n - 1) 2 / r`.
//! - **Thin lens** `H_f` (eq. 15): `d' = d - x / f`; `f > 0` converges
//!   (parallel rays meet at distance `f`).
//!
//! Composition ([`compose`]) drops exact identities and merges runs of
//! transports with compensated summation, so `1e6` followed by `-1e6` and
//! `1e-6` keeps the small offset to full precision.

mod bench;
mod ops;

pub use bench::{depth_of_disparity, Bench, CameraSpec, FieldPlacement, SamplingSpec};
pub use ops::{compose, Element, RayOp, MAX_ROTATION_DEG};
