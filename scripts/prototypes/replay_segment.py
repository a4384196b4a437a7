"""PROTOTYPE (not used by the pipeline): replay one segment of one method from its stored start
(the previous segment's last mesh and grasp, or the alignment), with an optional variant of the
HFM loop, and compare the per-frame error with the stored run's. No retrain (Table 2's runs
never retrained: frames.csv).

    python scripts/prototypes/replay_segment.py fold-0 --method ours [--variant guard_keeps_hand]

Variants:
    guard_keeps_hand: the topology guard never drops the hand's controls (it drops the cloud
        controls near the new intersections, or all of them, as before).
    hand_near_only: a held vertex is let go once no hand point is within ``motion_radius``
        (also when the hand is not seen), instead of staying pinned or following the whole
        hand's median motion.
    hand_unseen_release: as hand_near_only, only in frames with no hand in view (the
        pipeline's behaviour since 5a1c802, so now the same as no variant).
    hand_far_release: as hand_near_only, only in frames with the hand in view.
    hand_new_grasps: a vertex is newly held only if the cloud saw it the frame before (it just
        went out of sight by the hand); one long unseen is where the estimate is wrong, and
        holding it would pin it there.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def logger(path: Path | None):
    """``log(msg)``: print, and append to ``path`` if given."""
    def log(msg: str) -> None:
        print(msg, flush=True)
        if path:
            with open(path, "a") as fh:
                fh.write(msg + "\n")
    return log


def segment_start(key: str, method: str) -> dict:
    """What a replay of segment ``key`` for ``method`` starts from, as Table 2's run did: the
    config, template, truth, the segment's inputs, and the previous segment's last mesh and grasp
    and its detector (``detector``, a checkpoint path)."""
    from tiebot.cloth.template import load_template
    from tiebot.config import load
    from tiebot.eval.truth import demo_template
    from tiebot.io.recording import read_recording
    from tiebot.stages.mesh_sequence import _inputs, _load_mesh, hfm_params

    cfg = load("params.yaml")
    spec = cfg.mesh_sequence.segments[key]
    case_dir = Path("data/mesh") / spec.case
    tpl = load_template(case_dir / "align" / "template.ply")
    truth = read_recording(f"data/demo/{spec.case}.mcap")
    seg, _, frames = _inputs(cfg, key, Path("data/segment"), Path("data/match"))
    prev_dir = case_dir / ("align" if spec.index == 0 else f"{spec.prev}/{method}")
    return {"cfg": cfg, "spec": spec, "params": hfm_params(cfg, key), "tpl": tpl, "truth": truth, "ttpl": demo_template(cfg, truth),
            "seg": seg, "frames": frames,
            "start": _load_mesh(prev_dir / ("initial.ply" if spec.index == 0 else "last.ply"), tpl),
            "held": json.loads((prev_dir / "held.json").read_text()) if spec.index else [],
            "detector": Path("models/keypoints/initial.pt") if spec.index == 0 else prev_dir / "detector.pt"}


def stored_errors(case: str, frames):
    """Table 2's per-frame errors (m) of every method on ``frames`` of ``case`` (frame x method)."""
    import pandas as pd

    old = pd.read_csv("reports/table2/frames.csv")
    return old[old.case == case].pivot(index="frame", columns="method", values="error_m").loc[frames]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("key")
    ap.add_argument("--method", default="ours")
    ap.add_argument("--variant", default="")
    ap.add_argument("--log", type=Path, default=None)
    a = ap.parse_args()

    import pandas as pd

    from tiebot.cloth.sim import ClothSim
    from tiebot.eval.mesh_error import same_crossings, vertex_error
    from tiebot.nets.keypoint_train import load_checkpoint
    from tiebot.perception.keypoints import KeypointDetector
    from tiebot.real2sim import hfm

    if a.variant == "guard_keeps_hand":
        step = hfm.hfm_step

        def hfm_step(sim, tpl, previous, matches, keypoints, switches, params, cloud=None, samples=None, cloud_drop=(), hand=None):
            if hand is not None and len(cloud_drop):
                cloud_drop = np.setdiff1d(np.asarray(cloud_drop, np.int64), np.asarray(hand[0], np.int64))
            return step(sim, tpl, previous, matches, keypoints, switches, params, cloud, samples, cloud_drop, hand)

        hfm.hfm_step = hfm_step
        replace = hfm.replace

        def keep_hand(sw, **kw):  # the guard's "cloud dropped" fallback: keep the hand on
            kw.pop("use_hand", None)
            return replace(sw, **kw)

        hfm.replace = keep_hand
    elif a.variant in ("hand_near_only", "hand_unseen_release", "hand_far_release"):
        from scipy.spatial import cKDTree

        grasp = hfm.hand_grasp

        def hand_grasp(mesh, motion, held, params):
            held, targets = grasp(mesh, motion, held, params)
            if not len(held):
                return held, targets
            if not motion.seen:
                return (held, targets) if a.variant == "hand_far_release" else (held[:0], targets[:0])
            if a.variant == "hand_unseen_release":
                return held, targets
            near = cKDTree(motion.start).query(mesh[held])[0] < params.motion_radius
            return held[near], targets[near]

        hfm.hand_grasp = hand_grasp
    elif a.variant == "hand_new_grasps":
        from scipy.spatial import cKDTree

        grasp = hfm.hand_grasp
        state = {"seen": None}

        def hand_grasp(mesh, motion, held, params):
            held = np.asarray(held, np.int64)
            seen = cKDTree(motion.cloth).query(mesh)[0] <= params.seen_distance if len(motion.cloth) else np.zeros(len(mesh), bool)
            new, targets = grasp(mesh, motion, held, params)
            if state["seen"] is not None:
                keep = np.isin(new, held) | state["seen"][new]
                new, targets = new[keep], targets[keep]
            state["seen"] = seen
            return new, targets

        hfm.hand_grasp = hand_grasp
    elif a.variant:
        raise SystemExit(f"unknown variant {a.variant!r}")

    log = logger(a.log)
    st = segment_start(a.key, a.method)
    cfg, spec, params, tpl, truth, ttpl, frames, start, held = (
        st[k] for k in ("cfg", "spec", "params", "tpl", "truth", "ttpl", "frames", "start", "held"))
    detect = None
    if hfm.METHODS[a.method].use_keypoints:
        net, _, _ = load_checkpoint(st["detector"])
        det = KeypointDetector(net, cfg.keypoints.net, cfg.keypoints.decode, seed=cfg.seed)

        def detect(points, colours):
            return det.predict(points, colours)[0].poses

    sim = ClothSim(tpl, cfg.tie_material, cfg.sim, device=cfg.device)
    samples = hfm.surface_samples(tpl, 4000, seed=cfg.seed)
    rows = []
    for f, r in zip(frames, hfm.estimate(sim, tpl, frames, start, hfm.METHODS[a.method], params, detect=detect,
                                          samples=samples, held=held)):
        gt = truth.frames[f.index].mesh_gt[0]
        rows.append({"frame": f.index, "error_m": vertex_error(r.positions, tpl, gt, ttpl), "gauss_ok": same_crossings(r.positions, tpl, gt, ttpl),
                     "guard": r.extra["guard"], "held": len(r.extra["held"]), "intersections": r.intersections})
    new = pd.DataFrame(rows).set_index("frame")
    old = stored_errors(spec.case, new.index)
    log(f"RESULT {a.key} {a.method} variant={a.variant or 'none'}: error mean {new.error_m.mean():.4f} m (stored {old[a.method].mean():.4f}; "
        f"no_kp {old['no_kp'].mean():.4f}, no_lf {old['no_lf'].mean():.4f}); last frame {new.error_m.iloc[-1]:.4f} "
        f"(stored {old[a.method].iloc[-1]:.4f}); Gauss {100 * new.gauss_ok.mean():.0f} %; max intersections {new.intersections.max()}")
    log("RESULT per frame (frame, new, stored, held, guard): " + str([(int(i), round(float(e), 3), round(float(o), 3), int(h), g)
                                                                      for i, e, o, h, g in zip(new.index, new.error_m, old[a.method], new.held, new.guard)]))


if __name__ == "__main__":
    main()
