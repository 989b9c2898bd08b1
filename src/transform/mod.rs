//! 4D wavelet transforms: Haar (orthonormal and integer S-transform), CDF 5/3 and CDF 9/7 lifting.
