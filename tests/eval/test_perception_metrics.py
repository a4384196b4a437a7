"""Perception metrics on hand-made ground truth with known answers."""

import numpy as np

from tiebot.cloth.material import MaterialLocator
from tiebot.eval.perception import mask_iou, match_errors


def test_mask_iou_of_two_overlapping_squares():
    a = np.zeros((10, 10), bool)
    b = np.zeros((10, 10), bool)
    a[0:4, 0:4] = True  # 16 px
    b[2:6, 2:6] = True  # 16 px, 4 shared
    assert mask_iou(a, b) == 4 / 28
    assert mask_iou(a, a) == 1.0
    assert mask_iou(np.zeros_like(a), np.zeros_like(a)) == 1.0


def test_match_errors_against_a_moved_unit_square():
    # A 1 m square of two triangles, UV = (x, y); at frame t it has moved +0.1 m in x.
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    loc = MaterialLocator(uv, faces)
    verts1 = np.c_[uv + [0.1, 0.0], np.zeros(4)]
    uv0 = np.full((4, 4, 2), np.nan, np.float32)
    uv0[1, 1] = (0.25, 0.5)  # pixel (u=1, v=1) shows material point (0.25, 0.5)
    uv0[2, 3] = (0.75, 0.25)  # pixel (u=3, v=2)
    m = np.zeros((3, 10), np.float32)
    m[0, :2], m[0, 7:10] = (1, 1), (0.35, 0.5, 0.0)  # exactly right
    m[1, :2], m[1, 7:10] = (3, 2), (0.85, 0.27, 0.0)  # 2 cm off in y
    m[2, :2] = (0, 0)  # starts off the cloth
    err = match_errors(m, uv0, verts1, loc)
    assert np.allclose(err[:2], [0.0, 0.02], atol=1e-6)
    assert np.isinf(err[2])
