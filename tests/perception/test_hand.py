"""The hand between two frames (tiebot.perception.hand) on a synthetic overhead view.

A camera 1 m above the table looks straight down; the table and a strip of cloth lie at z = 0,
and a textured "hand" 5 cm above the table moves 8 px (≈ 1.45 cm at that depth) to the right
between the frames. The hand's points, their height and their motion are known.
"""

import numpy as np
import pytest

from tiebot.config import HandConfig
from tiebot.io.recording import Calibration, Frame
from tiebot.perception.hand import FrameHands, HandMotion, frame_hand, frame_hand_pixels, hand_motion, point_clusters
from tiebot.render.camera import PinholeCamera, look_at

W, H, F = 640, 480, 525.0
K = np.array([[F, 0, 319.5], [0, F, 239.5], [0, 0, 1.0]])
POSE = look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0])
HAND_ROWS, HAND_COLS, SHIFT = slice(180, 260), slice(300, 380), 8


def _frame(index: int, hand_at: int | None, rng_seed: int = 0, hand_rows: slice = HAND_ROWS) -> Frame:
    rng = np.random.default_rng(rng_seed)
    table = rng.integers(0, 255, (H, W), dtype=np.uint8)  # textured, so the flow has something to hold
    hand_tex = np.random.default_rng(1).integers(0, 255, (80, 80), dtype=np.uint8)[: hand_rows.stop - hand_rows.start]
    grey, depth = table.copy(), np.full((H, W), 1.0, np.float32)
    mask = np.zeros((H, W), bool)
    mask[270:290, 100:540] = True  # the cloth: a strip on the table, beside the hand
    if hand_at is not None:
        cols = slice(HAND_COLS.start + hand_at, HAND_COLS.stop + hand_at)
        grey[hand_rows, cols], depth[hand_rows, cols] = hand_tex, 0.95
    cam = PinholeCamera(K, W, H, POSE)
    cloth, _ = cam.backproject(depth, mask=mask)
    return Frame(index, 0, np.repeat(grey[:, :, None], 3, axis=2), depth, camera_pose=POSE, mask=mask,
                 points=cloth.astype(np.float32))


def test_the_hand_points_and_their_motion():
    calib = Calibration(K, W, H)
    m = hand_motion(calib, _frame(0, 0), _frame(1, SHIFT), HandConfig())
    assert m.seen and len(m.start) > 1000
    np.testing.assert_allclose(m.start[:, 2], 0.05, atol=1e-3)  # 5 cm above the table
    step = np.median(m.end - m.start, axis=0)
    assert np.linalg.norm(step) == pytest.approx(SHIFT / F * 0.95, rel=0.15)
    assert abs(step[2]) < 2e-3  # moved sideways, not up
    assert len(m.cloth) == 20 * 440  # the cloud of frame t-1, passed on


def test_no_hand_and_a_missing_mask():
    calib = Calibration(K, W, H)
    assert not hand_motion(calib, _frame(0, None), _frame(1, None), HandConfig()).seen
    far = HandConfig(reach=0.01)  # the hand farther from the cloth than reach: not the hand
    assert not hand_motion(calib, _frame(0, 0), _frame(1, SHIFT), far).seen
    bad = _frame(1, SHIFT)
    bad.mask = None
    with pytest.raises(ValueError, match="frame 1"):
        hand_motion(calib, _frame(0, 0), bad, HandConfig())


def test_hidden_points_lie_behind_the_depth_of_frame_t_minus_1():
    before, after = _frame(0, 0), _frame(1, SHIFT)
    motion = hand_motion(Calibration(K, W, H), before, after, HandConfig())
    assert motion.camera is not None and motion.depth is before.depth
    # Under the hand (5 cm above the table) a point on the table is hidden; beside it, or on
    # the hand's own surface, it is not; outside the image nothing can be told.
    cam = PinholeCamera(K, W, H, POSE)
    under = cam.backproject(before.depth, mask=np.pad(np.ones((1, 1), bool), ((220, H - 221), (340, W - 341))))[0]
    under_table = under * [1, 1, 0]
    beside = under_table + [0.2, 0.0, 0.0]
    far_out = np.array([[5.0, 0.0, 0.0]])
    hidden = motion.hidden(np.vstack([under_table, under, beside, far_out]), margin=0.02)
    np.testing.assert_array_equal(hidden, [True, False, False, False])
    assert not motion.hidden(under_table, margin=0.06).any()  # the hand is only 5 cm in front


