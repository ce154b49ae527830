#!/usr/bin/env bash
# Fuzz the real-data parsers with cargo-fuzz (libFuzzer), each target for a bounded time, then
# minimise the corpus so it can be committed (it is replayed by `cargo test`, tests/corpus.rs).
# Hand-written seeds live in seeds/TARGET/ (read, never minimised away); what the fuzzer finds goes
# to corpus/TARGET/.
#
#   realdata/scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]
#
# Needs `cargo install cargo-fuzz`. cargo-fuzz passes nightly-only rustc flags (-Zsanitizer,
# sanitizer coverage); with only a stable toolchain, RUSTC_BOOTSTRAP=1 unlocks them (a nightly
# toolchain works too: FUZZ_TOOLCHAIN=nightly). A crash leaves its input in
# realdata/fuzz/artifacts/TARGET/; copy it to realdata/fuzz/regressions/ once fixed.
set -euo pipefail
secs="${1:-30}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(depth_bin cal pose_txt pose_bin polhemus depth_png)
fi
cd "$(dirname "$0")/../fuzz"
tc=()
if [ -n "${FUZZ_TOOLCHAIN:-}" ]; then
    tc=("+$FUZZ_TOOLCHAIN")
else
    export RUSTC_BOOTSTRAP=1
fi
# Keep the fuzz build out of the main workspace's target folder.
export CARGO_TARGET_DIR="${FUZZ_TARGET_DIR:-$PWD/target}"
# FUZZ_JOBS=N runs N fuzzing processes a target (libFuzzer then logs to fuzz-K.log files).
par=()
if [ "${FUZZ_JOBS:-1}" -gt 1 ]; then
    par=(-jobs="$FUZZ_JOBS" -workers="$FUZZ_JOBS")
fi
for t in "${targets[@]}"; do
    echo "== $t: ${secs}s"
    mkdir -p "corpus/$t"
    cargo "${tc[@]}" fuzz run "$t" "corpus/$t" "seeds/$t" -- -max_total_time="$secs" -max_len=4096 \
        -rss_limit_mb=2048 "${par[@]}" -print_final_stats=1
    cargo "${tc[@]}" fuzz cmin "$t" "corpus/$t"
done
echo "corpus sizes:"
for t in "${targets[@]}"; do
    echo "  $t: $(find "corpus/$t" -type f | wc -l) files, $(du -sh "corpus/$t" | cut -f1)"
done
