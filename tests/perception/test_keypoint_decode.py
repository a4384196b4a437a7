"""Decoding keypoints from a synthetic per-point probability field with known answers."""

import numpy as np
import pytest

from tiebot.config import KeypointDecodeParams
from tiebot.perception.keypoints import KeypointError, decode


def _strip():
    """A 1.4 m x 6 cm strip of points on a 5 mm grid, symmetric about y = 0."""
    x, y = np.meshgrid(np.arange(0, 1.4001, 0.005), np.linspace(-0.03, 0.03, 13), indexing="ij")
    return np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]


def test_decode_finds_peaks_and_axes_of_a_known_field():
    pts = _strip()
    centres = np.array([[0.05, 0, 0], [0.35, 0, 0], [0.7, 0, 0], [1.05, 0, 0], [1.35, 0, 0]])
    d = np.linalg.norm(pts[:, None, :] - centres[None], axis=2)
    prob = np.exp(-(d**2) / (2 * 0.037**2))
    normal = np.tile([0.0, 0.0, -1.0], (len(pts), 1))
    direction = np.tile([1.0, 0.0, 0.0], (len(pts), 1))
    kp = decode(pts, prob, normal, direction, KeypointDecodeParams())
    assert np.abs(kp.poses[:, :3, 3] - centres).max() < 0.004
    np.testing.assert_allclose(kp.poses[:, :3, 2], np.tile([0, 0, -1.0], (5, 1)), atol=1e-9)
    np.testing.assert_allclose(kp.poses[:, :3, 0], np.tile([1.0, 0, 0], (5, 1)), atol=1e-9)
    np.testing.assert_allclose(kp.poses[:, :3, 1], np.tile([0, -1.0, 0], (5, 1)), atol=1e-9)  # y = z × x
    assert (kp.scores > 0.6).all()


def test_decode_uses_only_the_top_share_and_averages_axes_of_neighbours():
    pts = _strip()
    prob = np.zeros((len(pts), 5))
    target = np.array([0.7, 0.0, 0.0])
    near = np.linalg.norm(pts - target, axis=1) < 0.025
    prob[near, :] = 1.0
    prob[~near, :] = 0.2  # outside the top 1.5 %: must not pull the mean
    # Axes tilted about x by ±20° left and right of the peak average to the untilted ones.
    t = np.radians(20) * np.sign(pts[:, 1])
    normal = np.c_[np.zeros(len(pts)), np.sin(t), -np.cos(t)]
    direction = np.tile([1.0, 0.0, 0.0], (len(pts), 1))
    for axes in ("ball", "top"):
        kp = decode(pts, prob, normal, direction, KeypointDecodeParams(top_share=0.015, axes=axes, axis_power=1.0, axis_radius=0.03))
        assert np.linalg.norm(kp.poses[0, :3, 3] - target) < 0.01
        assert np.degrees(np.arccos(-kp.poses[0, 2, 2])) == pytest.approx(0.0, abs=4.0), axes


def test_top_axes_ignore_another_layer_that_the_ball_reaches():
    """A knot: a second layer 1 cm below the keypoint, its normal the other way up. The ball
    around the keypoint takes both layers; the top points (geodesically near) take one."""
    upper = _strip()
    lower = upper + [0.0, 0.0, -0.01]
    pts = np.r_[upper, lower]
    target = np.array([0.7, 0.0, 0.0])
    d = np.linalg.norm(pts - target, axis=1)
    prob = np.tile(np.exp(-d**2 / (2 * 0.02**2))[:, None], (1, 5))
    prob[len(upper):] *= 0.3  # the lower layer is geodesically far: low probability
    normal = np.r_[np.tile([0, 0, -1.0], (len(upper), 1)), np.tile([0.8, 0, 0.6], (len(lower), 1))]
    direction = np.tile([1.0, 0.0, 0.0], (len(pts), 1))
    top = decode(pts, prob, normal, direction, KeypointDecodeParams(top_share=0.01, axes="top"))
    ball = decode(pts, prob, normal, direction, KeypointDecodeParams(top_share=0.01, axes="ball", axis_radius=0.03))
    z_err = lambda kp: np.degrees(np.arccos(np.clip(-kp.poses[0, 2, 2], -1, 1)))  # noqa: E731
    assert z_err(top) < 1.0
    assert z_err(ball) > 20.0


def test_vote_axes_give_the_keypoint_frame_where_the_surface_turns_under_its_points():
    """The cloth bends at the keypoint (a knot): per-point normals turn by up to 60° on one side
    of it, so averaging them tilts z; each point's vote for the keypoint's own axes does not."""
    pts = _strip()
    target = np.array([0.7, 0.0, 0.0])
    d = np.linalg.norm(pts - target, axis=1)
    prob = np.tile(np.exp(-d**2 / (2 * 0.02**2))[:, None], (1, 5))
    t = np.radians(60) * np.clip((pts[:, 0] - 0.7) / 0.03, 0, 1)  # bends about y beyond the keypoint
    normal = np.c_[np.sin(t), np.zeros(len(pts)), -np.cos(t)]
    direction = np.c_[np.cos(t), np.zeros(len(pts)), np.sin(t)]
    vote_z = np.tile([0.0, 0.0, -1.0], (len(pts), 5, 1))
    vote_x = np.tile([1.0, 0.0, 0.0], (len(pts), 5, 1))
    params = KeypointDecodeParams(top_share=0.02, axis_power=1.0)
    z_err = lambda kp: np.degrees(np.arccos(np.clip(-kp.poses[0, 2, 2], -1, 1)))  # noqa: E731
    own = decode(pts, prob, normal, direction, params)
    voted = decode(pts, prob, normal, direction, params.model_copy(update={"axes": "vote"}), (vote_z, vote_x))
    assert z_err(own) > 5.0
    assert z_err(voted) < 1e-6
    np.testing.assert_allclose(voted.poses[:, :3, 3], own.poses[:, :3, 3])  # positions do not depend on the axes
    with pytest.raises(KeypointError, match="votes"):
        decode(pts, prob, normal, direction, params.model_copy(update={"axes": "vote"}))


