#!/usr/bin/env python3
"""How much a model's error grows when the head centre, where the crop goes, is off.

Runs `eval --center-offset` with the crop centre moved along the camera's x, y and z axes by
each offset, and prints for every run the MAE and the mean signed error per angle, then the
slope of each mean signed error on each axis (degrees per mm, a least-squares line through the
runs and the centred one). A network trained on exactly centred crops (`--no-augment`) reads
part of the pose from where the face lies in the crop: TZ on `test-f` turned 0.5 input pixels
(2.3 mm) to the right reads yaw 1.8 degrees lower (docs/experiments.md, "The crop"). Real head
centres are not known to a millimetre, so this is the number to look at before trusting a
model on real frames.

usage: center_sensitivity.py --model RUN --data DIR [--offsets -5,-2.5,2.5,5]
                             [--eval target/release/eval] [--out DIR] [--max-frames N]
"""
import argparse
import json
import os
import subprocess
import sys

import numpy as np

ANGLES = ("pitch", "roll", "yaw")


def run_eval(args, offset, out):
    cmd = [args.eval, "--model", args.model, "--data", args.data, "--out", out, "--quiet",
           "--center-offset", ",".join(f"{c:g}" for c in offset)]
    if args.max_frames:
        cmd += ["--max-frames", str(args.max_frames)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"center_sensitivity: {' '.join(cmd)} failed:\n{r.stderr.strip()}")
    with open(os.path.join(out, "report.json")) as f:
        rep = json.load(f)
    mae = [rep["metrics"][a]["mean"] for a in ANGLES]
    pp = rep.get("per_person") or {}
    signed = [pp.get("mean_signed_error", {}).get(a, float("nan")) for a in ANGLES]
    return mae, signed, rep["metrics"]["geodesic"]["mean"]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--offsets", default="-5,-2.5,2.5,5", help="mm, comma-separated")
    p.add_argument("--eval", default="target/release/eval")
    p.add_argument("--out", default=None, help="folder for the eval runs (default: RUN/center-sensitivity)")
    p.add_argument("--max-frames", type=int, default=None)
    args = p.parse_args()
    try:
        offsets = [float(v) for v in args.offsets.split(",")]
    except ValueError:
        sys.exit(f"center_sensitivity: --offsets `{args.offsets}`: expected numbers in mm")
    out = args.out or os.path.join(args.model, "center-sensitivity")
    os.makedirs(out, exist_ok=True)
    base = run_eval(args, (0.0, 0.0, 0.0), os.path.join(out, "0"))
    print("axis  offset mm | MAE pitch  roll   yaw | signed pitch  roll   yaw | geodesic")
    row = lambda ax, o, r: print(
        f"{ax:>4} {o:+9.2f} | {r[0][0]:9.2f} {r[0][1]:5.2f} {r[0][2]:5.2f} | "
        f"{r[1][0]:+12.2f} {r[1][1]:+5.2f} {r[1][2]:+5.2f} | {r[2]:8.2f}")
    row("-", 0.0, base)
    slopes = {}
    for i, ax in enumerate("xyz"):
        xs, ys = [0.0], [base[1]]
        for o in offsets:
            off = [0.0, 0.0, 0.0]
            off[i] = o
            r = run_eval(args, off, os.path.join(out, f"{ax}{o:+g}"))
            row(ax, o, r)
            xs.append(o)
            ys.append(r[1])
        xs, ys = np.array(xs), np.array(ys)
        slopes[ax] = [float(np.polyfit(xs, ys[:, k], 1)[0]) for k in range(3)]
    print("\nslope of the mean signed error, degrees per mm of centre offset:")
    print("axis   pitch    roll     yaw")
    for ax, s in slopes.items():
        print(f"{ax:>4} {s[0]:+7.3f} {s[1]:+7.3f} {s[2]:+7.3f}")
    with open(os.path.join(out, "slopes.json"), "w") as f:
        json.dump({"offsets_mm": offsets, "deg_per_mm": {a: dict(zip(ANGLES, s)) for a, s in slopes.items()}},
                  f, indent=2)


if __name__ == "__main__":
    main()
