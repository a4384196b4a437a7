"""PROTOTYPE, not used by the pipeline: keypoint axes from the cloud's own geometry (issue 5).

Why: Table 3's in-view keypoints still miss the angle targets (z / x 8.6 / 10.8 deg in view,
45 deg on frame 58 keypoint 2) although their positions are within 1-2 cm. The net's axis votes
average what its receptive field sees, which in a knot includes other layers. Here, around each
decoded keypoint, a neighbourhood is taken *on its own layer*: the points whose cloud geodesic
distance from the wide tip (keypoint_ruler.cloud_geodesic) lies within ``--band`` of the
keypoint's own, and within ``--radius`` of it. Then:

* z: the smallest principal axis of that neighbourhood, signed to agree with the net's z (the
  net tells front from back by colour; the geometry cannot);
* x: the least-squares gradient of the geodesic distance over the neighbourhood, projected into
  the tangent plane (the arc length grows along the midline), signed to agree with the net's x.

A keypoint with fewer than ``--min-points`` neighbours keeps the net's axes.

    .venv/bin/python scripts/prototypes/decode_geometry.py models/keypoints/table3 [--band 0.015] [--radius 0.03]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from tiebot.cloth.keypoint_frames import orthonormal_frame
from tiebot.config import load
from tiebot.eval.keypoints import pose_errors
from tiebot.nets.keypoint_train import load_checkpoint
from tiebot.perception.keypoint_ruler import cloud_geodesic
from tiebot.perception.keypoints import KeypointDetector
from tiebot.stages.keypoint_table import load_test_set


def geometric_axes(points, g, pose, band, radius, min_points, x_mode):
    p = pose[:3, 3]
    gk = g[np.argmin(np.linalg.norm(points - p, axis=1))]
    near = np.linalg.norm(points - p, axis=1) < radius
    if np.isfinite(gk):
        near &= np.isfinite(g) & (np.abs(g - gk) < band)
    if near.sum() < min_points:
        return None
    q = points[near] - points[near].mean(0)
    _, _, vt = np.linalg.svd(q, full_matrices=False)
    z = vt[2] * np.sign(vt[2] @ pose[:3, 2] or 1.0)
    if x_mode == "pca":
        x = vt[0]
    else:
        if not np.isfinite(gk):
            return None
        gg = g[near] - g[near].mean()
        x, *_ = np.linalg.lstsq(q, gg, rcond=None)
    x = x - (x @ z) * z
    x = x * np.sign(x @ pose[:3, 0] or 1.0)
    return orthonormal_frame(z, x)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dirs", nargs="+", type=Path)
    ap.add_argument("--band", type=float, default=0.015)
    ap.add_argument("--radius", type=float, default=0.03)
    ap.add_argument("--min-points", type=int, default=8)
    a = ap.parse_args()
    cfg = load("params.yaml")
    test = load_test_set(cfg)
    arc = test.template.keypoint_arclength()
    dp = cfg.keypoints.decode
    rows = []
    for folder in a.dirs:
        for t in test.frames:
            f = folder / f"iterative_{t:04d}.pt"
            if not f.exists():
                continue
            net, params, _ = load_checkpoint(f)
            (pts, col), true, seen = test.clouds[t], test.truths[t], test.seen[t]
            kp, out = KeypointDetector(net, params, dp, seed=cfg.seed, keypoint_arc=arc).predict(pts, col)
            base = pose_errors(kp.poses, true)
            sp = out["points"]
            g = cloud_geodesic(sp, kp.poses[0, :3, 3], dp.ruler_neighbours, dp.ruler_edge)
            # the full cloud is denser: use it for the local fits
            gfull = cloud_geodesic(pts, kp.poses[0, :3, 3], dp.ruler_neighbours, dp.ruler_edge)
            res = {}
            for name, (cloud, gd, mode) in {"geo_s": (sp, g, "grad"), "geo_f": (pts, gfull, "grad"), "pca_f": (pts, gfull, "pca")}.items():
                poses = kp.poses.copy()
                for j in range(5):
                    r = geometric_axes(cloud, gd, kp.poses[j], a.band, a.radius, a.min_points, mode)
                    if r is not None:
                        poses[j, :3, :3] = r
                res[name] = pose_errors(poses, true)
            for j in range(5):
                row = dict(dir=folder.name, frame=t, k=j, seen=bool(seen[j]), pos=base["position"][j], z=base["z"][j], x=base["x"][j])
                for name, e in res.items():
                    row[f"z_{name}"], row[f"x_{name}"] = e["z"][j], e["x"][j]
                rows.append(row)
    df = pd.DataFrame(rows)
    print(df.round(3).to_string())
    cols = ["pos"] + [c for c in df.columns if c.startswith(("z", "x"))]
    for name, part in (("all", df), ("in view", df[df.seen]), ("hidden", df[~df.seen])):
        print(f"{name}:")
        print(part.groupby("dir")[cols].mean().round(3).to_string())


if __name__ == "__main__":
    main()
