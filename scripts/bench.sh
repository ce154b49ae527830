#!/usr/bin/env bash
# Benchmarks on this machine: generator frames/s, training samples/s, inference latency and
# throughput, end to end per frame, with a PyTorch (CPU) reference of the same network and
# training step run on the same frames in the same run. Not part of CI (minutes of CPU).
#
#   scripts/bench.sh [--quick] [--sweep] [--no-torch] [--rounds N] [--out DIR] [--plot FILE]
#
#   --quick      fewer frames and repetitions (a smoke run, noisy figures)
#   --sweep      also `gen bench --sweep` (render cost by triangle count x resolution) and the
#                dataset-size series; with --plot, draw them
#   --no-torch   skip the reference (the table then says so)
#   --rounds N   alternate ours / torch N times per thread count, report medians (default 3)
#   --out DIR    where results go (default $TARGET/bench-results): results.tsv, report.md, logs
#   --plot FILE  write the cost-growth plot (PNG; needs --sweep and matplotlib in the venv)
#
# Environment: CARGO_TARGET_DIR (default ./target), TORCH_VERSION (default 2.9.0),
# BENCH_VENV (default scripts/.venv), BENCH_REPS (repetitions inside each figure).
#
# The reference is installed from PyPI into the venv on first use. PyPI's Linux torch wheel is the
# CUDA build: `import torch` needs its nvidia-* packages even on a CPU-only machine (it refuses
# to import without libcublas), so the full install is made (about 6.8 GB, several minutes); it
# runs on the CPU with MKL / oneDNN. If it cannot be installed, the table says so instead of
# printing a number.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

QUICK=0 SWEEP=0 TORCH=1 ROUNDS=3 OUT="" PLOT=""
while [[ $# -gt 0 ]]; do
    case "$1" in
        --quick) QUICK=1 ;;
        --sweep) SWEEP=1 ;;
        --no-torch) TORCH=0 ;;
        --rounds) ROUNDS="${2:?--rounds needs a number}"; shift ;;
        --out) OUT="${2:?--out needs a folder}"; shift ;;
        --plot) PLOT="${2:?--plot needs a file}"; shift ;;
        -h|--help) sed -n '2,25p' "$0"; exit 0 ;;
        *) echo "error: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
    shift
done
[[ "$ROUNDS" =~ ^[1-9][0-9]*$ ]] || { echo "error: --rounds must be a positive integer" >&2; exit 2; }

TARGET="${CARGO_TARGET_DIR:-$ROOT/target}"
OUT="${OUT:-$TARGET/bench-results}"
VENV="${BENCH_VENV:-$ROOT/scripts/.venv}"
TORCH_VERSION="${TORCH_VERSION:-2.9.0}"
if [[ $QUICK == 1 ]]; then
    GEN_FRAMES=100 REPS="${BENCH_REPS:-5}" SIZES="100 400"
else
    GEN_FRAMES=400 REPS="${BENCH_REPS:-20}" SIZES="250 1000 4000"
fi
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
RES="$OUT/results.tsv"
: >"$RES"
log() { echo "[bench] $*" >&2; }
# results.tsv: impl, threads, round, key, value
put() { printf '%s\t%s\t%s\t%s\t%s\n' "$@" >>"$RES"; }

# --- build -------------------------------------------------------------------------------------
log "building (release) into $TARGET"
# One cargo invocation for both (separate ones resolve burn's features differently and rebuild it).
cargo build --release --locked -p headpose-gen --bin gen -p headpose-train --example bench >&2
GEN="$TARGET/release/gen"
RBENCH="$TARGET/release/examples/bench"

# --- machine -----------------------------------------------------------------------------------
{
    echo "cpu: $(lscpu | sed -n 's/^Model name:[[:space:]]*//p' | head -1)"
    echo "cores: $(nproc) (lscpu: $(lscpu | sed -n 's/^CPU(s):[[:space:]]*//p' | head -1) CPUs, $(lscpu | sed -n 's/^Thread(s) per core:[[:space:]]*//p') thread(s) per core)"
    echo "kernel: $(uname -r)"
    echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
    echo "commit: $(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet 2>/dev/null || echo ' (+ local changes)')"
    echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
} >"$OUT/machine.txt"
cat "$OUT/machine.txt" >&2

# --- the reference: install if needed ----------------------------------------------------------
TORCH_STATUS="skipped (--no-torch)"
PY=""
if [[ $TORCH == 1 ]]; then
    if [[ -x "$VENV/bin/python" ]] && "$VENV/bin/python" -c 'import torch, numpy' 2>/dev/null; then
        TORCH_STATUS="ok"
    else
        log "installing torch==$TORCH_VERSION and numpy from PyPI into $VENV (CUDA wheel, ~6.8 GB)"
        if python3 -m venv "$VENV" >"$OUT/venv.log" 2>&1 \
            && "$VENV/bin/pip" install --quiet "torch==$TORCH_VERSION" numpy >>"$OUT/venv.log" 2>&1 \
            && "$VENV/bin/python" -c 'import torch, numpy' >>"$OUT/venv.log" 2>&1; then
            TORCH_STATUS="ok"
        else
            TORCH_STATUS="not installed: $(tail -1 "$OUT/venv.log" | cut -c1-160) (full log $OUT/venv.log)"
        fi
    fi
    if [[ $TORCH_STATUS == ok ]]; then
        PY="$VENV/bin/python"
        "$PY" -c 'import torch; print("torch", torch.__version__, "cuda available:", torch.cuda.is_available())' >>"$OUT/machine.txt"
    fi
    log "reference: $TORCH_STATUS"
