"""The hand term: which cloth the hand holds out of view, and how it moves it."""

import numpy as np
import pytest

from tiebot.cloth.template import make_tie
from tiebot.config import Config
from tiebot.perception.hand import HandMotion
from tiebot.real2sim.hand_hold import hand_grasp
from tiebot.real2sim.hfm import HFMParams, surface_points, surface_samples


@pytest.fixture(scope="module")
def world():
    """``(cfg, tpl, None, rest)``: the tie lying flat (no simulator: the hand term needs none)."""
    cfg = Config()
    tpl = make_tie(cfg.template.tie)
    return cfg, tpl, None, tpl.vertices + [0.0, 0.0, cfg.sim.particle_radius]


def cloud_of(tpl, positions, n=3000, seed=0):
    return surface_points(positions, tpl.faces, surface_samples(tpl, n, seed))


def hidden_tip(tpl, rest):
    """``(tip mask, full cloud, cloud without the tip, hand points 2 cm over the tip)``."""
    tip = tpl.uv[:, 0] > 0.95
    cloud = cloud_of(tpl, rest)
    return tip, cloud, cloud[~tip[tpl.faces[surface_samples(tpl, 3000, 0)[0]]].any(axis=1)], rest[tip] + [0.0, 0.0, 0.02]


def camera_over(points):
    """A 160x120 camera 1 m above the centre of ``points`` (N, 3), looking down, and their mean depth (m)."""
    from tiebot.render.camera import PinholeCamera, look_at

    centre = points.mean(axis=0)
    cam = PinholeCamera(np.array([[300.0, 0, 79.5], [0, 300.0, 59.5], [0, 0, 1]]), 160, 120,
                        look_at(centre + [0, 0, 1.0], centre, [0, 1, 0]))
    return cam, 1.0 - points[:, 2].mean()


def test_the_hand_holds_unseen_cloth_until_the_cloud_sees_it_again(world):
    cfg, tpl, _, rest = world
    hp = HFMParams().hand
    tip, cloud, cloud_hidden, hand0 = hidden_tip(tpl, rest)
    lift = [0.0, 0.0, 0.04]
    held, targets = hand_grasp(rest, HandMotion(hand0, hand0 + lift, cloud_hidden), [], hp)
    assert set(held) <= set(np.nonzero(tpl.uv[:, 0] > 0.9)[0]) and tip[held].sum() >= tip.sum() - 1
    np.testing.assert_allclose(targets - rest[held], np.tile(lift, (len(held), 1)), atol=1e-12)
    # The hand still in view in the next frame, the tip still hidden: still held, and it follows.
    lifted = rest.copy()
    lifted[held] += lift
    again, still = hand_grasp(lifted, HandMotion(hand0 + lift, hand0 + 2 * np.array(lift), cloud_hidden), held, hp)
    np.testing.assert_array_equal(again, held)
    np.testing.assert_allclose(still - lifted[held], np.tile(lift, (len(held), 1)), atol=1e-12)
    # No hand in view: let go (nothing vouches for where Y_{t-1} has the hidden tip).
    gone, none = hand_grasp(lifted, HandMotion(np.zeros((0, 3)), np.zeros((0, 3)), cloud_hidden), held, hp)
    assert len(gone) == 0 and none.shape == (0, 3)
    # Seen cloth is never held: a hand beside the tip that the cloud sees takes nothing.
    assert len(hand_grasp(rest, HandMotion(hand0, hand0 + lift, cloud), [], hp)[0]) == 0
    # The cloud sees the tip again (put down): let go.
    assert len(hand_grasp(rest, HandMotion(hand0, hand0, cloud), held, hp)[0]) == 0


