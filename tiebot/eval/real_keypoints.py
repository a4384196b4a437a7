"""Keypoint detection on the paper's real tie1 data, against the authors' meshes.

Reference keypoints. The authors' HFM meshes (365 vertices, ``N.glb``) carry no keypoint
indices, so ours are found on them the way our template defines them: at the arc-length
fractions ``template.tie.keypoint_fractions`` of the midline, from the wide tip.

* The two tips are the ends of the mesh's geodesic diameter (two sweeps of exact geodesics); the
  wide tip is the one with more mesh area within 15 cm (geodesic).
* A vertex v lies on the midline where d_wide(v) + d_narrow(v) ≈ L (the tip-to-tip geodesic
  length); keypoint f is the vertex minimising |d_wide(v) − f·L| + |d_wide(v) + d_narrow(v) − L|.
* Its z axis is the normal of the file's first geometry (``<N>_back``; the file does not say
  which side is the tie's front, so z errors are also given sign-free), its x axis the
  gradient of d_wide (towards the narrow tip).

All of this is intrinsic (geodesic), so it is done on each frame's mesh on its own: merging
duplicate corners by position gave face lists that differ between files, so vertex indices
are not relied on to name the same material point across frames.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import trimesh

from tiebot.cloth.keypoint_frames import geodesic_distances, orthonormal_frame, vertex_axes
from tiebot.config import Config
from tiebot.eval.keypoints import pose_errors
from tiebot.eval.real_tie1 import FRAMES, data_to_world, load_cloud, real_views


def authors_mesh(folder: Path, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) in the data's frame and units and faces (F, 3) of the first geometry of
    ``<frame>.glb``, duplicate corners merged in order of first appearance."""
    scene = trimesh.load(Path(folder) / f"{frame}.glb", process=False)
    node = scene.graph.nodes_geometry[0]
    T, name = scene.graph[node]
    mesh = scene.geometry[name]
    corners = trimesh.transform_points(mesh.vertices[mesh.faces.ravel()], T)
    _, first, inverse = np.unique(np.round(corners, 6), axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # unique rows by first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return corners[first[order]], rank[inverse.ravel()].reshape(-1, 3)


def reference_keypoints(vertices: np.ndarray, faces: np.ndarray, fractions) -> tuple[np.ndarray, np.ndarray]:
    """Indices (5,) of the keypoint vertices of an authors' mesh (module docstring), and every
    vertex's arc-length coordinate from the wide tip (V,), in [0, 1]."""
    d0 = geodesic_distances(vertices, faces, [0])[0]
    a = int(np.argmax(d0))
    da = geodesic_distances(vertices, faces, [a])[0]
    b = int(np.argmax(da))
    db = geodesic_distances(vertices, faces, [b])[0]
    tri_area = 0.5 * np.linalg.norm(np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]]), axis=1)
    length = float(da[b])
    near = lambda d: tri_area[(d[faces] < 0.1 * length).all(axis=1)].sum()  # noqa: E731
    wide, narrow = (da, db) if near(da) >= near(db) else (db, da)
    off_mid = np.abs(wide + narrow - length)
    return np.array([int(np.argmin(np.abs(wide - f * length) + off_mid)) for f in fractions]), wide / length


def reference_poses(vertices: np.ndarray, faces: np.ndarray, keypoints: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(5, 4, 4) poses: z = -normal of the mesh's winding, x = growing arc length ``u``."""
    z, x = vertex_axes(vertices, faces, np.c_[u, np.zeros_like(u)])
    poses = np.tile(np.eye(4), (len(keypoints), 1, 1))
    poses[:, :3, :3] = orthonormal_frame(z[keypoints], x[keypoints])
    poses[:, :3, 3] = vertices[keypoints]
    return poses


@dataclass
class Tie1Result:
    """Per frame and detector: ``table`` (errors; columns ``_poses``, ``_true`` hold the predicted
    and reference poses), ``means`` per detector, and ``views``: frame number → the cloud splatted
    into our camera (for figures)."""

    table: pd.DataFrame
    means: pd.DataFrame
    views: dict

# The authors' clouds are the tie's points alone: a detector that takes the hand sees none.
NO_HAND = (np.zeros((0, 3)), np.zeros((0, 3)))


def evaluate_tie1(cfg: Config, folder: Path, detectors: dict) -> Tie1Result:
    """Run each detector on the 13 real clouds; errors against the authors' meshes (metres)."""
    folder = Path(folder)
    if not (folder / f"{FRAMES[0]}_pc.glb").is_file():
        raise FileNotFoundError(f"keypoints.eval.real: {folder} has no {FRAMES[0]}_pc.glb (the paper's tie1 data)")
    world = data_to_world(folder)
    rows = []
    views = {n: dataclasses.replace(frame, mask=mask) for n, frame, mask, _ in real_views(cfg, folder)}
    for n in FRAMES:
        verts, f = authors_mesh(folder, n)
        verts = world(verts)
        kp, u = reference_keypoints(verts, f, cfg.template.tie.keypoint_fractions)
        true = reference_poses(verts, f, kp, u)
        pts, col = load_cloud(folder, n)
        for name, det in detectors.items():
            k, _ = det.predict(world(pts), col / 255.0, hand=NO_HAND)
            e = pose_errors(k.poses, true)
            rows.append({"frame": n, "method": name, "position": float(e["position"].mean()), "z": float(e["z"].mean()),
                         "z_unsigned": float(np.minimum(e["z"], 180 - e["z"]).mean()), "x": float(e["x"].mean()), "_poses": k.poses, "_true": true})
    table = pd.DataFrame(rows)
    return Tie1Result(table, table.groupby("method")[["position", "z", "z_unsigned", "x"]].mean(), views)
