//! Colour transforms applied before the wavelet (lfw §3.2).
//!
//! Both act on the first three channels of centred samples (`x - centre`);
//! a fourth channel (alpha) is only centred.

/// Rows of the orthonormal rotation used in lossy mode (lfw §3.2):
/// luma `(R + G + B) / sqrt 3`, chroma `(R - B) / sqrt 2` and
/// `(R - 2G + B) / sqrt 6` (the 3-point DCT). Orthonormal, so a coefficient
/// error of `e` is an RGB error of `e` in the squared sense.
pub const ORTHO: [[f32; 3]; 3] = [
    [0.577_350_26, 0.577_350_26, 0.577_350_26],
    [0.707_106_77, 0.0, -0.707_106_77],
    [0.408_248_3, -0.816_496_6, 0.408_248_3],
];

/// Forward orthonormal rotation of one centred RGB triple.
#[inline]
pub fn ortho_forward(rgb: [f32; 3]) -> [f32; 3] {
    let m = &ORTHO;
    [0, 1, 2].map(|i| m[i][0] * rgb[0] + m[i][1] * rgb[1] + m[i][2] * rgb[2])
}

/// Inverse (transpose) of [`ortho_forward`].
#[inline]
pub fn ortho_inverse(y: [f32; 3]) -> [f32; 3] {
    let m = &ORTHO;
    [0, 1, 2].map(|j| m[0][j] * y[0] + m[1][j] * y[1] + m[2][j] * y[2])
}

/// Reversible YCoCg-R of one integer RGB triple: returns `[Y, Co, Cg]`.
#[inline]
pub fn ycocg_forward([r, g, b]: [i32; 3]) -> [i32; 3] {
    let co = r - b;
    let t = b + (co >> 1);
    let cg = g - t;
    let y = t + (cg >> 1);
    [y, co, cg]
}

/// Exact inverse of [`ycocg_forward`] (wrapping, so hostile input cannot panic).
#[inline]
pub fn ycocg_inverse([y, co, cg]: [i32; 3]) -> [i32; 3] {
    let t = y.wrapping_sub(cg >> 1);
    let g = cg.wrapping_add(t);
    let b = t.wrapping_sub(co >> 1);
    let r = b.wrapping_add(co);
    [r, g, b]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ycocg_r_is_exactly_reversible() {
        for r in (-128..128).step_by(7) {
            for g in (-128..128).step_by(5) {
                for b in (-32768..32768).step_by(997) {
                    assert_eq!(ycocg_inverse(ycocg_forward([r, g, b])), [r, g, b]);
                }
            }
        }
        // Hand-computed: R=10, G=20, B=4 -> Co=6, t=7, Cg=13, Y=13.
        assert_eq!(ycocg_forward([10, 20, 4]), [13, 6, 13]);
    }

    #[test]
    fn ortho_rows_are_orthonormal() {
        for (i, a) in ORTHO.iter().enumerate() {
            for (j, b) in ORTHO.iter().enumerate() {
                let d: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-6);
            }
        }
        let x = [12.0, -3.5, 100.0];
        let y = ortho_inverse(ortho_forward(x));
        assert!(x.iter().zip(y).all(|(a, b)| (a - b).abs() < 1e-4));
    }
}