def test_position_votes_place_a_keypoint_the_cloud_lacks():
    """A hand hides the strip's end: the top points sit on the visible cloth 10 cm short of the
    keypoint, and their votes (offsets to it) put it where it is."""
    pts = _strip()
    pts = pts[pts[:, 0] < 1.25]  # the last 15 cm hidden
    hidden = np.array([1.35, 0.0, 0.0])
    d = np.linalg.norm(pts - hidden, axis=1)
    prob = np.tile(np.exp(-(d**2) / (2 * 0.037**2))[:, None], (1, 5))
    normal = np.tile([0.0, 0.0, -1.0], (len(pts), 1))
    direction = np.tile([1.0, 0.0, 0.0], (len(pts), 1))
    offsets = np.tile((hidden - pts)[:, None, :], (1, 5, 1))
    top = decode(pts, prob, normal, direction, KeypointDecodeParams())
    vote = decode(pts, prob, normal, direction, KeypointDecodeParams(position="vote"), offsets=offsets)
    assert np.linalg.norm(top.poses[4, :3, 3] - hidden) > 0.1  # on the visible cloth
    np.testing.assert_allclose(vote.poses[:, :3, 3], np.tile(hidden, (5, 1)), atol=1e-9)
    np.testing.assert_allclose(vote.poses[:, :3, :3], top.poses[:, :3, :3])  # the axes do not change
    with pytest.raises(KeypointError, match="position_votes"):
        decode(pts, prob, normal, direction, KeypointDecodeParams(position="vote"))



def test_ruler_puts_keypoints_at_their_arc_length_when_the_field_slides_along_the_tie():
    """Where a hand hides the narrow end the detector slides keypoints 1-4 towards the wide tip
    (docs/keypoints.md, "Hidden extent"): here the same field shifted 5 cm along the strip. The
    ruler measures each keypoint's arc length from the wide tip along the cloud and puts it back;
    the paper's decoding keeps the shift. Without the arc lengths it fails clearly."""
    pts = _strip()
    arc = np.array([0.05, 0.35, 0.7, 1.05, 1.35])
    true = np.c_[arc, np.zeros((5, 2))]
    shift = np.array([0.0, 0.05, 0.05, 0.05, 0.05])
    prob = np.exp(-((pts[:, :1] - (arc - shift)[None]) ** 2) / (2 * 0.037**2))
    normal = np.tile([0.0, 0.0, -1.0], (len(pts), 1))
    direction = np.tile([1.0, 0.0, 0.0], (len(pts), 1))
    top = decode(pts, prob, normal, direction, KeypointDecodeParams())
    ruler = decode(pts, prob, normal, direction, KeypointDecodeParams(position="ruler"), arc=arc)
    err_top = np.linalg.norm(top.poses[:, :3, 3] - true, axis=1)
    err_ruler = np.linalg.norm(ruler.poses[:, :3, 3] - true, axis=1)
    assert (err_top[1:] > 0.045).all() and err_top[0] < 0.004
    # The weight is p times a Gaussian of width ruler_tau about the arc length: the product of two
    # Gaussians, so what is left of the shift is about tau^2 / (tau^2 + sigma^2) of it.
    assert (err_ruler[1:] < 0.4 * err_top[1:]).all() and err_ruler.max() < 0.02, err_ruler
    # A sharper ruler keeps less (0.34 cm of 5), plus a few mm: points across the width are
    # farther from the tip by the graph's paths than their arc length.
    sharp = decode(pts, prob, normal, direction, KeypointDecodeParams(position="ruler", ruler_tau=0.01), arc=arc)
    assert np.linalg.norm(sharp.poses[:, :3, 3] - true, axis=1).max() < 0.01
    np.testing.assert_allclose(ruler.poses[:, :3, :3], top.poses[:, :3, :3])  # the axes as decoded
    with pytest.raises(KeypointError, match="arc lengths"):
        decode(pts, prob, normal, direction, KeypointDecodeParams(position="ruler"))


def test_ruler_leaves_a_keypoint_beyond_a_gap_as_decoded():
    """A keypoint the cloud cannot reach without crossing a gap longer than ``ruler_edge`` (a
    hidden span) keeps the paper's decoding; those before the gap are placed."""
    pts = _strip()
    pts = pts[(pts[:, 0] < 0.9) | (pts[:, 0] > 1.0)]
    arc = np.array([0.05, 0.35, 0.7, 1.05, 1.35])
    prob = np.exp(-((pts[:, :1] - (arc - [0.0, 0.03, 0.03, 0.03, 0.03])[None]) ** 2) / (2 * 0.037**2))
    normal = np.tile([0.0, 0.0, -1.0], (len(pts), 1))
    direction = np.tile([1.0, 0.0, 0.0], (len(pts), 1))
    top = decode(pts, prob, normal, direction, KeypointDecodeParams())
    ruler = decode(pts, prob, normal, direction, KeypointDecodeParams(position="ruler", ruler_tau=0.01), arc=arc)
    np.testing.assert_allclose(ruler.poses[3:, :3, 3], top.poses[3:, :3, 3])
    np.testing.assert_allclose(ruler.poses[1:3, :3, 3], np.c_[arc[1:3], np.zeros((2, 2))], atol=0.01)
