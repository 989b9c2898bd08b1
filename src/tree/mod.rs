//! The hexadeca-tree: build from wavelet coefficients, prune bottom-up, breadth-first order.
