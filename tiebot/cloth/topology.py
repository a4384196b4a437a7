"""Geometry checks used for validity and success: self-intersections and knot diagrams.

* :func:`self_intersections` finds pairs of triangles of one mesh that pass through each
  other, ignoring pairs that share a vertex (adjacent triangles always touch). It uses
  Open3D's triangle–triangle tests with a bounding-box broad phase.
* :func:`gauss_code` projects a tie's midline onto the table and lists its crossings in
  order along the tie, each marked over or under: the Gauss code of the knot diagram.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def self_intersections(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Pairs (K, 2) of triangle indices that intersect, among triangles sharing no vertex."""
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(vertices, dtype=np.float64)),
        o3d.utility.Vector3iVector(np.asarray(faces, dtype=np.int32)),
    )
    pairs = np.asarray(mesh.get_self_intersecting_triangles(), dtype=np.int64).reshape(-1, 2)
    if len(pairs) == 0:
        return pairs
    fa, fb = faces[pairs[:, 0]], faces[pairs[:, 1]]
    shares = (fa[:, :, None] == fb[:, None, :]).any(axis=(1, 2))
    return np.sort(pairs[~shares], axis=1)


def count_self_intersections(vertices: np.ndarray, faces: np.ndarray) -> int:
    """Number of intersecting non-adjacent triangle pairs (0 for a valid cloth state)."""
    return int(len(self_intersections(vertices, faces)))


@dataclass(frozen=True)
class Crossing:
    """One crossing of the projected midline with itself.

    Attributes:
        arcs: arc lengths (m) from the midline's start of the two passes, first < second.
        over: 0 if the first pass (smaller arc length) is on top, else 1.
        sign: +1 / -1, the handedness: sign of (over direction × under direction)·z.
        point: (x, y) of the crossing on the table, m.
        gap: height of the over pass above the under pass, m.
    """

    arcs: tuple[float, float]
    over: int
    sign: int
    point: tuple[float, float]
    gap: float


@dataclass(frozen=True)
class GaussCode:
    """Crossings of a midline diagram and the order in which the tie meets them."""

    crossings: tuple[Crossing, ...]
    sequence: tuple[tuple[int, str], ...]  # (crossing id, "O" or "U") in order along the tie

    def __len__(self) -> int:
        return len(self.crossings)

    @property
    def word(self) -> str:
        """E.g. ``"O1 U2 O3 U1 O2 U3"``: crossing ids from 1 in order of first meeting."""
        return " ".join(f"{s}{c + 1}" for c, s in self.sequence)

    @property
    def alternating(self) -> bool:
        """Over and under alternate along the tie (true of every reduced overhand diagram)."""
        marks = [s for _, s in self.sequence]
        return len(marks) >= 2 and all(a != b for a, b in zip(marks, marks[1:]))


def gauss_code(midline: np.ndarray, merge_distance: float = 0.0) -> GaussCode:
    """The Gauss code of a midline polyline (N, 3) projected onto the xy plane (the table).

    Segments sharing a vertex are not tested. Crossings closer than ``merge_distance`` (m)
    along *both* passes are merged into one: a tie lying doubled over itself would otherwise
    count every wiggle of two near-parallel midlines.
    """
    p = np.asarray(midline, dtype=np.float64)
    a, b = p[:-1], p[1:]
    n = len(a)
    seg_len = np.linalg.norm(b - a, axis=1)
    arc0 = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
    i, j = np.triu_indices(n, k=2)
    d1, d2 = (b - a)[i, :2], (b - a)[j, :2]
    r = a[j, :2] - a[i, :2]
    den = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    ok = np.abs(den) > 1e-12
    s = np.where(ok, (r[:, 0] * d2[:, 1] - r[:, 1] * d2[:, 0]) / np.where(ok, den, 1), -1)
    t = np.where(ok, (r[:, 0] * d1[:, 1] - r[:, 1] * d1[:, 0]) / np.where(ok, den, 1), -1)
    hit = ok & (s >= 0) & (s < 1) & (t >= 0) & (t < 1)
    i, j, s, t = i[hit], j[hit], s[hit], t[hit]
    zi = a[i, 2] + s * (b - a)[i, 2]
    zj = a[j, 2] + t * (b - a)[j, 2]
    arcs_i, arcs_j = arc0[i] + s * seg_len[i], arc0[j] + t * seg_len[j]
    order = np.argsort(arcs_i)
    raw = []
    for k in order:
        over = 0 if zi[k] >= zj[k] else 1
        dov, dun = (d1[hit][k], d2[hit][k]) if over == 0 else (d2[hit][k], d1[hit][k])
        sign = 1 if dov[0] * dun[1] - dov[1] * dun[0] > 0 else -1
        pt = a[i[k], :2] + s[k] * d1[hit][k]
        raw.append(Crossing((float(arcs_i[k]), float(arcs_j[k])), over, sign, (float(pt[0]), float(pt[1])), float(abs(zi[k] - zj[k]))))
    crossings: list[Crossing] = []
    for c in raw:
        if merge_distance > 0 and any(
            abs(c.arcs[0] - m.arcs[0]) < merge_distance and abs(c.arcs[1] - m.arcs[1]) < merge_distance for m in crossings
        ):
            continue
        crossings.append(c)
    passes = []
    for cid, c in enumerate(crossings):
        passes.append((c.arcs[0], cid, "O" if c.over == 0 else "U"))
        passes.append((c.arcs[1], cid, "U" if c.over == 0 else "O"))
    passes.sort()
    # Renumber crossings by first meeting so that equal diagrams give equal words.
    first: dict[int, int] = {}
    for _, cid, _ in passes:
        first.setdefault(cid, len(first))
    ordered = tuple(crossings[k] for k in sorted(first, key=first.get))
    sequence = tuple((first[cid], mark) for _, cid, mark in passes)
    return GaussCode(ordered, sequence)
