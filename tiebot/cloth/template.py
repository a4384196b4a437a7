"""Cloth templates: a parametric tie and a towel, as structured triangle grids with UV.

Both templates share one interface, :class:`ClothTemplate`. A template lies flat in the
world's table plane (z = 0, normal +z is the *front* side), centred on the origin, with its
long axis along +x. Vertex ``i * cols + j`` sits in row ``i`` (along the cloth) and column
``j`` (across); column ``cols // 2`` is the midline.

Tie (``u`` runs from the wide tip, u = 0, to the narrow tip, u = 1; ``v`` across, 0 … 1):

* width tapers smoothly (half-cosine) from ``wide_width`` to ``narrow_width``;
* each end is a 90° point: the midline vertex of the end row is the tip and the edge
  vertices of that row sit half a width behind it;
* keypoints: the 5 midline vertices nearest to ``keypoint_fractions`` of the midline's arc
  length (default 0.03, 0.25, 0.5, 0.75, 0.97: near each tip, and the quarter points).
  This reads the paper's Fig. 4 as "ends and points along the midline"; the ends are inset by
  3 % so that a keypoint's midline direction (its x axis) is well defined;
* grasp candidates: ``num_candidates`` midline vertices evenly spaced by arc length, tips
  included (paper appendix, "How to Control Tie"), each with its 1-ring grasp region.

Towel (``u`` along the long side, ``v`` across): keypoints are the four corners (in order
(0,0), (0,1), (1,1), (1,0) of (u, v)) and the centre; candidates are border vertices evenly
spaced along the perimeter, starting at the corner u = v = 0, since folding grasps edges.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

import json
from pathlib import Path

import numpy as np

from tiebot.config import TieConfig, TowelConfig
from tiebot.io.mesh import MeshData, MeshFileError, read_ply, write_ply

FRONT, BACK = 0, 1


@dataclass(frozen=True, eq=False)
class ClothTemplate:
    """A cloth mesh in its rest state with the indices later stages need.

    Attributes:
        name: ``"tie"`` or ``"towel"``.
        vertices: (V, 3) rest positions, m, world frame (table plane z = 0).
        uv: (V, 2) material coordinates in [0, 1]: u along, v across.
        faces: (F, 3) triangles, wound so that the front side's normal is +z at rest.
        rows: vertex rows along the cloth.
        cols: vertices across the cloth.
        midline: (rows,) midline vertex indices, from u = 0 to u = 1.
        keypoints: (5,) keypoint vertex indices, in their defined order.
        candidates: (K,) grasp candidate vertex indices.
    """

    name: str
    vertices: np.ndarray
    uv: np.ndarray
    faces: np.ndarray
    rows: int
    cols: int
    midline: np.ndarray
    keypoints: np.ndarray
    candidates: np.ndarray
    meta: dict[str, float] = field(default_factory=dict)

    @property
    def num_vertices(self) -> int:
        return len(self.vertices)

    @cached_property
    def edges(self) -> np.ndarray:
        """(E, 2) unique undirected edges, sorted, lower index first."""
        e = np.concatenate([self.faces[:, [0, 1]], self.faces[:, [1, 2]], self.faces[:, [2, 0]]])
        e = np.sort(e, axis=1)
        return np.unique(e, axis=0)

    @cached_property
    def _neighbours(self) -> list[np.ndarray]:
        nbrs: list[list[int]] = [[] for _ in range(self.num_vertices)]
        for a, b in self.edges:
            nbrs[a].append(int(b))
            nbrs[b].append(int(a))
        return [np.array(sorted(n), dtype=np.int64) for n in nbrs]

    def one_ring(self, vertex: int) -> np.ndarray:
        """The vertex and its edge-connected neighbours (the paper's grasp region), sorted."""
        return np.unique(np.concatenate([[vertex], self._neighbours[vertex]]))

    def grasp_region(self, vertex: int, radius: float | None = None) -> np.ndarray:
        """Vertices grasped when a gripper closes on ``vertex``.

        Args:
            vertex: centre vertex index.
            radius: if given, every vertex within this rest-state distance (m) of the centre is
                added to the 1-ring; a patch of ≈ 1.5 cm avoids local stretching on fine meshes.
        """
        ring = self.one_ring(vertex)
        if radius is None:
            return ring
        d = np.linalg.norm(self.vertices - self.vertices[vertex], axis=1)
        return np.union1d(ring, np.flatnonzero(d <= radius))

    def grasp_rows(self, vertex: int, half_rows: int = 1) -> np.ndarray:
        """Every vertex of the rows within ``half_rows`` of ``vertex``'s row: a gripper closed
        across the whole width of a narrow cloth such as a tie.

        A patch that holds only part of a row leaves free vertices of that row between pinned
        ones; turning the grasp then pinches them into a crease that intersects itself.
        """
        r = vertex // self.cols
        lo, hi = max(0, r - half_rows), min(self.rows - 1, r + half_rows)
        return np.arange(lo * self.cols, (hi + 1) * self.cols)

    @property
    def candidate_rings(self) -> list[np.ndarray]:
        return [self.one_ring(int(c)) for c in self.candidates]

    def render_faces(self) -> tuple[np.ndarray, np.ndarray]:
        """Double-sided triangles for two-coloured rendering.

        Returns:
            faces: (2F, 3): the F front triangles, then the same triangles reversed (back side).
            side: (2F,) ``FRONT`` (0) or ``BACK`` (1) for each triangle.
        """
        faces = np.concatenate([self.faces, self.faces[:, ::-1]])
        side = np.repeat(np.array([FRONT, BACK], dtype=np.uint8), len(self.faces))
        return faces, side

    def triangle_areas(self, positions: np.ndarray | None = None) -> np.ndarray:
        p = self.vertices if positions is None else positions
        a, b, c = p[self.faces[:, 0]], p[self.faces[:, 1]], p[self.faces[:, 2]]
        return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)

    @property
    def area(self) -> float:
        """Rest area, m²."""
        return float(self.triangle_areas().sum())

    def midline_arclength(self, positions: np.ndarray | None = None) -> np.ndarray:
        """Cumulative arc length (m) along the midline vertices, starting at 0."""
        p = (self.vertices if positions is None else positions)[self.midline]
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])

    def keypoint_arclength(self) -> np.ndarray:
        """(K,) m: each keypoint's arc length along the rest midline from u = 0."""
        where = {int(v): i for i, v in enumerate(self.midline)}
        missing = [int(k) for k in self.keypoints if int(k) not in where]
        if missing:
            raise ValueError(f"keypoint vertices {missing} are not on the midline")
        return self.midline_arclength()[[where[int(k)] for k in self.keypoints]]

    def boundary_loop(self) -> np.ndarray:
        """Border vertex indices in order, counter-clockwise seen from +z, starting at vertex 0."""
        r, c = self.rows, self.cols
        idx = np.arange(r * c).reshape(r, c)
        # Row 0 runs along -x end; walk: row 0 across (+y), then last column along, back, first column.
        loop = np.concatenate([idx[0, :], idx[1:, -1], idx[-1, -2::-1], idx[-2:0:-1, 0]])
        return np.roll(loop[::-1], 1) if _signed_area(self.vertices[loop, :2]) < 0 else loop


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _grid_faces(rows: int, cols: int) -> np.ndarray:
    """Two triangles per quad, diagonals mirrored about the midline so that each midline
    vertex's 1-ring is left-right symmetric."""
    mid = cols // 2
    faces = []
    for i in range(rows - 1):
        for j in range(cols - 1):
            a, b = i * cols + j, (i + 1) * cols + j  # (i, j), (i+1, j)
            c, d = a + 1, b + 1  # (i, j+1), (i+1, j+1)
            if j < mid:  # diagonal a–d
                faces += [(a, b, d), (a, d, c)]
            else:  # diagonal b–c
                faces += [(a, b, c), (b, d, c)]
    return np.asarray(faces, dtype=np.int64)


