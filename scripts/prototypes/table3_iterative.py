"""Table 3's Iterative row (all keypoints and those in view) from a folder of the stage's
checkpoints (`iterative_<t>.pt`), decoded with params.yaml's decoding: for a keypoint_table run
stopped before its RS row (docs/keypoints.md, "The training budget").

    python scripts/prototypes/table3_iterative.py MODELS/table3 [...]
"""
import sys
from pathlib import Path
import numpy as np
from tiebot.config import load
from tiebot.eval.keypoints import pose_errors
from tiebot.nets.keypoint_train import load_checkpoint
from tiebot.perception.keypoints import KeypointDetector
from tiebot.stages.keypoint_table import load_test_set, _detect

cfg = load(Path("params.yaml"))
test = load_test_set(cfg)
for folder in sys.argv[1:]:
    errs, vis = [], []
    for t in test.frames:
        net, _, _ = load_checkpoint(Path(folder) / f"iterative_{t:04d}.pt")
        det = KeypointDetector(net.cpu(), cfg.keypoints.net, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=test.template.keypoint_arclength())
        e = pose_errors(_detect(det, test.clouds[t], test.hands[t]), test.truths[t])
        errs.append(np.c_[e["position"], e["z"], e["x"]]); vis.append(test.seen[t])
    E, V = np.concatenate(errs), np.concatenate(vis)
    print(folder, "all", E.mean(0).round(4), "in view", E[V].mean(0).round(4))
    print("  per frame (pos, z, x):", [tuple(x.mean(0).round(3)) for x in errs])
