//! cargo-fuzz entry point; the body is in `fuzz/bodies/split.rs`.
#![no_main]

#[path = "../bodies/split.rs"]
mod body;

libfuzzer_sys::fuzz_target!(|data: &[u8]| body::run(data));