def test_each_hand_moves_what_it_holds_as_one(world):
    """Two hands, one over each hidden tip. The first turns as it lifts (its points move 2-6 cm,
    by their position), the second slides. With ``motion: hand`` each tip moves by its own
    hand's mean motion, so the held cloth keeps its shape; ``local`` medians pull the first
    tip's vertices apart."""
    _, tpl, _, rest = world
    u = tpl.uv[:, 0]
    tips = (u > 0.95) | (u < 0.05)
    cloud = cloud_of(tpl, rest)
    hidden = cloud[~tips[tpl.faces[surface_samples(tpl, 3000, 0)[0]]].any(axis=1)]
    a, b = rest[u > 0.95] + [0.0, 0.0, 0.02], rest[u < 0.05] + [0.0, 0.0, 0.02]
    x = (a[:, 0] - a[:, 0].min()) / np.ptp(a[:, 0])
    step_a = np.c_[np.zeros((len(a), 2)), 0.02 + 0.04 * x]
    step_b = np.tile([0.03, 0.0, 0.0], (len(b), 1))
    motion = HandMotion(np.r_[a, b], np.r_[a + step_a, b + step_b], hidden)
    assert len(np.unique(motion.hands(0.05))) == 2
    hp = HFMParams().hand
    assert hp.motion == "hand"
    held, targets = hand_grasp(rest, motion, [], hp)
    disp = targets - rest[held]
    on_a = u[held] > 0.5
    assert on_a.sum() >= (u > 0.95).sum() - 1 and (~on_a).sum() >= (u < 0.05).sum() - 1
    np.testing.assert_allclose(disp[on_a], np.tile(step_a.mean(axis=0), (on_a.sum(), 1)), atol=1e-12)
    np.testing.assert_allclose(disp[~on_a], np.tile([0.03, 0.0, 0.0], ((~on_a).sum(), 1)), atol=1e-12)
    _, local = hand_grasp(rest, motion, [], hp.model_copy(update={"motion": "local"}))
    assert np.ptp((local - rest[held])[on_a, 2]) > 0.005  # 7 mm across a 7 cm tip; 0 with motion: hand


def test_the_hand_holds_cloth_hidden_under_it_though_the_cloud_passes_near(world):
    cfg, tpl, _, rest = world
    hp = HFMParams().hand
    tip = tpl.uv[:, 0] > 0.95
    cloud = cloud_of(tpl, rest)  # the cloud passes within seen_distance of every vertex
    hand0 = rest[tip] + [0.0, 0.0, 0.02]
    lift = [0.0, 0.0, 0.04]
    cam, z_tip = camera_over(rest[tip])
    covered = np.full((120, 160), z_tip - 0.05, np.float32)  # something 5 cm above the tip's layer
    held, targets = hand_grasp(rest, HandMotion(hand0, hand0 + lift, cloud, cam, covered), [], hp)
    assert tip[held].sum() >= tip.sum() - 1 and set(held) <= set(np.nonzero(tpl.uv[:, 0] > 0.9)[0])
    np.testing.assert_allclose(targets - rest[held], np.tile(lift, (len(held), 1)), atol=1e-12)
    # The depth shows the tip itself (nothing in front), or the check is off: the cloud decides, and it sees the tip.
    open_view = np.full((120, 160), z_tip, np.float32)
    assert len(hand_grasp(rest, HandMotion(hand0, hand0 + lift, cloud, cam, open_view), [], hp)[0]) == 0
    off = hp.model_copy(update={"hidden_margin": None})
    assert len(hand_grasp(rest, HandMotion(hand0, hand0 + lift, cloud, cam, covered), [], off)[0]) == 0


