"""Automatic initial alignment: the tie template laid along a tie seen lying on the table.

TieBot aligns the first mesh by hand; here it is fitted to the first frame's segmented cloud:

1. the cloud's footprint on the table is subsampled (farthest points) and joined into a
   neighbour graph; two Dijkstra sweeps give its geodesic diameter, tip to tip;
2. every point gets its graph distance from one tip, and the centroids of slices of that
   distance are the midline (smoothed), in any curve, an S-shape included;
3. the wide end is the one whose slices are wider; length and width scales are the observed
   midline length and median slice width over the template's;
4. the (scaled) template is laid along the midline, front or back up, and settled in the
   simulator.

The tie must lie on the table, unknotted, with its two tips visible.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from tiebot.cloth.template import ClothTemplate


class AlignmentError(ValueError):
    """A cloud the alignment cannot lay the tie along (too few points, no single strip)."""


@dataclass
class Midline:
    """The observed tie: midline (M, 2) in the table plane from the wide tip, its arc length
    (M,) m, and the width (M,) m across it."""

    points: np.ndarray
    arclength: np.ndarray
    width: np.ndarray

    @property
    def length(self) -> float:
        return float(self.arclength[-1])


@dataclass
class Alignment:
    """The fitted tie: ``template`` (scaled to the observed size), its ``positions`` (V, 3) m
    after settling, the midline it was laid along, the scales and the side up."""

    template: ClothTemplate
    positions: np.ndarray
    midline: Midline
    length_scale: float
    width_scale: float
    front_up: bool


def _graph(nodes: np.ndarray, radius: float):
    tree = cKDTree(nodes)
    pairs = tree.query_pairs(radius, output_type="ndarray")
    w = np.linalg.norm(nodes[pairs[:, 0]] - nodes[pairs[:, 1]], axis=1)
    n = len(nodes)
    return coo_matrix((np.r_[w, w], (np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]])), shape=(n, n)).tocsr()


def fit_midline(points: np.ndarray, nodes: int = 400, slice_length: float = 0.02, smooth: float = 1.5) -> Midline:
    """The midline of a strip-shaped cloud lying on the table (only x, y are used).

    Args:
        points: (N, 3) or (N, 2) m.
        nodes: graph nodes (farthest-point samples of the footprint).
        slice_length: m of geodesic distance per midline sample.
        smooth: Gaussian smoothing of the slice centroids, in slices.

    Raises:
        AlignmentError: fewer than 50 points, or the footprint falls apart into pieces.
    """
    xy = np.asarray(points, np.float64)[:, :2]
    if len(xy) < 50:
        raise AlignmentError(f"{len(xy)} points are too few to find the tie's midline")
    import fpsample

    idx = fpsample.bucket_fps_kdline_sampling(np.c_[xy, np.zeros(len(xy))].astype(np.float32), min(nodes, len(xy)), h=7, start_idx=0)
    node_xy = xy[np.asarray(idx, np.int64)]
    spacing = float(np.median(cKDTree(node_xy).query(node_xy, k=2)[0][:, 1]))
    # The smallest neighbour radius that joins the footprint (real clouds have holes: a gap
    # the graph must bridge); too large a radius would cut across the tie's own bends.
    for mult in (2.5, 4.0, 6.0, 9.0):
        graph = _graph(node_xy, mult * spacing)
        n_parts, labels = connected_components(graph, directed=False)
        main = np.bincount(labels).argmax()
        if (labels == main).mean() >= 0.9:
            break
    else:
        raise AlignmentError(f"the tie's footprint falls into {n_parts} pieces (largest {100 * (labels == main).mean():.0f} % of it, "
                             f"with neighbours up to {mult * spacing:.3f} m apart)")
    d0 = dijkstra(graph, indices=int(np.flatnonzero(labels == main)[0]))
    a = int(np.where(np.isfinite(d0), d0, -1).argmax())
    dist = dijkstra(graph, indices=a)
    b = int(np.where(np.isfinite(dist), dist, -1).argmax())
    # Every point takes the geodesic distance of its nearest node (plus the way to it).
    near_d, near = cKDTree(node_xy).query(xy)
    s = dist[near]
    ok = np.isfinite(s)
    xy, s = xy[ok], s[ok]
    total = float(dist[b])
    bins = max(4, int(np.ceil(total / slice_length)))
    which = np.minimum((s / total * bins).astype(int), bins - 1)
    cent = np.array([xy[which == k].mean(axis=0) if (which == k).any() else [np.nan, np.nan] for k in range(bins)])
    good = np.isfinite(cent).all(axis=1)
    cent = cent[good]
    cent = gaussian_filter1d(cent, smooth, axis=0, mode="nearest")
    # The tips themselves: the diameter's ends (a tie's pointed tips lie on its midline).
    line = np.vstack([node_xy[a], cent, node_xy[b]])
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    keep = np.r_[True, seg > 1e-6]
    line = line[keep]
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))]
    width = _widths(xy, line, arc)
    mid = Midline(line, arc, width)
    third = max(1, len(arc) // 3)
    if width[-third:].mean() > width[:third].mean():  # start at the wide tip
        mid = Midline(line[::-1].copy(), arc[-1] - arc[::-1], width[::-1].copy())
    return mid


def _frames(line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents and left normals (tangent turned +90°) at the polyline's points."""
    t = np.gradient(line, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    return t, np.c_[-t[:, 1], t[:, 0]]


def _widths(xy: np.ndarray, line: np.ndarray, arc: np.ndarray) -> np.ndarray:
    """Width across the midline at each of its points: the spread of the points nearest to it."""
    _, nearest = cKDTree(line).query(xy)
    _, left = _frames(line)
    off = np.einsum("nd,nd->n", xy - line[nearest], left[nearest])
    width = np.full(len(line), np.nan)
    for k in range(len(line)):
        o = off[nearest == k]
        if len(o) >= 5:
            # The 3rd to 97th percentile of points spread evenly across is 94 % of the width.
            width[k] = (np.percentile(o, 97) - np.percentile(o, 3)) / 0.94
    ok = np.isfinite(width)
    return np.interp(arc, arc[ok], width[ok]) if ok.any() else np.zeros(len(line))


def template_widths(tpl: ClothTemplate) -> tuple[np.ndarray, np.ndarray]:
    """Midline arc length (rows,) and width (rows,) of the template at rest."""
    grid = np.arange(tpl.num_vertices).reshape(tpl.rows, tpl.cols)
    w = np.linalg.norm(tpl.vertices[grid[:, -1], :2] - tpl.vertices[grid[:, 0], :2], axis=1)
    return tpl.midline_arclength(), w


def scaled_template(tpl: ClothTemplate, length_scale: float, width_scale: float) -> ClothTemplate:
    """The template stretched along (x) and across (y) its rest shape."""
    return dataclasses.replace(tpl, vertices=tpl.vertices * [length_scale, width_scale, 1.0])


def lay_along(tpl: ClothTemplate, mid: Midline, front_up: bool = True, height: float = 0.0) -> np.ndarray:
    """Template vertices (V, 3) laid flat along ``mid``: the rest position along the tie goes to
    arc length, across it to the midline's normal (left for front up, right for back up).

    A template longer or shorter than the midline seen (tips cut by the image border, say) is
    centred on it and runs straight on beyond its ends.
    """
    rest = tpl.vertices
    s = rest[:, 0] - rest[tpl.midline[0], 0]  # the wide tip's midline vertex at s = 0
    s = s + 0.5 * (mid.length - float(tpl.midline_arclength()[-1]))
    t, left = _frames(mid.points)
    # Positions and frames along the midline by arc length; straight on beyond the tips.
    sc = np.clip(s, 0.0, mid.length)
    base = np.c_[np.interp(sc, mid.arclength, mid.points[:, 0]), np.interp(sc, mid.arclength, mid.points[:, 1])]
    tan = np.c_[np.interp(sc, mid.arclength, t[:, 0]), np.interp(sc, mid.arclength, t[:, 1])]
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-12)
    nrm = np.c_[-tan[:, 1], tan[:, 0]]
    base = base + (s - sc)[:, None] * tan
    side = 1.0 if front_up else -1.0
    xy = base + side * rest[:, 1:2] * nrm
    return np.c_[xy, np.full(len(xy), height)]


