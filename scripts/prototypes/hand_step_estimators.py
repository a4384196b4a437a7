"""PROTOTYPE (not used by the pipeline): five estimates of a demonstrator hand's step t-1 -> t,
each against the demo's true step (``metadata.hands``, the grasp point), per hand cluster.

    python scripts/prototypes/hand_step_estimators.py knot

Per cluster of :meth:`tiebot.perception.hand.HandMotion.hands` (as the hand term clusters; the
true hand is the demo's hand nearest the cluster's median in x-y):

* ``flow_mean``: the hand term's (``hand.motion: hand``): the mean flow step of the cluster;
* ``flow_med``: the component-wise median of the same steps;
* ``icp_t``: translation-only trimmed ICP (2 cm) of frame t-1's hand points near the cluster
  onto frame t's hand points, from ``flow_mean``;
* ``icp_rigid``: Open3D point-to-point ICP (rigid), from ``flow_mean``; the step of the true
  grasp point under the fitted transform;
* ``model``: a grasp point from the rendered hand's shape (``tiebot/render/rgbd.py``: a vertical
  arm cylinder of radius 3 cm over the grasp, the palm's top 4.5 cm above it) at t minus at t-1:
  x-y the centre of a circle of radius 3 cm fitted to the arm's (blue) points, z the palm's
  (skin) 95th-percentile height minus 4.5 cm. It knows the synthetic hand's shape: a real
  demonstration would need a hand-pose estimator in its place.

Measured 2026-12-21 (session 37; step error, m, median / mean / 90th percentile over the
(frame, cluster) pairs): knot (69 pairs) flow_mean 0.0011 / 0.0071 / 0.0111, flow_med 0.0004 /
0.0060 / 0.0045, icp_t 0.0006 / 0.0075 / 0.0268, icp_rigid 0.0008 / 0.0091 / 0.0197, model
0.0003 / 0.0103 / 0.0365 (g0 - h0, the model's grasp point against the true one, 0-1 mm where a
cluster holds one whole hand). Fold: flow_mean 0.0011 / 0.0011 / 0.0017, flow_med 0.0006 /
0.0006 / 0.0009, model 0.0000 / 0.0001 / 0.0002; ring_lift: flow_mean 0.0003 / 0.0042 / 0.0126,
flow_med 0.0000 / 0.0034 / 0.0106; flip: 0.0011 / 0.0022 / 0.0024 against 0.0007 / 0.0020 / 0.0017.
Where a cluster is one hand every estimate is within about a millimetre. Per true hand (each
demo hand against the cluster of the hand point nearest it), the flow is more than 1 cm off at
knot frames 43-44, 58, 62-69: the pulling hand's 8-9 cm steps (44, 62), a stray cluster of 9 points
nearest the still hand (58), the two hands merged
into one cluster (63-65), the pulling hand behind the other's arm (66-68), so the estimator is
not the lever; identity and sight are. A tracker on the model's grasp points (the nearest
predicted x-y claims the points, a missed hand coasts on its last step; not kept) lost identity
where the two hands overlap (knot frames 57-65): summed step error 0.75-2.98 m against the flow's 0.81 m.
"""
import json
import sys
from functools import lru_cache

import numpy as np
import open3d as o3d
from scipy.optimize import least_squares
from scipy.spatial import cKDTree

from tiebot.config import load
from tiebot.io.recording import read_recording
from tiebot.perception.flow import TwoWayFlow
from tiebot.perception.hand import frame_hand, hand_motion

cfg = load("params.yaml")
hp = cfg.mesh_sequence.hfm.hand
case = sys.argv[1] if len(sys.argv) > 1 else "knot"
seg = read_recording(f"data/segment/{case}.mcap")
demo = read_recording(f"data/demo/{case}.mcap", max_frames=1)
hands = json.loads(demo.metadata["tiebot"]["hands"])
flow = TwoWayFlow()


@lru_cache(maxsize=2)
def hand_of(t):
    """Frame t's hand points and colours (each frame is frame t of one pair and t-1 of the next)."""
    return frame_hand(seg.calibration, seg.frames[t], hp)


