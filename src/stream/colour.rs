//! Colour transforms applied before the wavelet (lfw §3.2).
//!
//! Both act on the first three channels of centred samples (`x - centre`);
//! a fourth channel (alpha) is only centred.

use crate::stream::header::Colour;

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

/// BT.601 luma weights `(Kr, Kg, Kb)` (ITU-R BT.601, full range).
pub const BT601: [f32; 3] = [0.299, 0.587, 0.114];

/// Rows of the BT.601 full-range YCbCr matrix used by colour code 3
/// (lfw §3.2): `Y = Kr R + Kg G + Kb B`, `Cb = (B - Y) / 1.772`,
/// `Cr = (R - Y) / 1.402`, the same Y, U and V as PSNR-YUV measures, so a
/// coefficient error in one channel is an error of that channel alone.
pub const YCBCR601: [[f32; 3]; 3] = [
    [0.299, 0.587, 0.114],
    [-0.168_735_89, -0.331_264_1, 0.5],
    [0.5, -0.418_687_6, -0.081_312_4],
];

/// Inverse of [`YCBCR601`]: `R = Y + 1.402 Cr`, `B = Y + 1.772 Cb`,
/// `G = (Y - Kr R - Kb B) / Kg`.
pub const YCBCR601_INV: [[f32; 3]; 3] = [
    [1.0, 0.0, 1.402],
    [1.0, -0.344_136_28, -0.714_136_3],
    [1.0, 1.772, 0.0],
];

/// Forward lossy colour transform of one centred RGB triple: `m * rgb`.
#[inline]
pub fn matrix_forward(m: &[[f32; 3]; 3], rgb: [f32; 3]) -> [f32; 3] {
    [0, 1, 2].map(|i| m[i][0] * rgb[0] + m[i][1] * rgb[1] + m[i][2] * rgb[2])
}

/// A 3x3 colour matrix, row-major.
pub type Matrix = [[f32; 3]; 3];

/// The transpose of a 3x3 matrix (the inverse of an orthonormal one).
const fn transpose(m: &[[f32; 3]; 3]) -> [[f32; 3]; 3] {
    [
        [m[0][0], m[1][0], m[2][0]],
        [m[0][1], m[1][1], m[2][1]],
        [m[0][2], m[1][2], m[2][2]],
    ]
}

const ORTHO_INV: [[f32; 3]; 3] = transpose(&ORTHO);

/// The forward and inverse matrices of a lossy colour transform (codes 2
/// and 3, lfw §3.2); `None` for the others.
#[inline]
pub fn lossy_matrices(c: Colour) -> Option<(&'static Matrix, &'static Matrix)> {
    match c {
        Colour::Orthonormal => Some((&ORTHO, &ORTHO_INV)),
        Colour::Ycbcr601 => Some((&YCBCR601, &YCBCR601_INV)),
        _ => None,
    }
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
    fn ycbcr601_is_bt601_and_inverts() {
        // Hand values (BT.601 full range): red (1, 0, 0) has Y = 0.299,
        // Cb = -0.299 / 1.772, Cr = (1 - 0.299) / 1.402 = 0.5; grey
        // (1, 1, 1) has Y = 1 and no chroma.
        let red = matrix_forward(&YCBCR601, [1.0, 0.0, 0.0]);
        let want = [0.299, -0.299 / 1.772, 0.5];
        assert!(
            red.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6),
            "{red:?}"
        );
        let grey = matrix_forward(&YCBCR601, [1.0, 1.0, 1.0]);
        assert!((grey[0] - 1.0).abs() < 1e-6 && grey[1].abs() < 1e-6 && grey[2].abs() < 1e-6);
        for x in [[12.0f32, -3.5, 100.0], [-128.0, 127.0, 0.25]] {
            let y = matrix_forward(&YCBCR601_INV, matrix_forward(&YCBCR601, x));
            assert!(
                x.iter().zip(y).all(|(a, b)| (a - b).abs() < 1e-4),
                "{x:?} {y:?}"
            );
        }
        let (f, i) = lossy_matrices(Colour::Ycbcr601).unwrap();
        assert_eq!((f, i), (&YCBCR601, &YCBCR601_INV));
        assert!(lossy_matrices(Colour::YcocgR).is_none());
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
