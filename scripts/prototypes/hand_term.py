"""PROTOTYPE, not used by the pipeline: a stateful hand term for HFM, measured 2026-12-16.

Why: in `fold` (and the knot's narrow end) the hand carries a part it hides; no match and no
cloud reach it, so HFM leaves it behind (docs/real2sim.md, "Where it still fails"). Here a
vertex of Y_{t-1} is *grasped* when a hand point of frame t-1 (a non-tie pixel standing > 1.5 cm
above the table, within 15 cm of the tie) is within R_HOLD and no tie point is within SEEN of
it; a grasped vertex stays grasped until the cloud sees it again, and each frame it is pinned
and moved by the median 3-D displacement (DIS flow of the hand pixels, lifted by depth) of the
hand points within 6 cm. It rides in as extra cloud controls (monkeypatched
``tiebot.real2sim.hfm.cloud_controls``), so the topology guard covers it.

Measured (this 2-core box, w/o KP, same inputs and start meshes as Table 2 at cace494):
fold-0 0.1401 -> 0.0887 m (last frame 24.8 -> 16.2 cm); knot-2 0.0378 -> 0.0268 m.

To adopt it properly: hand pairs from the segment recording in ``FrameInput``; the grasp set
in ``estimate``'s state and in mesh_sequence's progress.json (a resumed run must restore it to
stay bit-identical); a unit test; then ``dvc repro`` of the mesh stages.

    python scripts/prototypes/hand_term.py fold fold-0 40 no_kp [start.ply] [--hand] [--save last.ply]
"""

import os
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
import tiebot.real2sim.hfm as H
from tiebot.perception.segment import frame_camera
from tiebot.perception.flow import TwoWayFlow, grey
from tiebot.perception.match import lift

HAND = {}
R_HOLD = float(os.environ.get("R_HOLD", 0.03)); SEEN = float(os.environ.get("SEEN", 0.01))
FLOW = TwoWayFlow()
STATE = {"held": np.zeros(0, np.int64), "disp": None}

def hand_pairs(seg, t):
    f0, f1 = seg.frames[t - 1], seg.frames[t]
    cam0, cam1 = frame_camera(seg.calibration, f0), frame_camera(seg.calibration, f1)
    pts, rc = cam0.backproject(f0.depth, mask=~f0.mask)
    sel = (pts[:, 2] > 0.015) & (pts[:, 2] < 0.6)
    pts, rc = pts[sel], rc[sel]
    tie0 = f0.points.astype(np.float64)
    near = cKDTree(tie0).query(pts)[0] < 0.15 if len(pts) else np.zeros(0, bool)
    pts, rc = pts[near], rc[near]
    if len(pts) < 5: return None, tie0
    px = rc[:, ::-1].astype(np.float32)
    p1, err = FLOW.follow(grey(f0.color), grey(f1.color), px)
    ok = np.isfinite(err) & (err < 1.0)
    x1 = lift(cam1, p1[ok], f1.depth)
    ok2 = np.isfinite(x1).all(axis=1)
    x0, x1 = pts[ok][ok2], x1[ok2]
    good = np.linalg.norm(x1 - x0, axis=1) < 0.15
    return ((x0[good], x1[good]) if good.sum() >= 5 else None), tie0

def prepare(seg, frames):
    for f in frames:
        if f.index > 0:
            HAND[id(f.points)] = hand_pairs(seg, f.index)

