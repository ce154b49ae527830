#!/usr/bin/env python3
"""Yaw-band specialists, measured offline: does a second network per band of poses help?

Takes eval's predictions.csv of a first-stage model and of one specialist for high |yaw| and one
for low |yaw|, all on the same frames (the same `eval` flags). Each frame is routed by the first
stage's *predicted* |yaw| (never the label): at or above THRESHOLD to the high specialist, below
it to the low one. Prints pitch / roll / yaw MAE over all frames and by band of true |yaw|
(0-30, 30-60, 60+), for the first stage alone, each specialist alone and both.

Measured (docs/experiments.md, "Yaw-band specialists"): specialists fine-tuned from X2 on |yaw|
in 40..75 and in -50..50 gain no more than training X2 further on every pose (X3), so `eval` has
no cascade.

usage: route_by_yaw.py FIRST.csv HIGH.csv LOW.csv [THRESHOLD ...]   (default 45 degrees)
"""
import csv
import sys

ANGLES = ("pitch", "roll", "yaw")


def load(path):
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        sys.exit(f"error: cannot read {path}: {e.strerror}")
    need = {"id", "pitch", "yaw", "roll", "true_pitch", "true_yaw", "true_roll"}
    if not rows or not need <= rows[0].keys():
        sys.exit(f"error: {path} is not eval's predictions.csv (columns {sorted(need)})")
    try:
        return {int(r["id"]): {k: float(r[k]) for k in need - {"id"}} for r in rows}
    except ValueError as e:
        sys.exit(f"error: {path}: {e}")


def mae(rows):
    n = len(rows)
    return [sum(abs(r[k] - r["true_" + k]) for r in rows) / n for k in ANGLES]


def pick(first, high, low, to_high):
    """The specialist's row where one is given for the frame's side of the threshold, else the first."""
    chosen = high if to_high else low
    return first if chosen is None else chosen


def fmt(values, digits=3):
    return " / ".join(f"{v:.{digits}f}" for v in values)


def by_band(rows):
    """MAE by band of true |yaw|, as eval's by-yaw bands (0-30, 30-60, 60+)."""
    bands = {}
    for r in rows:
        bands.setdefault(min(int(abs(r["true_yaw"]) // 30), 2), []).append(r)
    names = {0: "0-30", 1: "30-60", 2: "60+"}
    return "  ".join(f"{names[b]}: {fmt(mae(bands[b]), 2)}" for b in sorted(bands))


def main(argv):
    if len(argv) < 4 or argv[1] in ("-h", "--help"):
        sys.exit(__doc__)
    first, high, low = (load(p) for p in argv[1:4])
    if not first.keys() == high.keys() == low.keys():
        sys.exit("error: the three files hold different frames: evaluate all on the same --data")
    try:
        thresholds = [float(t) for t in argv[4:]] or [45.0]
    except ValueError:
        sys.exit(f"error: thresholds must be numbers of degrees, got {argv[4:]}")
    for t in thresholds:
        to_high = {i: abs(r["yaw"]) >= t for i, r in first.items()}
        for name, use_high, use_low in (("first", 0, 0), ("high", 1, 0), ("low", 0, 1), ("both", 1, 1)):
            rows = [pick(first[i], high[i] if use_high else None, low[i] if use_low else None, h)
                    for i, h in to_high.items()]
            print(f"threshold {t:g}  {name:5}  p / r / y {fmt(mae(rows))}   {by_band(rows)}")


if __name__ == "__main__":
    main(sys.argv)
