//! The lfw side of the rate-distortion sweep, through the library API.

use super::common::{Point, Res, Views};

/// Encodes and decodes `views` with lfw at a sweep of settings.
pub fn run(_views: &Views, _quick: bool) -> Res<Vec<Point>> {
    // Filled in when the codec (tree, quantiser, stream) lands on main.
    Err("the lfw encoder is not on this branch yet".into())
}
