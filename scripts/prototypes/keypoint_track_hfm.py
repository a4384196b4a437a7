"""PROTOTYPE, not used by the pipeline: Table 3's tracked decoding with Y_{t-1} taken from the
HFM fit (``mesh_sequence``'s Ours meshes of the knot) instead of the true shape (issue 5).

Table 3 stands the true mesh of frame t-1 in for Real2Sim's estimate, for the retrain and for
:func:`tiebot.real2sim.keypoint_track.track_keypoints`; this measures how much of the tracked
rows' gain survives the estimate's own error. Decode only, on the stored Table 3 checkpoints.

    .venv/bin/python scripts/prototypes/keypoint_track_hfm.py [--meshes data/mesh/knot]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from tiebot.config import load
from tiebot.eval.keypoints import pose_errors
from tiebot.eval.truth import true_shape
from tiebot.io.mesh import read_ply
from tiebot.nets.keypoint_train import load_checkpoint
from tiebot.perception.flow import TwoWayFlow
from tiebot.perception.hand import hand_motion
from tiebot.perception.keypoints import KeypointDetector
from tiebot.real2sim.keypoint_track import held_sets, track_keypoints
from tiebot.stages.keypoint_table import load_test_set


def hfm_mesh(root: Path, t: int) -> np.ndarray:
    hits = sorted(root.glob(f"knot-*/ours/frame_{t:04d}.ply"))
    if not hits:
        raise FileNotFoundError(f"{root}: no Ours mesh of frame {t} (run `dvc repro mesh_sequence`)")
    return np.asarray(read_ply(hits[0]).vertices, np.float64)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--meshes", type=Path, default=Path("data/mesh/knot"))
    a = ap.parse_args()
    cfg = load("params.yaml")
    test = load_test_set(cfg)
    tpl, seg, hp = test.template, test.segment, cfg.mesh_sequence.hfm
    flow = TwoWayFlow()
    last = max(test.frames)
    motions = {t: hand_motion(seg.calibration, seg.frames[t - 1], seg.frames[t], hp.hand, flow) for t in range(1, last + 1)}
    sources = {"truth": {t: true_shape(test.truth_template, test.truth, t, tpl) for t in range(last)},
               "hfm": {t: hfm_mesh(a.meshes, t) for t in range(1, last)}}
    sources["hfm"][0] = sources["truth"][0]  # frame 0 is the alignment's; only the tracked frames matter
    after = {src: held_sets([shapes[u - 1] for u in range(1, last)], [motions[u] for u in range(1, last)], hp)
             for src, shapes in sources.items()}  # after[src][t - 2]: what the hand holds after frame t-1
    rows = []
    for name, ckpt in (("Iterative", None), ("RS", "rs.pt"), ("Initial", "../initial.pt")):
        for t in test.frames:
            net, params, _ = load_checkpoint(Path("models/keypoints/table3") / (ckpt or f"iterative_{t:04d}.pt"))
            det = KeypointDetector(net, params, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=tpl.keypoint_arclength())
            kp, _ = det.predict(*test.clouds[t])
            row = {k: dict(method=name, frame=t, keypoint=k, seen=bool(test.seen[t][k])) for k in range(5)}
            for k, e in enumerate(pose_errors(kp.poses, test.truths[t])["position"]):
                row[k]["detected"] = e
            for src, shapes in sources.items():
                held = after[src][t - 2] if t >= 2 else None
                tr = track_keypoints(kp.poses, shapes[t - 1], tpl, test.clouds[t][0], motions[t], hp, held)
                err = pose_errors(tr.poses, test.truths[t])
                for k in range(5):
                    row[k] |= {f"{src}": err["position"][k], f"{src}_z": err["z"][k], f"{src}_x": err["x"][k], f"{src}_source": tr.source[k]}
            rows += row.values()
    df = pd.DataFrame(rows)
    pd.set_option("display.width", 220)
    print(df[df.method == "Iterative"].round(4).to_string())
    cols = ["detected", "truth", "truth_z", "truth_x", "hfm", "hfm_z", "hfm_x"]
    print(df.groupby("method")[cols].mean().round(4).to_string())


if __name__ == "__main__":
    main()
