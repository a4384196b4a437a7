"""PROTOTYPE (not used by the pipeline): does retraining the detector near the current estimate
help HFM where the Chamfer trigger never fires?

In Table 2's runs the retrain trigger (Chamfer of X_t to Y_t above ``chamfer_threshold``) never
fires in the knot: the cloud term keeps the surface within 3 mm of the cloud even where the
material coordinates drift. So HFM uses the *initial* detector throughout (issue 5's Table 3:
Initial 0.117 m / 46 deg against Iterative 0.037 m / 20 deg). This replays one segment of a
method from the stored start (the previous segment's last mesh, grasp and detector) with a
warm-started retrain near the estimate every ``every`` frames (0: once, at the segment's start),
and compares the per-frame error with the stored run's.

    python scripts/prototypes/segment_retrain.py knot-2 [--method ours] [--every 0] [--log FILE]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from proto_common import tie_arc  # noqa: E402 (this folder is first on sys.path when run as a script)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("key")
    ap.add_argument("--method", default="ours")
    ap.add_argument("--every", type=int, default=0, help="retrain every N frames (0: once, at the start)")
    ap.add_argument("--log", type=Path, default=None)
    a = ap.parse_args()

    import pandas as pd

    from tiebot.cloth.sim import ClothSim
    from tiebot.eval.keypoints import pose_errors, true_keypoint_poses
    from tiebot.eval.mesh_error import same_crossings, vertex_error
    from tiebot.nets.keypoint_train import load_checkpoint
    from tiebot.perception.keypoints import KeypointDetector
    from tiebot.real2sim.hfm import METHODS, estimate, surface_samples
    from tiebot.real2sim.keypoint_retrain import KeypointTrainer
    from tiebot.stages.keypoints import recording_camera

    sys.path.insert(0, str(Path(__file__).parent))
    from replay_segment import logger, segment_start, stored_errors

    log = logger(a.log)
    st = segment_start(a.key, a.method)
    cfg, spec, params, tpl, truth, ttpl, seg, frames, start, held = (
        st[k] for k in ("cfg", "spec", "params", "tpl", "truth", "ttpl", "seg", "frames", "start", "held"))
    net, _, _ = load_checkpoint(st["detector"])
    det = KeypointDetector(net, cfg.keypoints.net, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=tie_arc())
    det0 = KeypointDetector(net, cfg.keypoints.net, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=tie_arc())  # the stored run's
    trainer = KeypointTrainer(cfg, tpl, recording_camera(seg))
    sim = ClothSim(tpl, cfg.tie_material, cfg.sim, device=cfg.device)
    samples = surface_samples(tpl, 4000, seed=cfg.seed)
    every = a.every or len(frames)
    prev, rows, retrain_s = start, [], []

    detected = {}  # the fit's own detections, scored below instead of detecting twice

    def detect(points, colours):
        detected[id(points)] = poses = det.predict(points, colours)[0].poses
        return poses

    for c0 in range(0, len(frames), every):
        t0 = time.perf_counter()
        new, rep = trainer.train_near(prev, seed=cfg.seed + 7000 + c0, net=det.net)
        det.net = new.eval()
        retrain_s.append(time.perf_counter() - t0)
        for f, r in zip(frames[c0:c0 + every], estimate(sim, tpl, frames[c0:c0 + every], prev, METHODS[a.method], params,
                                                          detect=detect, samples=samples, held=held)):
            gt = truth.frames[f.index].mesh_gt[0]
            true_kp = true_keypoint_poses(ttpl, gt, tpl.uv[tpl.keypoints])
            poses = detected.pop(id(f.points), None)
            kp_err = pose_errors(poses if poses is not None else detect(f.points, f.colours), true_kp)
            kp0 = pose_errors(det0.predict(f.points, f.colours)[0].poses, true_kp)
            rows.append({"frame": f.index, "error_m": vertex_error(r.positions, tpl, gt, ttpl),
                         "gauss_ok": same_crossings(r.positions, tpl, gt, ttpl), "kp_used": r.keypoints_used,
                         "kp_pos_m": float(kp_err["position"].mean()), "kp_z": float(kp_err["z"].mean()),
                         "kp0_pos_m": float(kp0["position"].mean()), "kp0_z": float(kp0["z"].mean())})
            prev, held = r.positions, r.extra["held"]
    trainer.close()
    new_t = pd.DataFrame(rows).set_index("frame")
    old = stored_errors(spec.case, new_t.index)
    log(f"RESULT {a.key} {a.method} every={a.every}: retrain seconds {[round(s) for s in retrain_s]}")
    log(f"RESULT {a.key} {a.method} every={a.every}: error mean {new_t.error_m.mean():.4f} m (stored {a.method} "
        f"{old[a.method].mean():.4f}, no_kp {old['no_kp'].mean():.4f}, no_lf {old['no_lf'].mean():.4f}); "
        f"last frame {new_t.error_m.iloc[-1]:.4f} (stored {old[a.method].iloc[-1]:.4f}); Gauss {100 * new_t.gauss_ok.mean():.0f} %; "
        f"keypoints used {int(new_t.kp_used.sum())}; detector on the frames: position {new_t.kp_pos_m.mean():.4f} m, z {new_t.kp_z.mean():.1f} deg "
        f"(start detector {new_t.kp0_pos_m.mean():.4f} m, {new_t.kp0_z.mean():.1f} deg)")
    log("RESULT per frame (frame, new, stored): " + str([(int(i), round(float(e), 3), round(float(o), 3))
                                                         for i, e, o in zip(new_t.index, new_t.error_m, old[a.method])]))


if __name__ == "__main__":
    main()
