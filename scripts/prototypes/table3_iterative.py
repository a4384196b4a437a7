"""Table 3's rows (all keypoints and those in view) decoded from checkpoints with params.yaml's
decoding: a folder of the stage's ``iterative_<t>.pt`` (the Iterative row, for a keypoint_table
run stopped before its RS row), or one checkpoint used on every test frame (an Initial row),
optionally with the cloud size it was trained on (docs/keypoints.md, "The training budget").

    python scripts/prototypes/table3_iterative.py MODELS/table3 [CKPT.pt:2048 ...]
"""
import sys
from pathlib import Path

import numpy as np

from tiebot.config import load
from tiebot.eval.keypoints import pose_errors
from tiebot.nets.keypoint_train import load_checkpoint
from tiebot.perception.keypoints import KeypointDetector
from tiebot.stages.keypoint_table import _detect, load_test_set


def main() -> None:
    cfg = load(Path("params.yaml"))
    test = load_test_set(cfg)
    for arg in sys.argv[1:]:
        path, _, points = arg.partition(":")
        net_params = cfg.keypoints.net.model_copy(update={"points": int(points)}) if points else cfg.keypoints.net
        errs, vis = [], []
        for t in test.frames:
            ckpt = Path(path) / f"iterative_{t:04d}.pt" if Path(path).is_dir() else Path(path)
            net, _, _ = load_checkpoint(ckpt)
            det = KeypointDetector(net, net_params, cfg.keypoints.decode, seed=cfg.seed,
                                   keypoint_arc=test.template.keypoint_arclength())
            e = pose_errors(_detect(det, test.clouds[t], test.hands[t]), test.truths[t])
            errs.append(np.c_[e["position"], e["z"], e["x"]])
            vis.append(test.seen[t])
        E, V = np.concatenate(errs), np.concatenate(vis)
        print(arg, "all", E.mean(0).round(4), "in view", E[V].mean(0).round(4))
        print("  per frame (pos, z, x):", [tuple(x.mean(0).round(3)) for x in errs])


if __name__ == "__main__":
    main()
