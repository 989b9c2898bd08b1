//! Bench files (TOML text) into the optics parser: parse, validate, compose
//! the frame. Anything may fail; a bench that parses must give a finite
//! frame within the image limits, and must survive a serialise/parse trip.
//!
//! Shared by the fuzz target and `tests/fuzz_regressions.rs`.
use lfw::optics::Bench;

/// The target: any input may fail; none may panic.
pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(bench) = Bench::from_toml_str(text) else {
        return;
    };
    let frame = bench.frame().expect("a validated bench composes");
    assert!(frame.op.is_finite());
    assert!(frame.width >= 1 && frame.height >= 1);
    assert!((frame.width as u64) * (frame.height as u64) <= lfw::render::MAX_IMAGE_PIXELS);
    assert!(
        frame.validate().is_ok(),
        "bench frame fails Frame::validate: {frame:?}"
    );
    let again = toml::to_string(&bench).expect("a bench serialises");
    let back = Bench::from_toml_str(&again).expect("a serialised bench parses");
    assert_eq!(back.elements.len(), bench.elements.len());
}
