//! cargo-fuzz entry point; the body is in `fuzz/bodies/bench_file.rs`.
#![no_main]

#[path = "../bodies/bench_file.rs"]
mod body;

libfuzzer_sys::fuzz_target!(|data: &[u8]| body::run(data));
