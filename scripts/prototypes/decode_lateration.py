"""PROTOTYPE, not used by the pipeline: place each keypoint by multilateration of its
probability field instead of the mean of its top points (issue 5).

The labels are p = exp(-d^2 / 2 sigma^2) of the geodesic distance d to the keypoint, so a
trained net's p at a point says how far the keypoint is: d = sigma sqrt(-2 ln p). Where a
hand or another layer hides one side of a keypoint, the top points lie on the other side and
their mean is pulled that way (Table 3, 9fc353f: the in-view keypoints 1-3 are off mostly
*along their own x axis*, 2-7 cm, towards the wide tip); the distances still point back to it.
The position solves min_c sum_i w_i rho(|x_i - c| - d_i) (scipy least_squares, soft L1) over the
points with p above ``--floor``, weights p (near points: the Euclidean distance is nearer the
geodesic one), started at the top-5 % mean; the axes are the pipeline's.

    .venv/bin/python scripts/prototypes/decode_lateration.py models/keypoints/table3 [more dirs]

Measured 2026-12-18 (9fc353f's checkpoints): top 0.0392 m, lateration 0.0415-0.0444 (in view
0.0246 -> 0.030-0.033, hidden 0.097 -> 0.086-0.090): the net's p is not calibrated to distance,
and the field itself is shifted (the ruler, tiebot/perception/keypoint_ruler.py, is what helps).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from tiebot.config import load
from tiebot.eval.keypoints import pose_errors
from tiebot.nets.keypoint_train import load_checkpoint
from tiebot.perception.keypoints import KeypointDetector
from tiebot.stages.keypoint_table import load_test_set

from proto_common import tie_arc  # noqa: E402 (this folder is first on sys.path when run as a script)


def laterate(points: np.ndarray, p: np.ndarray, start: np.ndarray, sigma: float, floor: float,
             power: float, scale: float) -> np.ndarray:
    """The point c whose distances to ``points`` best match those their probabilities ``p`` imply."""
    use = p > floor
    if use.sum() < 4:
        return start
    x, q = points[use], np.clip(p[use], 1e-6, 1.0)
    d = sigma * np.sqrt(-2.0 * np.log(q))
    w = np.sqrt(q ** power)

    def res(c):
        return w * (np.linalg.norm(x - c, axis=1) - d)

    return least_squares(res, start, loss="soft_l1", f_scale=scale).x


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dirs", nargs="+", type=Path)
    ap.add_argument("--floors", default="0.05,0.2,0.5")
    ap.add_argument("--powers", default="1,2")
    ap.add_argument("--scale", type=float, default=0.01)
    ap.add_argument("--sigma", type=float, default=None, help="m; default keypoints.data.sigma")
    a = ap.parse_args()
    cfg = load("params.yaml")
    sigma = a.sigma or cfg.keypoints.data.sigma
    test = load_test_set(cfg)
    variants = [(float(f), float(w)) for f in a.floors.split(",") for w in a.powers.split(",")]
    rows = []
    for folder in a.dirs:
        for t in test.frames:
            net, params, _ = load_checkpoint(folder / f"iterative_{t:04d}.pt")
            (pts, col), true, seen = test.clouds[t], test.truths[t], test.seen[t]
            kp, out = KeypointDetector(net, params, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=tie_arc()).predict(pts, col)
            base = pose_errors(kp.poses, true)
            for j in range(5):
                row = dict(dir=folder.name if folder.name != "table3" else str(folder), frame=t, k=j, seen=bool(seen[j]),
                           top=base["position"][j], z=base["z"][j], x=base["x"][j])
                for f, w in variants:
                    c = laterate(out["points"], out["prob"][:, j], kp.poses[j, :3, 3], sigma, f, w, a.scale)
                    row[f"lat{f:g}p{w:g}"] = float(np.linalg.norm(c - true[j, :3, 3]))
                rows.append(row)
    df = pd.DataFrame(rows)
    cols = ["top"] + [c for c in df.columns if c.startswith("lat")]
    print(df.round(3).to_string())
    print("all keypoints (m):")
    print(df.groupby("dir")[cols].mean().round(4).to_string())
    print("in view:")
    print(df[df.seen].groupby("dir")[cols].mean().round(4).to_string())
    print("hidden:")
    print(df[~df.seen].groupby("dir")[cols].mean().round(4).to_string())


if __name__ == "__main__":
    main()