def _nearest_by_arclength(s: np.ndarray, targets: np.ndarray) -> np.ndarray:
    return np.abs(s[None, :] - targets[:, None]).argmin(axis=1)


def tie_width(cfg: TieConfig, s: np.ndarray) -> np.ndarray:
    """Tie width (m) at midline distance ``s`` (m) from the wide tip, ignoring the points."""
    t = np.clip(s / cfg.length, 0.0, 1.0)
    return cfg.narrow_width + (cfg.wide_width - cfg.narrow_width) * 0.5 * (1.0 + np.cos(np.pi * t))


def make_tie(cfg: TieConfig) -> ClothTemplate:
    """Build the tie template from its parameters (see the module docstring)."""
    rows, cols, L = cfg.rows, cfg.cols, cfg.length
    s = np.linspace(0.0, L, rows)
    w = np.linspace(-1.0, 1.0, cols)
    S, Wc = np.meshgrid(s, w, indexing="ij")
    half = 0.5 * tie_width(cfg, S)
    # 90° points: the edge of each end row sits half a width behind the tip; the offset fades
    # out over twice that distance, which keeps x monotone along every column.
    tip_w, tip_n = 0.5 * cfg.wide_width, 0.5 * cfg.narrow_width
    x = S + tip_w * np.abs(Wc) * np.clip(1.0 - S / (2 * tip_w), 0.0, None)
    x -= tip_n * np.abs(Wc) * np.clip(1.0 - (L - S) / (2 * tip_n), 0.0, None)
    y = Wc * half
    vertices = np.stack([x - L / 2, y, np.zeros_like(x)], axis=-1).reshape(-1, 3)
    uv = np.stack([S / L, (Wc + 1) / 2], axis=-1).reshape(-1, 2)
    midline = np.arange(rows) * cols + cols // 2
    arc = np.linspace(0.0, L, rows)  # midline is straight at rest: arc length = s
    keypoints = midline[_nearest_by_arclength(arc, np.asarray(cfg.keypoint_fractions) * L)]
    cand_rows = np.unique(np.round(np.linspace(0, rows - 1, cfg.num_candidates)).astype(np.int64))
    meta = {"length": L, "wide_width": cfg.wide_width, "narrow_width": cfg.narrow_width}
    return _grid_template("tie", vertices, uv, rows, cols, keypoints, midline[cand_rows], meta)


