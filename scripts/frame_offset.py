#!/usr/bin/env python3
"""Head-frame offset between Biwi's labels and the generator's ICT head frame, measured on real
frames without any network: render ICT heads (clean sensor, no hair or body, neutral) at each
real frame's labelled pose and centre with the pitch shifted by delta, and report the depth
residual against the real frame over a 55 px disk around the head centre (each synthetic frame's
median offset removed, so identity depth does not count, and the best image shift
(36 px up to 12 down, +-12 across) taken, so a centre placed differently is not read as a rotation). The delta with the smallest residual
is the pitch at which our heads look like the labelled real head, and its image shift is how far
Biwi's centre lies from our head-frame origin (the eye midpoint), seen in the image: on the
fixtures, delta 0 and 26-27 px (41-43 mm), the measurement behind core's
BIWI_CENTRE_IN_HEAD_FRAME. The heads are placed with our origin at Biwi's centre on purpose (the
raw pose.bin, not the loader's converted label), so the script measures the offset itself.

    python3 scripts/frame_offset.py --gen target/release/gen \
        --fixtures ../shared/fixtures/biwi/fanelli_demo --meshes ../shared/meshes/ict-facekit

Needs numpy and pillow. Reads Biwi depth.bin (run-length int16) and pose.bin (6 float32:
centre mm, then pitch, yaw, roll in degrees, R = Rx Ry Rz)."""
import argparse, glob, os, struct, subprocess, sys, tempfile

import numpy as np
from PIL import Image


SHIFT_UP, SHIFT_DOWN, SHIFT_X, STEP = 36, 12, 12, 3


def read_depth(path):
    b = open(path, "rb").read()
    w, h = struct.unpack_from("<ii", b, 0)
    o, i, d = 8, 0, np.zeros(w * h, np.int16)
    while i < w * h:
        empty, full = struct.unpack_from("<ii", b, o)
        o += 8
        i += empty
        d[i : i + full] = np.frombuffer(b, np.int16, full, o)
        o += 2 * full
        i += full
    return d.reshape(h, w).astype(float)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gen", required=True)
    ap.add_argument("--fixtures", required=True)
    ap.add_argument("--meshes", required=True)
    ap.add_argument("--deltas", default="-10,-5,0,5,10,15,20")
    ap.add_argument("--heads", type=int, default=12)
    a = ap.parse_args()
    fx, cx, cy = 575.816, 320.0, 240.0
    poses = sorted(glob.glob(os.path.join(a.fixtures, "*_pose.bin")))
    if not poses:
        sys.exit(f"no *_pose.bin in {a.fixtures}")
    tmp = tempfile.mkdtemp(prefix="frame_offset_")
    for pose in poses:
        x, y, z, p, yw, r = struct.unpack("<6f", open(pose, "rb").read()[:24])
        u, v = fx * x / z + cx, fx * y / z + cy
        real = read_depth(pose.replace("_pose.bin", "_depth.bin"))
        hh, ww = real.shape
        yy, xx = np.mgrid[:hh, :ww]
        disk = (xx - u) ** 2 + (yy - v) ** 2 < 55**2
        # A window around the disk, wide enough for every shift.
        y0, y1 = int(v) - 60 - SHIFT_DOWN, int(v) + 60 + SHIFT_UP
        x0, x1 = int(u) - 60 - SHIFT_X, int(u) + 60 + SHIFT_X
        rw, dsk = real[y0:y1, x0:x1], disk[y0:y1, x0:x1]
        row = []
        for d in [float(s) for s in a.deltas.split(",")]:
            out = os.path.join(tmp, f"{os.path.basename(pose)}_{d}")
            pd = p + d
            subprocess.run(
                [a.gen, "--count", str(a.heads), "--seed", "3", "--out", out, "--meshes", a.meshes,
                 f"--pitch={pd}..{pd}", f"--yaw={yw}..{yw}", f"--roll={r}..{r}",
                 "--distance", f"{z}..{z}", "--center-u", f"{u}..{u}", "--center-v", f"{v}..{v}",
                 "--clean", "--no-hair", "--no-body", "--expressions", "0", "-q"],
                check=True, stdout=subprocess.DEVNULL)
            res, shifts = [], []
            for f in sorted(glob.glob(os.path.join(out, "depth", "**", "*.png"), recursive=True)):
                syn = np.array(Image.open(f)).astype(float)
                # The best image shift (synthetic moved by dx, dy), so a head centre placed
                # differently on the face in the two head frames is not read as a rotation.
                best = (np.inf, 0, 0)
                for dy in range(-SHIFT_UP, SHIFT_DOWN + 1, STEP):
                    for dx in range(-SHIFT_X, SHIFT_X + 1, STEP):
                        sw = syn[y0 - dy : y1 - dy, x0 - dx : x1 - dx]
                        m = dsk & (rw > 0) & (sw > 0) & (np.abs(rw - sw) < 150)
                        if m.sum() < 0.5 * dsk.sum():
                            continue
                        diff = rw[m] - sw[m]
                        e = np.mean(np.abs(diff - np.median(diff)))
                        if e < best[0]:
                            best = (e, dx, dy)
                res.append(best[0])
                shifts.append(best[1:])
            sx, sy = np.mean(shifts, 0)
            row.append((d, float(np.mean(res)), sx, sy))
        best = min(row, key=lambda t: t[1])
        print(f"{os.path.basename(pose)}: label pitch {p:.1f} yaw {yw:.1f} roll {r:.1f}; "
              + ", ".join(f"{d:+.0f}: {e:.2f} mm (shift {sx:+.0f}, {sy:+.0f} px)" for d, e, sx, sy in row)
              + f"; best pitch offset {best[0]:+.0f} deg, image shift {best[2]:+.1f}, {best[3]:+.1f} px"
              + f" ({best[3] * z / fx:+.0f} mm at the head)")


if __name__ == "__main__":
    main()
