#!/usr/bin/env python3
"""Markdown report (and optional plot) of scripts/bench.sh's results.tsv.

results.tsv rows: impl, threads, round, key, value. Figures measured in several rounds are
reported as the median over the rounds; ratios are taken between those medians, ours and torch
having alternated within each round. Standard library only, except matplotlib for --plot.
"""

import argparse
import statistics
import sys
from collections import defaultdict


def load(path):
    vals = defaultdict(list)
    for line in open(path):
        parts = line.rstrip("\n").split("\t")
        if len(parts) != 5:
            continue
        impl, threads, _round, key, value = parts
        vals[(impl, int(threads), key)].append(float(value))
    return {k: statistics.median(v) for k, v in vals.items()}, {k: len(v) for k, v in vals.items()}


def fmt(v, unit):
    if v is None:
        return "—"
    if unit == "ms":
        return f"{v:.3f} ms"
    return f"{v:,.0f}" if v >= 100 else f"{v:,.1f}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--results", required=True)
    ap.add_argument("--machine", required=True)
    ap.add_argument("--torch-status", default="ok")
    ap.add_argument("--plot")
    a = ap.parse_args()
    med, count = load(a.results)
    g = lambda impl, t, key: med.get((impl, t, key))
    out = []
    p = out.append

    p("## Machine\n")
    for line in open(a.machine):
        p(f"- {line.strip()}")
    rounds = max([count[k] for k in count if k[0] in ("ours", "torch")] or [0])
    p("")

    p("## Generator, 640x480 Kinect v1 (`gen bench`), frames/s\n")
    p("| stage | head alone, 1 thread | head alone, 2 threads | with body and hair, 1 thread | with body and hair, 2 threads |")
    p("|---|---:|---:|---:|---:|")
    for stage in ("render", "render+sensor", "render+sensor+png"):
        cells = [fmt(g("gen", t, f"{scene}:{stage}"), "") for scene in ("head", "scene") for t in (1, 2)]
        p(f"| {stage} | " + " | ".join(cells) + " |")
    p("")

    torch_ok = a.torch_status == "ok"
    p(f"## Network: ours (burn flex) and the PyTorch reference, median of {rounds} round(s)\n")
    if not torch_ok:
        p(f"PyTorch reference: **{a.torch_status}** — no torch figures.\n")
    p("Ratio = our speed / torch's speed (> 1: ours faster; for latencies torch ms / our ms).\n")
    p("| figure | ours, 1 thread | torch, 1 thread | ratio | ours, 2 threads | torch, 2 threads | ratio |")
    p("|---|---:|---:|---:|---:|---:|---:|")
    rows = [
        ("inference, batch 1 (latency)", "infer_b1_ms", "ms", True),
        ("inference, batch 64 (frames/s)", "infer_b64_fps", "", False),
        ("training, batch 64, single (samples/s)", "train_single_sps", "", False),
        ("training, Siamese, 64 pairs (pairs/s)", "train_siam_pps", "", False),
        ("end to end, batch 1: crop + normalise + network", "e2e_ms", "ms", True),
        ("  of which crop + normalise", "crop_ms", "ms", True),
    ]
    extra = [("torch jit-frozen (oneDNN) inference, batch 1", "jit_infer_b1_ms", "ms", True),
             ("torch jit-frozen (oneDNN) inference, batch 64 (frames/s)", "jit_infer_b64_fps", "", False)]
    fast = [k for k in {k[2] for k in med if k[0] == "fast"}]
    for label, key, unit, lower in rows + extra:
        okey = key.removeprefix("jit_")
        cells = []
        for t in (1, 2):
            o, r = g("ours", t, okey), g("torch", t, key)
            ratio = "—"
            if o and r:
                ratio = f"{(r / o if lower else o / r):.2f}x"
            cells += [fmt(o, unit), fmt(r, unit) if torch_ok else "not installed", ratio]
        p(f"| {label} | " + " | ".join(cells) + " |")
    for key in sorted(fast):
        unit = "ms" if key.endswith("_ms") else ""
        cells = []
        for t in (1, 2):
            o, r = g("fast", t, key), g("torch", t, key)
            ratio = f"{(r / o if unit else o / r):.2f}x" if o and r else "—"
            cells += [fmt(o, unit), fmt(r, unit) if torch_ok else "not installed", ratio]
        label = {"infer_b1_ms": "inference, batch 1 (latency)",
                 "infer_b64_fps": "inference, batch 64 (frames/s)",
                 "e2e_ms": "end to end, batch 1",
                 "train_single_sps": "training, batch 64, single (samples/s)",
                 "train_siam_pps": "training, Siamese, 64 pairs (pairs/s)"}.get(key, f"`{key}`")
        p(f"| fast CPU engine: {label} | " + " | ".join(cells) + " |")
    p("")

    p("## Goals\n")
    gh, gs = g("gen", 2, "head:render+sensor"), g("gen", 2, "scene:render+sensor")
    verdict = lambda ok: "met" if ok else "**missed**"
    if gh is not None:
        p(f"- generator render + sensor on 2 threads >= 1,000 frames/s: head alone {gh:,.0f}, "
          f"with body and hair {gs or 0:,.0f} — {verdict(gh >= 1000)} (head alone), "
          f"{verdict((gs or 0) >= 1000)} (with body and hair)")
    for impl, name in (("fast", "fast CPU engine, the default of eval/predict"), ("ours", "burn flex")):
        b1 = g(impl, 1, "infer_b1_ms")
        if b1 is not None:
            p(f"- inference batch 1 on one core <= 1.18 ms (10x the paper's 11.8 ms), {name}: "
              f"{b1:.3f} ms — {verdict(b1 <= 1.18)}")
    for impl, engine in (("fast", "CPU training engine, the default of train"), ("ours", "burn flex")):
        for key, name in (("train_single_sps", "single"), ("train_siam_pps", "Siamese")):
            for t in (1, 2):
                o, r = g(impl, t, key), g("torch", t, key)
                if o and r:
                    p(f"- training ({name}, {t} thread(s)) >= 1.0x PyTorch, {engine}: {o / r:.2f}x "
                      f"— {verdict(o >= r)}")
                elif o and not torch_ok:
                    p(f"- training ({name}, {t} thread(s)) vs PyTorch, {engine}: not measured "
                      f"({a.torch_status})")
    p("")

    sweep = {k[2]: v for k, v in med.items() if k[0] == "sweep"}
    if sweep:
        tris = sorted({int(k.split("@")[0]) for k in sweep})
        res = sorted({k.split("@")[1] for k in sweep}, key=lambda r: int(r.split("x")[0]))
        p("## Render cost by triangle count and resolution (`gen bench --sweep`, 1 thread, ms a frame)\n")
        p("| triangles | " + " | ".join(res) + " |")
        p("|---:|" + "---:|" * len(res))
        for n in tris:
            p(f"| {n:,} | " + " | ".join(
                f"{sweep.get(f'{n}@{r}', float('nan')):.3f}" for r in res) + " |")
        p("")
    sizes = {k[2]: v for k, v in med.items() if k[0] == "gensize"}
    if sizes:
        ns = sorted({int(k.split("@")[1]) for k in sizes})
        p("## Dataset size: a whole `gen --count N` run (default scene, 2 threads)\n")
        p("| frames | seconds | frames/s | MB on disk | KB a frame |")
        p("|---:|---:|---:|---:|---:|")
        for n in ns:
            s, b = sizes.get(f"seconds@{n}"), sizes.get(f"bytes@{n}")
            p(f"| {n:,} | {s:.2f} | {n / s:,.0f} | {b / 1e6:.1f} | {b / n / 1e3:.1f} |")
        p("")
        sps = g("ours", 2, "train_siam_pps")
        if sps:
            p(f"Training cost per epoch grows linearly with the dataset too: N training frames are N "
              f"Siamese pairs, so an epoch of 100,000 frames takes about {100000 / sps / 60:.0f} "
              f"minutes at the measured {sps:.1f} pairs/s (2 threads).\n")

    print("\n".join(out))

    if a.plot:
        if not sweep:
            print("no sweep results: run with --sweep for the plot", file=sys.stderr)
            return
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, 2 if sizes else 1, figsize=(10 if sizes else 5.5, 3.8), dpi=90)
        ax = axes[0] if sizes else axes
        for r in res:
            pts = [(n, sweep[f"{n}@{r}"]) for n in tris if f"{n}@{r}" in sweep]
            ax.plot([x for x, _ in pts], [y for _, y in pts], "o-", label=r)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("mesh triangles")
        ax.set_ylabel("render ms / frame (1 thread)")
        ax.set_title("render cost vs triangles and resolution")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(title="resolution")
        if sizes:
            ax = axes[1]
            xs = ns
            ys = [sizes[f"seconds@{n}"] for n in ns]
            ax.plot(xs, ys, "o-", label="gen wall time")
            ax.set_xlabel("frames in the dataset")
            ax.set_ylabel("seconds (2 threads, default scene)")
            ax.set_title("dataset generation time vs size")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.3)
            ax2 = ax.twinx()
            ax2.plot(xs, [sizes[f"bytes@{n}"] / 1e6 for n in ns], "s--", color="tab:red",
                     label="MB on disk")
            ax2.set_yscale("log")
            ax2.set_ylabel("MB on disk", color="tab:red")
        fig.tight_layout()
        fig.savefig(a.plot)
        print(f"plot written to {a.plot}", file=sys.stderr)


if __name__ == "__main__":
    main()
