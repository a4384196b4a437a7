"""Ground-truth images for perception: the material coordinate (UV) of every cloth pixel.

A pixel's UV names the material point it shows, so a true correspondence between two
frames is known: the same UV, wherever the cloth has moved. Rays through the pixel
centres are cast against the cloth's mid-surface with Open3D's ray caster (Embree); the
first hit's triangle and barycentric coordinates interpolate the vertices' UV.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d

from tiebot.render.camera import PinholeCamera


def pixel_rays(cam: PinholeCamera, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """(N, 6) world rays (origin, unit direction) through the centres of pixels (rows, cols)."""
    d_cam = np.stack([(cols - cam.K[0, 2]) / cam.K[0, 0], (rows - cam.K[1, 2]) / cam.K[1, 1], np.ones(len(rows))], axis=1)
    d = d_cam @ cam.pose[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.broadcast_to(cam.pose[:3, 3], d.shape)
    return np.concatenate([o, d], axis=1).astype(np.float32)


def cast_first_hits(vertices: np.ndarray, faces: np.ndarray, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First triangle hit by each ray.

    Returns:
        face (N,) int64 (-1 where the ray misses) and barycentric weights (N, 3) of the hit
        point on that triangle's vertices (a, b, c).
    """
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.uint32))
    )
    hit = scene.cast_rays(o3d.core.Tensor(np.ascontiguousarray(rays, np.float32)))
    face = hit["primitive_ids"].numpy().astype(np.int64)
    face[~np.isfinite(hit["t_hit"].numpy())] = -1
    b12 = hit["primitive_uvs"].numpy().astype(np.float64)  # weights of vertices b and c
    bary = np.concatenate([1.0 - b12.sum(axis=1, keepdims=True), b12], axis=1)
    return face, bary


def uv_image(cam: PinholeCamera, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Material coordinates of the pixels in ``mask``.

    Args:
        cam: the camera that rendered the view.
        vertices: (V, 3) cloth positions, m, world.
        faces: (F, 3) triangles.
        uv: (V, 2) material coordinates of the vertices.
        mask: (H, W) bool, the visible cloth pixels (occluders already excluded).

    Returns:
        (H, W, 2) float32 UV; NaN outside ``mask`` and where the mid-surface is missed
        (silhouette pixels that only the rendered layers' offset covers).
    """
    out = np.full((cam.height, cam.width, 2), np.nan, np.float32)
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return out
    face, bary = cast_first_hits(vertices, faces, pixel_rays(cam, rows, cols))
    ok = face >= 0
    tri = np.asarray(faces)[face[ok]]
    out[rows[ok], cols[ok]] = np.einsum("nk,nkc->nc", bary[ok], np.asarray(uv)[tri]).astype(np.float32)
    return out
