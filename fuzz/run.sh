#!/usr/bin/env bash
# Runs every fuzz target for SECONDS each (default 60), seeded from
# fuzz/seeds/<target>/ and the generated corpus in fuzz/corpus/<target>/.
# Installs cargo-fuzz if missing; on a stable toolchain (no nightly) it uses
# RUSTC_BOOTSTRAP=1, which libFuzzer's sanitizer flags need.
# Usage: fuzz/run.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")"
secs="${1:-60}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(decode embedded chunk_index import roundtrip transform bench_file split map_frames)
fi
if ! command -v cargo-fuzz >/dev/null 2>&1 && [ ! -x "$HOME/.cargo/bin/cargo-fuzz" ]; then
    cargo install cargo-fuzz --locked
fi
export PATH="$HOME/.cargo/bin:$PATH"
toolchain=()
if rustup toolchain list 2>/dev/null | grep -q '^nightly'; then
    toolchain=(+nightly)
else
    export RUSTC_BOOTSTRAP=1
    # An earlier plain stable run caches "not nightly"; forget it.
    rm -f target/.rustc_info.json
fi
mkdir -p target
for t in "${targets[@]}"; do
    mkdir -p "corpus/$t" "seeds/$t"
    echo "== fuzz target $t: ${secs}s"
    cargo "${toolchain[@]}" fuzz run "$t" "corpus/$t" "seeds/$t" -- \
        -max_total_time="$secs" -max_len=65536 -rss_limit_mb=2048 -timeout=10 \
        -print_final_stats=1 2>&1 | tee "target/fuzz-$t.log" |
        grep -E '(DONE|INITED|^Done |stat::number_of_executed_units|stat::average_exec_per_sec|SUMMARY|Test unit written)' || true
    if grep -qE 'SUMMARY|Test unit written|panicked' "target/fuzz-$t.log"; then
        echo "!! fuzz target $t found a crash: see fuzz/target/fuzz-$t.log and fuzz/artifacts/$t/" >&2
        exit 1
    fi
done