def test_cloth_nearest_a_stray_hand_point_moves_with_the_hand(world):
    """A lone hand point near part of the hidden tip (a stray pixel, moving on its own) is no
    hand of its own: every held vertex moves by the one hand's mean motion, so the tip keeps its
    shape (knot-2 frame 26: sheared, then dropped by the topology guard, without this)."""
    _, tpl, _, rest = world
    u = tpl.uv[:, 0]
    tip, out_of_view = u > 0.95, u > 0.85
    cloud = cloud_of(tpl, rest)
    hidden = cloud[~out_of_view[tpl.faces[surface_samples(tpl, 3000, 0)[0]]].any(axis=1)]
    hand = rest[tip] + [0.0, 0.0, 0.02]
    far = np.nonzero(out_of_view & ~tip)[0]
    lone = far[np.argmin(np.abs(u[far] - 0.88))]  # 5 cm and more from the hand's points
    stray = rest[[lone]] + [0.0, 0.0, 0.01]
    step = [0.03, 0.0, 0.0]
    motion = HandMotion(np.r_[hand, stray], np.r_[hand + step, stray + [0.02, 0.01, 0.01]], hidden)
    hp = HFMParams().hand
    assert hp.min_points > 1 and len(np.unique(motion.hands(hp.hand_gap))) == 2
    held, targets = hand_grasp(rest, motion, [], hp)
    assert tip[held].sum() >= tip.sum() - 1 and lone in held
    mean = (motion.end - motion.start).mean(axis=0)
    np.testing.assert_allclose(targets - rest[held], np.tile(mean, (len(held), 1)), atol=1e-12)
    _, apart = hand_grasp(rest, motion, [], hp.model_copy(update={"min_points": 1}))
    assert np.ptp(apart - rest[held], axis=0).max() > 0.005  # the old rule: the stray point's cloth moved on its own


def test_seen_rest_moves_the_seen_end_of_a_held_part_and_no_other_cloth(world):
    """The hidden tip is held; the row next to it (u 0.949) is seen and lies within
    ``hold_radius`` of the hand. With ``seen_rest`` it moves with the hand too; another part of
    the tie laid beside the tip under the hand (the row at u 0.3, 1 m away in the material)
    does not, and nor does anything without ``seen_rest``."""
    _, tpl, _, rest = world
    u = np.round(tpl.uv[:, 0], 3)
    tip, end, far = u > 0.95, np.isclose(u, 0.949), np.isclose(u, 0.308)
    assert end.sum() == far.sum() == tpl.cols
    mesh = rest.copy()
    mesh[far] = mesh[far] * [0.0, 1.0, 1.0] + [rest[:, 0].max() + 0.02, 0.0, 0.0]
    faces = tpl.faces[surface_samples(tpl, 3000, 0)[0]]
    seen = ~(tip | far)[faces].any(axis=1)  # (the far row's faces now span the tie: not sampled)
    cloud = np.r_[cloud_of(tpl, rest)[seen], mesh[end], mesh[far]]
    hand0 = rest[tip] + [0.0, 0.0, 0.02]
    lift = np.array([0.05, 0.0, 0.04])
    motion = HandMotion(hand0, hand0 + lift, cloud)
    hp = HFMParams().hand
    off, _ = hand_grasp(mesh, motion, [], hp, rest)
    assert set(off) == set(np.nonzero(tip)[0])
    on = hp.model_copy(update={"seen_rest": 0.03})
    held, targets = hand_grasp(mesh, motion, [], on, rest)
    assert set(held) == set(np.nonzero(tip | end)[0])
    np.testing.assert_allclose(targets - mesh[held], np.tile(lift, (len(held), 1)), atol=1e-12)
    # Seen cloth moved along is not kept held: the next frame holds the hidden tip alone.
    again, _ = hand_grasp(mesh, motion, held, hp, rest)
    assert set(again) == set(np.nonzero(tip)[0])
    with pytest.raises(ValueError, match="seen_rest"):
        hand_grasp(mesh, motion, [], on)


