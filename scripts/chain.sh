#!/usr/bin/env bash
# The training chains behind the networks in trainer/pretrained and trainer/pair (and the
# other chains in docs/experiments.md), as one resumable script: the data (`gen`), every warm
# restart in order, and the evaluations on the test sets. Most stages' original run folders were
# lost with the machines they ran on; this is the recipe they recorded, so the numbers can be
# rebuilt on any machine (they have been, to the hundredth; docs/experiments.md, "The training
# chains").
#
#   scripts/chain.sh [--chain short|long|wide|fresh|mirror] [--work DIR] [--meshes DIR]
#                    [--until STAGE] [--smoke] [--threads N]
#
#   --chain NAME  short (default): a tenth of the paper's weight decay from scratch, then warm
#                 restarts at none on more frames; X6 is the built-in network (trainer/pretrained);
#                 long: the paper's decay until SZ2, then WD, WD0 and the Biwi-like WDc;
#                 wide: X6 widened to 48 / 192 / 128 and trained on 6,000 persons no earlier
#                 stage saw; needs R/X6 (--chain short --until X6, or a copy of
#                 trainer/pretrained);
#                 fresh: X6 as it is (30 / 120 / 84) on those 6,000 new persons (Y1, Y2), X7's
#                 restart with only the persons changed; needs R/X6 as wide does;
#                 mirror: the fresh chain, then K1-K4: Y2 trained on every pair flipped
#                 left-right (`train --mirror-prob 1`), a network of the other projector side,
#                 also read as an ensemble with Y2 (sets named -27+Y2: `eval --ensemble R/Y2`,
#                 27 crops each; -27m+Y2: with `--combine median`), then Y3 (Y2 + 5 epochs) read
#                 with K4. Y2 and K4 are kept in trainer/pair.
#   --work DIR    where D/ (datasets) and R/ (runs) go (default ./chain-work, git-ignored)
#   --meshes DIR  the ICT FaceKit folder (default ../shared/meshes/ict-facekit)
#   --until STAGE stop after this stage (default: the chain's last uniform-pose stage);
#                 stages, in order:
#                 short: T2d X1 X2 X3 X4 X5 X6 X7 X8 Xc
#                 long:  F2 F2w F2y F2z TZ SZ SZ2 WD WD0 WDc
#                 wide:  V1 V2 V3 V4
#                 fresh: Y1 Y2
#                 mirror: Y1 Y2 K1 K2 K3 K4 Y3
#   --smoke       every count / 400 and every stage 1 epoch: checks that the recipe runs (minutes)
#   --threads N   training threads (default 2, as every recorded run)
#
# Rerunning resumes: `gen` finishes an interrupted dataset (a finished one is left as it is), `train`
# resumes an interrupted run and returns at once from a finished one. Evaluations go to
# R/<RUN>/eval-<set>/ (report.json, plots; the printout beside it) and a line each to R/summary.tsv
# (run, set, pitch / roll / yaw / geodesic mean error); a set named -27 is read with 27
# test-time crops (`eval --center-average 2.5 --roll-average 5`); dev-f and test-g are two more
# uniform sets of unseen persons (ids 1100-1129, 1200-1259), the three together the goal's test.
#
# Recorded results (pitch / roll / yaw MAE, degrees, in the angles of R = Rx(pitch) Ry(yaw)
# Rz(roll); uniform = D/test-f, Biwi-like = test-biwi-f and test-biwi2-f; 27 crops = test-f-27).
# Time, 2 threads on 2-core machines: 96-105 s per 80,000-frame epoch and 197-211 s per 160,000
# on an Intel Xeon (1,290-1,415 samples/s), `gen` 4-7 min per 80,000 frames; T2d, X1 and X2
# with their data 1 h 29 min; T2d to X6 about 2 h 20 min on an AMD EPYC (docs/BENCHMARKS.md).
#   F2   16 epochs, 80k frames, lr 0.1 -> 0.001             uniform 2.55 / 2.56 / 1.73
#   F2z  after F2w, F2y, F2z                                uniform 2.37 / 2.41 / 1.65
#   TZ   F2z + 6 epochs --crop tilt on 160k frames          uniform 2.11 / 2.29 / 1.61
#   SZ2  TZ + 12 epochs                                     uniform 2.04 / 2.24 / 1.57
#   WD0  SZ2 + 6 epochs at weight decay 5e-5, + 6 at 0      uniform 1.94 / 2.14 / 1.49
#   WDc  WD + 6 epochs on 40k Biwi-like frames              Biwi-like 1.37 / 1.25 / 1.27 and
#                                                           1.22 / 1.25 / 1.18
# and the short chain:
#   T2d  16 epochs, 80k frames, decay 5e-5                  uniform 2.19 / 2.45 / 1.60
#   X1   T2d + 6 epochs on 160k at no decay                 uniform 2.09 / 2.34 / 1.55
#   X2   X1 + 6 epochs                                      uniform 2.07 / 2.31 / 1.53,
#                                                           27 crops 1.96 / 2.17 / 1.45
#   X3   X2 + 5 epochs on 240k                              uniform 2.04 / 2.26 / 1.51,
#                                                           27 crops 1.93 / 2.12 / 1.44
#   X4   X3 + 5 epochs, lr 0.003 -> 0.00005                uniform 2.01 / 2.24 / 1.50,
#                                                           27 crops 1.91 / 2.10 / 1.42
#   X5   X4 + 5 epochs                                      uniform 2.00 / 2.22 / 1.49,
#                                                           27 crops 1.89 / 2.08 / 1.41
#   X6   X5 + 5 epochs, lr 0.002 -> 0.00003                uniform 1.98 / 2.21 / 1.48,
#                                                           27 crops 1.88 / 2.07 / 1.41
#   X7   X6 + 5 epochs                                      uniform 1.97 / 2.19 / 1.47,
#                                                           27 crops 1.87 / 2.06 / 1.40
#   X8   X7 + 5 epochs                                      uniform 1.96 / 2.18 / 1.47,
#                                                           27 crops 1.86 / 2.05 / 1.39
#   Xc: not yet measured
# and the mirror chain (27 crops each, test-f / dev-f / test-g):
#   Y2       X6 + 10 epochs on new persons                  1.85 / 2.05 / 1.39, 1.85 / 2.10 / 1.35,
#                                                           1.83 / 2.12 / 1.44
#   Y2 + K1  mean                                           1.79 / 1.96 / 1.36, 1.79 / 2.00 / 1.30,
#                                                           1.75 / 2.05 / 1.39
#   Y2 + K4  --combine median                               1.76 / 1.92 / 1.34, 1.76 / 1.95 / 1.29,
#                                                           1.74 / 1.99 / 1.37
#   (Not stages: X7 widened, `train ... --init X7 --filters 40 --features 160 --hidden 112`
#   with X8's flags, W8 in docs/experiments.md, "Network width", 27 crops 1.86 / 2.04 / 1.39; W9
#   and W10, 4 and 5 more epochs of the same command, 27 crops 1.85 / 2.04 / 1.38 and 1.84 /
#   2.01 / 1.37; W11, W10 widened to 48 / 192 / 128 and 4 epochs, 1.82 / 2.01 / 1.37; W12, 2 more
#   at lr 0.001 -> 0.00003, 1.82 / 2.00 / 1.37.)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
WORK="$ROOT/chain-work" MESHES="$ROOT/../shared/meshes/ict-facekit" UNTIL="" SMOKE=0 THREADS=2
CHAIN=short
usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "${BASH_SOURCE[0]}"; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --chain) CHAIN="$2"; shift 2 ;;
    --work) WORK="$2"; shift 2 ;;
    --meshes) MESHES="$2"; shift 2 ;;
    --until) UNTIL="$2"; shift 2 ;;
    --smoke) SMOKE=1; shift ;;
    --threads) THREADS="$2"; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "error: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case "$CHAIN" in
  short) STAGES=(T2d X1 X2 X3 X4 X5 X6 X7 X8 Xc) LAST=X8 ;;
  long) STAGES=(F2 F2w F2y F2z TZ SZ SZ2 WD WD0 WDc) LAST=WD0 ;;
  wide) STAGES=(V1 V2 V3 V4) LAST=V4 ;;
  fresh) STAGES=(Y1 Y2) LAST=Y2 ;;
  mirror) STAGES=(Y1 Y2 K1 K2 K3 K4 Y3) LAST=Y3 ;;
  *) echo "error: --chain '$CHAIN' is not short, long, wide, fresh or mirror" >&2; exit 2 ;;
