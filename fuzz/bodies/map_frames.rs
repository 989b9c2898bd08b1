//! The range-coded disparity-map frames of format 2.3 (formats/lfw.md
//! §3.6 "Map frames", `lfw::stream::mapcode`): byte 0 and 1 pick a grid of
//! 1..=64 x 1..=64 blocks, the rest is a map frame and, after its first
//! half, a sides frame. Errors are fine; panics and hangs are not. What
//! decodes must come back the same through the encoder (the coding is
//! one-to-one on what it accepts).
//!
//! Shared by the fuzz target and `tests/fuzz_regressions.rs`.
use lfw::stream::mapcode;

/// The target: any input may fail; none may panic.
pub fn run(data: &[u8]) {
    let [r, q, frame @ ..] = data else {
        return;
    };
    let (rows, cols) = (1 + *r as usize % 64, 1 + *q as usize % 64);
    if let Ok([a, b]) = mapcode::decode_values(frame, rows, cols) {
        assert_eq!((a.len(), b.len()), (rows * cols, rows * cols));
        let again = mapcode::encode_values([&a, &b], rows, cols);
        let back = mapcode::decode_values(&again, rows, cols).expect("re-encoded map decodes");
        assert_eq!(back, [a, b], "map frame round trip");
    }
    let sides = &frame[frame.len() / 2..];
    if let Ok([a, b]) = mapcode::decode_sides(sides, rows, cols) {
        assert!(
            a.iter().chain(&b).all(|&s| s <= 2),
            "side codes are 0, 1 or 2"
        );
        let again = mapcode::encode_sides([&a, &b], rows, cols);
        let back = mapcode::decode_sides(&again, rows, cols).expect("re-encoded sides decode");
        assert_eq!(back, [a, b], "sides frame round trip");
    }
}
