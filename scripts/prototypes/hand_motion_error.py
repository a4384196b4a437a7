"""PROTOTYPE (not used by the pipeline): the hand term's measured motion against the demo's
true hand motion, frame by frame.

    python scripts/prototypes/hand_motion_error.py fold [--frames 26]

For each pair (t-1, t), prints the true displacement of each demo hand (recording metadata
``hands``) and the median displacement of the hand points (:func:`tiebot.perception.hand.hand_motion`)
within 6 cm of it in x-y, m. Measured 2026-12-16 on fold: within 1 mm in every frame 2-23
(frame 1: no hand in frame 0; docs/real2sim.md).
"""

import argparse
import json

import numpy as np

from tiebot.config import load
from tiebot.io.recording import read_recording
from tiebot.perception.flow import TwoWayFlow
from tiebot.perception.hand import hand_motion


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("case")
    ap.add_argument("--frames", type=int, default=10**6)
    a = ap.parse_args()
    cfg = load("params.yaml")
    seg, demo = read_recording(f"data/segment/{a.case}.mcap"), read_recording(f"data/demo/{a.case}.mcap")
    hands = json.loads(demo.metadata["tiebot"]["hands"])
    flow = TwoWayFlow()
    for t in range(1, min(len(seg), a.frames)):
        m = hand_motion(seg.calibration, seg.frames[t - 1], seg.frames[t], cfg.mesh_sequence.hfm.hand, flow)
        h0, h1 = np.array(hands[t - 1]), np.array(hands[t])
        if not m.seen or len(h0) != len(h1) or not len(h0):
            print(t, "no hand seen" if not m.seen else "hands appear or leave")
            continue
        step = m.end - m.start
        rows = []
        for k in range(len(h0)):
            near = np.linalg.norm(m.start[:, :2] - h0[k][:2], axis=1) < 0.06
            est = np.median(step[near], axis=0).round(3).tolist() if near.any() else None
            rows.append({"true": (h1[k] - h0[k]).round(3).tolist(), "measured": est, "points": int(near.sum())})
        print(t, rows)


if __name__ == "__main__":
    main()
