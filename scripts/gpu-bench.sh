#!/usr/bin/env bash
# GPU benchmark of the generator's renderers, for a machine with a GPU, in one short run (about
# 2-4 minutes after the build): `gen bench` for the CPU rasteriser and the wgpu renderer side by
# side (stages render / +sensor / +PNG, by thread count), then the sweep of render cost by
# triangle count and resolution, and the wgpu-vs-CPU parity test. Prints tables; writes nothing.
#
#   scripts/gpu-bench.sh                 # build (release) and run
#   GEN=path/to/gen scripts/gpu-bench.sh # use a gen already built (--features wgpu, the default)
#   FRAMES=200 THREADS=1,4,16 scripts/gpu-bench.sh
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
echo "== stages, embedded head with body and hair (default scene), Kinect v1 640x480"
timeout 150 "$GEN" bench --renderer cpu,wgpu --frames "$FRAMES" --threads "$THREADS"
echo
echo "== render cost by triangles and resolution, head alone (1 CPU thread for geometry)"
timeout 150 "$GEN" bench --renderer cpu,wgpu --frames "$((FRAMES / 2))" --threads 1 --sweep --no-body --no-hair \
  | sed -n '/^render only/,$p'
if [[ "${PARITY:-1}" == 1 ]] && command -v cargo >/dev/null; then
  echo
  echo "== parity with the CPU rasteriser (mean / p99 |dz| mm, silhouette pixels)"
  CI=1 timeout 240 cargo test --release --locked -p headpose-gen --test gpu_parity -- --nocapture 2>&1 \
    | grep -E '^(ALL|gpu parity|test result)' || true
fi
