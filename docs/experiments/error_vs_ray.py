#!/usr/bin/env python3
"""How a model's signed angle errors follow where the head is in the image.

Fits each angle's signed error (eval's predictions.csv) linearly on the head centre's azimuth
and elevation (degrees off the optical axis, elevation positive below it as image y; from the dataset's labels.jsonl) and prints the
slopes, degrees of error per degree of offset. A model that reads a head high or low in the
image as a pitch shows a pitch slope on the elevation (the paper's planar crop: 0.085 on
`test-f` for F2; `train --crop tilt`: 0.017 for T2; docs/experiments.md, "The crop").

usage: error_vs_ray.py RUN/eval-DIR/predictions.csv DATA/labels.jsonl
"""
import csv
import json
import sys

import numpy as np


def main(pred_path: str, labels_path: str) -> None:
    labels = {}
    with open(labels_path) as f:
        for line in f:
            j = json.loads(line)
            labels[j["id"]] = j
    err, ray = [], []
    with open(pred_path) as f:
        for r in csv.DictReader(f):
            j = labels[int(r["id"])]
            x, y, z = j["center_mm"]
            err.append([float(r[k]) - float(r["true_" + k]) for k in ("pitch", "yaw", "roll")])
            ray.append([np.degrees(np.arctan2(x, z)), np.degrees(np.arctan2(y, z))])
    err, ray = np.array(err), np.array(ray)
    design = np.c_[ray, np.ones(len(ray))]
    print(f"{len(err)} frames; azimuth {ray[:, 0].min():.1f}..{ray[:, 0].max():.1f}, "
          f"elevation {ray[:, 1].min():.1f}..{ray[:, 1].max():.1f} degrees")
    for i, name in enumerate(("pitch", "yaw", "roll")):
        c, *_ = np.linalg.lstsq(design, err[:, i], rcond=None)
        print(f"{name:5} MAE {np.abs(err[:, i]).mean():.3f}; slope on azimuth {c[0]:+.3f}, "
              f"on elevation {c[1]:+.3f}, mean signed error {err[:, i].mean():+.3f}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
