"""Oriented keypoints of a cloth mesh, and the per-point labels the keypoint detector learns.

A keypoint's frame (TieBot Sec. 3.1):

* **z axis**: the surface normal, pointing from the positive side to the negative side. Our
  positive side is the template's *front* (its triangles are wound so that the front normal
  is +z at rest), so z = -n_front: a tie lying front-up has z pointing down into the table;
* **x axis**: the midline direction, the way the material coordinate u grows (from the wide
  tip, u = 0, to the narrow tip), projected into the tangent plane;
* **y axis**: z x x (right-handed).

Labels of a point on the surface (appendix A.3): per keypoint, p = exp(-d² / 2σ²) with d the
exact geodesic distance on the mesh from the keypoint vertex (pygeodesic,
interpolated inside the point's nearest triangle); and the z and x axes there (vertex axes
interpolated, so that they turn smoothly over a bent cloth).

Positions are metres in the world frame.
"""

from __future__ import annotations

import numpy as np


def face_u_directions(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(F, 3) unit gradient of the material coordinate u within each triangle.

    The gradient g lies in the triangle's plane with g·e1 = Δu1 and g·e2 = Δu2 for its two
    edges from the first corner: the midline direction wherever the cloth is.
    """
    v = np.asarray(vertices, np.float64)
    e1 = v[faces[:, 1]] - v[faces[:, 0]]
    e2 = v[faces[:, 2]] - v[faces[:, 0]]
    du1 = uv[faces[:, 1], 0] - uv[faces[:, 0], 0]
    du2 = uv[faces[:, 2], 0] - uv[faces[:, 0], 0]
    a, b, c = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    det = a * c - b * b
    det = np.where(np.abs(det) < 1e-20, 1e-20, det)
    alpha = (c * du1 - b * du2) / det
    beta = (a * du2 - b * du1) / det
    g = alpha[:, None] * e1 + beta[:, None] * e2
    return g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)


def orthonormal_frame(z: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(…, 3, 3) rotation with columns (x, y, z): z normalised, x made orthogonal to it, y = z × x."""
    z = z / np.maximum(np.linalg.norm(z, axis=-1, keepdims=True), 1e-12)
    x = x - (x * z).sum(-1, keepdims=True) * z
    x = x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def vertex_axes(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex z and x axes (V, 3), unit: the area-weighted mean of the incident triangles'.

    Interpolating these inside a triangle gives axes that turn smoothly over a bent cloth,
    where a triangle's own axes jump by the angle between neighbouring triangles.
    """
    v = np.asarray(vertices, np.float64)
    n = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])  # length = 2·area
    area = np.linalg.norm(n, axis=1, keepdims=True)
    x_face = face_u_directions(v, faces, uv) * area
    z, x = np.zeros_like(v), np.zeros_like(v)
    for c in range(3):
        np.add.at(z, faces[:, c], -n)
        np.add.at(x, faces[:, c], x_face)
    frame = orthonormal_frame(z, x)
    return frame[:, :, 2], frame[:, :, 0]


def interpolated_poses(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """(N, 4, 4) poses of surface points given by triangle (N,) and barycentric weights (N, 3)."""
    z, x = vertex_axes(vertices, faces, uv)
    tri = faces[face]
    poses = np.tile(np.eye(4), (len(face), 1, 1))
    poses[:, :3, :3] = orthonormal_frame(np.einsum("nc,nck->nk", bary, z[tri]), np.einsum("nc,nck->nk", bary, x[tri]))
    poses[:, :3, 3] = np.einsum("nc,nck->nk", bary, np.asarray(vertices, np.float64)[tri])
    return poses


def keypoint_poses(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, keypoints: np.ndarray) -> np.ndarray:
    """(K, 4, 4) poses of the keypoint vertices: the vertex position and its (x, y, z) axes."""
    z, x = vertex_axes(vertices, faces, uv)
    k = np.asarray(keypoints)
    poses = np.tile(np.eye(4), (len(k), 1, 1))
    poses[:, :3, :3] = orthonormal_frame(z[k], x[k])
    poses[:, :3, 3] = np.asarray(vertices, np.float64)[k]
    return poses


def geodesic_distances(vertices: np.ndarray, faces: np.ndarray, sources) -> np.ndarray:
    """(K, V) geodesic distance (m) on the mesh from each source vertex to every vertex.

    Exact polyhedral geodesics (Mitchell–Mount–Papadimitriou, Kirsanov's implementation in
    pygeodesic): the heat method (potpourri3d) was off by up to 1 cm on the thin tie strip.
    Vertices that no path reaches (another component) get ``inf``.
    """
    import pygeodesic.geodesic as geodesic

    alg = geodesic.PyGeodesicAlgorithmExact(np.asarray(vertices, np.float64), np.asarray(faces, np.int32))
    out = np.stack([alg.geodesicDistances(np.array([int(s)]), None)[0] for s in np.asarray(sources)])
    out[out > 1e100] = np.inf  # the library's "unreached"
    return out


def closest_faces(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest triangle (N,) and barycentric weights (N, 3) of each point, by Open3D."""
    import open3d as o3d  # here, not at the top: simulation-only users (GPU hosts) may lack it

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.uint32)))
    hit = scene.compute_closest_points(o3d.core.Tensor(np.asarray(points, np.float32)))
    face = hit["primitive_ids"].numpy().astype(np.int64)
    b12 = hit["primitive_uvs"].numpy().astype(np.float64)
    bary = np.c_[1.0 - b12.sum(1), b12]
    return face, bary


def point_labels(
    vertices: np.ndarray,
    faces: np.ndarray,
    uv: np.ndarray,
    keypoints: np.ndarray,
    points: np.ndarray,
    sigma: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Training labels of points (N, 3) on or next to the surface (each takes its nearest triangle).

    Args:
        sigma: width (m) of the keypoint probability p = exp(-d²/2σ²), d geodesic.

    Returns:
        prob (N, K), z axes (N, 3) and x axes (N, 3), float32.
    """
    dist = geodesic_distances(vertices, faces, keypoints)  # (K, V)
    face, bary = closest_faces(vertices, faces, points)
    tri = faces[face]
    d = np.einsum("nc,knc->nk", bary, dist[:, tri])
    prob = np.exp(-(d**2) / (2 * sigma**2))
    axes = interpolated_poses(vertices, faces, uv, face, bary)[:, :3, :3]
    return prob.astype(np.float32), axes[:, :, 2].astype(np.float32), axes[:, :, 0].astype(np.float32)
