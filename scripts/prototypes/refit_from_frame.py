"""PROTOTYPE (not used by the pipeline): refit the last frames of a segment from the stored Ours
run's Y_{t0-1} (and its grasp), in several modes, against the stored run (session 45, the
settled fold: docs/real2sim.md, "The settled fold is a slide the matches hold").

    python scripts/prototypes/refit_from_frame.py fold-0 25 stored stored-static stored-nofm retrain-nogate

Modes (words joined by '-'): ``stored`` the stored detector, ``retrain`` one retrained near
Y_{t0-1} (warm start, cached in /tmp/refit_<key>_<t0>.pt), ``nogate`` keypoints not gated by
the matches, ``nofm`` the w/o FM switches (no matches), ``static`` ``hfm.static_matches`` 0.005
(params.yaml's since session 46), ``nostatic`` it off, ``r<m>`` another ``keypoint_radius``.
"""
import sys, json, dataclasses
from pathlib import Path
import numpy as np


def main():
    sys.path.insert(0, str(Path(__file__).parent))
    import torch
    from replay_segment import segment_start, stored_errors
    from tiebot.cloth.sim import ClothSim
    from tiebot.eval.mesh_error import vertex_error
    from tiebot.io.mesh import read_ply
    from tiebot.nets.keypoint_train import load_checkpoint
    from tiebot.perception.keypoints import KeypointDetector
    from tiebot.real2sim.hfm import METHODS, estimate, surface_samples
    from tiebot.real2sim.keypoint_retrain import KeypointTrainer
    from tiebot.stages.keypoints import recording_camera
    key, t0, modes = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    st = segment_start(key, "ours")
    cfg, params, tpl, truth, ttpl, seg, frames = (st[k] for k in ("cfg", "params", "tpl", "truth", "ttpl", "seg", "frames"))
    case = st["spec"].case
    d = Path(f"data/mesh/{case}/{key}/ours")
    prev = np.asarray(read_ply(d / f"frame_{t0 - 1:04d}.ply").vertices, np.float64)
    rows = json.loads((d / "progress.json").read_text())["rows"]
    held = next(r["held"] for r in rows if r["frame"] == t0 - 1)
    net, _, _ = load_checkpoint(st["detector"])
    arc = tpl.keypoint_arclength()
    cache = Path(f"/tmp/refit_{key}_{t0}.pt")
    if not any("retrain" in m for m in modes):
        new = net
    elif cache.is_file():
        import copy
        new = copy.deepcopy(net); new.load_state_dict(torch.load(cache)); new.eval()
    else:
        with KeypointTrainer(cfg, tpl, recording_camera(seg)) as tr:
            new, rep = tr.train_near(prev, seed=cfg.seed + 9000 + t0, net=net)
        torch.save(new.state_dict(), cache)
        print("retrain", rep.summary(), flush=True)
    sub = [f for f in frames if f.index >= t0]
    old = stored_errors(case, [f.index for f in sub])
    sim = ClothSim(tpl, cfg.tie_material, cfg.sim, device=cfg.device)
    samples = surface_samples(tpl, 4000, seed=cfg.seed)
    for mode in modes:
        det = KeypointDetector(new if "retrain" in mode else net, cfg.keypoints.net, cfg.keypoints.decode, seed=cfg.seed, keypoint_arc=arc)
        sw = dataclasses.replace(METHODS["no_fm" if "nofm" in mode else "ours"], gate_keypoints="nogate" not in mode)
        p = params
        if "static" in mode:
            p = params.model_copy(update={"static_matches": None if "nostatic" in mode else 0.005})
        if "-r" in mode:
            p = dataclasses.replace(params, keypoint_radius=float(mode.split("-r")[1])) if dataclasses.is_dataclass(params) else params.model_copy(update={"keypoint_radius": float(mode.split("-r")[1])})
        errs, used, ch = [], [], []
        for f, r in zip(sub, estimate(sim, tpl, sub, prev, sw, p, detect=lambda p, c: det.predict(p, c)[0].poses,
                                      samples=samples, held=held)):
            errs.append(vertex_error(r.positions, tpl, truth.frames[f.index].mesh_gt[0], ttpl)); used.append(r.keypoints_used); ch.append(round(1000 * r.chamfer, 2))
        print(f"{mode}: frames {t0}-{sub[-1].index} mean {np.mean(errs):.4f} (stored {old['ours'].mean():.4f}); last {errs[-1]:.4f}; "
              f"per frame {np.round(errs, 4).tolist()}; kp used {used}; chamfer mm {ch}", flush=True)


if __name__ == "__main__":
    main()
