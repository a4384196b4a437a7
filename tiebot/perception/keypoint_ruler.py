"""Keypoints placed by their arc length from the wide tip, measured on the cloud.

A single-cloud detector places a keypoint in the middle of a plain strip by the cloth it sees
around it; where a hand hides the narrow end it slides the keypoints it can see towards the wide
tip (Table 3's frame 20: keypoint 2 3.6 cm along its own x axis, 0.0 across; the same net on a
clean render of the shape is within 2 cm: docs/keypoints.md, "Hidden extent"). The wide tip is
found within millimetres, and the tie is all but inextensible, so keypoint k lies the template's
arc length s_k - s_0 from it along the cloth. The cloud's geodesic distance from the decoded
wide tip (shortest paths over a k-nearest-neighbour graph, scipy) picks, among the points the
net gives keypoint k, those at that distance.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree


def cloud_geodesic(points: np.ndarray, source: np.ndarray, neighbours: int, max_edge: float) -> np.ndarray:
    """Shortest-path distances (m) over the cloud from its point nearest ``source``.

    Args:
        points: (N, 3) m.
        source: (3,) m.
        neighbours: each point's edges to its nearest points.
        max_edge: longer edges are left out (a gap the camera does not see across), m.

    Returns:
        (N,) m; ``inf`` where no path of short edges reaches.
    """
    tree = cKDTree(points)
    d, j = tree.query(points, neighbours + 1)
    i = np.repeat(np.arange(len(points)), neighbours)
    d, j = d[:, 1:].ravel(), j[:, 1:].ravel()
    ok = d < max_edge
    graph = coo_matrix((d[ok], (i[ok], j[ok])), shape=(len(points), len(points))).tocsr()
    return dijkstra(graph, directed=False, indices=int(tree.query(source)[1]))


def ruler_positions(points: np.ndarray, prob: np.ndarray, positions: np.ndarray, arc: np.ndarray, tau: float,
                    top: int, neighbours: int, max_edge: float) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints 1..K-1 re-placed by their arc length from keypoint 0.

    Each point's weight for keypoint k is its probability times exp(-(g - (s_k - s_0))^2 / 2 tau^2),
    g its geodesic distance from keypoint 0; the position is the weighted mean of the ``top``
    heaviest. A keypoint with no point within 3 tau of its arc length (hidden, or beyond a gap)
    keeps ``positions[k]``.

    Args:
        points: (N, 3) m; ``prob``: (N, K) the detector's probabilities.
        positions: (K, 3) m, the keypoints as decoded without the ruler (row 0: the wide tip).
        arc: (K,) m, the keypoints' arc lengths along the template's midline.
        tau: m, the tolerance on the arc length.

    Returns:
        (K, 3) positions and (K,) whether the ruler placed each.
    """
    g = cloud_geodesic(points, positions[0], neighbours, max_edge)
    out, placed = positions.copy(), np.zeros(len(positions), bool)
    for k in range(1, len(positions)):
        target = arc[k] - arc[0]
        # exp(-inf) = 0: points no path reaches weigh nothing
        w = np.exp(-0.5 * ((g - target) / tau) ** 2) * prob[:, k]
        if not ((np.abs(g - target) < 3 * tau) & (w > 0)).any():
            continue
        idx = np.argsort(-w)[:top]
        out[k] = (w[idx] / w[idx].sum()) @ points[idx]
        placed[k] = True
    return out, placed
