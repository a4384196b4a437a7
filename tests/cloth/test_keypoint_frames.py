"""Keypoint frames and labels against shapes whose geodesics and axes are known."""

import numpy as np
import pytest

from tiebot.cloth.keypoint_frames import geodesic_distances, keypoint_poses, point_labels
from tiebot.cloth.template import make_tie
from tiebot.config import TieConfig


def _grid(rows=121, cols=7, length=1.2, width=0.06):
    u, v = np.meshgrid(np.linspace(0, 1, rows), np.linspace(0, 1, cols), indexing="ij")
    uv = np.c_[u.ravel(), v.ravel()]
    faces = []
    for i in range(rows - 1):
        for j in range(cols - 1):
            a, b, c, d = i * cols + j, i * cols + j + 1, (i + 1) * cols + j, (i + 1) * cols + j + 1
            faces += [[a, c, b], [b, c, d]]
    flat = np.c_[uv[:, 0] * length, (uv[:, 1] - 0.5) * width, np.zeros(len(uv))]
    return flat, np.array(faces), uv


def test_geodesics_on_a_flat_strip_are_planar_distances():
    flat, faces, _ = _grid()
    src = 3  # a border vertex of the first row
    d = geodesic_distances(flat, faces, [src])[0]
    truth = np.linalg.norm(flat - flat[src], axis=1)
    assert np.abs(d - truth).max() < 0.01 + 0.02 * truth.max()
    assert np.median(np.abs(d - truth)) < 0.005


def test_geodesics_on_a_rolled_strip_follow_the_arc():
    flat, faces, uv = _grid()
    # Roll the strip into a half circle of radius R: the geodesic along it is the arc, not the chord.
    R = 1.2 / np.pi
    ang = uv[:, 0] * np.pi
    rolled = np.c_[R * np.sin(ang), flat[:, 1], R * (1 - np.cos(ang))]
    mid = 3  # row 0, middle column
    d = geodesic_distances(rolled, faces, [mid])[0]
    along = flat[:, 0]  # arc length along the strip on the midline
    on_mid = np.arange(len(uv)) % 7 == 3
    np.testing.assert_allclose(d[on_mid], along[on_mid], atol=0.012)
    chord = np.linalg.norm(rolled[on_mid] - rolled[mid], axis=1)
    assert d[on_mid][-1] > chord[-1] + 0.3  # far from the straight-line distance


def test_labels_and_axes_of_a_flat_tie():
    tpl = make_tie(TieConfig())
    verts = tpl.vertices
    poses = keypoint_poses(verts, tpl.faces, tpl.uv, tpl.keypoints)
    np.testing.assert_allclose(poses[:, :3, 2], np.tile([0, 0, -1.0], (5, 1)), atol=1e-9)  # front up: z points down
    np.testing.assert_allclose(poses[:, :3, 0], np.tile([1.0, 0, 0], (5, 1)), atol=1e-6)  # u grows along +x
    # Points on the midline: the label is a Gaussian of the distance along it.
    pts = verts[tpl.midline]
    sigma = 0.037
    prob, z, x = point_labels(verts, tpl.faces, tpl.uv, tpl.keypoints, pts, sigma)
    s = tpl.midline_arclength()
    s_kp = s[[int(np.flatnonzero(tpl.midline == k)[0]) for k in tpl.keypoints]]
    expected = np.exp(-((s[:, None] - s_kp[None]) ** 2) / (2 * sigma**2))
    np.testing.assert_allclose(prob, expected, atol=0.03)
    assert prob.argmax(axis=0).tolist() == [int(np.flatnonzero(tpl.midline == k)[0]) for k in tpl.keypoints]
    np.testing.assert_allclose(z, np.tile([0, 0, -1.0], (len(pts), 1)), atol=1e-6)
    np.testing.assert_allclose(x, np.tile([1.0, 0, 0], (len(pts), 1)), atol=1e-5)


def test_a_flipped_tie_turns_z_and_keeps_x_along_the_material():
    tpl = make_tie(TieConfig())
    flipped = tpl.vertices * [1.0, -1.0, -1.0] + [0, 0, 0.01]  # turned over about the x axis
    poses = keypoint_poses(flipped, tpl.faces, tpl.uv, tpl.keypoints)
    np.testing.assert_allclose(poses[:, :3, 2], np.tile([0, 0, 1.0], (5, 1)), atol=1e-9)
    np.testing.assert_allclose(poses[:, :3, 0], np.tile([1.0, 0, 0], (5, 1)), atol=1e-6)
    assert np.linalg.det(poses[0, :3, :3]) == pytest.approx(1.0)