def front_is_up(colours: np.ndarray, front: np.ndarray, back: np.ndarray) -> bool:
    """Whether the visible colours (N, 3) in [0, 1] are nearer the front colour than the back's
    (by chromaticity, so shading does not matter)."""
    def chroma(c):
        c = np.asarray(c, np.float64).reshape(-1, 3)
        return c / np.maximum(c.sum(axis=1, keepdims=True), 1e-9)

    c = chroma(colours)
    return bool(np.linalg.norm(c - chroma(front), axis=1).mean() <= np.linalg.norm(c - chroma(back), axis=1).mean())


def align(points: np.ndarray, tpl: ClothTemplate, front_up: bool = True, scale: bool = True, height: float = 0.0,
          settle=None) -> Alignment:
    """Lay ``tpl`` along the tie in ``points`` (N, 3) m, world frame with the table at z = 0.

    Args:
        front_up: which side faces the camera.
        scale: fit the template's length and width to the cloud (else keep its size).
        height: m above the table to lay the mesh at (e.g. the simulator's particle radius).
        settle: ``f(template, positions) -> positions``, e.g. a few hundred simulator steps;
            ``None`` keeps the laid-out mesh.
    """
    mid = fit_midline(points)
    arc, w = template_widths(tpl)
    ls = mid.length / float(arc[-1]) if scale else 1.0
    # Width: the observed over the template's at the same fraction, over the middle 80 %
    # (the tips' widths are all edge).
    frac = mid.arclength / mid.length
    inner = (frac > 0.1) & (frac < 0.9)
    tpl_w = np.interp(frac * arc[-1], arc, w)
    ws = float(np.median(mid.width[inner] / tpl_w[inner])) if scale and inner.any() else 1.0
    fitted = scaled_template(tpl, ls, ws) if scale else tpl
    pos = lay_along(fitted, mid, front_up, height)
    if settle is not None:
        pos = np.asarray(settle(fitted, pos), np.float64)
    return Alignment(fitted, pos, mid, ls, ws, front_up)
