"""PROTOTYPE, not used by the pipeline: top vs vote positions, and a hybrid (the vote only where
it lands off the cloud, i.e. where the keypoint is hidden), on Table 3's own Iterative
checkpoints (issue 5; needs a detector trained with keypoints.net.position_votes, as the
pipeline's are since 986c2b4, after `dvc repro keypoint_table`).

    .venv/bin/python scripts/prototypes/vote_hybrid.py

Measured 2026-12-18 (9fc353f's checkpoints, seed 0): top 0.0392, vote 0.0400 m; hybrid with
0.5 / 1 / 1.5 / 2 / 3 cm: 0.0379 / 0.0390 / 0.0379 / 0.0379 / 0.0376 m (docs/keypoints.md).
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from tiebot.config import load
from tiebot.nets.keypoint_train import load_checkpoint
from tiebot.perception.keypoints import KeypointDetector
from tiebot.stages.keypoint_table import load_test_set

from proto_common import tie_arc  # noqa: E402 (this folder is first on sys.path when run as a script)


def main() -> None:
    cfg = load("params.yaml")
    test = load_test_set(cfg)
    rows = []
    for t in test.frames:
        net, params, _ = load_checkpoint(f"models/keypoints/table3/iterative_{t:04d}.pt")
        pts, col = test.clouds[t]
        pts = np.asarray(pts, np.float64)
        true, seen = test.truths[t], test.seen[t]
        for pos in ("top", "vote"):
            det = KeypointDetector(net, params, cfg.keypoints.decode.model_copy(update={"position": pos}), seed=cfg.seed, keypoint_arc=tie_arc())
            kp, _ = det.predict(pts, col)
            off_cloud = cKDTree(pts).query(kp.poses[:, :3, 3])[0]
            err = np.linalg.norm(kp.poses[:, :3, 3] - true[:, :3, 3], axis=1)
            rows += [dict(frame=t, k=j, seen=bool(seen[j]), pos=pos, e=err[j], d=off_cloud[j]) for j in range(5)]
    df = pd.DataFrame(rows)
    wide = df.pivot_table(index=["frame", "k", "seen"], columns="pos", values=["e", "d"])
    print(wide.round(3).to_string())
    print(df.groupby("pos").e.mean().round(4).to_string())
    for dist in (0.005, 0.01, 0.015, 0.02, 0.03):
        use = wide[("d", "vote")] > dist
        mixed = np.where(use, wide[("e", "vote")], wide[("e", "top")])
        print(f"hybrid, vote where it lands > {100 * dist:.1f} cm off the cloud: {int(use.sum())} votes, {mixed.mean():.4f} m")


if __name__ == "__main__":
    main()
