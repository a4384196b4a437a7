"""The UV-matched per-vertex metric and the Gauss-code check on hand-made pairs."""

import numpy as np
import pytest

from tiebot.cloth.template import make_tie
from tiebot.config import TieConfig
from tiebot.cloth.topology import gauss_code
from tiebot.eval.mesh_error import same_crossings, vertex_error


def bend(v):
    """A smooth deformation of rest positions: lifted and curved (any resolution)."""
    x, y = v[:, 0], v[:, 1]
    return np.c_[x + 0.1 * np.sin(2 * x), y + 0.2 * np.sin(3 * x), 0.05 * (1 + np.cos(2 * x)) + 0.1 * y]


def test_same_shape_on_two_triangulations_is_zero_and_an_offset_is_measured():
    coarse, fine = make_tie(TieConfig(rows=79, cols=5)), make_tie(TieConfig(rows=157, cols=9))
    truth = bend(fine.vertices)
    est = bend(coarse.vertices)
    # Carried by UV between meshes, a smooth shape differs only by interpolation (< 1 mm).
    assert vertex_error(est, coarse, truth, fine) < 1e-3
    assert vertex_error(est + [0.0, 0.01, 0.0], coarse, truth, fine) == pytest.approx(0.01, abs=1e-3)
    # A mirrored estimate (vertices matched by index, not by material) is far off.
    assert vertex_error(est[::-1], coarse, truth, fine) > 0.3


def test_crossings_compare_over_under():
    tie = make_tie(TieConfig(rows=79, cols=5))
    tau = np.linspace(-1.5, 1.5, tie.rows)
    # The alpha curve (τ² - 1, τ(τ² - 1)) crosses itself once, at τ = ±1.
    loop = np.c_[0.2 * (tau**2 - 1), 0.2 * tau * (tau**2 - 1), np.zeros_like(tau)]
    s = np.linspace(0, 1, tie.rows)
    up = np.repeat(loop.copy(), tie.cols, axis=0)
    up[:, 2] = np.repeat(0.02 * s, tie.cols)
    down = up.copy()
    down[:, 2] = np.repeat(0.02 * (1 - s), tie.cols)
    assert same_crossings(up, tie, up, tie)
    assert len(gauss_code(up[tie.midline], 0.03)) == 1
    assert not same_crossings(up, tie, down, tie)
