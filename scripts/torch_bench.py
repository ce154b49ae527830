#!/usr/bin/env python3
"""PyTorch (CPU) reference of the trainer's network and training step, for scripts/bench.sh.

The same network as trainer/src/model.rs: input 1x64x64; unpadded conv 5x5x30 -> max-pool 2 ->
tanh -> conv 5x5x30 -> pool -> tanh -> conv 4x4x30 -> pool -> tanh -> conv 3x3x30 -> tanh ->
conv 3x3x120 -> tanh -> fc 120->84 -> tanh -> fc 84->3 (pool before tanh, as ours).

The same training step as trainer/src/train/ (and trainer/examples/bench.rs): one pass
(single) or two weight-shared passes (Siamese), L = L_cnn1 + L_cnn2 + L_siam, each the sum of
squared errors over the batch, divided by the batch size (`--loss-reduction mean`, the default);
the loss read back to the host; per-parameter gradient-norm clipping at 1.0; SGD momentum 0.9,
dampening 0, weight decay 5e-4, batch 64.

Usage: torch_bench.py --threads N [--data FILE] [--reps 20]
FILE is what `BENCH_EXPORT` of the Rust bench writes (u32 LE n, n x 64 x 64 f32 inputs, n x 3
f32 targets), so both sides run on the same frames. Prints medians, and RESULT<TAB>key<TAB>value
lines (keys as the Rust bench; `jit_*` for the traced, frozen oneDNN inference variant).
"""

import argparse
import os
import statistics
import sys
import time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, required=True)
    ap.add_argument("--data", help="inputs written by the Rust bench (BENCH_EXPORT)")
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--no-jit", action="store_true", help="skip the frozen-graph variant")
    args = ap.parse_args()

    import numpy as np
    import torch
    import torch.nn as nn
    import torch.nn.functional as F

    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(1)
    torch.manual_seed(0)

    class HeadPoseNet(nn.Module):
        def __init__(self):
            super().__init__()
            self.conv1 = nn.Conv2d(1, 30, 5)
            self.conv2 = nn.Conv2d(30, 30, 5)
            self.conv3 = nn.Conv2d(30, 30, 4)
            self.conv4 = nn.Conv2d(30, 30, 3)
            self.conv5 = nn.Conv2d(30, 120, 3)
            self.fc1 = nn.Linear(120, 84)
            self.fc2 = nn.Linear(84, 3)

        def forward(self, x):
            x = torch.tanh(F.max_pool2d(self.conv1(x), 2))
            x = torch.tanh(F.max_pool2d(self.conv2(x), 2))
            x = torch.tanh(F.max_pool2d(self.conv3(x), 2))
            x = torch.tanh(self.conv4(x))
            x = torch.tanh(self.conv5(x))
            x = torch.flatten(x, 1)
            x = torch.tanh(self.fc1(x))
            return self.fc2(x)

    frames = 128
    if args.data:
        raw = open(args.data, "rb").read()
        n = int(np.frombuffer(raw[:4], dtype="<u4")[0])
        if n < frames:
            sys.exit(f"error: {args.data} holds {n} frames; the benchmark needs {frames}")
        body = np.frombuffer(raw[4:], dtype="<f4")
        if body.size != n * (64 * 64 + 3):
            sys.exit(f"error: {args.data} is not a bench export ({body.size} floats for {n} frames)")
        x_all = torch.from_numpy(body[: n * 4096].copy()).reshape(n, 1, 64, 64)[:frames]
        t_all = torch.from_numpy(body[n * 4096 :].copy()).reshape(n, 3)[:frames]
    else:
        x_all = torch.randn(frames, 1, 64, 64)
        t_all = torch.rand(frames, 3) * 2 - 1

    net = HeadPoseNet()
    macs = sum(
        m.weight.numel() * (o * o if isinstance(m, nn.Conv2d) else 1)
        for m, o in [(net.conv1, 60), (net.conv2, 26), (net.conv3, 10), (net.conv4, 3),
                     (net.conv5, 1), (net.fc1, 1), (net.fc2, 1)]
    )
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, "
          f"mkldnn {torch.backends.mkldnn.is_available()}, {macs} multiply-adds a frame")

    def result(key, value):
        print(f"RESULT\t{key}\t{value:.6f}", flush=True)

    def infer_figures(model, prefix, label):
        singles = [x_all[i : i + 1].contiguous() for i in range(frames)]
        with torch.inference_mode():
            for i in range(10):
                model(singles[i])
            ts = []
            for i in range(args.reps * 10):
                t0 = time.perf_counter()
                model(singles[i % frames])
                ts.append(time.perf_counter() - t0)
            b1 = statistics.median(ts)
            print(f"{label}inference batch 1: {b1 * 1e3:.3f} ms a frame (median of {len(ts)})")
            result(prefix + "infer_b1_ms", b1 * 1e3)
            x64 = [x_all[:64].contiguous(), x_all[64:128].contiguous()]
            model(x64[0])
            ts = []
            for i in range(args.reps):
                t0 = time.perf_counter()
                model(x64[i % 2])
                ts.append(time.perf_counter() - t0)
            b64 = 64 / statistics.median(ts)
            print(f"{label}inference batch 64: {b64:.0f} frames/s")
            result(prefix + "infer_b64_fps", b64)

    net.eval()
    infer_figures(net, "", "")
    if not args.no_jit:
        try:
            with torch.inference_mode():
                traced = torch.jit.trace(net, x_all[:1])
            frozen = torch.jit.optimize_for_inference(torch.jit.freeze(traced.eval()))
            infer_figures(frozen, "jit_", "jit frozen ")
        except Exception as e:  # the frozen variant is an extra; report and go on
            print(f"jit frozen variant failed: {e}", file=sys.stderr)

    # Training steps.
    net = HeadPoseNet()
    net.train()
    opt = torch.optim.SGD(net.parameters(), lr=0.001, momentum=0.9, dampening=0.0,
                          weight_decay=5e-4, nesterov=False)
    params = list(net.parameters())
    xa, xb = x_all[:64].contiguous(), x_all[64:128].contiguous()
    ta, tb = t_all[:64].contiguous(), t_all[64:128].contiguous()

    def step(siamese):
        opt.zero_grad(set_to_none=True)
        y1 = net(xa)
        d1 = y1 - ta
        loss = (d1 * d1).sum()
        if siamese:
            y2 = net(xb)
            d2 = y2 - tb
            ds = (y1 - y2) - (ta - tb)
            loss = loss + (d2 * d2).sum() + (ds * ds).sum()
        loss = loss / 64
        float(loss.item())
        loss.backward()
        # Per-parameter gradient-norm clipping (burn's GradientClipping::Norm(1.0)): each
        # tensor's gradient scaled by min(1, 1 / (||g|| + eps)).
        grads = [p.grad for p in params]
        norms = torch._foreach_norm(grads)
        torch._foreach_mul_(grads, [torch.clamp(1.0 / (n + 1e-6), max=1.0) for n in norms])
        opt.step()

    for siamese in (False, True):
        ts = []
        for i in range(max(args.reps, 3) + 2):
            t0 = time.perf_counter()
            step(siamese)
            if i >= 2:
                ts.append(time.perf_counter() - t0)
        s = statistics.median(ts)
        if siamese:
            print(f"training, Siamese step of 64 pairs (two passes): {64 / s:.1f} pairs/s "
                  f"= {128 / s:.0f} images/s")
            result("train_siam_pps", 64 / s)
        else:
            print(f"training, batch 64: {64 / s:.0f} samples/s")
            result("train_single_sps", 64 / s)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()
