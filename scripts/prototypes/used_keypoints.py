"""PROTOTYPE (a diagnostic, not used by the pipeline): how good are the detections HFM *uses*?

Table 3 scores all five keypoints of a few frames; HFM uses, per frame, only the detections
that survive its gate (no match takes the keypoint's region on Y_{t-1}) and its jump limit
(``keypoint_max_jump`` from Y_{t-1}). This replays that selection on a finished
``mesh_sequence`` run (the stored meshes Y_{t-1}, the segment's start detector, the stored
matches) and scores the used detections against the truth, beside the same keypoints of
Y_{t-1} (what the fit would have had without them). The topology guard may still drop some
of them later; frames.csv's ``guard`` column says where.

    python scripts/prototypes/used_keypoints.py knot-2 [ours|no_fm|no_lf]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def main() -> None:
    from tiebot.cloth.keypoint_frames import keypoint_poses
    from tiebot.cloth.template import load_template
    from tiebot.config import load
    from tiebot.eval.keypoints import pose_errors, true_keypoint_poses
    from tiebot.eval.truth import demo_template
    from tiebot.io.recording import read_recording
    from tiebot.nets.keypoint_train import load_checkpoint
    from tiebot.perception.keypoints import KeypointDetector
    from tiebot.real2sim.hfm import gate_keypoints, seen_vertices
    from tiebot.stages.mesh_sequence import _inputs, _load_mesh, hfm_params

    key, method = sys.argv[1], (sys.argv[2] if len(sys.argv) > 2 else "ours")
    cfg = load("params.yaml")
    spec, params = cfg.mesh_sequence.segments[key], hfm_params(cfg, key)
    case_dir = Path("data/mesh") / spec.case
    tpl = load_template(case_dir / "align" / "template.ply")
    truth = read_recording(f"data/demo/{spec.case}.mcap")
    ttpl = demo_template(cfg, truth)
    _, span, frames = _inputs(cfg, key, Path("data/segment"), Path("data/match"))
    # Ours never retrained in Table 2's run (frames.csv); a retrained segment would need the
    # detector of each frame, which is not stored.
    ckpt = Path("models/keypoints/initial.pt") if spec.index == 0 else case_dir / spec.prev / method / "detector.pt"
    net, npar, _ = load_checkpoint(ckpt)
    det = KeypointDetector(net, npar, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=tpl.keypoint_arclength())
    start = case_dir / "align" / "initial.ply" if spec.index == 0 else case_dir / spec.prev / method / "last.ply"
    used_err, prior_err, all_err, counts = [], [], [], []
    reasons, per_keypoint = {}, {}
    for f in frames:
        prev = _load_mesh(start if f.index == span.start else case_dir / key / method / f"frame_{f.index - 1:04d}.ply", tpl)
        decoded = det.predict(f.points, f.colours)[0]
        kp = decoded.poses
        true = true_keypoint_poses(ttpl, truth.frames[f.index].mesh_gt[0], tpl.uv[tpl.keypoints])
        if METHOD_USES_MATCHES[method]:  # each gate alone, to tell which took each detection (the first that applies)
            taken = np.isfinite(gate_keypoints(prev, tpl, kp, f.matches, params)).all(axis=(1, 2))
            seen_all = np.isfinite(gate_keypoints(prev, tpl, kp, None, params, f.points)).all(axis=(1, 2))
        else:
            taken = seen_all = np.ones(len(kp), bool)
        jump_ok = np.linalg.norm(kp[:, :3, 3] - prev[tpl.keypoints], axis=1) <= params.keypoint_max_jump
        for k in range(len(kp)):
            why = "match" if not taken[k] else "unseen" if not seen_all[k] else "jump" if not jump_ok[k] else "used"
            reasons[why] = reasons.get(why, 0) + 1
            per_keypoint.setdefault(k, {}).setdefault(why, 0)
            per_keypoint[k][why] += 1
        ok = taken & seen_all & jump_ok  # gate_keypoints with both gates is NaN where either one is
        e, e_prior = pose_errors(kp, true), pose_errors(keypoint_poses(prev, tpl.faces, tpl.uv, tpl.keypoints), true)
        all_err.append(e["position"])
        counts.append(int(ok.sum()))
        near_cloud = seen_vertices(prev, f.points, params.hand.seen_distance)  # Y_(t-1)'s vertices that X_t sees (as the gate)
        for k in np.nonzero(ok)[0]:
            region = tpl.grasp_region(int(tpl.keypoints[k]), params.keypoint_radius)
            used_err.append((f.index, k, e["position"][k], e["z"][k], e["x"][k], decoded.scores[k], near_cloud[region].mean()))
            prior_err.append((e_prior["position"][k], e_prior["z"][k], e_prior["x"][k]))
    u, p = np.array(used_err).reshape(-1, 7), np.array(prior_err).reshape(-1, 3)
    print(f"RESULT {key} {method}: {len(frames)} frames, detections used {len(u)} of {5 * len(frames)} "
          f"(per frame {counts}); all detections' position error mean {np.concatenate(all_err).mean():.4f} m")
    print(f"RESULT gates (first that drops each detection; the topology guard may drop used ones later): {reasons}; "
          f"per keypoint {per_keypoint}")
    if len(u):
        better = (u[:, 2] < p[:, 0]).mean()
        print(f"RESULT used detections: position mean {u[:, 2].mean():.4f} / median {np.median(u[:, 2]):.4f} m, "
              f"z {u[:, 3].mean():.1f} deg, x {u[:, 4].mean():.1f} deg | Y_(t-1)'s own keypoints there: position mean "
              f"{p[:, 0].mean():.4f} / median {np.median(p[:, 0]):.4f} m, z {p[:, 1].mean():.1f}, x {p[:, 2].mean():.1f} | "
              f"detection nearer the truth than Y_(t-1) in {100 * better:.0f} %")
        print("RESULT per used detection (frame, keypoint, pos m, detected - prior m, score, seen share of the region in X_t):",
              [(int(a), int(b), round(float(c), 3), round(float(c - q), 3), round(float(sc), 3), round(float(sn), 2))
               for (a, b, c, _, _, sc, sn), (q, _, _) in zip(u, p)])
        gain = u[:, 2] - p[:, 0]
        if len(u) > 2:
            print(f"RESULT Spearman(score, detected - prior) = {spearman(u[:, 5], gain):.2f} (negative: confident detections help)")


def spearman(a, b) -> float:
    from scipy.stats import spearmanr

    return float(spearmanr(a, b).statistic)


METHOD_USES_MATCHES = {"ours": True, "no_lf": True, "no_fm": False}

if __name__ == "__main__":
    main()
