//! Image formation from a light field (paper eqs. 17-18): pinhole and finite-aperture cameras.
