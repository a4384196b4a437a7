"""Stage ``template``: the tie and towel template meshes and rendered views of them.

Writes ``<out>/tie.ply`` and ``<out>/towel.ply`` (double-sided faces with ``side``, UV,
midline / keypoint / candidate index lists), ``<out>/views.mcap`` (a recording in the
contract: front and back view of each template, with mask, segmented cloud and ground-truth
mesh), PNG figures in ``<reports>/templates/`` and metrics in ``<reports>/metrics/template.json``.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from tiebot.cloth.template import ClothTemplate, make_tie, make_towel, save_template
from tiebot.config import Config
from tiebot.io.atomic import write_text
from tiebot.io.recording import Calibration, Frame, RecordingWriter
from tiebot.render.camera import PinholeCamera
from tiebot.render.rgbd import ClothMesh, Renderer
from tiebot.render.views import KEYPOINT_COLORS, caption, contact_sheet, draw_outline, draw_vertices, write_png

log = logging.getLogger(__name__)

REST_HEIGHT = 1e-3  # m above the table, clear of its surface for rendering


def _flipped(v: np.ndarray) -> np.ndarray:
    """Turn the cloth over about its long (x) axis, back side up."""
    out = v * [1.0, -1.0, -1.0]
    out[:, 2] += REST_HEIGHT - out[:, 2].min()
    return out


def _aspect(tpl: ClothTemplate) -> float:
    ext = np.ptp(tpl.vertices[:, :2], axis=0)
    return float(ext[0] / ext[1])


def template_metrics(tpl: ClothTemplate) -> dict[str, float]:
    s = tpl.midline_arclength()
    out = {
        "vertices": tpl.num_vertices,
        "faces": len(tpl.faces),
        "area_m2": round(tpl.area, 6),
        "midline_length_m": round(float(s[-1]), 6),
        "num_candidates": len(tpl.candidates),
    }
    if tpl.name == "tie":
        idx = {int(v): k for k, v in enumerate(tpl.midline)}
        cs = s[[idx[int(c)] for c in tpl.candidates]]
        out["candidate_spacing_m"] = round(float(np.diff(cs).mean()), 6)
        out["candidate_spacing_spread_m"] = round(float(np.ptp(np.diff(cs))), 6)
    return out


def run(cfg: Config, out_dir: Path = Path("data/templates"), report_dir: Path = Path("reports")) -> dict:
    """Build both templates, save them, and render their views.

    Args:
        cfg: validated parameters (``template``, ``camera``, ``render``, ``seed``).
        out_dir: folder for the PLY files and ``views.mcap``.
        report_dir: folder for figures (``templates/``) and metrics (``metrics/``).

    Returns:
        The metrics written to ``<report_dir>/metrics/template.json``.
    """
    out_dir, report_dir = Path(out_dir), Path(report_dir)
    templates = [make_tie(cfg.template.tie), make_towel(cfg.template.towel)]
    base_cam = PinholeCamera.from_config(cfg.camera)
    calib = Calibration(K=base_cam.K, width=base_cam.width, height=base_cam.height)
    metrics: dict[str, dict] = {}
    views = []
    with Renderer(cfg.render, seed=cfg.seed) as renderer, RecordingWriter(
        out_dir / "views.mcap", calib, metadata={"tiebot": {"case": "template_views"}}
    ) as rec:
        for tpl in templates:
            save_template(tpl, out_dir / f"{tpl.name}.ply")
            metrics[tpl.name] = template_metrics(tpl)
            front = tpl.vertices + [0.0, 0.0, REST_HEIGHT]
            cam = base_cam.fit_view(tpl.vertices, cfg.render.view_margin)
            panels, rows_seen = [], []
            for side, verts in (("front", front), ("back", _flipped(front))):
                view = renderer.render(cam, [ClothMesh(verts, tpl.faces, tpl.uv, _aspect(tpl))])
                pts, pix = cam.backproject(view.depth, view.cloth_mask)
                rec.write(
                    Frame(
                        index=len(views),
                        t_ns=len(views) * 1_000_000_000,
                        color=view.color,
                        depth=view.depth,
                        camera_pose=cam.pose,
                        mask=view.cloth_mask,
                        points=pts,
                        point_colors=view.color[pix[:, 0], pix[:, 1]],
                        mesh_gt=(verts, tpl.faces),
                    )
                )
                views.append(f"{tpl.name}/{side}")
                rows_seen += [int(pix[:, 0].min()), int(pix[:, 0].max())]
                img = draw_outline(view.color, cam, verts, tpl.boundary_loop(), (0, 160, 0))
                img = draw_vertices(img, cam, verts[tpl.candidates], (255, 255, 255), 2)
                img = draw_vertices(img, cam, verts[tpl.keypoints], KEYPOINT_COLORS, 5, [f"k{i}" for i in range(5)])
                panels.append(caption(img, f"{tpl.name} {side}: {tpl.num_vertices} vertices, {len(tpl.candidates)} candidates (white), keypoints k0-k4"))
            # Crop the figure to the cloth's rows (a tie is a thin strip across a 4:3 image).
            top, bottom = max(0, min(rows_seen) - 50), min(cam.height, max(rows_seen) + 30)
            panels = [np.vstack([p[:24], p[max(top, 24) : bottom]]) for p in panels]
            write_png(report_dir / "templates" / f"{tpl.name}.png", contact_sheet(panels, 1))
        rec.add_metadata("tiebot", {"views": json.dumps(views)})
    write_text(report_dir / "metrics" / "template.json", json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    log.info("templates: %s", metrics)
    return metrics
