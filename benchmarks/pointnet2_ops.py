"""PointNet++ sampling and grouping: naive loops against the vectorised ops, and a training step.

    python benchmarks/pointnet2_ops.py [--repeats 5] [--device cpu|cuda]

For 1024–4096 points (batch 24, 256 centres, 16 neighbours) it times farthest-point sampling
(a per-cloud torch loop, the batched torch loop, fpsample on the CPU) and ball query (a loop
over centres against one cdist + topk), then one training step of the default network at
batch 24. Medians over repeats; ratios are within one run. Writes
reports/benchmarks/pointnet2_<device>.md. Not a test: numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
import torch

from tiebot.config import KeypointNetParams
from tiebot.io.atomic import write_text
from tiebot.nets.keypoint_train import net_config
from tiebot.nets.pointnet2 import KeypointNet, ball_query, farthest_point_sample, farthest_point_sample_torch


def _median(fn, repeats: int, device: torch.device) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        if device.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def fps_per_cloud(xyz: torch.Tensor, npoint: int) -> torch.Tensor:
    """The textbook version: one cloud at a time."""
    return torch.cat([farthest_point_sample_torch(xyz[b : b + 1], npoint) for b in range(len(xyz))])


def ball_query_loop(radius: float, nsample: int, xyz: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """The textbook version: one centre at a time, first ``nsample`` hits in index order."""
    B, S, _ = centres.shape
    out = torch.zeros(B, S, nsample, dtype=torch.long, device=xyz.device)
    for b in range(B):
        for s in range(S):
            hits = torch.nonzero(((xyz[b] - centres[b, s]) ** 2).sum(-1) <= radius**2).flatten()[:nsample]
            out[b, s, : len(hits)] = hits
            out[b, s, len(hits) :] = hits[0] if len(hits) else 0
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    dev = torch.device(args.device)
    g = torch.Generator().manual_seed(0)
    rows = ["| points | FPS per-cloud loop (ms) | FPS batched torch (ms) | FPS fpsample (ms) | ball query loop (ms) | ball query vectorised (ms) | speed-up FPS | speed-up ball query |",
            "|---|---|---|---|---|---|---|---|"]
    for n in (1024, 2048, 4096):
        xyz = (torch.rand(24, n, 3, generator=g) * 1.5).to(dev)
        centres = xyz[:, :256]
        loop = _median(lambda: fps_per_cloud(xyz, 256), args.repeats, dev)
        batched = _median(lambda: farthest_point_sample_torch(xyz, 256), args.repeats, dev)
        used = _median(lambda: farthest_point_sample(xyz, 256), args.repeats, dev) if dev.type == "cpu" else float("nan")
        bq_loop = _median(lambda: ball_query_loop(0.05, 16, xyz, centres), max(1, args.repeats // 2), dev)
        bq = _median(lambda: ball_query(0.05, 16, xyz, centres), args.repeats, dev)
        best = min(batched, used) if dev.type == "cpu" else batched
        rows.append(f"| {n} | {1e3 * loop:.1f} | {1e3 * batched:.1f} | {1e3 * used:.1f} | {1e3 * bq_loop:.1f} | {1e3 * bq:.2f} | {loop / best:.1f}x | {bq_loop / bq:.0f}x |")
    net = KeypointNet(net_config(KeypointNetParams())).to(dev)
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    xyz, rgb = torch.rand(24, 1024, 3).to(dev), torch.rand(24, 1024, 3).to(dev)

    def step():
        out = net(xyz, rgb)
        loss = out.prob.square().mean() + out.normal.abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    step_s = _median(step, args.repeats, dev)
    name = torch.cuda.get_device_name(dev) if dev.type == "cuda" else f"{platform.processor() or platform.machine()} CPU, {torch.get_num_threads()} threads"
    text = "\n".join(
        [f"# PointNet++ ops on {name}", "", "Batch 24, 256 centres, 16 neighbours within 5 cm; medians over "
         f"{args.repeats} repeats. Speed-ups: the per-cloud / per-centre loop over the op the network uses.", "", *rows, "",
         f"Training step of the default network (1024 points, batch 24, forward + backward + Adam): **{step_s:.3f} s**", ""]
    )
    print(text)
    write_text(args.out or Path(f"reports/benchmarks/pointnet2_{dev.type}.md"), text)


if __name__ == "__main__":
    main()
