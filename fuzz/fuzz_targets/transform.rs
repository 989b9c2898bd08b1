//! cargo-fuzz entry point; the body is in `fuzz/bodies/transform.rs`.
#![no_main]

#[path = "../bodies/transform.rs"]
mod body;

libfuzzer_sys::fuzz_target!(|data: &[u8]| body::run(data));
