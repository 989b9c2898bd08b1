//! cargo-fuzz entry point; the body is in `fuzz/bodies/embedded.rs`.
#![no_main]

#[path = "../bodies/embedded.rs"]
mod body;

libfuzzer_sys::fuzz_target!(|data: &[u8]| body::run(data));
