//! cargo-fuzz entry point; the body is in `fuzz/bodies/map_frames.rs`.
#![no_main]

#[path = "../bodies/map_frames.rs"]
mod body;

libfuzzer_sys::fuzz_target!(|data: &[u8]| body::run(data));
