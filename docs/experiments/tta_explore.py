#!/usr/bin/env python3
"""Test-time augmentation explorer: the MAE of any set of crops (and of several runs at once)
without one eval per combination.

Each crop (centre offset dx, dy, dz in mm, camera axes; roll about the head centre's ray in
degrees) is one `eval --center-offset DX,DY,DZ --roll R` whose predictions.csv is cached; the
MAE of a set is computed from the cached predictions, averaged arithmetically per angle as
`eval` averages its crops, so a set equal to eval's own (`--center-average 2.5 --roll-average 5`
= `--grid 2.5 --rolls 0,-5,5`) gives eval's numbers. Choose settings on a set that is not the
one you report (docs/experiments.md used `dev-f` for that).

    docs/experiments/tta_explore.py --model R/X7 --data D/dev-f --grid 2.5 --rolls 0,-5,5
    docs/experiments/tta_explore.py --model R/X7 --model R/W8 --data D/dev-f --grid 3.75 --n 3 --dz 0,-10,10
"""
import argparse
import csv
import os
import subprocess
import sys


def numbers(text):
    return [float(v) for v in text.split(",") if v.strip()]


def cache_name(path):
    """A folder name for `path` that two runs (or datasets) of the same name elsewhere do not share."""
    return os.path.abspath(path).strip(os.sep).replace(os.sep, "_")


def crop(args, model, dx, dy, dz, roll):
    key = f"{dx:g}_{dy:g}_{dz:g}_{roll:g}"
    out = os.path.join(args.cache, cache_name(model), cache_name(args.data), key)
    path = os.path.join(out, "predictions.csv")
    weights = os.path.join(model, "best.bpk") if os.path.isdir(model) else model
    stale = os.path.exists(path) and os.path.exists(weights) and \
        os.path.getmtime(path) < os.path.getmtime(weights)
    if stale or not os.path.exists(path):
        os.makedirs(out, exist_ok=True)
        cmd = [args.eval, "--model", model, "--data", args.data, "--out", out, "--quiet",
               "--center-offset", f"{dx},{dy},{dz}", "--roll", f"{roll}"]
        r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            sys.exit(f"eval failed for {model} crop {key}:\n{r.stderr}")
    with open(path) as f:
        rows = list(csv.DictReader(f))
    truth = [(float(r["true_pitch"]), float(r["true_roll"]), float(r["true_yaw"])) for r in rows]
    pred = [(float(r["pitch"]), float(r["roll"]), float(r["yaw"])) for r in rows]
    return truth, pred


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", action="append", required=True, help="run folder (repeat to average runs)")
    ap.add_argument("--data", required=True, help="dataset folder written by gen")
    ap.add_argument("--grid", type=float, default=0.0, help="centre grid step, mm (0: the centre alone)")
    ap.add_argument("--n", type=int, default=3, help="grid side, odd (3: nine centres)")
    ap.add_argument("--rolls", type=numbers, default=[0.0], help="crop rolls, degrees, e.g. 0,-5,5")
    ap.add_argument("--dz", type=numbers, default=[0.0], help="offsets along z, mm, e.g. 0,-10,10")
    ap.add_argument("--eval", default="target/release/eval", help="the eval binary")
    ap.add_argument("--cache", default="target/tta-cache", help="folder for the per-crop evals")
    args = ap.parse_args()
    if args.n < 1 or args.n % 2 == 0:
        sys.exit(f"--n must be a positive odd number (got {args.n})")
    if not os.path.exists(args.eval):
        sys.exit(f"{args.eval} not found: cargo build --release first, or pass --eval")
    h = (args.n - 1) // 2 if args.grid > 0 else 0
    crops = [(i * args.grid, j * args.grid, z, r) for i in range(-h, h + 1)
             for j in range(-h, h + 1) for z in args.dz for r in args.rolls]
    acc, truth, count = None, None, 0
    for m in args.model:
        for c in crops:
            truth, p = crop(args, m, *c)
            if acc is None:
                acc = [[0.0] * 3 for _ in p]
            if len(p) != len(acc):
                sys.exit(f"{m}: {len(p)} predictions for {len(acc)} frames")
            for a, q in zip(acc, p):
                for k in range(3):
                    a[k] += q[k]
            count += 1
    mae = [sum(abs(a[k] / count - t[k]) for a, t in zip(acc, truth)) / len(truth) for k in range(3)]
    print(f"{len(args.model)} run(s) x {len(crops)} crops on {len(truth)} frames: "
          f"pitch {mae[0]:.3f}  roll {mae[1]:.3f}  yaw {mae[2]:.3f}")


if __name__ == "__main__":
    main()