def _grid_template(name, vertices, uv, rows, cols, keypoints, candidates, meta) -> ClothTemplate:
    return ClothTemplate(
        name=name,
        vertices=vertices,
        uv=uv,
        faces=_grid_faces(rows, cols),
        rows=rows,
        cols=cols,
        midline=np.arange(rows) * cols + cols // 2,
        keypoints=np.asarray(keypoints, dtype=np.int64),
        candidates=np.asarray(candidates, dtype=np.int64),
        meta=meta,
    )


def make_towel(cfg: TowelConfig) -> ClothTemplate:
    """Build the towel template from its parameters (see the module docstring)."""
    rows, cols = cfg.rows, cfg.cols
    u = np.linspace(0.0, 1.0, rows)
    v = np.linspace(0.0, 1.0, cols)
    U, V = np.meshgrid(u, v, indexing="ij")
    vertices = np.stack([(U - 0.5) * cfg.length, (V - 0.5) * cfg.width, np.zeros_like(U)], -1).reshape(-1, 3)
    uv = np.stack([U, V], axis=-1).reshape(-1, 2)
    idx = np.arange(rows * cols).reshape(rows, cols)
    keypoints = [idx[0, 0], idx[0, -1], idx[-1, -1], idx[-1, 0], idx[rows // 2, cols // 2]]
    meta = {"length": cfg.length, "width": cfg.width}
    tpl = _grid_template("towel", vertices, uv, rows, cols, keypoints, [], meta)
    loop = tpl.boundary_loop()
    if cfg.num_candidates > len(loop):
        raise ValueError(f"towel: num_candidates ({cfg.num_candidates}) exceeds border vertices ({len(loop)})")
    p = vertices[loop]
    seg = np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
    targets = np.arange(cfg.num_candidates) * seg.sum() / cfg.num_candidates
    picks = loop[_nearest_by_arclength(arc, targets)]
    if len(np.unique(picks)) != len(picks):
        raise ValueError(f"towel: {cfg.num_candidates} candidates do not fit {len(loop)} border vertices uniquely")
    return dataclasses.replace(tpl, candidates=np.asarray(picks, dtype=np.int64))


_COMMENT = "tiebot-template "


def save_template(tpl: ClothTemplate, path: str | Path) -> None:
    """Write a template as a PLY: double-sided faces with ``side``, UV, and index elements."""
    faces, side = tpl.render_faces()
    info = {"name": tpl.name, "rows": tpl.rows, "cols": tpl.cols, **tpl.meta}
    write_ply(
        path,
        MeshData(
            vertices=tpl.vertices,
            faces=faces,
            uv=tpl.uv,
            face_side=side,
            indices={"midline": tpl.midline, "keypoint": tpl.keypoints, "candidate": tpl.candidates},
            comments=[_COMMENT + json.dumps(info, sort_keys=True)],
        ),
    )


def load_template(path: str | Path) -> ClothTemplate:
    """Read a template written by :func:`save_template`.

    Raises:
        MeshFileError: if the file is no tiebot template.
    """
    mesh = read_ply(path)
    info = next((json.loads(c[len(_COMMENT) :]) for c in mesh.comments if c.startswith(_COMMENT)), None)
    missing = [k for k in ("midline", "keypoint", "candidate") if k not in mesh.indices]
    if info is None or missing or mesh.uv is None or mesh.face_side is None:
        raise MeshFileError(f"{path}: not a tiebot template (missing {missing or 'header/uv/side'})")
    return ClothTemplate(
        name=info.pop("name"),
        vertices=mesh.vertices,
        uv=mesh.uv,
        faces=mesh.faces[mesh.face_side == FRONT],
        rows=int(info.pop("rows")),
        cols=int(info.pop("cols")),
        midline=mesh.indices["midline"],
        keypoints=mesh.indices["keypoint"],
        candidates=mesh.indices["candidate"],
        meta={k: float(v) for k, v in info.items()},
    )