esac
UNTIL="${UNTIL:-$LAST}"
[[ " ${STAGES[*]} " == *" $UNTIL "* ]] || { echo "error: --until '$UNTIL' is not a stage: ${STAGES[*]}" >&2; exit 2; }
[[ -d "$MESHES" ]] || { echo "error: no ICT FaceKit meshes at '$MESHES' (--meshes DIR)" >&2; exit 2; }
# gen compares settings by the path's spelling when it resumes: always the same one.
MESHES="$(cd "$MESHES" && pwd -P)"

TARGET="${CARGO_TARGET_DIR:-$ROOT/target}"
cargo build --release --locked -p headpose-gen -p headpose-train --bins --manifest-path "$ROOT/Cargo.toml"
GEN="$TARGET/release/gen" TRAIN="$TARGET/release/train" EVAL="$TARGET/release/eval"
D="$WORK/D" R="$WORK/R"
mkdir -p "$D" "$R"

# Smoke runs scale the frame counts down and cut every stage to one epoch.
count() { if ((SMOKE)); then echo $(( $1 / 400 > 40 ? $1 / 400 : 40 )); else echo "$1"; fi; }
epochs() { if ((SMOKE)); then echo 1; else echo "$1"; fi; }

dataset() { # NAME COUNT IDS SEED [gen flags...]
  local name=$1 n; n=$(count "$2"); local ids=$3 seed=$4; shift 4
  # gen resumes a folder written with the same settings and refuses one with other settings.
  "$GEN" --count "$n" --out "$D/$name" --meshes "$MESHES" --identities "$ids" --seed "$seed" "$@"
}