_orig = H.cloud_controls
STATS = []
LAST = {}
def cloud_controls(mesh, cloud, faces, samples, exclude=(), count=8, distance=0.02, max_displacement=0.15):
    key = id(cloud)
    pairs, pc = HAND.get(key, (None, None))
    if pc is None:
        return _orig(mesh, cloud, faces, samples, exclude, count, distance, max_displacement)
    if key not in LAST:   # first call for this frame: update the grasp state (guard redos reuse it)
        held = STATE["held"]
        unseen = cKDTree(pc).query(mesh)[0] > SEEN
        if pairs is not None:
            x0, x1 = pairs
            new = np.nonzero((cKDTree(x0).query(mesh)[0] < R_HOLD) & unseen)[0]
            held = np.union1d(held, new)
            d = np.linalg.norm(x1 - x0, axis=1)
            # the hand's motion near the held cloth: median displacement of its pairs within 5 cm
            if len(held):
                idx = cKDTree(x0).query_ball_point(mesh[held], 0.06)
                disp = np.stack([np.median(x1[i] - x0[i], axis=0) if len(i) else np.full(3, np.nan) for i in idx])
                fallback = np.median(x1 - x0, axis=0)
                disp = np.where(np.isfinite(disp), disp, fallback)
            else:
                disp = np.zeros((0, 3))
        else:
            disp = np.zeros((len(held), 3))   # hand not seen: held cloth stays where it was
        keepmask = unseen[held] if len(held) else np.zeros(0, bool)  # a held vertex seen again is let go
        STATE["held"] = held[keepmask]
        LAST[key] = (held[keepmask], disp[keepmask] if len(disp) else disp)
        STATS.append((len(held[keepmask]), round(float(np.linalg.norm(disp[keepmask], axis=1).mean()), 3) if keepmask.any() else 0))
    held, disp = LAST[key]
    held_ex = ~np.isin(held, np.asarray(exclude, np.int64))
    held, disp = held[held_ex], disp[held_ex]
    v, t = _orig(mesh, cloud, faces, samples, np.r_[np.asarray(exclude, np.int64), held], count, distance, max_displacement)
    return np.r_[held, v].astype(np.int64), np.r_[mesh[held] + disp, t]
H.cloud_controls = cloud_controls


# --- the run -------------------------------------------------------------------
from tiebot.config import load
from tiebot.io.recording import read_recording
from tiebot.io.mesh import read_ply
from tiebot.cloth.template import load_template
from tiebot.cloth.sim import ClothSim
from tiebot.eval.truth import demo_template
from tiebot.eval.mesh_error import vertex_error
from tiebot.real2sim.hfm import METHODS, estimate, surface_samples
from tiebot.stages.mesh_sequence import _inputs, hfm_params
HAND_ON = "--hand" in sys.argv
if not HAND_ON:
    H.cloud_controls = _orig
SAVE = sys.argv[sys.argv.index("--save") + 1] if "--save" in sys.argv else None
argv = [a for a in sys.argv if a != "--hand"]
if SAVE:
    argv = argv[: argv.index("--save")] + argv[argv.index("--save") + 2:]
case, key = argv[1], argv[2]; n = int(argv[3]); method = argv[4]
start_ply = argv[5] if len(argv) > 5 else f"data/mesh/{case}/align/initial.ply"
cfg = load("params.yaml"); params = hfm_params(cfg, key)
tpl = load_template(f"data/mesh/{case}/align/template.ply")
truth = read_recording(f"data/demo/{case}.mcap"); ttpl = demo_template(cfg, truth)
seg, span, frames = _inputs(cfg, key, Path("data/segment"), Path("data/match"))
frames = frames[:n]
if HAND_ON: prepare(seg, frames)
sim = ClothSim(tpl, cfg.tie_material, cfg.sim)
start = read_ply(start_ply).vertices
errs = []; ni = []; last = start
for r in estimate(sim, tpl, frames, start, METHODS[method], params, samples=surface_samples(tpl, 4000)):
    errs.append(vertex_error(r.positions, tpl, truth.frames[r.index].mesh_gt[0], ttpl)); ni.append(r.intersections)
    last = r.positions
if SAVE:
    from tiebot.io.mesh import MeshData, write_ply
    write_ply(SAVE, MeshData(last, tpl.faces))
print("hand" if HAND_ON else "no hand", method, "per-frame cm:", " ".join(f"{e*100:.1f}" for e in errs), "mean", f"{np.mean(errs):.4f}", "max int", max(ni), flush=True)
if HAND_ON:
    print("grasped vertices, mean displacement (m) per frame:", STATS)