def test_frame_hand_takes_the_hand_pixels_of_one_frame_with_their_colours():
    calib = Calibration(K, W, H)
    f = _frame(0, 0)
    pts, col = frame_hand(calib, f, HandConfig(reach=0.5))
    assert len(pts) == 80 * 80 and col.shape == (80 * 80, 3)  # the hand's square, none of the table or the cloth
    assert 1000 < len(frame_hand(calib, f, HandConfig())[0]) < 80 * 80  # its far rows lie beyond reach (15 cm) of the cloth
    np.testing.assert_allclose(pts[:, 2], 0.05, atol=1e-3)
    assert 0.0 <= col.min() and col.max() <= 1.0
    assert len(frame_hand(calib, _frame(0, None), HandConfig())[0]) == 0
    f.depth = None
    with pytest.raises(ValueError, match="frame 0"):
        frame_hand(calib, f, HandConfig())


def test_a_lone_point_far_from_the_hand_is_not_a_second_hand():
    """Single linkage parts two hands 20 cm apart, but a lone point 6 cm below one hand (as
    knot-2 frames 23-26 had: a stray pixel between the gripper and the table) joins the hand
    nearest it, unless one point is allowed to be a hand."""
    g = np.stack(np.meshgrid(np.linspace(0, 0.03, 4), np.linspace(0, 0.03, 4)), -1).reshape(-1, 2)
    a = np.c_[g, np.full(len(g), 0.12)]
    b = a + [0.2, 0.0, 0.0]
    stray = np.array([[0.0, 0.0, 0.06]])
    start = np.r_[a, b, stray]
    motion = HandMotion(start, start + 0.01, np.zeros((0, 3)))
    raw = motion.hands(0.05)
    assert len(np.unique(raw)) == 3 and raw[-1] not in raw[:-1]
    label = motion.hands(0.05, min_points=5)
    assert len(np.unique(label)) == 2
    assert label[-1] == label[0] and label[0] != label[len(a)]
    np.testing.assert_array_equal(label[:-1], raw[:-1])  # the real hands keep their labels
    # No cluster big enough to be a hand: the labels stay as they were.
    few = HandMotion(start[[0, len(a), -1]], start[[0, len(a), -1]], np.zeros((0, 3)))
    np.testing.assert_array_equal(few.hands(0.05, min_points=5), few.hands(0.05))


def test_under_cloth_tells_cloth_that_hides_a_point_from_the_hand_that_does():
    """A camera 1 m above the table looking down; the depth of t-1 reads a surface 10 cm up
    over the left half of the image (a lifted layer of cloth: cloud points there) and over the
    right half (the hand: hand points there). A table point under either is hidden; only the
    one under the cloth is under cloth. A point nothing hides is not."""
    k = np.array([[400.0, 0, 200], [0, 400.0, 150], [0, 0, 1]])
    cam = PinholeCamera(k, 400, 300, look_at([0, 0, 1.0], [0, 0, 0], [0, 1, 0]))
    depth = np.full((300, 400), 0.9)
    depth[:, 190:210] = 1.0  # a gap: the table itself seen
    xs = np.linspace(-0.2, 0.2, 41)
    grid = np.stack(np.meshgrid(xs, xs), -1).reshape(-1, 2)
    layer = np.c_[grid, np.full(len(grid), 0.1)]
    cloth_side, hand_side = layer[layer[:, 0] < -0.03], layer[layer[:, 0] > 0.03]
    motion = HandMotion(hand_side, hand_side, cloth_side, cam, depth)
    points = np.array([[-0.1, 0.05, 0.0], [0.1, 0.05, 0.0], [0.0, 0.05, 0.0]])  # under cloth, under the hand, in the gap
    np.testing.assert_array_equal(motion.hidden(points, 0.02), [True, True, False])
    np.testing.assert_array_equal(motion.under_cloth(points, 0.02), [True, False, False])
    assert not HandMotion(hand_side, hand_side, cloth_side).under_cloth(points, 0.02).any()  # no view: cannot tell


class _LostFlow:
    """A flow whose round trip fails at every pixel (as on a fast, plain gripper)."""

    def follow(self, grey0, grey1, px):
        return px.astype(np.float32), np.full(len(px), 10.0)


