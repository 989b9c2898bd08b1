#!/usr/bin/env bash
# CI check: the fuzz targets still compile (no libFuzzer run, works on
# stable via RUSTC_BOOTSTRAP=1, which libfuzzer-sys needs). The crash
# inputs found so far are replayed by `cargo test --test fuzz_regressions`.
set -euo pipefail
cd "$(dirname "$0")/.."
RUSTC_BOOTSTRAP=1 cargo build --manifest-path fuzz/Cargo.toml --bins
