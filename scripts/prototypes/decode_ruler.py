"""PROTOTYPE, not used by the pipeline: place keypoints 1-4 by their arc length from the wide
tip, measured on the cloud (issue 5).

Why: on Table 3's frame 20 the narrow end is under the hand, and the detector slides the in-view
keypoints 1-3 along the tie towards the wide tip (keypoint 2: 3.6 cm along its own x, 0.0 across;
scripts/prototypes/hidden_extent.py: the same net on a clean render is within 2 cm everywhere,
and cutting u > 0.85 away moves keypoints 1-3 by 3, 7 and 11 cm). The wide tip itself is found
within 3-10 mm on every test frame, and the tie is all but inextensible, so keypoint k lies at
the template's arc length s_k - s_0 from it along the cloth. Here the cloud's own geodesic
distance from the decoded wide tip (scipy's Dijkstra on a k-nearest-neighbour graph of the
detector's sampled points, edges under ``--edge`` m) weights each of the top points by
exp(-(g - (s_k - s_0))^2 / 2 tau^2) times its p; keypoints with no point within 3 tau of their
arc length (hidden, or cut off by a gap) keep the pipeline's decoding. The axes are the
pipeline's.

    .venv/bin/python scripts/prototypes/decode_ruler.py models/keypoints/table3 [--taus 0.01,0.02,0.04] [--k 16]

Adopted 2026-12-18 as ``keypoints.decode.position: ruler`` (this script now sweeps the
pipeline's own functions; the figures are in docs/keypoints.md, "Hidden extent").
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from tiebot.config import load
from tiebot.eval.keypoints import pose_errors
from tiebot.nets.keypoint_train import load_checkpoint
from tiebot.perception.keypoint_ruler import ruler_positions
from tiebot.perception.keypoints import KeypointDetector
from tiebot.stages.keypoint_table import load_test_set


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dirs", nargs="+", type=Path)
    ap.add_argument("--taus", default="0.01,0.02,0.04")
    ap.add_argument("--k", type=int, default=16)
    ap.add_argument("--edge", type=float, default=0.03)
    a = ap.parse_args()
    cfg = load("params.yaml")
    test = load_test_set(cfg)
    tpl = test.template
    arc = tpl.keypoint_arclength()
    taus = [float(t) for t in a.taus.split(",")]
    rows = []
    for folder in a.dirs:
        for t in test.frames:
            f = folder / f"iterative_{t:04d}.pt"
            if not f.exists():
                continue
            net, params, _ = load_checkpoint(f)
            (pts, col), true, seen = test.clouds[t], test.truths[t], test.seen[t]
            top_decode = cfg.keypoints.decode.model_copy(update={"position": "top"})
            kp, out = KeypointDetector(net, params, top_decode, seed=cfg.seed).predict(pts, col)
            base = pose_errors(kp.poses, true)["position"]
            row = {j: dict(dir=str(folder), frame=t, k=j, seen=bool(seen[j]), top=base[j]) for j in range(5)}
            for tau in taus:
                top = max(1, int(round(cfg.keypoints.decode.top_share * len(out["points"]))))
                p, used = ruler_positions(out["points"], out["prob"], kp.poses[:, :3, 3], arc, tau, top, a.k, a.edge)
                err = np.linalg.norm(p - true[:, :3, 3], axis=1)
                for j in range(5):
                    row[j][f"tau{tau:g}"] = err[j]
                    row[j][f"used{tau:g}"] = bool(used[j])
            rows += row.values()
    df = pd.DataFrame(rows)
    cols = ["top"] + [c for c in df.columns if c.startswith("tau")]
    print(df.round(3).to_string())
    for name, part in (("all", df), ("in view", df[df.seen]), ("hidden", df[~df.seen])):
        print(f"{name} (m):")
        print(part.groupby("dir")[cols].mean().round(4).to_string())


if __name__ == "__main__":
    main()
