"""PROTOTYPE, not used by the pipeline: test-time augmentation (TTA) of the keypoint detector on
Table 3's own checkpoints and test clouds (issue 5).

Why: Table 3's z and x errors move by 5-7 deg between training draws of the same code (seeds,
even torch's thread count; docs/keypoints.md), and they sit on a few keypoints (the hidden tip,
the knot's keypoint 2) whose top points disagree. Decoding one cloud several ways and pooling
the answers costs only inference: does it steady them?

Each test frame's cloud is decoded ``--k`` times: turned about the vertical through its
horizontal centroid by yaws spread over +-``--yaw`` rad (the training augmentation's range) and/or
farthest-point sampled from another random start; each answer is turned back; positions are
pooled by the median, axes by the mean of z and x (then made orthonormal). ``single`` is the
pipeline's own decoding (yaw 0, first point first).

    .venv/bin/python scripts/prototypes/decode_tta.py [--models models/keypoints/table3] [--k 9]

Needs ``dvc repro keypoint_table`` (its ``iterative_<frame>.pt``) and the segment recordings.

Measured 2026-12-18 (986c2b4's checkpoints, decoding ``position: vote``, --k 9): single 0.0400 m /
15.40 / 13.58 deg; yaws, mean 0.0361 / 14.75 / 13.17; random starts, median 0.0366 / 16.58 /
13.57; both, mean 0.0353 / 16.33 / 13.19. One draw: not adopted (docs/keypoints.md).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from tiebot.cloth.keypoint_frames import orthonormal_frame
from tiebot.config import load
from tiebot.eval.keypoints import pose_errors
from tiebot.nets.keypoint_train import centre, load_checkpoint
from tiebot.perception.keypoints import KeypointDetector, sample_cloud
from tiebot.stages.keypoint_table import load_test_set

from proto_common import tie_arc  # noqa: E402 (this folder is first on sys.path when run as a script)


class _Resampled(KeypointDetector):
    """The pipeline's detector, sampling its points from a random start drawn from ``seed``."""

    def sample(self, points, hand=None):  # the pipeline's nets take no hand
        return sample_cloud(points, self.net_params.points, np.random.default_rng(self.seed), random_start=True)


def decode_once(net, params, dec, pts, col, yaw, seed):
    """(5, 4, 4) poses of the cloud turned by ``yaw`` (and sampled from start ``seed``, or the
    pipeline's first point when None), turned back."""
    c = centre(pts)
    R = Rotation.from_rotvec([0.0, 0.0, yaw]).as_matrix()
    det = KeypointDetector(net, params, dec, keypoint_arc=tie_arc()) if seed is None else _Resampled(net, params, dec, seed=seed, keypoint_arc=tie_arc())
    kp, _ = det.predict((pts - c) @ R.T + c, col)
    poses = kp.poses.copy()
    poses[:, :3, 3] = (poses[:, :3, 3] - c) @ R + c
    poses[:, :3, :3] = R.T @ poses[:, :3, :3]
    return poses


def pool(poses: np.ndarray, position: str) -> np.ndarray:
    """(A, 5, 4, 4) answers -> (5, 4, 4): median or mean position, mean axes made orthonormal."""
    out = np.tile(np.eye(4), (poses.shape[1], 1, 1))
    out[:, :3, 3] = np.median(poses[:, :, :3, 3], axis=0) if position == "median" else poses[:, :, :3, 3].mean(0)
    out[:, :3, :3] = orthonormal_frame(poses[:, :, :3, 2].mean(0), poses[:, :, :3, 0].mean(0))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", type=Path, default=Path("models/keypoints/table3"))
    ap.add_argument("--k", type=int, default=9, help="answers pooled per frame")
    ap.add_argument("--yaw", type=float, default=0.3, help="rad: the yaws span +- this")
    ap.add_argument("--out", type=Path, default=Path("/tmp/decode_tta.csv"))
    a = ap.parse_args()
    cfg = load("params.yaml")
    test = load_test_set(cfg)
    yaws = np.linspace(-a.yaw, a.yaw, a.k)
    rows = []
    for t in test.frames:
        pts, col = test.clouds[t]
        pts = np.asarray(pts, np.float64)
        true, seen = test.truths[t], test.seen[t]
        net, params, _ = load_checkpoint(a.models / f"iterative_{t:04d}.pt")
        dec = cfg.keypoints.decode
        single = decode_once(net, params, dec, pts, col, 0.0, None)
        by_yaw = np.stack([decode_once(net, params, dec, pts, col, y, None) for y in yaws])
        by_seed = np.stack([decode_once(net, params, dec, pts, col, 0.0, cfg.seed + i) for i in range(a.k)])
        both = np.stack([decode_once(net, params, dec, pts, col, y, cfg.seed + i) for i, y in enumerate(yaws)])
        variants = {"single": single, "yaw_median": pool(by_yaw, "median"), "yaw_mean": pool(by_yaw, "mean"),
                    "start_median": pool(by_seed, "median"), "both_median": pool(both, "median"), "both_mean": pool(both, "mean")}
        for name, poses in variants.items():
            err = pose_errors(poses, true)
            rows += [dict(frame=t, keypoint=k, visible=bool(seen[k]), decode=name, **{n: float(e[k]) for n, e in err.items()}) for k in range(5)]
        print(f"frame {t} done", flush=True)
    df = pd.DataFrame(rows)
    df.to_csv(a.out, index=False)
    print(df.groupby("decode")[["position", "z", "x"]].mean().round(4).to_string())
    print("in view:")
    print(df[df.visible].groupby("decode")[["position", "z", "x"]].mean().round(4).to_string())


if __name__ == "__main__":
    main()