def test_a_hand_the_flow_loses_moves_by_its_centroid_when_track_share_is_set():
    """The flow loses every hand point. With ``track_share`` the hand moves by the shift of its
    centroid to the hand of frame t: 40 px at 0.95 m, 7.24 cm. A hand of which frame t shows
    less than half (leaving the view) is not tracked: its centroid would lie elsewhere."""
    calib = Calibration(K, W, H)
    before, after = _frame(0, 0), _frame(1, 40)
    assert not hand_motion(calib, before, after, HandConfig(), _LostFlow()).seen
    raw = len(frame_hand(calib, before, HandConfig())[0])
    tracked = hand_motion(calib, before, after, HandConfig(track_share=0.5), _LostFlow())
    assert len(tracked.start) == raw
    np.testing.assert_allclose(tracked.end - tracked.start, np.tile([40 / F * 0.95, 0.0, 0.0], (raw, 1)), atol=2e-3)
    partial = _frame(1, 40, hand_rows=slice(HAND_ROWS.start + 60, HAND_ROWS.stop))  # a quarter of the hand at t
    assert not hand_motion(calib, before, partial, HandConfig(track_share=0.5), _LostFlow()).seen
    # A hand the flow follows is left as the flow has it.
    followed = hand_motion(calib, before, _frame(1, SHIFT), HandConfig(track_share=0.5))
    np.testing.assert_array_equal(followed.end, hand_motion(calib, before, _frame(1, SHIFT), HandConfig()).end)


def test_hand_motion_takes_the_frames_hand_pixels_from_its_caller():
    """A sequence passes each frame's hand pixels on (each depth is back-projected once): the
    motion is the one computed from scratch, and the pixels given are the ones used."""
    calib, params = Calibration(K, W, H), HandConfig(track_share=0.5)
    before, after = _frame(0, 0), _frame(1, 40)
    px0, px1 = frame_hand_pixels(calib, before, params), frame_hand_pixels(calib, after, params)
    for flow in (None, _LostFlow()):
        ref = hand_motion(calib, before, after, params, flow)
        given = hand_motion(calib, before, after, params, flow, (px0, px1))
        np.testing.assert_array_equal(given.start, ref.start)
        np.testing.assert_array_equal(given.end, ref.end)
    half = (px0[0][::2], px0[1][::2])  # half the points given: those are the ones moved
    np.testing.assert_array_equal(hand_motion(calib, before, after, params, _LostFlow(), (half, px1)).start, half[0])
    pts, col = frame_hand(calib, after, params, px1)
    np.testing.assert_array_equal(pts, px1[0])
    np.testing.assert_array_equal(col, frame_hand(calib, after, params)[1])


def test_frame_hands_walks_a_sequence_as_the_functions_do_one_frame_at_a_time():
    calib, params = Calibration(K, W, H), HandConfig(track_share=0.5)
    frames = [_frame(0, 0), _frame(1, SHIFT), _frame(2, 40)]
    seen = FrameHands(calib, frames, params)
    for t in (1, 2):
        m, ref = seen.motion(t), hand_motion(calib, frames[t - 1], frames[t], params)
        np.testing.assert_array_equal(m.start, ref.start)
        np.testing.assert_array_equal(m.end, ref.end)
        for a, b in zip(seen.points(t), frame_hand(calib, frames[t], params)):
            np.testing.assert_array_equal(a, b)
    assert sorted(seen._pixels) == [1, 2]  # frame 0 is let go once frame 2 is reached


def test_point_clusters_parts_points_farther_apart_than_the_gap():
    g = np.stack(np.meshgrid(np.linspace(0, 0.04, 20), np.linspace(0, 0.04, 20)), -1).reshape(-1, 2)
    a = np.c_[g, np.full(len(g), 0.1)]
    label = point_clusters(np.r_[a, a + [0.1, 0.0, 0.0], a + [0.0, 0.0, 0.03]], 0.05)
    assert len(np.unique(label[: 2 * len(a)])) == 2 and len(np.unique(label[: len(a)])) == 1
    assert (label[2 * len(a):] == label[0]).all()  # 3 cm above the first: the same cluster
    assert point_clusters(np.zeros((0, 3)), 0.05).shape == (0,)