def test_grow_rest_keeps_another_strand_under_the_hand_out_of_its_hold(world):
    """The hand holds the hidden tip; the next rows (u 0.93-0.95) and a row of another part of
    the tie (u 0.3, 1 m away in the material) laid under the hand are hidden too. With
    ``grow_rest`` the hand takes the rows next to what it held and leaves the other strand;
    without, it takes both. The first grasp (nothing held yet) is not limited."""
    _, tpl, _, rest = world
    u = np.round(tpl.uv[:, 0], 3)
    tip, nxt, far = u > 0.95, (u > 0.925) & (u <= 0.95), np.isclose(u, 0.308)
    mesh = rest.copy()
    mesh[far] = mesh[far] * [0.0, 1.0, 1.0] + [rest[:, 0].max() + 0.02, 0.0, 0.0]
    faces = tpl.faces[surface_samples(tpl, 3000, 0)[0]]
    hidden = tip | nxt | far
    cloud = cloud_of(tpl, rest)[~hidden[faces].any(axis=1)]
    hand0 = np.r_[rest[tip | nxt], mesh[far]] + [0.0, 0.0, 0.02]
    motion = HandMotion(hand0, hand0 + [0.05, 0.0, 0.04], cloud)
    hp = HFMParams().hand
    held_tip = np.nonzero(tip)[0]
    assert set(hand_grasp(mesh, motion, held_tip, hp, rest)[0]) == set(np.nonzero(hidden)[0])
    on = hp.model_copy(update={"grow_rest": 0.1})
    assert set(hand_grasp(mesh, motion, held_tip, on, rest)[0]) == set(np.nonzero(tip | nxt)[0])
    assert set(hand_grasp(mesh, motion, [], on, rest)[0]) == set(np.nonzero(hidden)[0])
    with pytest.raises(ValueError, match="grow_rest"):
        hand_grasp(mesh, motion, held_tip, on)


def test_held_targets_moves_a_given_set_as_hand_grasp_does(world):
    """``held_targets`` moves any given set, seen or not, by its hand's motion: the same targets
    ``hand_grasp`` gives the cloth it holds itself."""
    from tiebot.real2sim.hand_hold import held_targets

    _, tpl, _, rest = world
    hp = HFMParams().hand
    tip, _, hidden, hand0 = hidden_tip(tpl, rest)
    lift = np.array([0.01, 0.0, 0.04])
    motion = HandMotion(hand0, hand0 + lift, hidden)
    held, targets = hand_grasp(rest, motion, [], hp)
    np.testing.assert_allclose(held_targets(rest, motion, held, hp), targets, atol=1e-12)
    # A set the hand would not take (seen cloth beside the tip) moves with it all the same.
    beside = np.nonzero((tpl.uv[:, 0] > 0.9) & ~tip)[0]
    np.testing.assert_allclose(held_targets(rest, motion, beside, hp) - rest[beside], np.tile(lift, (len(beside), 1)), atol=1e-12)


