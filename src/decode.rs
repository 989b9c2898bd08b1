//! Point queries (single-chain traversal, paper eqs. 21-22), region and whole-field decode.