score() { # RUN SET DATASET [eval flags...]: skipped where the report is newer than the weights
  local run=$1 set=$2 data=$3 out row; shift 3
  out="$R/$run/eval-$set"
  [[ "$out/report.json" -nt "$R/$run/best.bpk" ]] && return 0
  "$EVAL" --model "$R/$run" --data "$D/$data" --out "$out" --quiet "$@" > "$out.txt"
  # "this model  depth  p ± s  r ± s  y ± s  g ± s": the four means, pitch / roll / yaw / geodesic
  row=$(awk '/^this model /{print $4, $7, $10, $13; exit}' "$out.txt")
  printf '%s\t%s\t%s\n' "$run" "$set" "$row" >> "$R/summary.tsv"
}

PARTNER="" # set by a chain whose stage joins an earlier run: also read as the two's ensemble
evaluate() { # RUN: the test sets with one crop, and the uniform ones with 27
  local set
  for set in test-f test-biwi-f test-biwi2-f; do score "$1" "$set" "$set"; done
  for set in test-f dev-f test-g; do
    score "$1" "$set-27" "$set" --center-average 2.5 --roll-average 5
    [[ -z "$PARTNER" ]] || score "$1" "$set-27+$PARTNER" "$set" --center-average 2.5 \
      --roll-average 5 --ensemble "$R/$PARTNER"
    [[ -z "$PARTNER" ]] || score "$1" "$set-27m+$PARTNER" "$set" --center-average 2.5 \
      --roll-average 5 --ensemble "$R/$PARTNER" --combine median
  done
}

