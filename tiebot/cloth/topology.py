"""Geometry checks used for validity and success: self-intersections and knot diagrams.

* :func:`self_intersections` finds pairs of triangles of one mesh that pass through each
  other, ignoring pairs that share a vertex (adjacent triangles always touch): a vectorised
  bounding-box broad phase, then a separating-axis test with a tolerance. Written here
  because Open3D's ``get_self_intersecting_triangles`` (used first) reported coplanar
  triangles lying side by side — a cloth resting flat on a table — as intersecting, and
  because the check must be deterministic: the demo's retries depend on it.
* :func:`gauss_code` projects a tie's midline onto the table and lists its crossings in
  order along the tie, each marked over or under: the Gauss code of the knot diagram.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def self_intersections(vertices: np.ndarray, faces: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """Pairs (K, 2) of triangle indices that intersect, among triangles sharing no vertex.

    Args:
        vertices: (V, 3) positions, m.
        faces: (F, 3) triangles.
        tol: overlap (m) below which two triangles count as touching, not intersecting.
    """
    v = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    tri = v[faces]
    lo, hi = tri.min(axis=1) - tol, tri.max(axis=1) + tol
    pairs = []
    n = len(faces)
    # Broad phase: bounding-box overlap, in row blocks to bound memory (n² / 2 pairs).
    block = max(1, 2_000_000 // max(n, 1))
    for start in range(0, n, block):
        rows = np.arange(start, min(n, start + block))
        ov = np.all((lo[rows, None, :] <= hi[None, :, :]) & (hi[rows, None, :] >= lo[None, :, :]), axis=2)
        ov &= np.arange(n)[None, :] > rows[:, None]
        i, j = np.nonzero(ov)
        pairs.append(np.stack([rows[i], j], axis=1))
    pairs = np.concatenate(pairs) if pairs else np.empty((0, 2), dtype=np.int64)
    if len(pairs) == 0:
        return pairs
    fa, fb = faces[pairs[:, 0]], faces[pairs[:, 1]]
    shares = (fa[:, :, None] == fb[:, None, :]).any(axis=(1, 2))
    pairs = pairs[~shares]
    real = _overlapping(tri[pairs[:, 0]], tri[pairs[:, 1]], tol)
    return pairs[real]


def _overlapping(A: np.ndarray, B: np.ndarray, tol: float) -> np.ndarray:
    """True where triangles A, B (K, 3, 3) interpenetrate by more than ``tol`` (m), not touch.

    Separating-axis test: non-coplanar triangles must each straddle the other's plane and
    overlap along every edge-cross-edge axis; coplanar ones must overlap along every in-plane
    edge normal.
    """

    def unit(x):
        n = np.linalg.norm(x, axis=-1, keepdims=True)
        return np.where(n > 1e-15, x / np.where(n > 1e-15, n, 1.0), 0.0), n[..., 0] > 1e-15

    def depth(u):
        pa = np.einsum("kij,kj->ki", A, u)
        pb = np.einsum("kij,kj->ki", B, u)
        return np.minimum(pa.max(1), pb.max(1)) - np.maximum(pa.min(1), pb.min(1))

    ea = np.roll(A, -1, axis=1) - A
    eb = np.roll(B, -1, axis=1) - B
    na, _ = unit(np.cross(ea[:, 0], ea[:, 1]))
    nb, _ = unit(np.cross(eb[:, 0], eb[:, 1]))
    da = np.einsum("kij,kj->ki", B - A[:, :1], na)  # B's vertices above/below A's plane
    db = np.einsum("kij,kj->ki", A - B[:, :1], nb)
    coplanar = np.abs(da).max(1) <= tol
    straddle = (da.min(1) < -tol) & (da.max(1) > tol) & (db.min(1) < -tol) & (db.max(1) > tol)
    cross_ok = np.ones(len(A), dtype=bool)
    for i in range(3):
        for j in range(3):
            u, ok = unit(np.cross(ea[:, i], eb[:, j]))
            # An axis along a face normal gives that face zero width: the straddle test covers it.
            ok &= (np.abs((u * na).sum(1)) < 1 - 1e-9) & (np.abs((u * nb).sum(1)) < 1 - 1e-9)
            cross_ok &= ~ok | (depth(u) > tol)
    plane_ok = np.ones(len(A), dtype=bool)
    for n, e in ((na, ea), (nb, eb)):
        for i in range(3):
            u, ok = unit(np.cross(n, e[:, i]))
            plane_ok &= ~ok | (depth(u) > tol)
    return np.where(coplanar, plane_ok, straddle & cross_ok)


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

    def same_as(self, other: GaussCode) -> bool:
        """The same diagram: the same word (crossings met in the same order, over or under)
        and the same handedness at each crossing; where the crossings lie is not compared."""
        return self.word == other.word and [c.sign for c in self.crossings] == [c.sign for c in other.crossings]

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
