#!/usr/bin/env bash
# GPU benchmark, for a machine with a GPU, in one short run (about 3-6 minutes after the builds):
# `gen bench` for the CPU rasteriser and the wgpu renderer side by side (stages render / +sensor /
# +PNG, by thread count), the sweep of render cost by triangle count and resolution, the
# wgpu-vs-CPU parity test, then the trainer on burn's flex (CPU) and wgpu backends (and libtorch
# CUDA with TCH=1): inference at batch 1 and 64 and training steps (single and Siamese, batch 64)
# from `trainer/examples/bench.rs`, and the wgpu-vs-flex forward/gradient test. Prints tables;
# writes only under a temporary folder.
#
#   scripts/gpu-bench.sh                 # build (release) and run
#   GEN=path/to/gen scripts/gpu-bench.sh # use a gen already built (--features wgpu, the default)
#   FRAMES=200 THREADS=1,4,16 scripts/gpu-bench.sh
#   TRAINER=0 scripts/gpu-bench.sh       # the renderer only
#   TCH=1 scripts/gpu-bench.sh           # also burn's libtorch backend on CUDA: needs PyTorch 2.9.0
#                                        # (`pip install torch==2.9.0`) and its python on PATH
#
# Needs a Vulkan (or Metal / DX12) driver: `vulkaninfo --summary` should list the GPU. Without
# one, wgpu falls back to whatever adapter exists (lavapipe on the CPU), and says so in the
# "wgpu adapter:" line: check it before quoting numbers.
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${FRAMES:-300}
THREADS=${THREADS:-1,$(nproc)}
if [[ -z "${GEN:-}" ]]; then
  cargo build --release --locked -p headpose-gen --bin gen
  GEN=${CARGO_TARGET_DIR:-target}/release/gen
fi
echo "== machine: $(nproc) cores, $(uname -m); GPU: $(command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name --format=csv,noheader | head -1 || echo '?')"
echo "== stages, the default head (ICT FaceKit, compact) with body and hair (default scene), Kinect v1 640x480"
timeout 150 "$GEN" bench --renderer cpu,wgpu --frames "$FRAMES" --threads "$THREADS"
echo
echo "== render cost by triangles and resolution, procedural head alone (1 CPU thread for geometry)"
timeout 150 "$GEN" bench --renderer cpu,wgpu --frames "$((FRAMES / 2))" --threads 1 --sweep --no-body --no-hair \
  | sed -n '/^render only/,$p'
if [[ "${PARITY:-1}" == 1 ]] && command -v cargo >/dev/null; then
  echo
  echo "== parity with the CPU rasteriser (mean / p99 |dz| mm, silhouette pixels)"
  CI=1 timeout 240 cargo test --release --locked -p headpose-gen --test gpu_parity -- --nocapture 2>&1 \
    | grep -E '^(ALL|gpu parity|test result)' || true
fi

if [[ "${TRAINER:-1}" == 1 ]]; then
  # The trainer's GPU backend: built here with --features wgpu (about 8 minutes on 16 cores the
  # first time; see docs/guide.md, "GPU backends"). BENCH_REPS timed repetitions of each batch-64
  # figure; BENCH_DATA (a gen folder) gives real frames as inputs.
  REPS=${BENCH_REPS:-20}
  FEATURES=wgpu
  BACKENDS=(flex wgpu)
  if [[ "${TCH:-0}" == 1 ]]; then
    FEATURES=wgpu,tch
    BACKENDS+=(tch-cuda)
    export LIBTORCH_USE_PYTORCH=1
    TORCH_LIB=$(python3 -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')
    export LD_LIBRARY_PATH="$TORCH_LIB${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
  fi
  cargo build --release --locked -p headpose-train --features "$FEATURES" --example bench
  BENCH=${CARGO_TARGET_DIR:-target}/release/examples/bench
  for b in "${BACKENDS[@]}"; do
    echo
    echo "== trainer, backend $b: inference batch 1 / 64, training steps batch 64 (medians of $REPS)"
    BENCH_REPS=$REPS timeout 240 "$BENCH" "$b" 2>&1 | grep -v '^RESULT' || echo "(backend $b failed)"
  done
  echo
  echo "== trainer, wgpu vs flex on the same weights (forward, gradients, a short training)"
  CI=1 timeout 300 cargo test --release --locked -p headpose-train --features "$FEATURES" \
    --test wgpu_backend -- --nocapture --test-threads 1 2>&1 \
    | grep -E '^(wgpu on|forward|loss|gradient|2 epochs|trained|test result)' || true
fi
