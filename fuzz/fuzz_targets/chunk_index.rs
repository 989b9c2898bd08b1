//! cargo-fuzz entry point; the body is in `fuzz/bodies/chunk_index.rs`.
#![no_main]

#[path = "../bodies/chunk_index.rs"]
mod body;

libfuzzer_sys::fuzz_target!(|data: &[u8]| body::run(data));
