"""Stage ``demo``: synthetic demonstrations with ground truth, the pipeline's default input.

For each case of ``cfg.demo.cases`` (see :mod:`tiebot.demo.cases`) the cloth is simulated
(in parallel processes), checked for self-intersections every ``check_interval`` steps, and
rendered every ``frame_interval`` seconds with the demonstrator's hands drawn at the grasps.
Writes ``<out>/<case>.mcap`` (the recording contract: colour, depth, camera pose,
ground-truth mesh, visible-cloth mask and per-pixel material UV per frame; phase starts and hand positions as metadata), contact sheets
``<reports>/demo/<case>.png`` and ``<reports>/metrics/demo.json``.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tiebot.cloth.template import ClothTemplate, make_tie, make_towel
from tiebot.cloth.topology import count_self_intersections, gauss_code
from tiebot.config import Config
from tiebot.io.atomic import write_text
from tiebot.io.recording import Calibration, Frame, RecordingWriter
from tiebot.io.workers import process_pool
from tiebot.render.camera import PinholeCamera
from tiebot.render.rgbd import ClothMesh, Occluder, Renderer
from tiebot.render.views import caption, contact_sheet, draw_outline, write_png

log = logging.getLogger(__name__)


def _templates(cfg: Config) -> tuple[ClothTemplate, ClothTemplate]:
    return make_tie(cfg.demo.tie), make_towel(cfg.demo.towel)


def simulate_case(name: str, cfg_json: str) -> dict:
    """Simulate one case (in a worker process). Returns samples and validity checks."""
    from tiebot.cloth.sim import ClothSim
    from tiebot.demo.cases import build_cases
    from tiebot.demo.script import perform

    cfg = Config.model_validate_json(cfg_json)
    tie, towel = _templates(cfg)
    case, tpl = build_cases(tie, towel)[name]
    material = cfg.demo.tie_material if case.cloth == "tie" else cfg.demo.towel_material
    sim = ClothSim(tpl, material, cfg.sim, device=cfg.device)
    checks = {"count": 0}

    def check(s) -> int:
        if s.steps % cfg.demo.check_interval:
            return 0
        checks["count"] += 1
        return count_self_intersections(s.positions[0], tpl.faces)

    t0 = time.perf_counter()
    if case.setup:
        perform(sim, list(case.phases[: case.setup]), sample_every=10**9)
    every = max(1, round(cfg.demo.frame_interval / cfg.sim.dt))
    traj = perform(sim, list(case.phases[case.setup :]), sample_every=every, progress=f"demo {name}", check=check)
    return {
        "name": name,
        "cloth": case.cloth,
        "positions": np.stack(traj.positions).astype(np.float32),
        "times": [st * cfg.sim.dt for st in traj.sample_steps],
        "hands": traj.hands,
        "phase_starts": traj.phase_starts,
        "phase_names": traj.phase_names,
        "phase_steps": traj.steps,
        "phase_seconds": traj.seconds,
        "checks": {**checks, "max": max(traj.max_intersections)},
        "attempts": traj.attempts,
        "accepted": traj.accepted,
        "sim_seconds": time.perf_counter() - t0,
        "device": sim.device,
    }


def _record(result: dict, tpl: ClothTemplate, cfg: Config, renderer: Renderer, out: Path, report_dir: Path) -> dict:
    cam = PinholeCamera.from_config(cfg.camera)
    calib = Calibration(K=cam.K, width=cam.width, height=cam.height)
    positions = result["positions"].astype(np.float64)
    aspect = float(np.ptp(tpl.vertices[:, 0]) / np.ptp(tpl.vertices[:, 1]))
    frame_counts, tiles = [], []
    n = len(positions)
    sheet_frames = set(np.linspace(0, n - 1, 16).round().astype(int)) | set(result["phase_starts"])
    meta = {
        "case": result["name"],
        "cloth": result["cloth"],
        "phase_starts": json.dumps(result["phase_starts"]),
        "phase_names": json.dumps(result["phase_names"]),
        "hands": json.dumps([[list(map(float, h)) for h in hs] for hs in result["hands"]]),
        "frame_interval_s": str(cfg.demo.frame_interval),
        "sim_dt_s": str(cfg.sim.dt),
    }
    with RecordingWriter(out / f"{result['name']}.mcap", calib, metadata={"tiebot": meta}) as rec:
        for k in tqdm(range(n), desc=f"render {result['name']}", leave=False):
            verts = positions[k]
            occ = [Occluder(tuple(h), "hand") for h in result["hands"][k]]
            view = renderer.render(cam, [ClothMesh(verts, tpl.faces, tpl.uv, aspect)], occ, uv=True)
            rec.write(
                Frame(
                    index=k,
                    t_ns=int(round(result["times"][k] * 1e9)),
                    color=view.color,
                    depth=view.depth,
                    camera_pose=cam.pose,
                    mesh_gt=(verts, tpl.faces),
                    mask_gt=view.cloth_mask,
                    uv_gt=view.uv,
                )
            )
            frame_counts.append(count_self_intersections(verts, tpl.faces))
            if k in sheet_frames:
                phase = max(i for i, s in enumerate(result["phase_starts"]) if s <= k)
                img = draw_outline(view.color, cam, verts, tpl.boundary_loop(), (0, 230, 0))
                tiles.append(caption(img, f"{result['name']} frame {k}: {result['phase_names'][phase]}"))
    sheet = contact_sheet(tiles, 4)
    write_png(report_dir / "demo" / f"{result['name']}.png", sheet[::2, ::2])
    midline = positions[-1][tpl.midline]
    code = gauss_code(midline, merge_distance=0.03) if result["cloth"] == "tie" else None
    return {
        "frames": n,
        "phases": len(result["phase_starts"]),
        "phase_names": result["phase_names"],
        "phase_steps": result["phase_steps"],
        "phase_wall_s": [round(s, 2) for s in result["phase_seconds"]],
        "phase_attempts": result["attempts"],
        "phase_accepted": result["accepted"],
        "sim_wall_s": round(result["sim_seconds"], 2),
        "device": result["device"],
        "self_intersections_max_frames": int(max(frame_counts)),
        "self_intersections_max_checked_steps": int(result["checks"]["max"]),
        "checked_steps_all_attempts": int(result["checks"]["count"]),
        **(
            {"gauss_code": code.word, "crossings": len(code), "alternating": bool(code.alternating)}
            if code is not None
            else {}
        ),
    }


def run(cfg: Config, out_dir: Path = Path("data/demo"), report_dir: Path = Path("reports")) -> dict:
    """Simulate, check and record every demonstration case.

    Returns:
        Per-case metrics, as written to ``<report_dir>/metrics/demo.json``.
    """
    out_dir, report_dir = Path(out_dir), Path(report_dir)
    tie, towel = _templates(cfg)
    cfg_json = cfg.model_dump_json()
    names = list(cfg.demo.cases)
    t0 = time.perf_counter()
    if cfg.demo.workers > 1 and len(names) > 1:
        # Warp runs CPU kernels on one thread: one process per core. Longest case first.
        order = sorted(names, key=lambda n: n != "knot")
        with process_pool(cfg.demo.workers) as pool:
            futures = {n: pool.submit(simulate_case, n, cfg_json) for n in order}
            results = {n: futures[n].result() for n in names}
    else:
        results = {n: simulate_case(n, cfg_json) for n in names}
    metrics: dict[str, dict] = {}
    with Renderer(cfg.render, seed=cfg.seed) as renderer:
        for n in names:
            tpl = tie if results[n]["cloth"] == "tie" else towel
            metrics[n] = _record(results[n], tpl, cfg, renderer, out_dir, report_dir)
            log.info("demo %s: %s", n, metrics[n])
    metrics["_total_wall_s"] = round(time.perf_counter() - t0, 1)
    write_text(report_dir / "metrics" / "demo.json", json.dumps(metrics, indent=2) + "\n")
    return metrics
