"""Initial alignment: the template laid along a tie lying on the table in an S-shape."""

import numpy as np
import pytest

from tiebot.cloth.template import make_tie
from tiebot.config import Config
from tiebot.real2sim.align import AlignmentError, align, fit_midline, front_is_up


def s_shaped(tpl, amplitude=0.15, period=1.0, reverse=False):
    """The template bent along y = A sin(2πx/P) by arc length, written out independently of
    the code under test: a fine analytic curve, its arc length by summation."""
    tau = np.linspace(-0.8, 0.8, 20001)
    curve = np.c_[tau, amplitude * np.sin(2 * np.pi * tau / period)]
    if reverse:
        curve = curve[::-1]
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))]
    tangent = np.gradient(curve, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    left = np.c_[-tangent[:, 1], tangent[:, 0]]
    # Centre the tie on the curve's middle.
    s = tpl.vertices[:, 0] - tpl.vertices[tpl.midline[0], 0] + (arc[-1] - 1.45) / 2
    i = np.searchsorted(arc, s).clip(0, len(arc) - 1)
    xy = curve[i] + tpl.vertices[:, 1:2] * left[i]
    return np.c_[xy, np.zeros(len(xy))]


def surface_points(verts, faces, n, rng, noise=0.001):
    f = faces[rng.integers(len(faces), size=n)]
    w = rng.dirichlet(np.ones(3), size=n)
    p = np.einsum("nk,nkd->nd", w, verts[f])
    return p + rng.normal(0, noise, p.shape)


@pytest.mark.parametrize("reverse", [False, True])
def test_s_shape_alignment_within_a_centimetre(reverse):
    tpl = make_tie(Config().template.tie)
    truth = s_shaped(tpl, reverse=reverse)
    cloud = surface_points(truth, tpl.faces, 6000, np.random.default_rng(0))
    fit = align(cloud, tpl)
    err = np.linalg.norm(fit.positions[:, :2] - truth[:, :2], axis=1)
    assert err.mean() < 0.01, err.mean()
    assert fit.length_scale == pytest.approx(1.0, abs=0.03)
    assert fit.width_scale == pytest.approx(1.0, abs=0.1)
    # The wide tip (u = 0) went to the right end.
    assert np.linalg.norm(fit.positions[tpl.midline[0]] - truth[tpl.midline[0]]) < 0.03


def test_scale_is_fitted():
    tpl = make_tie(Config().template.tie)
    truth = s_shaped(tpl) * [0.8, 0.8, 1.0]  # a smaller tie, bent the same way (shrunk curve)
    cloud = surface_points(truth, tpl.faces, 6000, np.random.default_rng(1))
    fit = align(cloud, tpl)
    assert fit.length_scale == pytest.approx(0.8, abs=0.03)
    assert np.linalg.norm(fit.positions[:, :2] - truth[:, :2], axis=1).mean() < 0.01


def test_side_from_colour_and_errors():
    front, back = np.array([178, 34, 40]) / 255, np.array([40, 62, 150]) / 255
    assert front_is_up(np.tile(front * 0.7, (10, 1)), front, back)
    assert not front_is_up(np.tile(back * 1.2, (10, 1)), front, back)
    with pytest.raises(AlignmentError, match="too few"):
        fit_midline(np.zeros((10, 3)))
    two = np.r_[np.random.default_rng(0).uniform([0, 0], [0.3, 0.05], (500, 2)), np.random.default_rng(1).uniform([1.0, 0], [1.3, 0.05], (500, 2))]
    with pytest.raises(AlignmentError, match="pieces"):
        fit_midline(two)
