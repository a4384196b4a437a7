"""PROTOTYPE (not used by the pipeline): how well the hand term measures each demonstrator hand's
motion, frame by frame, against the demo's own hand positions (``metadata.hands``).

For frames [FIRST, LAST) of CASE: the hand pixels of frame t-1 (:func:`tiebot.perception.hand.hand_pixels`),
each given to the nearest true hand; how many pass the flow's round trip, the lift onto frame t's
depth and the 3-D step check (as :func:`tiebot.perception.hand.hand_motion` filters them); their
median measured step against the hand's true step; and the clusters ``HandMotion.hands`` makes.

    python scripts/prototypes/hand_flow_check.py knot 55 72

Found (2026-12-21): in knot-4 the pulling hand is merged with the holding one (frames 60-65), and
from frame 66 its palm is hidden behind an arm (the rendered depth at its pixel 0.66-0.76 m, the
palm's 1.10-1.14 m), so the flow keeps almost none of its points; docs/real2sim.md.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from scipy.spatial import cKDTree

from tiebot.config import load
from tiebot.io.recording import read_recording
from tiebot.perception.flow import TwoWayFlow
from tiebot.perception.hand import HandMotion, frame_camera, grey, hand_pixels, lift


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("case")
    ap.add_argument("first", type=int)
    ap.add_argument("last", type=int)
    ap.add_argument("--params", default="params.yaml")
    a = ap.parse_args()
    hp = load(a.params).mesh_sequence.hfm.hand
    seg = read_recording(f"data/segment/{a.case}.mcap")
    hands = json.loads(read_recording(f"data/demo/{a.case}.mcap").metadata["tiebot"]["hands"])
    flow = TwoWayFlow()
    print("frame: [(true hand, pixels, round trip ok, lifted, step ok, median step m, true step m)]; clusters (points)")
    for t in range(max(1, a.first), a.last):
        b, f = seg.frames[t - 1], seg.frames[t]
        cam0, cam1 = frame_camera(seg.calibration, b), frame_camera(seg.calibration, f)
        pts, rc = hand_pixels(cam0, b.depth, b.mask, np.asarray(b.points, np.float64), hp)
        true0 = np.asarray(hands[t - 1], np.float64).reshape(-1, 3)
        if len(pts) == 0 or len(true0) == 0:
            print(t, f"{len(pts)} hand pixels, {len(true0)} true hands")
            continue
        own = cKDTree(true0).query(pts)[1]
        p1, err = flow.follow(grey(b.color), grey(f.color), rc[:, ::-1].astype(np.float32))
        ok = np.isfinite(err) & (err < hp.flow_check)
        x1 = lift(cam1, p1, f.depth)
        lifted = ok & np.isfinite(x1).all(axis=1)
        step = np.where(lifted[:, None], x1 - pts, np.nan)
        good = lifted & (np.linalg.norm(np.nan_to_num(step, nan=1e9), axis=1) < hp.max_step)
        true1 = np.asarray(hands[t], np.float64).reshape(-1, 3)
        rows = []
        for h in range(len(true0)):
            s = own == h
            med = np.round(np.median(step[s & good], axis=0), 3).tolist() if (s & good).any() else None
            tstep = np.round(true1[h] - true0[h], 3).tolist() if len(true1) == len(true0) else None
            rows.append((h, int(s.sum()), int((s & ok).sum()), int((s & lifted).sum()), int((s & good).sum()), med, tstep))
        label = HandMotion(pts[good], pts[good] + step[good], np.asarray(b.points), cam0, b.depth).hands(hp.hand_gap, hp.min_points)
        print(t, rows, "clusters", np.bincount(label)[np.unique(label)].tolist() if len(label) else [],
              "per true hand at t (palm depth, rendered depth at its pixel, m; raised pixels within 8 cm):", palms(cam1, f, true1, hp))


def palms(cam, frame, hands: np.ndarray, hp) -> list:
    """For each true hand in ``frame``: the depth (m) of its palm's centre (``tiebot/render/rgbd.py``
    draws the palm 3 cm above the grasp), the rendered depth at that pixel (much less: something
    nearer the camera, an arm, hides the palm; None: outside the image), and how many hand-like
    pixels lie within 8 cm of it in x-y (``hand_pixels`` without its ``reach`` limit: is it in view)."""
    raised, _ = hand_pixels(cam, frame.depth, frame.mask, np.asarray(frame.points, np.float64), hp.model_copy(update={"reach": 1e3}))
    out = []
    for h in np.asarray(hands, np.float64):
        uv, z = cam.project(h[None] + [0.0, 0.0, 0.03])
        u, v = int(uv[0, 0]), int(uv[0, 1])
        inside = 0 <= v < frame.depth.shape[0] and 0 <= u < frame.depth.shape[1]
        near = int((np.linalg.norm(raised[:, :2] - h[:2], axis=1) < 0.08).sum())
        out.append(((round(float(z[0]), 3), round(float(frame.depth[v, u]), 3)) if inside else None, near))
    return out


if __name__ == "__main__":
    main()