share_crops() { # NAME [train flags...]: a new warm restart reads the crops its --init cached
  # The crop caches are named by their labels and crop geometry, so the run a stage starts from
  # holds the same files for the same data: hard links save cropping 240,000 frames again
  # (3-3.5 minutes a stage, measured) and take no disk.
  local name=$1 init=""; shift
  while [[ $# -gt 0 ]]; do [[ "$1" == --init ]] && init=$2; shift; done
  [[ -n "$init" && -d "$init/data" && ! -e "$R/$name/log.json" ]] || return 0
  mkdir -p "$R/$name/data"
  find "$init/data" -maxdepth 1 -name 'crops-*.bin' -exec ln -f -t "$R/$name/data" {} +
}

stage() { # NAME EPOCHS [train flags...]
  local name=$1 ep; ep=$(epochs "$2"); shift 2
  echo "== $name ($(date -u +%H:%M:%S))"
  share_crops "$name" "$@"
  "$TRAIN" --synthetic --out "$R/$name" --epochs "$ep" --threads "$THREADS" --no-augment --quiet "$@"
  evaluate "$name"
  [[ "$name" != "$UNTIL" ]] || { echo "== stopped after $UNTIL"; exit 0; }
}

# Test sets: 30 persons never trained on each (ids 1000-1029, 2000-2029).
dataset test-f 1500 1000..1030 1
dataset test-biwi-f 1500 1000..1030 1 --poses biwi
dataset test-biwi2-f 1500 2000..2030 5 --poses biwi
dataset dev-f 1500 1100..1130 3
dataset test-g 3000 1200..1260 7
# Training sets: 2,000 persons (3000-4999), up to three draws of 80,000 frames; 200 others at
# Biwi-like poses.
[[ " wide fresh mirror " == *" $CHAIN "* ]] || dataset train-f 80000 3000..5000 20
F=(--data "$D/train-f") FF=(--data "$D/train-f" --data "$D/train-f21")
F3=("${FF[@]}" --data "$D/train-f22")

chain_short() {
  # From scratch at a tenth of the paper's decay, then warm restarts at none on more frames.
  stage T2d 16 "${F[@]}" --crop tilt --weight-decay 5e-5
  dataset train-f21 80000 3000..5000 21
  local X=(--crop tilt --weight-decay 0)
  stage X1 6 "${FF[@]}" "${X[@]}" --init "$R/T2d" --lr-start 0.01 --lr-end 0.0002
  stage X2 6 "${FF[@]}" "${X[@]}" --init "$R/X1" --lr-start 0.005 --lr-end 0.0001
  dataset train-f22 80000 3000..5000 22
  stage X3 5 "${F3[@]}" "${X[@]}" --init "$R/X2" --lr-start 0.005 --lr-end 0.0001
  stage X4 5 "${F3[@]}" "${X[@]}" --init "$R/X3" --lr-start 0.003 --lr-end 0.00005
  stage X5 5 "${F3[@]}" "${X[@]}" --init "$R/X4" --lr-start 0.003 --lr-end 0.00005
  stage X6 5 "${F3[@]}" "${X[@]}" --init "$R/X5" --lr-start 0.002 --lr-end 0.00003
  stage X7 5 "${F3[@]}" "${X[@]}" --init "$R/X6" --lr-start 0.002 --lr-end 0.00003
  stage X8 5 "${F3[@]}" "${X[@]}" --init "$R/X7" --lr-start 0.002 --lr-end 0.00003
  dataset train-biwi-f 40000 0..200 3 --poses biwi
  stage Xc 6 --data "$D/train-biwi-f" --init "$R/X8" --crop tilt --weight-decay 5e-5 \
    --lr-start 0.005 --lr-end 0.0002
}

new_persons() { # the three draws of persons no stage of the short chain saw, after X6
  [[ -f "$R/X6/best.bpk" ]] || {
    echo "error: the $CHAIN chain starts from X6: no $R/X6/best.bpk (run --chain short --until X6," \
      "or copy trainer/pretrained, which is X6, there)" >&2; exit 2; }
  dataset train-n23 80000 7000..9000 23
  dataset train-n24 80000 5000..7000 24
  dataset train-n25 80000 9000..11000 25
  N=(--data "$D/train-n23" --data "$D/train-n24" --data "$D/train-n25")
}

chain_wide() {
  # The network fits the persons it trained on better than new ones after 175 epochs
  # (docs/experiments.md), so the wider network trains on new persons: three draws of 2,000 each, none of them in
  # train-f, f21 or f22 (ids 3000-4999) or the test sets.
  local N; new_persons
  local X=(--crop tilt --weight-decay 0)
  # V1 is one epoch: on an AVX2-only 2-core machine a wide epoch over the 240,000 frames takes
  # over 15 minutes (measured), so the first wide stage ends, and is evaluated, after one.
  stage V1 1 "${N[@]}" "${X[@]}" --init "$R/X6" --filters 48 --features 192 --hidden 128 \
    --lr-start 0.002 --lr-end 0.00003
  stage V2 5 "${N[@]}" "${X[@]}" --init "$R/V1" --lr-start 0.002 --lr-end 0.00003
  stage V3 4 "${N[@]}" "${X[@]}" --init "$R/V2" --lr-start 0.002 --lr-end 0.00003
  stage V4 2 "${N[@]}" "${X[@]}" --init "$R/V3" --lr-start 0.001 --lr-end 0.00003
}

chain_fresh() {
  # X7's command with X6's 6,000 training persons swapped for 6,000 new ones: the built-in
  # network's size (and so its timings) stay, and X7 (27 crops 1.87 / 2.06 / 1.40 on test-f)
  # is the control.
  local N; new_persons
  local X=(--crop tilt --weight-decay 0)
  stage Y1 5 "${N[@]}" "${X[@]}" --init "$R/X6" --lr-start 0.002 --lr-end 0.00003
  stage Y2 5 "${N[@]}" "${X[@]}" --init "$R/Y1" --lr-start 0.002 --lr-end 0.00003
}

chain_mirror() {
  # Y2's answers on a frame and on its mirror image have errors that correlate at only
  # 0.61-0.68 (27 crops), but the mirrored ones are far worse (roll 2.9-3.1): the
  # projector shadows fall on the side no training frame had them. Trained on both sides at
  # once (--mirror-prob 0.5) the 30-filter network lost more roll than the mean of its two
  # answers gained (2 epochs; docs/experiments.md); K1 learns the other side alone, from Y2, and
  # joins Y2 as an ensemble.
  chain_fresh
  local N; new_persons
  PARTNER=Y2
  stage K1 5 "${N[@]}" --crop tilt --weight-decay 0 --init "$R/Y2" --mirror-prob 1 \
    --lr-start 0.002 --lr-end 0.00003
  stage K2 5 "${N[@]}" --crop tilt --weight-decay 0 --init "$R/K1" --mirror-prob 1 \
    --lr-start 0.002 --lr-end 0.00003
  stage K3 5 "${N[@]}" --crop tilt --weight-decay 0 --init "$R/K2" --mirror-prob 1 \
    --lr-start 0.002 --lr-end 0.00003
  stage K4 5 "${N[@]}" --crop tilt --weight-decay 0 --init "$R/K3" --mirror-prob 1 \
    --lr-start 0.002 --lr-end 0.00003
  # Y3: Y2 + 5 epochs of its own command, read with K4 (which had had 20 epochs since Y2).
  PARTNER=K4
  stage Y3 5 "${N[@]}" --crop tilt --weight-decay 0 --init "$R/Y2" --lr-start 0.002 --lr-end 0.00003
}

chain_long() {
  stage F2 16 "${F[@]}"
  stage F2w 10 "${F[@]}" --init "$R/F2" --lr-start 0.01 --lr-end 0.0002
  dataset train-f21 80000 3000..5000 21
  stage F2y 10 --data "$D/train-f21" --init "$R/F2w" --lr-start 0.01 --lr-end 0.0002
  stage F2z 6 "${FF[@]}" --init "$R/F2y" --lr-start 0.005 --lr-end 0.0002
  stage TZ 6 "${FF[@]}" --init "$R/F2z" --crop tilt --lr-start 0.01 --lr-end 0.0002
  stage SZ 6 "${FF[@]}" --init "$R/TZ" --lr-start 0.01 --lr-end 0.0002
  stage SZ2 6 "${FF[@]}" --init "$R/SZ" --lr-start 0.005 --lr-end 0.0001
  stage WD 6 "${FF[@]}" --init "$R/SZ2" --weight-decay 5e-5 --lr-start 0.005 --lr-end 0.0001
  stage WD0 6 "${FF[@]}" --init "$R/WD" --weight-decay 0 --lr-start 0.005 --lr-end 0.0001
  dataset train-biwi-f 40000 0..200 3 --poses biwi
  stage WDc 6 --data "$D/train-biwi-f" --init "$R/WD" --weight-decay 5e-5 --lr-start 0.005 --lr-end 0.0002
}

"chain_$CHAIN"
