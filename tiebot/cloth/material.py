"""Material points: from a UV coordinate to the point of a deformed cloth that carries it."""

from __future__ import annotations

import numpy as np

from tiebot.render.ground_truth import cast_first_hits


class MaterialLocator:
    """Finds the triangle and barycentric weights of UV coordinates in a cloth's UV layout.

    The UV layout (vertices at (u, v, 0)) is ray cast from above, so any triangulation with
    a one-to-one UV map works (tie, towel, a finer or coarser template).

    Args:
        uv: (V, 2) material coordinates of the vertices.
        faces: (F, 3) triangles.
    """

    def __init__(self, uv: np.ndarray, faces: np.ndarray):
        self.uv = np.asarray(uv, np.float64)
        self.faces = np.asarray(faces, np.int64)
        self._flat = np.concatenate([self.uv, np.zeros((len(self.uv), 1))], axis=1)

    def locate(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Face (N,) (-1 outside the cloth) and barycentric weights (N, 3) of UV points (N, 2)."""
        q = np.asarray(uv, np.float64).reshape(-1, 2)
        rays = np.zeros((len(q), 6))
        rays[:, :2] = q
        rays[:, 2] = 1.0
        rays[:, 5] = -1.0
        face, bary = cast_first_hits(self._flat, self.faces, rays)
        face[~np.isfinite(q).all(axis=1)] = -1
        return face, bary

    def points(self, positions: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """World points (N, 3) carrying ``uv`` (N, 2) when the vertices are at ``positions``.

        NaN rows where a UV lies outside the cloth.
        """
        face, bary = self.locate(uv)
        out = np.full((len(face), 3), np.nan)
        ok = face >= 0
        tri = self.faces[face[ok]]
        out[ok] = np.einsum("nk,nkc->nc", bary[ok], np.asarray(positions, np.float64)[tri])
        return out


def transfer(src_uv: np.ndarray, src_faces: np.ndarray, src_positions: np.ndarray, dst_uv: np.ndarray) -> np.ndarray:
    """Positions (N, 3) of the material points ``dst_uv`` (N, 2) on a cloth whose vertices (UV
    ``src_uv``) are at ``src_positions``: a shape carried over to another mesh of the same cloth.

    UVs on the border of the layout may miss its triangles by rounding; those are pulled
    towards the layout's centre by up to 1e-4 until they hit.
    """
    loc = MaterialLocator(src_uv, src_faces)
    q = np.asarray(dst_uv, np.float64).copy()
    out = loc.points(src_positions, q)
    mid = loc.uv.mean(axis=0)
    for eps in (1e-6, 1e-5, 1e-4):
        miss = ~np.isfinite(out).all(axis=1)
        if not miss.any():
            break
        q[miss] += eps * np.sign(mid - q[miss])
        out[miss] = loc.points(src_positions, q[miss])
    if not np.isfinite(out).all():
        raise ValueError(f"{int((~np.isfinite(out).all(axis=1)).sum())} material points lie outside the source cloth's UV layout")
    return out
