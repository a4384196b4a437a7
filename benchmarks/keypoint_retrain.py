"""Cost of one keypoint retrain (``KeypointTrainer.train_near``), split into its parts.

    python benchmarks/keypoint_retrain.py [--device cpu|cuda] [--clouds clouds.npz] [--save clouds.npz]

Simulates ``keypoints.data.shapes`` shapes near the flat template (batched worlds: one
launch on CUDA, ``data.workers`` processes on the CPU), renders and labels their clouds
(PyBullet, CPU), and trains ``keypoints.train.retrain_steps`` steps on them. Where PyBullet or
Open3D are missing (a bare GPU host), ``--clouds`` loads clouds saved by ``--save`` on a full
install instead, and the render time is reported as not measured. Writes
reports/benchmarks/keypoint_retrain_<device>.md. Not a test: numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
import torch

from tiebot.cloth.template import make_tie
from tiebot.config import Config
from tiebot.io.atomic import write_text
from tiebot.nets.keypoint_train import net_config, resolve_device, train
from tiebot.nets.pointnet2 import KeypointNet
from tiebot.real2sim.keypoint_data import CloudSet, ShapeMaker
from tiebot.render.camera import PinholeCamera

FIELDS = ("points", "colours", "prob", "z", "x", "poses")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--clouds", type=Path, help="labelled clouds (.npz) to train on instead of rendering")
    ap.add_argument("--save", type=Path, help="save the rendered clouds here (.npz)")
    ap.add_argument("--shapes", type=int, help="override keypoints.data.shapes")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    cfg = Config()
    kp = cfg.keypoints
    dev = resolve_device(args.device)
    count = args.shapes or kp.data.shapes
    tpl = make_tie(cfg.template.tie)
    start = tpl.vertices + [0.0, 0.0, cfg.sim.particle_radius]
    sim_device = "cuda" if dev.type == "cuda" else "cpu"
    with ShapeMaker(tpl, cfg.tie_material, cfg.sim, kp.data, device=sim_device) as maker:
        maker.make(start, min(2, count), seed=99)  # warm-up: kernel compile/load, worker start
        t0 = time.perf_counter()
        shapes = maker.make(start, count, seed=1)
        sim_s = time.perf_counter() - t0
    render_s = float("nan")
    if args.clouds:
        blob = np.load(args.clouds)
        clouds = CloudSet(*(blob[f] for f in FIELDS))
    else:
        from tiebot.real2sim.keypoint_data import render_clouds

        t0 = time.perf_counter()
        clouds = render_clouds(tpl, shapes, PinholeCamera.from_config(cfg.camera), kp.data, kp.net.points, cfg.render, seed=1)
        render_s = time.perf_counter() - t0
        if args.save:
            np.savez_compressed(args.save, **{f: getattr(clouds, f) for f in FIELDS})
    net = KeypointNet(net_config(kp.net)).to(dev)
    train(net, clouds, kp.train, 5, 0, dev, "warm-up")
    if dev.type == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    train(net, clouds, kp.train, kp.train.retrain_steps, 0, dev, "retrain")
    if dev.type == "cuda":
        torch.cuda.synchronize()
    train_s = time.perf_counter() - t0
    name = torch.cuda.get_device_name(dev) if dev.type == "cuda" else f"{platform.machine()} CPU, {torch.get_num_threads()} threads"
    total = sim_s + (0.0 if np.isnan(render_s) else render_s) + train_s
    text = "\n".join([
        f"# One keypoint retrain on {name}", "",
        f"{count} shapes near the flat tie ({tpl.num_vertices} vertices), {kp.data.views} views each, "
        f"{kp.train.retrain_steps} steps at batch {kp.train.batch} ({kp.net.points} points).", "",
        "| part | seconds |", "|---|---|",
        f"| simulate shapes ({sim_device}) | {sim_s:.1f} |",
        f"| render + label clouds (CPU) | {'not measured here' if np.isnan(render_s) else f'{render_s:.1f}'} |",
        f"| train ({dev.type}) | {train_s:.1f} |",
        f"| total | {total:.1f} |", "",
    ])
    print(text)
    write_text(args.out or Path(f"reports/benchmarks/keypoint_retrain_{dev.type}.md"), text)


if __name__ == "__main__":
    main()
