"""Seconds per frame of HFM (Ours, w/o KP) and the CPD baseline on one case, per device.

    python benchmarks/hfm_speed.py --save-inputs flip.npz            # on a full install (recordings)
    python benchmarks/hfm_speed.py --inputs flip.npz --device cuda   # anywhere with warp/newton/torch

On the `device` machines (no Warp, Newton, OpenCV or MCAP there): scripts/device/bundle.sh (three calls).

The inputs are a case's segmented clouds, matches, first mesh (``data/mesh/<case>/align``) and
the initial detector's keypoints per frame (detected once, so the timing is the HFM step: the
detector's own cost is in benchmarks/pointnet2_ops.py). No retrain (it needs PyBullet). Ours
and w/o KP run in the simulator on ``--device``; CPD is pycpd on the CPU either way. Prints a
table and writes reports/benchmarks/hfm_<device>.md. Not a test: numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
import warp as wp

from tiebot.cloth.sim import ClothSim
from tiebot.cloth.template import load_template, make_tie
from tiebot.config import Config, load
from tiebot.io.atomic import write_text
from tiebot.perception.hand import HandMotion
from tiebot.real2sim.hfm import METHODS, FrameInput, cpd_step, estimate, surface_samples
from tiebot.render.camera import PinholeCamera


def save_inputs(case: str, path: Path, frames: int, meshes: Path) -> None:
    from tiebot.io.mesh import read_ply
    from tiebot.io.recording import read_recording
    from tiebot.nets.keypoint_train import load_checkpoint
    from tiebot.perception.keypoints import KeypointDetector

    cfg = load("params.yaml")
    seg, mt = read_recording(f"data/segment/{case}.mcap"), read_recording(f"data/match/{case}.mcap")
    net, p, _ = load_checkpoint("models/keypoints/initial.pt")
    from tiebot.cloth.template import load_template

    arc = load_template(meshes / case / "align" / "template.ply").keypoint_arclength()
    det = KeypointDetector(net, p, cfg.keypoints.decode, keypoint_arc=arc)
    blob = {"start": read_ply(meshes / case / "align" / "initial.ply").vertices}
    from tiebot.perception.hand import frame_hand, hand_motion

    for t in range(1, min(frames + 1, len(seg))):
        f = seg.frames[t]
        col = f.point_colors.astype(np.float64) / 255.0
        blob[f"points_{t}"], blob[f"colours_{t}"], blob[f"matches_{t}"] = f.points, col, mt.frames[t].matches
        hand = hand_motion(seg.calibration, seg.frames[t - 1], f, cfg.mesh_sequence.hfm.hand)  # as mesh_sequence computes it
        blob[f"hand_start_{t}"], blob[f"hand_end_{t}"], blob[f"hand_cloth_{t}"] = hand.start, hand.end, hand.cloth
        cam = hand.camera  # frame t-1's view and depth, for HandMotion.hidden (hfm.hidden_margin)
        blob[f"hand_K_{t}"], blob[f"hand_pose_{t}"], blob[f"hand_depth_{t}"] = cam.K, cam.pose, hand.depth.astype(np.float32)
        blob[f"hand_size_{t}"] = np.array([cam.width, cam.height, cam.near, cam.far])
        seen = frame_hand(seg.calibration, f, cfg.mesh_sequence.hfm.hand) if p.hand else None
        blob[f"keypoints_{t}"] = det.predict(f.points.astype(np.float64), col, hand=seen)[0].poses
    np.savez_compressed(path, **blob)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--case", default="flip")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--inputs", type=Path)
    ap.add_argument("--save-inputs", type=Path)
    ap.add_argument("--meshes", type=Path, default=Path("data/mesh"), help="where <case>/align/initial.ply is")
    ap.add_argument("--kernel-by-kernel", action="store_true",
                    help="also time the methods with sim.graph_capture off, in the same run")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    if args.save_inputs:
        save_inputs(args.case, args.save_inputs, args.frames, args.meshes)
        return
    # The pipeline's settings (match radius, simulator), as mesh_sequence runs them.
    cfg = load("params.yaml") if Path("params.yaml").is_file() else Config()
    blob = np.load(args.inputs)
    tpl = load_template("data/templates/tie.ply") if Path("data/templates/tie.ply").is_file() else make_tie(cfg.template.tie)
    idx = sorted(int(k.split("_")[1]) for k in blob.files if k.startswith("points_"))
    def hand(t):  # inputs saved before the hand term have none; before hidden_margin, no view
        if f"hand_start_{t}" not in blob.files:
            return None
        motion = HandMotion(*(blob[f"hand_{k}_{t}"] for k in ("start", "end", "cloth")))
        if f"hand_K_{t}" in blob.files:
            w, h, near, far = blob[f"hand_size_{t}"]
            motion.camera = PinholeCamera(blob[f"hand_K_{t}"], int(w), int(h), blob[f"hand_pose_{t}"], float(near), float(far))
            motion.depth = blob[f"hand_depth_{t}"].astype(np.float64)
        return motion

    frames = [FrameInput(t, blob[f"points_{t}"].astype(np.float64), blob[f"colours_{t}"], blob[f"matches_{t}"], hand(t)) for t in idx]
    kps = {t: blob[f"keypoints_{t}"] for t in idx}
    start = blob["start"]
    params = cfg.mesh_sequence.hfm
    samples = surface_samples(tpl, 4000)
    rows = []
    sims = [("", cfg.sim)]
    if args.kernel_by_kernel:
        sims.append((" (kernel by kernel)", cfg.sim.model_copy(update={"graph_capture": False})))
    for suffix, sim_cfg in sims:
        sim = ClothSim(tpl, cfg.tie_material, sim_cfg, device=args.device)
        sim.settle(max_steps=5)  # kernel compile / load outside the timing
        for method in ("ours", "no_kp"):
            cur = iter(idx)
            detect = (lambda p, c: kps[next(cur)]) if METHODS[method].use_keypoints else None  # noqa: E731
            t0 = time.perf_counter()
            res = list(estimate(sim, tpl, frames, start, METHODS[method], params, detect=detect, samples=samples))
            wall = time.perf_counter() - t0
            rows.append((method + suffix, args.device, float(np.median([r.seconds for r in res])), wall / len(res), sim.cfg.dt))
    c = cfg.mesh_sequence.cpd
    t0 = time.perf_counter()
    p = start
    for f in frames:
        p = cpd_step(f.points, p, c.alpha, c.beta, c.iterations, 0, c.points)
    rows.append(("cpd", "cpu (pycpd)", (time.perf_counter() - t0) / len(frames), (time.perf_counter() - t0) / len(frames), float("nan")))
    lines = [f"# HFM seconds per frame: `{args.case}`, {len(frames)} frames, device {args.device}", "",
             f"{platform.node()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores, simulator on "
             f"{wp.get_device(args.device).name}. Generated by benchmarks/hfm_speed.py.", "",
             "| method | device | median s/frame (step + Chamfer + checks) | mean s/frame (wall) |", "|---|---|---|---|"]
    lines += [f"| {m} | {d} | {med:.3f} | {mean:.3f} |" for m, d, med, mean, _ in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    out = args.out or Path(f"reports/benchmarks/hfm_{args.device}.md")
    write_text(out, text)


if __name__ == "__main__":
    main()