fi
echo "torch: $TORCH_STATUS" >>"$OUT/machine.txt"

# --- generator -----------------------------------------------------------------------------------
# `gen bench` rows: "stage threads frames/s ms/frame".
gen_bench() { # scene-name, extra flags...
    local name="$1"; shift
    log "gen bench ($name)"
    "$GEN" bench --frames "$GEN_FRAMES" --threads 1,2 "$@" | tee "$OUT/gen-$name.txt" >&2
    # Columns: stage [renderer] threads frames/s ms/frame [cpu ms/frame]; CPU renderer rows only.
    awk -v n="$name" '$1 ~ /^render/ {
        if (NF == 4) { t = $2; f = $3 } else if ($2 == "cpu") { t = $3; f = $4 } else next
        printf "gen\t%s\t1\t%s:%s\t%s\n", t, n, $1, f }' \
        "$OUT/gen-$name.txt" >>"$RES"
}
gen_bench head --no-body --no-hair
gen_bench scene

if [[ $SWEEP == 1 ]]; then
    log "gen bench --sweep (render only, 1 thread, head alone)"
    "$GEN" bench --frames $((GEN_FRAMES / 3 + 1)) --threads 1 --sweep --no-body --no-hair \
        | tee "$OUT/gen-sweep.txt" >&2
    awk '/^ *[0-9]+ +[0-9]+x[0-9]+ / && (NF == 4 || $3 == "cpu") {
        printf "sweep\t1\t1\t%s@%s\t%s\n", $1, $2, $NF }' \
        "$OUT/gen-sweep.txt" >>"$RES"
    # Dataset size: a whole `gen` run (render + sensor + PNG + labels, default scene, 2 threads).
    for n in $SIZES; do
        d="$OUT/gen-size-$n"
        rm -rf "$d"
        log "gen --count $n (default scene, 2 threads)"
        t0=$(date +%s.%N)
        "$GEN" --count "$n" --out "$d" --threads 2 --quiet
        t1=$(date +%s.%N)
        put gensize 2 1 "seconds@$n" "$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.3f", b - a }')"
        put gensize 2 1 "bytes@$n" "$(du -sb "$d" | cut -f1)"
        rm -rf "$d"
    done
fi

# --- the same frames for both networks ---------------------------------------------------------
DATA="$OUT/frames"
rm -rf "$DATA"
log "writing 128 frames (default scene) for the network figures"
"$GEN" --count 128 --out "$DATA" --seed 7 --threads 2 --quiet
INPUTS="$OUT/inputs.bin"

# --- network: ours and torch, alternating --------------------------------------------------------
parse() { # impl threads round file
    # RESULT_FAST lines are the fast CPU engine's figures (trainer/src/engine/): impl "fast".
    awk -F'\t' -v i="$1" -v t="$2" -v r="$3" '
        $1 == "RESULT" { printf "%s\t%s\t%s\t%s\t%s\n", i, t, r, $2, $3 }
        $1 == "RESULT_FAST" && i == "ours" { printf "fast\t%s\t%s\t%s\t%s\n", t, r, $2, $3 }' \
        "$4" >>"$RES"
}
for threads in 1 2; do
    for round in $(seq 1 "$ROUNDS"); do
        log "ours, $threads thread(s), round $round/$ROUNDS"
        f="$OUT/ours-t$threads-r$round.txt"
        RAYON_NUM_THREADS=$threads BENCH_REPS=$REPS BENCH_DATA="$DATA" BENCH_EXPORT="$INPUTS" \
            "$RBENCH" >"$f"
        parse ours "$threads" "$round" "$f"
        if [[ -n "$PY" ]]; then
            log "torch, $threads thread(s), round $round/$ROUNDS"
            f="$OUT/torch-t$threads-r$round.txt"
            OMP_NUM_THREADS=$threads MKL_NUM_THREADS=$threads \
                "$PY" "$ROOT/scripts/torch_bench.py" --threads "$threads" --data "$INPUTS" \
                --reps "$REPS" >"$f"
            parse torch "$threads" "$round" "$f"
        fi
    done
done
echo "load average at end: $(cut -d' ' -f1-3 /proc/loadavg)" >>"$OUT/machine.txt"

# --- report --------------------------------------------------------------------------------------
REPORT_ARGS=(--results "$RES" --machine "$OUT/machine.txt" --torch-status "$TORCH_STATUS")
[[ -n "$PLOT" ]] && REPORT_ARGS+=(--plot "$PLOT")
REPORT_PY="python3"
if [[ -n "$PLOT" ]]; then
    if [[ -x "$VENV/bin/python" ]] && "$VENV/bin/python" -c 'import matplotlib' 2>/dev/null; then
        REPORT_PY="$VENV/bin/python"
    elif [[ -x "$VENV/bin/pip" ]] && "$VENV/bin/pip" install --quiet matplotlib >"$OUT/matplotlib.log" 2>&1; then
        REPORT_PY="$VENV/bin/python"
    else
        log "matplotlib could not be installed into $VENV: no plot"
    fi
fi
"$REPORT_PY" "$ROOT/scripts/bench_report.py" "${REPORT_ARGS[@]}" | tee "$OUT/report.md"
log "results in $OUT (results.tsv, report.md, raw outputs)"