def test_grow_hand_hidden_leaves_a_strand_under_seen_cloth_out_of_the_hold(world):
    """The hand holds the hidden tip. The next rows (u 0.925-0.95) are hidden by the hand (frame
    t-1's depth reads it 2 cm above them); a row of another part of the tie (u 0.3), laid beside
    the tip, is hidden by a lifted layer of seen cloth (5 cm above it, its points in the cloud)
    over the hand's fingers. Both lie within ``hold_radius`` of a hand point. With ``grow_hand_hidden`` the hand takes
    the rows it hides and leaves the strand the seen layer hides; without, it takes both."""
    from tiebot.render.camera import PinholeCamera, look_at

    _, tpl, _, rest = world
    u = np.round(tpl.uv[:, 0], 3)
    tip, nxt = u > 0.95, (u > 0.925) & (u <= 0.95)
    far = np.isclose(u, 0.308) & (np.abs(rest[:, 1]) < np.abs(rest[tip, 1]).max() + 0.005)  # the part of the row within the hand's reach
    assert far.sum() >= 2 and nxt.sum() >= 2
    mesh = rest.copy()
    mesh[far] = mesh[far] * [0.0, 1.0, 1.0] + [rest[:, 0].max() + 0.02, 0.0, 0.0]
    hidden = tip | nxt | far
    cloth = cloud_of(tpl, rest)[~hidden[tpl.faces[surface_samples(tpl, 3000, 0)[0]]].any(axis=1)]

    def patch(points, pad, height):
        """A 1 mm grid over the x-y box of ``points`` (padded by ``pad`` m) at ``height`` m."""
        lo, hi = points[:, :2].min(axis=0) - pad, points[:, :2].max(axis=0) + pad
        g = np.stack(np.meshgrid(np.arange(lo[0], hi[0], 0.001), np.arange(lo[1], hi[1], 0.001)), -1).reshape(-1, 2)
        return np.c_[g, np.full(len(g), height)]

    hand_top = patch(mesh[tip | nxt], 0.0, rest[:, 2].mean() + 0.02)
    layer = patch(mesh[far], 0.005, 0.05)
    centre = mesh[tip | far].mean(axis=0)
    cam = PinholeCamera(np.array([[300.0, 0, 79.5], [0, 300.0, 59.5], [0, 0, 1]]), 160, 120,
                        look_at(centre + [0, 0, 1.0], centre, [0, 1, 0]))
    depth = np.full((120, 160), 1.0 - rest[:, 2].mean(), np.float32)  # the table's cloth, nothing in front
    for surface in (hand_top, layer):  # paint what stands in front (a z-buffer of both patches)
        uv, z = cam.project(surface)
        c, r = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        ok = (c >= 0) & (c < 160) & (r >= 0) & (r < 120)
        np.minimum.at(depth, (r[ok], c[ok]), z[ok].astype(np.float32))
    hand0 = mesh[tip | nxt | far] + [0.0, 0.0, 0.02]  # fingers reach under the lifted layer too
    motion = HandMotion(hand0, hand0 + [0.05, 0.0, 0.04], np.r_[cloth, layer[::50]], cam, depth)
    hp = HFMParams().hand.model_copy(update={"hidden_margin": 0.01})
    held_tip = np.nonzero(tip)[0]
    assert motion.under_cloth(mesh[far], 0.01).all() and not motion.under_cloth(mesh[nxt], 0.01).any()
    assert set(hand_grasp(mesh, motion, held_tip, hp)[0]) == set(np.nonzero(hidden)[0])
    on = hp.model_copy(update={"grow_hand_hidden": True})
    assert set(hand_grasp(mesh, motion, held_tip, on)[0]) == set(np.nonzero(tip | nxt)[0])
    # The first grasp (nothing held yet) is not limited.
    assert set(hand_grasp(mesh, motion, [], on)[0]) == set(np.nonzero(hidden)[0])


def test_free_margin_lets_go_held_cloth_the_camera_saw_past_away_from_the_hand(world):
    cfg, tpl, _, rest = world
    tip, _, hidden, _ = hidden_tip(tpl, rest)
    held = np.nonzero(tip)[0]
    cam, z_tip = camera_over(rest[tip])
    behind = np.full((120, 160), z_tip + 0.05, np.float32)  # the camera saw 5 cm past the tip: free space
    covered = np.full((120, 160), z_tip - 0.05, np.float32)  # something 5 cm in front of it
    away = rest[tip] + [0.0, 0.08, 0.02]  # the hand 8 cm aside: farther than hold_radius
    over = rest[tip] + [0.0, 0.0, 0.02]
    hp = HFMParams().hand.model_copy(update={"free_margin": 0.02})
    assert hp.hold_radius < 0.08
    assert len(hand_grasp(rest, HandMotion(away, away, hidden, cam, behind), held, hp)[0]) == 0
    # Off, or something hid the tip, or the hand is over it: held as before.
    off = hp.model_copy(update={"free_margin": None})
    np.testing.assert_array_equal(hand_grasp(rest, HandMotion(away, away, hidden, cam, behind), held, off)[0], held)
    np.testing.assert_array_equal(hand_grasp(rest, HandMotion(away, away, hidden, cam, covered), held, hp)[0], held)
    np.testing.assert_array_equal(hand_grasp(rest, HandMotion(over, over, hidden, cam, behind), held, hp)[0], held)
