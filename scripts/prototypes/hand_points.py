"""PROTOTYPE: the demonstrator's hand points as detector input (``keypoints.net.hand``, issue 5).

Why: Table 3's hidden keypoints (the narrow end under the hand, frames 20, 39, 58) are 4-13 cm
off, over half of the table's position error; the detector sees the tie's cloud alone, so it
cannot know where the hidden end went. The camera does see the hand that holds it: the true
hidden keypoint lies 2.8-4.1 cm from the nearest hand point in those frames (the hand's
centroid 5.6-6.5 cm). Here the hand's points (the same rule as the hand term of HFM,
:func:`tiebot.perception.hand.hand_pixels`) join the cloud with one more input feature, in
training (the rendered hand) and in the test frames, and each hand point is labelled as the
cloth surface nearest it.

Runs Table 3's Iterative chain (the initial detector near frame 0, then a warm retrain near
t-1 before each test frame t) with the pipeline's seeds, and prints the errors next to the
stored Table 3 (``reports/table3/frames.csv``).

    .venv/bin/python scripts/prototypes/hand_points.py --out /tmp/hand23 [--no-hand] [--seed 7 --threads 1] [--hand-points 256]

Measured 2026-12-18 (this 2-core box), off -> on: seed 0 0.0271 -> 0.0262 m (hidden 0.0886 ->
0.0708, in view 0.0118 -> 0.0150); seed 7 on one thread 0.0314 -> 0.0341 (hidden 0.0997 ->
0.0829, in view 0.0143 -> 0.0220). Off by default (docs/keypoints.md, "The hand as input").
``--hand-points 256`` (2026-12-21: the cloth keeps its 1024 samples, the hand's on top): seed 0
0.0300 m (in view 0.0172, hidden 0.0814), seed 7 0.0313 (0.0226, 0.0660): the cloth in view still
loses, so the density was not the cause. Not adopted. With ``--centre-cloth`` too (each cloud
centred on its cloth samples alone): seed 0 0.0359 (0.0254, 0.0780), seed 7 0.0315 (0.0226, 0.0667).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--no-hand", action="store_true", help="the same chain without the hand (the baseline draw)")
    ap.add_argument("--data", type=Path, default=Path("data"))
    ap.add_argument("--seed", type=int, help="another draw: replaces params.yaml's seed (a pair of runs with and without the hand)")
    ap.add_argument("--hand-points", type=int, default=0,
                    help="keypoints.net.hand_points: hand points sampled on top of the cloth's (0: one pool, as measured first)")
    ap.add_argument("--centre-cloth", action="store_true",
                    help="with --hand-points: centre each cloud on its cloth samples alone (the first `points`), not on all")
    ap.add_argument("--threads", type=int, help="torch threads (the draw depends on it; the pipeline's is the default)")
    a = ap.parse_args()
    if a.threads:
        import torch

        torch.set_num_threads(a.threads)
    from tiebot.config import load
    from tiebot.eval.keypoints import pose_errors
    from tiebot.eval.truth import true_shape
    from tiebot.nets.keypoint_train import load_checkpoint, save_checkpoint
    from tiebot.perception.hand import frame_hand
    from tiebot.real2sim.keypoint_retrain import KeypointTrainer
    from tiebot.stages.keypoint_table import load_test_set
    from tiebot.stages.keypoints import recording_camera

    cfg = load("params.yaml")
    if a.seed is not None:
        cfg = cfg.model_copy(update={"seed": a.seed})
    hand_on = not a.no_hand
    cfg = cfg.model_copy(update={"keypoints": cfg.keypoints.model_copy(update={"net": cfg.keypoints.net.model_copy(update={"hand": hand_on, "hand_points": a.hand_points if hand_on else 0})})})
    if a.centre_cloth:
        if not a.hand_points:
            ap.error("--centre-cloth needs --hand-points (the cloth's samples come first only then)")
        import tiebot.nets.keypoint_train as kt
        import tiebot.perception.keypoints as kd

        n_cloth, plain = cfg.keypoints.net.points, kt.centre

        def cloth_centre(points: np.ndarray) -> np.ndarray:
            return plain(points[..., :n_cloth, :])

        kt.centre = kd.centre = cloth_centre  # training batches and the detector centre alike
    d = a.data
    test = load_test_set(cfg, d / "templates", d / "demo", d / "segment")
    tpl, truth, seg = test.template, test.truth, test.segment
    hp = cfg.mesh_sequence.hfm.hand
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    with KeypointTrainer(cfg, tpl, recording_camera(truth)) as trainer:
        init_path = a.out / "initial.pt"
        if init_path.exists():
            net = load_checkpoint(init_path)[0]
        else:
            net, rep = trainer.train_near(true_shape(test.truth_template, truth, 0, tpl), seed=cfg.seed)
            save_checkpoint(init_path, net, cfg.keypoints.net, rep.provenance())
        current = net
        for i, t in enumerate(test.frames):
            path = a.out / f"iterative_{t:04d}.pt"
            if path.exists():
                current = load_checkpoint(path)[0]
            else:
                current, rep = trainer.train_near(true_shape(test.truth_template, truth, t - 1, tpl), seed=cfg.seed + 1 + i, net=current)
                save_checkpoint(path, current, cfg.keypoints.net, rep.provenance())
            hand = frame_hand(seg.calibration, seg.frames[t], hp)
            for name, det in (("Iterative", trainer.detector(current)), ("Initial", trainer.detector(net))):
                kp, out = det.predict(*test.clouds[t], hand=hand)
                err = pose_errors(kp.poses, test.truths[t])
                for k in range(5):
                    rows.append({"method": name, "frame": t, "keypoint": k, "visible": bool(test.seen[t][k]),
                                 "hand_points": len(hand[0]), **{n: float(e[k]) for n, e in err.items()}})
    df = pd.DataFrame(rows)
    df.to_csv(a.out / "frames.csv", index=False)
    stored = pd.read_csv("reports/table3/frames.csv")
    for name, part in (("this run", df), ("stored Table 3", stored[stored.method.isin(["Iterative", "Initial"])])):
        print(f"{name}:")
        print(part.groupby(["method", "visible"])[["position", "z", "x"]].mean().round(4).to_string())
        print(part.groupby("method")[["position", "z", "x"]].mean().round(4).to_string())
    print(df[df.method == "Iterative"].round(3).to_string())


if __name__ == "__main__":
    main()
