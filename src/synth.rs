//! Synthetic light fields computed by exact ray casting: planes, paper, constant, impulse, checker, noise, ramp.

use crate::error::{Error, Result};
use crate::field::LightField;

/// Generates the named scene at `dims` (the scene's default dims when `None`).
pub fn by_name(name: &str, dims: Option<[usize; 4]>, seed: u64) -> Result<LightField> {
    let _ = (dims, seed);
    Err(Error::param(format!(
        "synthetic scene '{name}' is not available yet"
    )))
}
