"""Keypoints out of view, carried from Y_{t-1}: detected where the camera sees them, moved with
the hand that holds them, kept where nothing seen moved them."""

import numpy as np
import pytest

from tiebot.cloth.keypoint_frames import keypoint_poses
from tiebot.cloth.template import make_tie
from tiebot.config import Config
from tiebot.perception.hand import HandMotion
from tiebot.real2sim.hfm import HFMParams, surface_samples
from tiebot.real2sim.keypoint_track import CARRIED, DETECTED, KEPT, held_sets, track_keypoints


@pytest.fixture(scope="module")
def tie():
    tpl = make_tie(Config().template.tie)
    return tpl, tpl.vertices.astype(np.float64)


def cloud_without(tpl, positions, hidden):
    """Surface samples of ``positions`` (V, 3) on faces that touch no ``hidden`` vertex."""
    face, bary = surface_samples(tpl, 4000, 0)
    keep = ~hidden[tpl.faces[face]].any(axis=1)
    return np.einsum("nk,nkd->nd", bary, positions[tpl.faces[face]])[keep]


def noisy(poses, shift):
    out = poses.copy()
    out[:, :3, 3] += shift  # a detector's answer, off by ``shift`` m everywhere
    return out


def test_a_hidden_tip_the_hand_carries_moves_with_the_hand(tie):
    tpl, rest = tie
    params = HFMParams()
    tip = np.linalg.norm(rest - rest[tpl.keypoints[-1]], axis=1) < params.keypoint_radius + 0.03
    lift = np.array([0.03, 0.0, 0.05])
    moved = rest.copy()
    moved[tip] += lift
    hand0 = rest[tip] + [0.0, 0.0, 0.02]
    motion = HandMotion(hand0, hand0 + lift, cloud_without(tpl, rest, tip))
    detected = noisy(keypoint_poses(moved, tpl.faces, tpl.uv, tpl.keypoints), [0.0, 0.05, 0.0])
    out = track_keypoints(detected, rest, tpl, cloud_without(tpl, moved, tip), motion, params)
    assert out.source == [DETECTED] * (len(tpl.keypoints) - 1) + [CARRIED]
    truth = keypoint_poses(moved, tpl.faces, tpl.uv, tpl.keypoints)
    np.testing.assert_allclose(out.poses[-1], truth[-1], atol=1e-9)  # Y_{t-1}'s pose plus the hand's motion
    np.testing.assert_array_equal(out.poses[:-1], detected[:-1])  # the ones in view: the detector's
    assert len(out.held) and set(out.held) <= set(np.nonzero(tip)[0])


def test_hidden_cloth_no_hand_holds_keeps_its_pose_and_seen_cloth_keeps_the_detection(tie):
    tpl, rest = tie
    params = HFMParams()
    tip = np.linalg.norm(rest - rest[tpl.keypoints[-1]], axis=1) < params.keypoint_radius + 0.03
    cloud = cloud_without(tpl, rest, tip)
    far_hand = rest[tpl.keypoints[0]] + [0.0, 0.0, 0.3]  # a hand in view, nowhere near the tip
    motion = HandMotion(far_hand[None], far_hand[None], cloud)
    detected = noisy(keypoint_poses(rest, tpl.faces, tpl.uv, tpl.keypoints), [0.0, 0.04, 0.0])
    out = track_keypoints(detected, rest, tpl, cloud, motion, params)
    assert out.source[-1] == KEPT and out.source[:-1] == [DETECTED] * (len(tpl.keypoints) - 1)
    np.testing.assert_allclose(out.poses[-1], keypoint_poses(rest, tpl.faces, tpl.uv, tpl.keypoints)[-1], atol=1e-12)
    # The tip seen at t-1 and gone from frame t's cloud moved: the detection stands.
    whole = cloud_without(tpl, rest, np.zeros(len(rest), bool))
    seen_before = HandMotion(far_hand[None], far_hand[None], whole)
    assert track_keypoints(detected, rest, tpl, cloud, seen_before, params).source[-1] == DETECTED


def test_the_held_set_carries_over_frames_as_in_hfm(tie):
    """A hand over the hidden tip for two frames, then out of view: held, still held, let go."""
    tpl, rest = tie
    params = HFMParams()
    tip = np.linalg.norm(rest - rest[tpl.keypoints[-1]], axis=1) < 0.03
    cloud = cloud_without(tpl, rest, tip)
    hand = rest[tip] + [0.0, 0.0, 0.02]
    step = HandMotion(hand, hand, cloud)
    held = held_sets([rest, rest], [step, step], params)[-1]
    near = np.linalg.norm(rest - rest[tpl.keypoints[-1]], axis=1) < 0.05  # the tip and the faces' other corners
    assert set(np.nonzero(tip)[0]) <= set(held) <= set(np.nonzero(near)[0])
    assert len(held_sets([rest, rest], [step, HandMotion(np.zeros((0, 3)), np.zeros((0, 3)), cloud)], params)[-1]) == 0
    # One pass gives the held set after every frame: held, held, let go.
    gone = HandMotion(np.zeros((0, 3)), np.zeros((0, 3)), cloud)
    sets = held_sets([rest, rest, rest], [step, step, gone], params)
    np.testing.assert_array_equal(sets[0], sets[1])
    np.testing.assert_array_equal(sets[1], held)
    assert len(sets[2]) == 0 and held_sets([], [], params) == []


def test_bad_shapes_name_what_is_wrong(tie):
    tpl, rest = tie
    motion = HandMotion(np.zeros((0, 3)), np.zeros((0, 3)), rest)
    with pytest.raises(ValueError, match="detected poses"):
        track_keypoints(np.zeros((2, 4, 4)), rest, tpl, rest, motion, HFMParams())
    with pytest.raises(ValueError, match="Y_t-1"):
        track_keypoints(np.zeros((len(tpl.keypoints), 4, 4)), rest[:10], tpl, rest, motion, HFMParams())