def icp_t(src, dst, init, iters=30, trim=0.02):
    tree = cKDTree(dst)
    s = init.copy()
    for _ in range(iters):
        d, i = tree.query(src + s)
        ok = d < trim
        if ok.sum() < 5:
            break
        ds = (dst[i[ok]] - src[ok] - s).mean(axis=0)
        s = s + ds
        if np.linalg.norm(ds) < 1e-5:
            break
    return s


def icp_rigid(src, dst, init, h0):
    a, b = o3d.geometry.PointCloud(), o3d.geometry.PointCloud()
    a.points, b.points = o3d.utility.Vector3dVector(src), o3d.utility.Vector3dVector(dst)
    T0 = np.eye(4)
    T0[:3, 3] = init
    r = o3d.pipelines.registration.registration_icp(a, b, 0.02, T0, o3d.pipelines.registration.TransformationEstimationPointToPoint())
    T = r.transformation
    return T[:3, :3] @ h0 + T[:3, 3] - h0


def grasp_model(P, C):
    arm = C[:, 2] > C[:, 0]
    skin = ~arm
    if skin.sum() >= 5:
        ztop = np.percentile(P[skin, 2], 95)
        gz = ztop - 0.045
    else:
        gz = np.nan
    if arm.sum() >= 10:  # the arm's axis: a circle of known radius 0.03 m through its points
        xy = P[arm, :2]
        c = least_squares(lambda c: np.linalg.norm(xy - c, axis=1) - 0.03, xy.mean(axis=0)).x
    elif skin.sum() >= 5:
        top = skin & (P[:, 2] > ztop - 0.005)
        c = P[top, :2].mean(axis=0)
    else:
        c = np.full(2, np.nan)
    return np.r_[c, gz]


rows = []
for t in range(1, len(seg)):
    h0 = np.asarray(hands[t - 1], float).reshape(-1, 3)
    h1 = np.asarray(hands[t], float).reshape(-1, 3)
    f0, f1 = seg.frames[t - 1], seg.frames[t]
    m = hand_motion(seg.calibration, f0, f1, hp, flow)
    if not m.seen or not len(h0) or len(h0) != len(h1):
        continue
    label = m.hands(hp.hand_gap, hp.min_points)
    (P0, C0), (P1, C1) = hand_of(t - 1), hand_of(t)
    for c in np.unique(label):
        sel = label == c
        S = m.start[sel]
        k = np.argmin(np.linalg.norm(h0[:, :2] - np.median(S[:, :2], axis=0), axis=1))
        true = h1[k] - h0[k]
        step = m.end[sel] - S
        est = {"flow_mean": step.mean(0), "flow_med": np.median(step, 0)}
        # the cluster's full t-1 hand points (not only flow survivors)
        near0 = cKDTree(S).query(P0)[0] < hp.hand_gap
        src, srcC = P0[near0], C0[near0]
        est["icp_t"] = icp_t(src, P1, est["flow_mean"]) if len(P1) else est["flow_mean"]
        est["icp_rigid"] = icp_rigid(src, P1, est["flow_mean"], h0[k]) if len(P1) >= 5 else est["flow_mean"]
        g0 = grasp_model(src, srcC)
        moved = src + est["flow_mean"]
        near1 = cKDTree(moved).query(P1)[0] < hp.hand_gap if len(P1) else np.zeros(0, bool)
        g1 = grasp_model(P1[near1], C1[near1]) if near1.sum() >= 5 else np.full(3, np.nan)
        est["model"] = g1 - g0
        rows.append((t, int(c), k, len(S), float(np.linalg.norm(true)),
                     {n: float(np.linalg.norm(e - true)) for n, e in est.items()},
                     (g0 - h0[k]).round(3).tolist()))

names = ["flow_mean", "flow_med", "icp_t", "icp_rigid", "model"]
print(f"{case}: {len(rows)} (frame, cluster) pairs")
print("t c k n |true| " + " ".join(names) + "  model g0-h0")
for r in rows:
    print(r[0], r[1], r[2], r[3], f"{r[4]:.3f}", " ".join(f"{r[5][n]:.3f}" for n in names), r[6])
for n in names:
    e = np.array([r[5][n] for r in rows])
    print(f"{n:10s} median {np.nanmedian(e):.4f} mean {np.nanmean(e):.4f} p90 {np.nanpercentile(e, 90):.4f} nan {np.isnan(e).sum()}")
