"""PROTOTYPE (not used by the pipeline): where the optical flow loses the demonstrator's hand.

    python scripts/prototypes/hand_flow_census.py census knot     # per frame: each hand of t-1, the share the flow keeps
    python scripts/prototypes/hand_flow_census.py tip 0.2         # the knot tip's hand step against the truth, track_share off / on

Measured 2026-12-22 (session 43, docs/real2sim.md "The flow loses the fast gripper"): the
knot's tip gripper at frames 43-44 keeps 3 % and 0 % of its points; with track_share 0.2 its
step error goes 0.021 -> 0.003 and 0.083 -> 0.005 m.
"""

from __future__ import annotations

import sys

import numpy as np
from scipy.spatial import cKDTree

from tiebot.config import load
from tiebot.eval.truth import demo_template
from tiebot.io.recording import read_recording
from tiebot.perception.flow import TwoWayFlow
from tiebot.perception.hand import hand_motion, hand_pixels, point_clusters
from tiebot.render.camera import frame_camera


def census(case: str) -> None:
    cfg = load("params.yaml")
    hp = cfg.mesh_sequence.hfm.hand
    seg = read_recording(f"data/segment/{case}.mcap")
    flow = TwoWayFlow()
    for t in range(1, len(seg.frames)):
        b, a = seg.frames[t - 1], seg.frames[t]
        pts, _ = hand_pixels(frame_camera(seg.calibration, b), b.depth, b.mask, np.asarray(b.points), hp)
        if len(pts) < hp.min_points:
            continue
        lab = point_clusters(pts, hp.hand_gap)
        m = hand_motion(seg.calibration, b, a, hp, flow)
        kept = cKDTree(m.start).query(pts)[0] < 1e-9 if m.seen else np.zeros(len(pts), bool)
        hands = [f"n={int((lab == c).sum())} at {np.round(pts[lab == c].mean(0), 2)} kept {kept[lab == c].mean():.2f}"
                 for c in np.unique(lab) if (lab == c).sum() >= 50]
        print(f"frame {t}: " + " | ".join(hands))


def tip(share: float, frames=(39, 40, 43, 44, 45, 48, 57, 61, 62, 67, 68, 70)) -> None:
    cfg = load("params.yaml")
    hp = cfg.mesh_sequence.hfm.hand
    on = hp.model_copy(update={"track_share": share})
    seg, truth = read_recording("data/segment/knot.mcap"), read_recording("data/demo/knot.mcap")
    uv = np.asarray(demo_template(cfg, truth).uv)
    tip_v = np.nonzero(uv[:, 0] > uv[:, 0].max() - 0.03)[0]
    flow = TwoWayFlow()
    for t in frames:
        tip0, tip1 = truth.frames[t - 1].mesh_gt[0][tip_v].mean(0), truth.frames[t].mesh_gt[0][tip_v].mean(0)
        row = [f"frame {t}: true tip step {np.linalg.norm(tip1 - tip0):.3f} m"]
        for name, p in (("off", hp), ("on", on)):
            m = hand_motion(seg.calibration, seg.frames[t - 1], seg.frames[t], p, flow)
            if not m.seen:
                row.append(f"{name}: no hand")
                continue
            lab = m.hands(hp.hand_gap, hp.min_points)
            step = (m.end - m.start)[lab == lab[cKDTree(m.start).query(tip0)[1]]].mean(0)
            row.append(f"{name}: {len(m.start)} points, tip hand step {np.linalg.norm(step):.3f}, error {np.linalg.norm(tip0 + step - tip1):.3f}")
        print(" | ".join(row))


if __name__ == "__main__":
    census(sys.argv[2]) if sys.argv[1] == "census" else tip(float(sys.argv[2]))
