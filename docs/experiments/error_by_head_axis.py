#!/usr/bin/env python3
"""Which rotation about the head's own axes the Euler errors come from.

For each frame of eval's predictions.csv the error rotation R_true^T R_pred is taken as a
rotation vector in the head frame (x nod, y turn, z tilt, as eval's head_axes). The script then
removes one component at a time (or each person's mean of it) and decodes the corrected pose to
Euler angles again, printing pitch / yaw / roll MAE over all frames and at |yaw| >= 60.
predictions.csv holds Biwi's official angles, R = Rz(roll) Ry(yaw) Rx(pitch) (reports say
"convention": "biwi"; reports that say "fanelli" hold R = Rx(pitch) Ry(yaw) Rz(roll): pass
--fanelli). Near roll 0, a nod error e at yaw y reads as a pitch error
of about e / cos(y) and a roll error of about -e tan(y): that is where the uniform-pose miss lives
(docs/experiments.md, "The Euler coupling": TZ's pitch MAE 2.11 would be 0.93 without its nod
error).

usage: error_by_head_axis.py [--fanelli] RUN/eval-DIR/predictions.csv
"""
import csv
import sys

import numpy as np


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


FANELLI = "--fanelli" in sys.argv


def rot(pitch, yaw, roll):
    p, y, r = np.radians([pitch, yaw, roll])
    return rx(p) @ ry(y) @ rz(r) if FANELLI else rz(r) @ ry(y) @ rx(p)


def euler(m):
    """Inverse of rot: (pitch, yaw, roll) degrees, |yaw| <= 90."""
    if FANELLI:
        y = np.arcsin(np.clip(m[0, 2], -1, 1))
        return np.degrees([np.arctan2(-m[1, 2], m[2, 2]), y, np.arctan2(-m[0, 1], m[0, 0])])
    y = np.arcsin(np.clip(-m[2, 0], -1, 1))
    return np.degrees([np.arctan2(m[2, 1], m[2, 2]), y, np.arctan2(m[1, 0], m[0, 0])])


def log(m):
    """Rotation vector, degrees."""
    a = np.arccos(np.clip((np.trace(m) - 1) / 2, -1, 1))
    if a < 1e-9:
        return np.zeros(3)
    v = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / (2 * np.sin(a))
    return np.degrees(a) * v


def exp(w):
    a = np.radians(np.linalg.norm(w))
    if a < 1e-12:
        return np.eye(3)
    k = w / np.linalg.norm(w)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * kx + (1 - np.cos(a)) * kx @ kx


def main(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    truth = np.array([[float(r[k]) for k in ("true_pitch", "true_yaw", "true_roll")] for r in rows])
    pred = np.array([[float(r[k]) for k in ("pitch", "yaw", "roll")] for r in rows])
    person = np.array([r["identity"] for r in rows])
    err = np.array([log(rot(*t).T @ rot(*p)) for t, p in zip(truth, pred)])
    high = np.abs(truth[:, 1]) >= 60
    bias = np.zeros_like(err)
    for p in set(person):
        bias[person == p] = err[person == p].mean(0)

    def show(name, e):
        got = np.array([euler(rot(*t) @ exp(w)) for t, w in zip(truth, e)]) - truth
        print(f"{name:34} {np.abs(got).mean(0).round(2)}   {np.abs(got[high]).mean(0).round(2)}")

    print(f"{len(rows)} frames, {high.sum()} at |yaw| >= 60")
    print(f"head-axis error MAE nod / turn / tilt: {np.abs(err).mean(0).round(2)}; "
          f"per-person mean |bias| {np.abs(bias).mean(0).round(2)}")
    print(f"{'pitch / yaw / roll MAE':34} {'all frames':20} |yaw| >= 60")
    show("as predicted", err)
    for k, name in enumerate(("nod", "turn", "tilt")):
        e = err.copy()
        e[:, k] = 0
        show(f"without the {name} error", e)
        e = err.copy()
        e[:, k] -= bias[:, k]
        show(f"without each person's {name} bias", e)


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--fanelli"]
    if len(args) != 1:
        sys.exit(__doc__)
    main(args[0])
