"""PROTOTYPE, not used by the pipeline: do Table 3's detectors place keypoints by the cloth's
visible extent? (issue 5)

For each test frame t, the true shape of t (carried to the template) is rendered clean (no
hand, front up, ``--views`` jittered cameras) and decoded by ``<dir>/iterative_<t>.pt`` three
ways: the whole cloud; the cloud without the narrow end (u > ``--cut``); and only the points
near the template vertices the demo's segmented cloud of t sees (within 1 cm), i.e. the demo's
occlusion on a clean render. Position errors (m) per keypoint, mean over the views.

    .venv/bin/python scripts/prototypes/hidden_extent.py models/keypoints/table3

Measured 2026-12-18 (9fc353f's Table 3 checkpoints; keypoints 0-4, mean of 3 views, m):
frame 20 whole 0.008 / 0.007 / 0.011 / 0.016 / 0.009, u > 0.85 cut 0.008 / 0.031 / 0.070 /
0.109 / 0.189, the demo's occlusion 0.007 / 0.019 / 0.047 / 0.053 / 0.074; frame 58 whole
0.002 / 0.007 / 0.017 / 0.016 / 0.013, the demo's occlusion 0.003 / 0.050 / 0.042 / 0.049 /
0.107. The in-view keypoints of the demo's clouds are off along their own x axis, towards the
wide tip (frame 20 keypoint 2: -0.036 m along x, 0.000 across): the net compresses the keypoints
onto the cloth it sees (docs/keypoints.md, "Hidden extent").
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from tiebot.config import load
from tiebot.eval.keypoints import pose_errors
from tiebot.eval.truth import true_shape
from tiebot.nets.keypoint_train import load_checkpoint
from tiebot.perception.keypoints import KeypointDetector
from tiebot.real2sim.keypoint_data import Shapes, render_clouds
from tiebot.stages.keypoint_table import load_test_set
from tiebot.stages.keypoints import recording_camera

from proto_common import tie_arc  # noqa: E402 (this folder is first on sys.path when run as a script)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dir", type=Path)
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument("--cut", type=float, default=0.85)
    a = ap.parse_args()
    cfg = load("params.yaml")
    test = load_test_set(cfg)
    tpl, truth = test.template, test.truth
    params = cfg.keypoints.data.model_copy(update={"occlude_share": 0.0, "side_swap": 0.0, "hide_share": 0.0, "views": a.views})
    means = {}
    for t in test.frames:
        net, net_params, _ = load_checkpoint(a.dir / f"iterative_{t:04d}.pt")
        det = KeypointDetector(net, net_params, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=tie_arc())
        shape = true_shape(test.truth_template, truth, t, tpl)
        clouds = render_clouds(tpl, Shapes(shape[None], np.full((1, 1, 3), np.nan)), recording_camera(truth), params, 4096, cfg.render, seed=5)
        seen = cKDTree(test.clouds[t][0]).query(shape)[0] < 0.01
        vert = cKDTree(shape)
        errs = {"whole": [], f"u > {a.cut} cut": [], "demo's occlusion": []}
        for pts, col, true in zip(clouds.points.astype(np.float64), clouds.colours, clouds.poses):
            vi = vert.query(pts)[1]
            for name, keep in zip(errs, (np.ones(len(pts), bool), tpl.uv[vi, 0] <= a.cut, seen[vi])):
                errs[name].append(pose_errors(det.predict(pts[keep], col[keep])[0].poses, true)["position"])
        for name, e in errs.items():
            e = np.mean(e, axis=0)
            means.setdefault(name, []).append(e)
            print(f"frame {t} {name:>18}: " + " / ".join(f"{v:.3f}" for v in e) + f"  (mean {e.mean():.4f})")
    for name, e in means.items():
        print(f"all frames {name:>18}: mean {np.mean(e):.4f} m")


if __name__ == "__main__":
    main()
