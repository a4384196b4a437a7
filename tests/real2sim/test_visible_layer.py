"""Matches on the layer the camera sees (hfm.visible_layer), not the nearest vertex under it."""

import numpy as np

from tiebot.real2sim.hfm import HFMParams, matched_vertices, visible_layer


def grid(n: int, step: float, offset) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    v = np.c_[i.ravel() * step, j.ravel() * step, np.zeros(n * n)] + offset
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return v, np.r_[np.c_[a, b, c], np.c_[a, c, d]]


def two_layers():
    """A 2 cm grid on the table and a second one 4 mm above it, shifted half a cell: a point of
    the upper layer straight above a lower vertex is 4 mm from it and 14 mm from its own corners."""
    low, f = grid(8, 0.02, [0.0, 0.0, 0.0])
    up, _ = grid(8, 0.02, [0.01, 0.01, 0.004])
    return np.r_[low, up], np.r_[f, f + len(low)], len(low)


def test_a_match_on_the_upper_layer_takes_an_upper_vertex_with_its_displacement():
    mesh, faces, n_low = two_layers()
    p0 = np.array([[0.06, 0.06, 0.004], [0.08, 0.04, 0.004]])
    move = np.array([-0.03, 0.0, 0.01])
    m = np.c_[np.zeros((2, 4)), p0, p0 + move]
    params = HFMParams(match_radius=0.025)
    nearest = matched_vertices(mesh, m, params)[0]
    assert (nearest < n_low).all()  # the nearest-vertex rule puts both on the layer underneath
    out = visible_layer(mesh, faces, m, eye=np.array([0.07, 0.05, 1.0]), radius=params.match_radius)
    verts, disp = matched_vertices(mesh, out, params)
    assert len(verts) == 2 and (verts >= n_low).all()
    # each a corner of the upper face its point lies on, 14 mm away
    np.testing.assert_allclose(np.linalg.norm(mesh[verts][:, None] - p0[None], axis=2).min(axis=1), np.hypot(0.01, 0.01), atol=1e-6)
    np.testing.assert_allclose(disp, np.tile(move, (2, 1)), atol=1e-9)
    np.testing.assert_array_equal(out[:, :4], m[:, :4])  # the pixels are the match's own


def test_a_match_whose_ray_meets_no_face_near_its_point_is_dropped():
    mesh, faces, _ = two_layers()
    p0 = np.array([[0.06, 0.06, 0.05],     # 4.6 cm above the upper layer: the ray meets it far from the point
                   [0.50, 0.50, 0.0],      # off the cloth: the ray meets nothing
                   [0.06, 0.06, 0.004]])   # on the upper layer: kept
    m = np.c_[np.zeros((3, 4)), p0, p0 + [0.01, 0.0, 0.0]]
    out = visible_layer(mesh, faces, m, eye=np.array([0.07, 0.05, 1.0]), radius=0.025)
    assert len(out) == 1
    np.testing.assert_allclose(out[0, 7:10] - out[0, 4:7], [0.01, 0.0, 0.0], atol=1e-12)
    assert visible_layer(mesh, faces, None, np.zeros(3), 0.025) is None
    assert len(visible_layer(mesh, faces, m[:0], np.zeros(3), 0.025)) == 0
