"""Checks on the real tie1 data published with the paper (point clouds, no RGB images).

The clouds are already segmented (tie points only, Kinect colours), in the authors'
simulation units with y up. To check our first-frame tie detection on real sensor data, a
cloud is scaled to metres, laid on our rendered table and splatted into our camera: real
colours and real depth noise, our table. The splatted pixels are the true mask.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from tiebot.config import Config
from tiebot.io.recording import Calibration, Frame
from tiebot.render.camera import PinholeCamera
from tiebot.render.rgbd import Renderer

TIE_LENGTH = 1.45  # m, a real tie; the paper's tie1 is a standard one
FRAMES = (185, 241, 297, 425, 473, 721, 769, 1049, 1201, 1297, 1505, 1561, 1657)


def _load(path: Path):
    scene = trimesh.load(path)
    return scene.to_geometry() if isinstance(scene, trimesh.Scene) else scene


def load_cloud(folder: Path, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) in the file's units (y up) and colours (N, 3) uint8 of ``<frame>_pc.glb``."""
    cloud = _load(Path(folder) / f"{frame}_pc.glb")
    return np.asarray(cloud.vertices, float), np.asarray(cloud.colors)[:, :3].astype(np.uint8)


def metres_per_unit(folder: Path, frame: int = 185) -> float:
    """Scale of the data: a real tie's length over the longest mesh-edge path of the laid-out tie."""
    mesh = _load(Path(folder) / f"{frame}.glb")
    mesh.merge_vertices()
    e = mesh.edges_unique
    w = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1)
    n = len(mesh.vertices)
    graph = coo_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()
    # Two sweeps find the diameter of a strip (within vertex 0's component: the two sides of
    # the glTF may not share vertices).
    d = dijkstra(graph, indices=0)
    far = int(np.where(np.isfinite(d), d, -1).argmax())
    d = dijkstra(graph, indices=far)
    diameter = d[np.isfinite(d)].max()
    return TIE_LENGTH / float(diameter)


def table_plane(folder: Path, frame: int = 185) -> np.ndarray:
    """(a, b, c) of the data's table, y = a x + b z + c: the least-squares plane of the tie laid out."""
    p, _ = load_cloud(folder, frame)
    coef, *_ = np.linalg.lstsq(np.c_[p[:, 0], p[:, 2], np.ones(len(p))], p[:, 1], rcond=None)
    return coef


def to_world(points: np.ndarray, scale: float, plane: np.ndarray, centre: np.ndarray, lift: float = 0.001) -> np.ndarray:
    """Data frame (y up) → our world (z up, table z = 0), in metres, ``centre`` (data x, z) at the origin.

    The data's table is only roughly y = 0: heights are taken from ``plane`` (see
    :func:`table_plane`), and the laid-out tie's 5th-percentile height is put at ``lift``.
    """
    height = points[:, 1] - (plane[0] * points[:, 0] + plane[1] * points[:, 2] + plane[2])
    p = np.stack([points[:, 0] - centre[0], -(points[:, 2] - centre[1]), height], axis=1) * scale
    p[:, 2] += lift
    return p


def splat_view(
    renderer: Renderer, cam: PinholeCamera, points: np.ndarray, colours: np.ndarray, radius: int = 1
) -> tuple[Frame, np.ndarray]:
    """The table rendered by ``renderer`` with the points drawn over it (z-tested squares).

    Returns:
        the frame (colour, depth, pose) and the true mask: pixels the points won.
    """
    bg = renderer.render(cam, [])
    color, depth = bg.color.copy(), bg.depth.copy()
    px, z = cam.project(points)
    H, W = depth.shape
    zbuf = np.where(np.isfinite(depth), depth, np.inf).astype(np.float64)
    owner = np.full((H, W), -1)
    for dv in range(-radius, radius + 1):
        for du in range(-radius, radius + 1):
            u = np.rint(px[:, 0]).astype(int) + du
            v = np.rint(px[:, 1]).astype(int) + dv
            ok = (u >= 0) & (u < W) & (v >= 0) & (v < H) & (z > 0)
            order = np.argsort(-z[ok])  # far first, so the nearest point is written last
            uu, vv, zz, idx = u[ok][order], v[ok][order], z[ok][order], np.nonzero(ok)[0][order]
            win = zz < zbuf[vv, uu]
            zbuf[vv[win], uu[win]] = zz[win]
            owner[vv[win], uu[win]] = idx[win]
    mask = owner >= 0
    color[mask] = colours[owner[mask]]
    depth[mask] = zbuf[mask]
    return Frame(index=0, t_ns=0, color=color, depth=depth.astype(np.float32), camera_pose=cam.pose), mask


def data_to_world(folder: Path):
    """The map (N, 3) → (N, 3) from the data's frame and units to our world in metres, fixed by
    frame 185: scale from the tie's length, table levelled, the laid-out tie centred at the origin."""
    scale, plane = metres_per_unit(folder), table_plane(folder)
    ref, _ = load_cloud(folder, FRAMES[0])
    centre = 0.5 * (ref[:, [0, 2]].min(axis=0) + ref[:, [0, 2]].max(axis=0))
    height = ref[:, 1] - (plane[0] * ref[:, 0] + plane[1] * ref[:, 2] + plane[2])
    plane = plane + [0.0, 0.0, np.percentile(height, 5)]
    return lambda points: to_world(points, scale, plane, centre)


def real_views(cfg: Config, folder: Path, frames=FRAMES):
    """Yield (frame number, Frame, true mask, calibration) for the tie1 clouds in our camera."""
    cam = PinholeCamera.from_config(cfg.camera)
    calib = Calibration(K=cam.K, width=cam.width, height=cam.height)
    world = data_to_world(folder)
    with Renderer(cfg.render, seed=cfg.seed) as renderer:
        for n in frames:
            pts, col = load_cloud(folder, n)
            frame, truth = splat_view(renderer, cam, world(pts), col)
            yield n, frame, truth, calib
