//! 4D wavelet transforms: Haar (orthonormal and integer S-transform), CDF 5/3 and CDF 9/7 lifting.
//!
//! The 1D kernels below are the contract between the pyramid (which walks
//! the 4D field axis by axis, level by level) and the filters. Every kernel
//! works in place on one contiguous line of any length `n >= 1` and leaves
//! it *deinterleaved*: the `ceil(n/2)` low-pass (scaling) coefficients first,
//! then the `floor(n/2)` high-pass (detail) coefficients. A line of length 1
//! is left unchanged. The float kernels are scaled to be (near-)orthonormal,
//! so that one quantiser step gives about the same error at every level.

/// A wavelet filter along one axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Wavelet {
    /// Haar: orthonormal (float) or the integer S-transform (lossless).
    Haar,
    /// CDF 5/3 (LeGall), integer-reversible lifting.
    Cdf53,
    /// CDF 9/7, float lifting (lossy only).
    Cdf97,
}
