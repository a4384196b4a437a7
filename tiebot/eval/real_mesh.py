"""Real2Sim on the real tie1 data: the automatic alignment on frame 185, then the keypoint-driven
fit (HFM w/o FM: consecutive RGB frames are not published, so there are no local matches) from
each given frame to the next, against the authors' meshes.

All in our world frame and metres (:func:`tiebot.eval.real_tie1.data_to_world`). Our template
and the authors' mesh share no vertices, so the "per-vertex distance" is from each of our
vertices to the authors' surface (and the Chamfer distance to the real cloud as in HFM).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from tiebot.cloth.sim import ClothSim
from tiebot.cloth.template import ClothTemplate
from tiebot.config import Config
from tiebot.eval.real_keypoints import authors_mesh, reference_keypoints
from tiebot.eval.real_tie1 import FRAMES, data_to_world, load_cloud
from tiebot.real2sim.align import align
from tiebot.real2sim.hfm import METHODS, chamfer, hfm_step, surface_samples


def surface_distance(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, samples: int = 20000, seed: int = 0) -> np.ndarray:
    """Distance (N,) of points to a mesh surface, approximated by dense area-weighted samples."""
    rng = np.random.default_rng(seed)
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    f = rng.choice(len(faces), samples, p=area / area.sum())
    w = rng.dirichlet(np.ones(3), samples)
    pts = w[:, :1] * a[f] + w[:, 1:2] * b[f] + w[:, 2:] * c[f]
    return cKDTree(np.r_[pts, vertices]).query(points)[0]


@dataclass
class RealFit:
    """Per real frame: ``table`` (Chamfer to the cloud, distance to the authors' surface, keypoint
    distances), the meshes, the alignment's scales."""

    table: pd.DataFrame
    meshes: dict[int, np.ndarray]
    template: ClothTemplate
    length_scale: float
    width_scale: float


def fit_tie1(cfg: Config, folder: Path, tpl: ClothTemplate, detector, settle) -> RealFit:
    """Align on frame 185, then w/o-FM HFM steps frame to frame (the frames are seconds apart:
    no jump or turn limit on the detections)."""
    folder = Path(folder)
    if not (folder / f"{FRAMES[0]}_pc.glb").is_file():
        raise FileNotFoundError(f"mesh_sequence.real: {folder} has no {FRAMES[0]}_pc.glb (the paper's tie1 data)")
    world = data_to_world(folder)
    pts, _ = load_cloud(folder, FRAMES[0])
    fit = align(world(pts), tpl, front_up=True, scale=True, settle=settle)
    fitted = fit.template
    params = cfg.mesh_sequence.hfm.model_copy(update={"keypoint_max_jump": 10.0, "keypoint_max_turn": float(np.pi)})
    sim = ClothSim(fitted, cfg.tie_material, cfg.sim)
    samples = surface_samples(fitted, 4000, seed=cfg.seed)
    mesh, rows, meshes = fit.positions, [], {}
    for i, n in enumerate(FRAMES):
        pts, col = load_cloud(folder, n)
        cloud = world(pts)
        if i > 0:
            poses = detector(cloud, col / 255.0)
            mesh = hfm_step(sim, fitted, mesh, None, poses, METHODS["no_fm"], params)[0]
        verts, faces = authors_mesh(folder, n)
        verts = world(verts)
        ref, _ = reference_keypoints(verts, faces, cfg.template.tie.keypoint_fractions)
        c2m, m2c = chamfer(cloud, mesh, fitted.faces, samples)
        rows.append({"frame": n, "step": "alignment" if i == 0 else "w/o FM from the previous frame", "chamfer_m": c2m,
                     "chamfer_mesh_to_cloud_m": m2c,
                     "to_authors_surface_m": float(surface_distance(mesh, verts, faces).mean()),
                     "keypoint_m": float(np.linalg.norm(mesh[fitted.keypoints] - verts[ref], axis=1).mean())})
        meshes[n] = mesh
    return RealFit(pd.DataFrame(rows), meshes, fitted, fit.length_scale, fit.width_scale)
