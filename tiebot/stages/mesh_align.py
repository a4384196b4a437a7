"""Stage ``mesh_align``: the first mesh of a demonstration, fitted automatically.

Lays the estimator's template along the tie of frame 0's segmented cloud
(:func:`tiebot.real2sim.align.align`) and settles it in the simulator, or takes the mesh file
``mesh_sequence.initial_mesh.<case>`` when params give one. Writes ``<out>/<case>/align/``:
``template.ply`` (the estimator's template, scaled to the tie seen when
``mesh_sequence.align.scale``), ``initial.ply`` (its topology, world frame) and ``alignment.json`` (scales, side,
settle steps and, for a synthetic demo, the per-vertex error against the truth by UV).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from tiebot.cloth.sim import ClothSim
from tiebot.cloth.template import ClothTemplate, load_template, save_template
from tiebot.config import Config
from tiebot.eval.mesh_error import vertex_error
from tiebot.eval.truth import demo_template, true_shape
from tiebot.io.atomic import write_text
from tiebot.io.mesh import MeshData, read_ply, write_ply
from tiebot.io.recording import RecordingError, read_recording
from tiebot.real2sim.align import align, front_is_up
from tiebot.stages.keypoints import frame_cloud

log = logging.getLogger(__name__)


def settler(cfg: Config, steps: int):
    """``f(template, positions) -> positions``: a few hundred simulator steps of the laid mesh."""

    def settle(tpl: ClothTemplate, pos: np.ndarray) -> np.ndarray:
        sim = ClothSim(tpl, cfg.tie_material, cfg.sim, initial=pos + [0.0, 0.0, cfg.sim.particle_radius])
        sim.settle(max_steps=steps)
        return sim.positions[0]

    return settle


def initial_mesh(cfg: Config, case: str, tpl: ClothTemplate, seg_path: Path, demo_dir: Path = Path("data/demo")) -> tuple[ClothTemplate, np.ndarray, dict]:
    """The estimator's template (scaled to the tie seen, if params say so), frame 0's mesh
    (V, 3) for ``case`` and what was done to get it."""
    ms = cfg.mesh_sequence
    given = ms.initial_mesh.get(case)
    if given == "truth":
        # The paper aligns the first mesh by hand; "truth" stands in for that on a synthetic
        # demo whose first shape the automatic fit cannot take (a ring lying across itself).
        truth = read_recording(Path(demo_dir) / f"{case}.mcap")
        return tpl, true_shape(demo_template(cfg, truth), truth, 0, tpl), {"source": "truth (the demo's first mesh by UV: the paper's hand alignment)"}
    if given:
        mesh = read_ply(Path(given))
        if mesh.vertices.shape != tpl.vertices.shape:
            raise ValueError(f"{given} (params mesh_sequence.initial_mesh.{case}): {len(mesh.vertices)} vertices, "
                             f"the template has {tpl.num_vertices}")
        return tpl, np.asarray(mesh.vertices, np.float64), {"source": str(given)}
    rec = read_recording(seg_path)
    if not rec.frames:
        raise RecordingError(f"{seg_path}: no frames")
    points, colours = frame_cloud(rec, 0)
    side = ms.align.side
    up = front_is_up(colours, np.array(cfg.render.front_color) / 255, np.array(cfg.render.back_color) / 255) if side == "auto" else side == "front"
    fit = align(points, tpl, front_up=up, scale=ms.align.scale, settle=settler(cfg, ms.align.settle_steps))
    info = {"source": "automatic", "length_scale": fit.length_scale, "width_scale": fit.width_scale,
            "front_up": up, "observed_length_m": fit.midline.length}
    ratio = fit.midline.length / float(tpl.midline_arclength()[-1])
    if not ms.align.scale and abs(ratio - 1) > 0.15:
        # A midline far shorter than the tie: it lies across itself (a ring) or is folded;
        # the fit assumes an open strip. Said, not hidden: give an initial mesh instead.
        info["warning"] = (f"{seg_path}: frame 0: the midline found is {fit.midline.length:.3f} m, {100 * ratio:.0f} % of the "
                           f"template's; the tie does not lie as an open strip (set mesh_sequence.initial_mesh.{case})")
        log.warning(info["warning"])
    return fit.template, fit.positions, info


def run(cfg: Config, case: str, template_dir: Path = Path("data/templates"), segment_dir: Path = Path("data/segment"),
        demo_dir: Path = Path("data/demo"), out_dir: Path = Path("data/mesh")) -> dict:
    """Align the template to frame 0 of ``case``; returns the alignment summary."""
    tpl = load_template(Path(template_dir) / "tie.ply")
    seg_path = Path(segment_dir) / f"{case}.mcap"
    if not seg_path.is_file():
        raise RecordingError(f"{seg_path}: not found (run `dvc repro segment`)")
    tpl, positions, info = initial_mesh(cfg, case, tpl, seg_path, demo_dir)
    truth_path = Path(demo_dir) / f"{case}.mcap"
    if truth_path.is_file():
        truth = read_recording(truth_path)
        if truth.frames and truth.frames[0].mesh_gt is not None:
            ttpl = demo_template(cfg, truth)
            info["error_m"] = round(vertex_error(positions, tpl, truth.frames[0].mesh_gt[0], ttpl), 5)
    out = Path(out_dir) / case / "align"
    save_template(tpl, out / "template.ply")
    write_ply(out / "initial.ply", MeshData(positions.astype(np.float32), tpl.faces, uv=tpl.uv))
    write_text(out / "alignment.json", json.dumps(info, indent=2) + "\n")
    return info
