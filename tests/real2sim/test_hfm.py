"""HFM steps in the simulator: pulled by matches, by keypoints, and the backtrack-and-retrain trigger."""

import numpy as np
import pytest

from tiebot.cloth.keypoint_frames import keypoint_poses
from tiebot.cloth.template import make_tie
from tiebot.config import Config
from dataclasses import replace

from tiebot.perception.hand import HandMotion
from tiebot.real2sim.hfm import (METHODS, FrameInput, HFMParams, chamfer, cloud_controls, estimate, hfm_step,
                                 inextensible_controls, match_controls, static_frame,
                                 surface_points, surface_samples)


@pytest.fixture(scope="module")
def world():
    cfg = Config()
    tpl = make_tie(cfg.template.tie)
    from tiebot.cloth.sim import ClothSim

    sim = ClothSim(tpl, cfg.tie_material, cfg.sim)
    rest = tpl.vertices + [0.0, 0.0, cfg.sim.particle_radius]
    return cfg, tpl, sim, rest


def cloud_of(tpl, positions, n=3000, seed=0):
    return surface_points(positions, tpl.faces, surface_samples(tpl, n, seed))


def test_matches_become_controls_with_their_displacement(world):
    _, tpl, _, rest = world
    p0 = rest[tpl.midline[10:20]] + [0.001, 0.0, 0.0]
    m = np.c_[np.zeros((10, 4)), p0, p0 + [0.02, 0.0, 0.0]]
    verts, targets = match_controls(rest, m, HFMParams())
    np.testing.assert_array_equal(np.sort(verts), np.sort(tpl.midline[10:20]))
    np.testing.assert_allclose(targets - rest[verts], np.tile([0.02, 0.0, 0.0], (10, 1)), atol=1e-9)
    # Far from the mesh, or beyond the largest displacement: left out.
    far = np.c_[np.zeros((1, 4)), [[0, 0.5, 0]], [[0.02, 0.5, 0]]]
    assert len(match_controls(rest, far, HFMParams())[0]) == 0


def test_chamfer_of_a_shifted_tie(world):
    _, tpl, _, rest = world
    s = surface_samples(tpl, 4000)
    on, _ = chamfer(cloud_of(tpl, rest, seed=1), rest, tpl.faces, s)
    off, _ = chamfer(cloud_of(tpl, rest + [0.0, 0.2, 0.0], seed=1), rest, tpl.faces, s)
    assert on < 0.004 and off > 0.05


def test_a_drift_backtracks_retrains_and_redoes_the_frame(world):
    """The tie slides 4 cm; the detector first sees nothing new (keypoints where the mesh is),
    so the fit stays behind and its Chamfer distance exceeds the threshold: HFM retrains near
    the previous estimate (once, the budget) and redoes the frame with the new detections."""
    _, tpl, sim, rest = world
    moved = rest + [0.0, 0.04, 0.0]
    frames = [FrameInput(1, cloud_of(tpl, moved), np.zeros((3000, 3)), None), FrameInput(2, cloud_of(tpl, moved, seed=3), np.zeros((3000, 3)), None)]
    state = {"trained": False, "retrained_near": []}

    def detect(points, colours):
        return keypoint_poses(moved if state["trained"] else rest, tpl.faces, tpl.uv, tpl.keypoints)

    def retrain(mesh):
        state["trained"] = True
        state["retrained_near"].append(mesh.copy())

    params = HFMParams(settle_steps=40, chamfer_threshold=0.01, max_retrains=1, keypoint_max_jump=0.1)
    no_cloud = replace(METHODS["no_fm"], use_cloud=False)  # the trigger alone: the cloud term would pull the tie itself
    out = list(estimate(sim, tpl, frames, rest, no_cloud, params, detect=detect, retrain=retrain))
    assert len(state["retrained_near"]) == 1
    np.testing.assert_allclose(state["retrained_near"][0], rest)  # backtracked to Y_{t-1}
    assert out[0].retrained and not out[1].retrained
    assert out[0].chamfer < 0.01 and out[0].flag == ""
    assert np.linalg.norm(out[0].positions[tpl.keypoints] - moved[tpl.keypoints], axis=1).max() < 0.01
    assert out[0].intersections == 0


def test_without_a_retrain_budget_the_drift_is_flagged(world):
    _, tpl, sim, rest = world
    moved = rest + [0.0, 0.04, 0.0]
    frames = [FrameInput(1, cloud_of(tpl, moved), np.zeros((3000, 3)), None)]
    detect = lambda p, c: keypoint_poses(rest, tpl.faces, tpl.uv, tpl.keypoints)  # noqa: E731
    no_cloud = replace(METHODS["no_fm"], use_cloud=False)
    out = list(estimate(sim, tpl, frames, rest, no_cloud, HFMParams(settle_steps=20, max_retrains=0), detect=detect, retrain=lambda m: None))
    assert not out[0].retrained and "above the threshold" in out[0].flag


def test_a_keypoint_pulled_through_held_cloth_is_dropped(world):
    """A misdetected keypoint 6 cm along the tie, onto cloth that the matches hold in place:
    pinned regions are kinematic, so the pull overlaps the two layers (tens of intersecting
    triangles). The guard redoes the frame without that keypoint (the other four still pull)
    and keeps it intersection-free."""
    _, tpl, sim, rest = world
    poses = keypoint_poses(rest, tpl.faces, tpl.uv, tpl.keypoints)
    poses[2, 0, 3] += 0.06
    near = np.nonzero(np.linalg.norm(rest[:, :2] - poses[2, :2, 3], axis=1) < 0.04)[0]
    frame = FrameInput(1, cloud_of(tpl, rest), np.zeros((3000, 3)), np.c_[np.zeros((len(near), 4)), rest[near], rest[near]])
    detect = lambda p, c: poses  # noqa: E731
    ungated = replace(METHODS["no_lf"], gate_keypoints=False)  # the guard alone (the gate might drop it first)
    # The stretch check alone drops it too: its target is 6 cm from matches 2-4 cm away on the cloth.
    checked = list(estimate(sim, tpl, [frame], rest, replace(ungated, keep_topology=False),
                            HFMParams(settle_steps=40, keypoint_max_jump=0.2), detect=detect))[0]
    assert checked.intersections == 0 and checked.keypoints_used == 4 and checked.controls == len(near)
    params = HFMParams(settle_steps=40, keypoint_max_jump=0.2, max_strain=None)  # the guard alone from here on
    unguarded = list(estimate(sim, tpl, [frame], rest, replace(ungated, keep_topology=False), params, detect=detect))[0]
    assert unguarded.intersections > 10 and unguarded.keypoints_used == 5
    guarded = list(estimate(sim, tpl, [frame], rest, ungated, params, detect=detect))[0]
    assert guarded.intersections == 0 and guarded.keypoints_used == 4 and guarded.controls == len(near)
    assert guarded.extra["guard"] == "keypoints 2 dropped"


def test_a_keypoint_on_matched_cloth_is_not_used(world):
    """Matches hold the cloth around keypoint 2 still; the detector puts that keypoint 3 cm
    away. The gate uses only the other four (their regions hold no match), so the cloth stays
    where the matches say; without the gate (and the topology guard, which would undo it) the
    keypoint drags its region off."""
    _, tpl, sim, rest = world
    poses = keypoint_poses(rest, tpl.faces, tpl.uv, tpl.keypoints)
    poses[2, 1, 3] += 0.03
    kv = tpl.keypoints[2]
    held = np.nonzero(np.linalg.norm(rest - rest[kv], axis=1) < 0.03)[0]
    matches = np.c_[np.zeros((len(held), 4)), rest[held], rest[held]]
    frame = FrameInput(1, cloud_of(tpl, rest), np.zeros((3000, 3)), matches)
    params = HFMParams(settle_steps=40, max_strain=None)  # the gate alone: the stretch check would drop it too
    detect = lambda p, c: poses  # noqa: E731
    moved = {}
    for gate in (True, False):
        sw = replace(METHODS["ours"], gate_keypoints=gate, keep_topology=gate, use_cloud=False)
        r = list(estimate(sim, tpl, [frame], rest, sw, params, detect=detect))[0]
        moved[gate] = float(np.linalg.norm(r.positions[kv] - rest[kv]))
        assert r.keypoints_used == (4 if gate else 5), (gate, r.keypoints_used, r.extra["guard"])
    assert moved[True] < 0.003 and moved[False] > 0.015, moved


def test_static_frame_needs_no_hand_in_view_and_matches_that_barely_move():
    p0 = np.random.default_rng(0).uniform(-0.3, 0.3, (50, 3))
    still = np.c_[np.zeros((50, 4)), p0, p0 + 0.001]  # 1.7 mm each
    moving = still.copy()
    moving[:5, 7:10] += 0.05  # 10 % of them move 5 cm: the 95th percentile sees them
    no_hand = HandMotion(np.zeros((0, 3)), np.zeros((0, 3)), p0)
    hand = HandMotion(p0[:3], p0[:3], p0)
    frame = lambda m, h: FrameInput(1, p0, np.zeros_like(p0), m, h)  # noqa: E731
    assert static_frame(frame(still, no_hand), 0.005)
    assert not static_frame(frame(still, no_hand), 0.001)
    assert not static_frame(frame(moving, no_hand), 0.005)
    assert not static_frame(frame(still, hand), 0.005)  # a hand in view may be about to move the cloth
    assert not static_frame(frame(still, None), 0.005)  # the hand not known: no claim
    assert not static_frame(frame(None, no_hand), 0.005)
    assert not static_frame(frame(still, no_hand), None)  # off


def test_still_matches_give_way_where_the_fit_without_them_explains_the_cloud_better(world):
    """The narrow end (u > 0.6) truly lies up to 4 cm aside (the cloud and the detector say so),
    but still matches hold the estimate's end in place: a slide the matches keep. In a frame with
    no hand in view, ``static_matches`` also fits the frame without them and keeps that fit,
    whose Chamfer distance is lower, if a hand has just let go (it held a vertex at t-1); with a
    hand in view, or off, or with no hold before, or with a margin (``static_gain``) the gain
    does not clear, the matches hold the end."""
    _, tpl, sim, rest = world
    kv, u = tpl.keypoints[4], tpl.uv[:, 0]
    truth = rest + 0.04 * np.clip((u - 0.6) / 0.15, 0.0, 1.0)[:, None] * [0.0, 1.0, 0.0]
    poses = keypoint_poses(truth, tpl.faces, tpl.uv, tpl.keypoints)
    held = np.nonzero(u > 0.6)[0][::3]
    matches = np.c_[np.zeros((len(held), 4)), rest[held], rest[held]]
    cloud = cloud_of(tpl, truth)
    no_hand = HandMotion(np.zeros((0, 3)), np.zeros((0, 3)), cloud)
    far_hand = HandMotion(np.array([[0.0, 0.5, 0.3]]), np.array([[0.0, 0.5, 0.3]]), cloud)  # in view, holding nothing
    sw = replace(METHODS["ours"], keep_topology=False)
    moved, notes = {}, {}
    let_go = [int(np.argmin(u))]  # the wide tip, held at t-1: out of view at t, the hand let go
    cases = (("static", 0.005, no_hand, 0.0, let_go), ("off", None, no_hand, 0.0, let_go),
             ("hand in view", 0.005, far_hand, 0.0, let_go), ("never held", 0.005, no_hand, 0.0, ()),
             ("margin", 0.005, no_hand, 0.99, let_go))  # a 99 % lower Chamfer distance: out of reach
    for name, limit, hand, gain, held in cases:
        params = HFMParams(settle_steps=40, max_strain=None, static_matches=limit, static_gain=gain)
        r = list(estimate(sim, tpl, [FrameInput(1, cloud, np.zeros((3000, 3)), matches, hand)], rest, sw, params,
                          detect=lambda p, c: poses, held=held))[0]
        moved[name], notes[name] = float(r.positions[kv, 1] - rest[kv, 1]), r.extra["guard"]
    assert moved["static"] > 0.03 and all(abs(moved[k]) < 0.005 for k in ("off", "hand in view", "never held", "margin")), moved
    assert notes["static"] == "still matches left out" and notes["off"] == notes["never held"] == notes["margin"] == "", notes


def test_a_keypoint_on_cloth_the_cloud_does_not_see_is_not_used(world):
    """The cloud of frame t misses everything within 6 cm of keypoint 2 (a hand over it), and
    the detector puts that keypoint 3 cm off. With ``gate_unseen`` only the other four pull;
    without it the guess drags the hidden region along."""
    _, tpl, sim, rest = world
    poses = keypoint_poses(rest, tpl.faces, tpl.uv, tpl.keypoints)
    poses[2, 1, 3] += 0.03
    kv = tpl.keypoints[2]
    cloud = cloud_of(tpl, rest)
    cloud = cloud[np.linalg.norm(cloud - rest[kv], axis=1) > 0.06]
    far = np.nonzero(np.linalg.norm(rest - rest[kv], axis=1) > 0.3)[0][:5]  # a few matches, far from keypoint 2
    frame = FrameInput(1, cloud, np.zeros((len(cloud), 3)), np.c_[np.zeros((len(far), 4)), rest[far], rest[far]])
    params = HFMParams(settle_steps=40)
    detect = lambda p, c: poses  # noqa: E731
    used = 5 - sum(np.isin(tpl.grasp_region(int(k), params.keypoint_radius), far).any() for k in tpl.keypoints)  # the match gate's
    moved = {}
    for unseen in (True, False):
        sw = replace(METHODS["ours"], gate_unseen=unseen, keep_topology=False, use_cloud=False, use_hand=False)
        r = list(estimate(sim, tpl, [frame], rest, sw, params, detect=detect))[0]
        moved[unseen] = float(np.linalg.norm(r.positions[kv] - rest[kv]))
        assert r.keypoints_used == (used - 1 if unseen else used), (unseen, r.keypoints_used)
    assert moved[True] < 0.005 and moved[False] > 0.015, moved


def swung_tip(tpl, rest, angle=0.5, start=0.85):
    """The tie with its last part (u > ``start``) turned rigidly about the vertical axis through
    the midline at ``start``: a tip carried sideways, every length kept."""
    u = tpl.uv[:, 0]
    pivot = rest[tpl.midline[np.argmin(np.abs(u[tpl.midline] - start))]]
    c, s = np.cos(angle), np.sin(angle)
    out = rest.copy()
    tip = u > start
    out[tip, :2] = (rest[tip, :2] - pivot[:2]) @ np.array([[c, s], [-s, c]]) + pivot[:2]
    return out, tip


def test_cloud_points_the_mesh_does_not_explain_pull_its_nearest_vertices(world):
    _, tpl, _, rest = world
    samples = surface_samples(tpl, 4000)
    assert len(cloud_controls(rest, cloud_of(tpl, rest), tpl.faces, samples)[0]) == 0  # all explained
    moved, tip = swung_tip(tpl, rest)
    cloud = cloud_of(tpl, moved)
    verts, targets = cloud_controls(rest, cloud, tpl.faces, samples, count=8, distance=0.02)
    assert 1 <= len(verts) <= 8
    assert (tpl.uv[verts, 0] > 0.75).all()  # the vertices nearest the swung tip's points
    from scipy.spatial import cKDTree

    assert cKDTree(cloud).query(targets)[0].max() < 1e-9  # targets are cloud points ...
    assert cKDTree(rest).query(targets)[0].min() > 0.02  # ... that the mesh did not explain
    held = verts[:3]
    assert not np.isin(held, cloud_controls(rest, cloud, tpl.faces, samples, exclude=held)[0]).any()


def test_a_tip_without_matches_follows_the_cloud(world):
    """The tip swings away in one frame and no match survives on it (too fast for the flow):
    matches alone leave it behind; the cloud term pulls it most of the way, intersection-free."""
    _, tpl, sim, rest = world
    moved, tip = swung_tip(tpl, rest)
    body = np.nonzero(~tip & (tpl.uv[:, 0] < 0.8))[0][::7]
    matches = np.c_[np.zeros((len(body), 4)), rest[body], rest[body]]  # the rest holds still
    frame = FrameInput(1, cloud_of(tpl, moved), np.zeros((3000, 3)), matches)
    params = HFMParams(settle_steps=60)
    errors = {}
    for name, sw in (("matches", replace(METHODS["no_kp"], use_cloud=False)), ("with cloud", METHODS["no_kp"])):
        r = list(estimate(sim, tpl, [frame], rest, sw, params))[0]
        errors[name] = float(np.linalg.norm(r.positions[tip] - moved[tip], axis=1).mean())
        assert r.intersections == 0
    assert r.extra["cloud_controls"] > 0
    assert errors["with cloud"] < 0.5 * errors["matches"], errors


def test_a_hidden_tip_the_hand_lifts_follows_the_hand(world):
    """The hand lifts the tip 4 cm; the cloud cannot see it (hidden) and no match reaches it:
    without the hand term the tip stays on the table, with it the tip follows the hand."""
    _, tpl, sim, rest = world
    tip = tpl.uv[:, 0] > 0.95
    moved = rest.copy()
    moved[tip] += [0.0, 0.0, 0.04]
    face, bary = surface_samples(tpl, 3000, 0)
    seen = ~tip[tpl.faces[face]].any(axis=1)
    cloud = np.einsum("nk,nkd->nd", bary, moved[tpl.faces[face]])[seen]
    body = np.nonzero(tpl.uv[:, 0] < 0.8)[0][::7]
    matches = np.c_[np.zeros((len(body), 4)), rest[body], rest[body]]
    hand0 = rest[tip] + [0.0, 0.0, 0.02]
    frame = FrameInput(1, cloud, np.zeros((len(cloud), 3)), matches,
                       HandMotion(hand0, hand0 + [0.0, 0.0, 0.04], cloud_of(tpl, rest)[seen]))
    errors = {}
    for name, sw in (("no hand", replace(METHODS["no_kp"], use_hand=False)), ("hand", METHODS["no_kp"])):
        r = list(estimate(sim, tpl, [frame], rest, sw, HFMParams(settle_steps=60)))[0]
        errors[name] = float(np.linalg.norm(r.positions[tip] - moved[tip], axis=1).mean())
        assert r.intersections == 0
    assert len(r.extra["held"]) > 0
    assert errors["hand"] < 0.5 * errors["no hand"], errors


def _stand_in_guard(world, monkeypatch, added, fitted, regions=4, elsewhere=False, hand_far=False):
    """Runs ``_guard`` on stand-in fits: new intersections at keypoint 2's region, where a cloud
    control and a vertex the hand holds both pulled. Redo k (0: the first fit) has
    ``added[k]`` more intersections than the frame before and Chamfer ``fitted[k]``; every redo
    keeps ``regions`` key regions. With ``elsewhere`` every other keypoint is detected 1 m off.
    Returns ``(note, intersections, calls, k)``: the guard's note and count, for each redo
    its keypoints dropped, cloud and hand switches and whether the held vertex and the cloud
    control's vertex may not be controls, and which fit (k) the guard kept. With ``hand_far``
    the hand holds a vertex at the template's far end, away from the intersections."""
    from tiebot.real2sim import hfm

    _, tpl, sim, rest = world
    kv = int(tpl.keypoints[2])
    ring = np.unique(tpl.faces[(tpl.faces == kv).any(axis=1)])
    held, pulled = int(ring[ring != kv][0]), kv
    if hand_far:
        held = int(np.argmax(np.linalg.norm(rest - rest[kv], axis=1)))
    around = np.nonzero((tpl.faces == kv).any(axis=1))[0]
    calls = []

    def fit(sim_, tpl_, prev, matches, kp, sw, params, cloud=None, samples=None, cloud_drop=(), hand=None):
        drop = np.asarray(cloud_drop, np.int64)
        calls.append((None if kp is None else np.flatnonzero(np.isnan(kp[:, 0, 3])).tolist(), sw.use_cloud, sw.use_hand,
                      held in drop, pulled in drop))
        return rest + len(calls), 0, regions, np.array([held, pulled])  # each redo's positions tell it apart

    monkeypatch.setattr(hfm, "hfm_step", fit)
    monkeypatch.setattr(hfm, "self_intersections", lambda p, f: np.array([[around[0], around[1]]] * (1 + added[0])))
    monkeypatch.setattr(hfm, "count_self_intersections", lambda p, f: 1 + added[int(round(p[0, 0] - rest[0, 0]))])
    monkeypatch.setattr(hfm, "chamfer", lambda c, p, f, s: (fitted[int(round(p[0, 0] - rest[0, 0]))], 0.0))
    poses = keypoint_poses(rest, tpl.faces, tpl.uv, tpl.keypoints)
    if elsewhere:
        poses[np.arange(len(poses)) != 2, :3, 3] += 1.0
    first = (rest, 0, 5, np.array([held, pulled]))
    out, n, note = hfm._guard(sim, tpl, rest, None, poses, METHODS["ours"], HFMParams(), first, base=1,
                              cloud=np.zeros((1, 3)), samples=(), hand=(np.array([held]), rest[[held]]))
    return note, n, calls, int(round(out[0][0, 0] - rest[0, 0]))


def test_guard_tries_every_redo_and_never_drops_the_hand_with_the_cloud_alone(world, monkeypatch):
    """Each redo drops what its note says: the keypoint there alone; then the cloud control
    there but not the hand's vertex; then the hand's too; then every cloud control, the hand
    kept; then the cloud and the hand; then frames; then keypoints. All seven are tried (the
    first that adds no intersections is not necessarily the best fit)."""
    note, _, calls, _ = _stand_in_guard(world, monkeypatch, [3, 0, 0, 0, 0, 0, 0, 0], [0.0] + [0.01] * 7)
    assert calls == [([2], True, True, False, False),  # keypoints 2 dropped
                     ([2], True, True, False, True),  # cloud controls there
                     ([2], True, True, True, True),  # cloud and hand controls there
                     ([2], False, True, False, False),  # every cloud control, the hand kept
                     ([2], False, False, False, False),  # the cloud and the hand
                     ([2], False, False, False, False),  # frames too (use_frames is off there)
                     (None, False, False, False, False)], calls  # keypoints
    assert note == "keypoints 2 dropped"  # a tie: the earliest


def test_guard_keeps_the_hand_where_the_cloth_it_holds_is_far_from_the_intersections(world, monkeypatch):
    """Held cloth away from the new intersections did not pull a layer through: no redo drops
    the hand's controls, and the redos after "cloud dropped" keep the hand on (fold-0 frame 13:
    dropping the hand fitted the cloud 0.6 mm better and the truth 8 mm worse)."""
    note, _, calls, _ = _stand_in_guard(world, monkeypatch, [3, 0, 0, 0, 0, 0, 0, 0], [0.0, 0.03, 0.02, 0.03, 0.01, 0.03, 0.03, 0.03],
                                        hand_far=True)
    assert calls == [([2], True, True, False, False),  # keypoints 2 dropped
                     ([2], True, True, False, True),  # cloud controls there (the held vertex is not there)
                     ([2], False, True, False, False),  # every cloud control, the hand kept
                     ([2], False, True, False, False),  # frames too, the hand kept
                     (None, False, True, False, False)], calls  # keypoints, the hand kept
    assert note == "cloud, frames and keypoints 2 dropped"


def test_guard_skips_a_redo_that_would_repeat_the_fit_before(world, monkeypatch):
    """With the cloud and the hand off, dropping frames repeats a fit that kept no key region,
    and dropping keypoints one where no keypoint but those at the intersections was detected
    near the mesh (no match gave way to a key region): neither is fitted again."""
    *_, calls, _ = _stand_in_guard(world, monkeypatch, [3] * 8, [0.0] * 8, regions=0)
    assert [c[0] for c in calls] == [[2]] * 5 + [None]  # no frames redo
    *_, calls, _ = _stand_in_guard(world, monkeypatch, [3] * 8, [0.0] * 8, elsewhere=True)
    assert [c[0] for c in calls] == [[2]] * 6  # no keypoints redo
    *_, calls, _ = _stand_in_guard(world, monkeypatch, [3] * 8, [0.0] * 8, regions=0, elsewhere=True)
    assert [c[0] for c in calls] == [[2]] * 5


@pytest.mark.parametrize("added, fitted, kept, note", [
    ([3, 0, 0, 0, 0, 0, 0, 0], [0.0, 0.03, 0.02, 0.01, 0.02, 0.005, 0.03, 0.03], 5, "cloud and hand and keypoints 2 dropped"),
    ([3, 1, 0, 2, 0, 3, 3, 3], [0.0, 0.01, 0.04, 0.01, 0.02, 0.01, 0.01, 0.01], 4, "cloud and keypoints 2 dropped"),
    ([3, 2, 1, 2, 2, 2, 1, 3], [0.0, 0.01, 0.04, 0.01, 0.01, 0.01, 0.02, 0.01], 6, "cloud and hand, frames and keypoints 2 dropped"),
    ([1, 2, 2, 2, 2, 2, 2, 2], [0.02] + [0.0] * 7, 0, "kept"),
])
def test_guard_keeps_the_best_fit_of_those_adding_fewest_intersections(world, monkeypatch, added, fitted, kept, note):
    """Of the first fit and its redos, the guard keeps one adding the fewest intersections and,
    of those, the one nearest the cloud (Chamfer); the first fit only if no redo adds fewer."""
    got, n, _, which = _stand_in_guard(world, monkeypatch, added, fitted)
    assert (which, got, n) == (kept, note, 1 + added[kept])


def test_a_frame_with_hand_points_passes_them_to_the_detector(world):
    """``FrameInput.hand_points`` (``keypoints.net.hand``) reach the detector as a third
    argument; frames without them keep the two-argument call."""
    _, tpl, sim, rest = world
    hand = (np.array([[0.1, 0.0, 0.05]]), np.array([[0.5, 0.4, 0.3]]))
    seen = []

    def detect(points, colours, *hand_points):
        seen.append(hand_points)
        return keypoint_poses(rest, tpl.faces, tpl.uv, tpl.keypoints)

    frames = [FrameInput(1, cloud_of(tpl, rest), np.zeros((3000, 3)), None),
              FrameInput(2, cloud_of(tpl, rest), np.zeros((3000, 3)), None, hand_points=hand)]
    list(estimate(sim, tpl, frames, rest, METHODS["no_fm"], HFMParams(settle_steps=5, max_retrains=0), detect=detect))
    assert seen[0] == () and seen[-1] == (hand,)


def test_a_control_that_would_stretch_the_cloth_is_dropped():
    rest = np.c_[np.arange(5) * 0.1, np.zeros(5), np.zeros(5)]
    moved = rest + [0.03, 0.02, 0.0]  # the strip moved as a whole: every control kept
    assert inextensible_controls(rest, moved, 0.05, 0.01).all()
    bunched = rest * [0.5, 1.0, 1.0]  # closer together than at rest: cloth can buckle, nothing dropped
    assert inextensible_controls(rest, bunched, 0.05, 0.01).all()
    # The middle one pulled 8 cm aside: 12.8 cm from its neighbours, which are 10 cm away at rest.
    out = moved.copy()
    out[2] += [0.0, 0.08, 0.0]
    np.testing.assert_array_equal(inextensible_controls(rest, out, 0.05, 0.01), [True, True, False, True, True])
    assert inextensible_controls(rest, out, 0.5, 0.01).all()  # within a looser strain


def _strain(tpl, positions):
    e = tpl.edges
    return np.linalg.norm(positions[e[:, 0]] - positions[e[:, 1]], axis=1) / np.linalg.norm(
        tpl.vertices[e[:, 0]] - tpl.vertices[e[:, 1]], axis=1)


def test_a_misplaced_match_does_not_stretch_the_fit(world):
    """Matches hold the tie still but one drags a vertex of the middle 8 cm aside: pinned, it
    stretches the cloth around it; with ``max_strain`` it conflicts with its neighbours and is
    dropped, and the fit keeps the tie's length."""
    _, tpl, sim, rest = world
    body = tpl.midline[::4]
    starts, ends = rest[body].copy(), rest[body].copy()
    bad = len(body) // 2
    ends[bad] += [0.0, 0.08, 0.0]
    matches = np.c_[np.zeros((len(body), 4)), starts, ends]
    sw = replace(METHODS["no_kp"], use_cloud=False, use_hand=False)
    params = HFMParams(settle_steps=20, max_controls=len(body))
    tight, n_tight, _, _ = hfm_step(sim, tpl, rest, matches, None, sw, params.model_copy(update={"max_strain": 0.05}))
    assert HFMParams().max_strain is not None  # on by default
    loose, n_loose, _, _ = hfm_step(sim, tpl, rest, matches, None, sw, params.model_copy(update={"max_strain": None}))
    assert n_loose == len(body) and n_tight == len(body) - 1
    assert _strain(tpl, loose).max() > 1.5
    assert _strain(tpl, tight).max() < 1.1
    assert np.linalg.norm(tight - rest, axis=1).max() < 0.01


def test_a_cloud_control_pulls_cloth_that_can_reach_its_point(world):
    """A match holds the middle of the tie still; a cloud point the mesh does not explain lies
    10 cm to the side of the cloth 5 cm along. The nearest vertex cannot reach it without
    stretching the cloth from the held one; the cloud control takes the nearest vertex that can
    (far enough along the tie), within ``max_displacement``, or none."""
    from tiebot.real2sim.hfm import _inextensible

    _, tpl, _, rest = world
    m = int(tpl.midline[len(tpl.midline) // 2])
    point = rest[m] + [0.05, 0.10, 0.0]
    nearest = int(np.argmin(np.linalg.norm(rest - point, axis=1)))
    params = HFMParams()
    *_, verts, targets, keep = _inextensible(tpl, rest, [], [], [], [m, nearest], [rest[m], point], 1, params)
    assert keep.all() and verts[0] == m and verts[1] != nearest
    w = verts[1]
    reach = (1 + params.max_strain) * np.linalg.norm(tpl.vertices[:, :2] - tpl.vertices[m, :2], axis=1) + params.strain_tol
    can = np.nonzero(reach >= np.linalg.norm(point - rest[m]))[0]
    can = can[can != m]
    assert w == can[np.argmin(np.linalg.norm(rest[can] - point, axis=1))]
    assert np.linalg.norm(tpl.vertices[w] - tpl.vertices[m]) > np.linalg.norm(tpl.vertices[nearest] - tpl.vertices[m])
    # Off: the nearest vertex, as cloud_controls chose it.
    *_, verts, _, keep = _inextensible(tpl, rest, [], [], [], [m, nearest], [rest[m], point], 1, params.model_copy(update={"max_strain": None}))
    assert keep.all() and verts[1] == nearest
    # Nothing within max_displacement can reach it: dropped.
    *_, keep = _inextensible(tpl, rest, [], [], [], [m, nearest], [rest[m], point], 1, params.model_copy(update={"max_displacement": 0.08}))
    np.testing.assert_array_equal(keep, [True, False])


def test_a_blocked_cloud_control_keeps_to_its_own_strand(world):
    """As above, but the tie's far end lies 1 cm under the cloud point (a crossing: the other
    strand, which can reach the point from the held vertex). Without ``retarget_radius`` the
    blocked cloud control jumps to the far end's vertex under the point; with it, it keeps to
    cloth within that rest distance of its nearest vertex, and takes the same vertex as with
    no far end there."""
    from tiebot.real2sim.hfm import _inextensible

    _, tpl, _, rest = world
    m = int(tpl.midline[len(tpl.midline) // 2])
    point = rest[m] + [0.05, 0.10, 0.0]
    nearest = int(np.argmin(np.linalg.norm(rest - point, axis=1)))
    params = HFMParams()
    assert params.retarget_radius is not None
    args = ([m, nearest], [rest[m], point], 1)
    own = _inextensible(tpl, rest, [], [], [], *args, params)[3][1]
    far = np.nonzero(np.linalg.norm(tpl.vertices - tpl.vertices[nearest], axis=1) > params.retarget_radius)[0]
    assert len(far)
    crossed = rest.copy()
    crossed[far] = point + [0.0, 0.0, -0.01] + 0.01 * (rest[far] - rest[far].mean(axis=0))
    *_, verts, _, keep = _inextensible(tpl, crossed, [], [], [], *args, params.model_copy(update={"retarget_radius": None}))
    assert keep.all() and verts[1] in far
    *_, verts, _, keep = _inextensible(tpl, crossed, [], [], [], *args, params)
    assert keep.all() and verts[1] == own
    assert np.linalg.norm(tpl.vertices[own] - tpl.vertices[nearest]) <= params.retarget_radius


def test_a_match_that_two_cloud_controls_cannot_reach_is_dropped(world):
    """A match holds the middle of the tie where it was; two cloud points the mesh does not
    explain lie 10 cm to the side of the cloth 5 cm either way along it, so the cloth is there
    now and the match is the misplaced one. Neither cloud control can reach its point from the
    held vertex: in the stretch check the match is in two conflicts, each cloud control in one,
    so the match goes and both take their nearest vertices. With one cloud point (one conflict
    each: the cloud control goes first), a match on cloth the hand holds (no ``voters``) or
    ``cloud_vote`` off, the match stays and the cloud controls take vertices farther along."""
    from tiebot.real2sim.hfm import _inextensible

    _, tpl, _, rest = world
    m = int(tpl.midline[len(tpl.midline) // 2])
    points = rest[m] + np.array([[0.05, 0.10, 0.0], [-0.05, 0.10, 0.0]])
    nearest = [int(np.argmin(np.linalg.norm(rest - p, axis=1))) for p in points]
    verts, targets = [m, *nearest], np.r_[rest[m][None], points]
    params = HFMParams()
    assert params.cloud_vote
    *_, v, _, keep = _inextensible(tpl, rest, [], [], [], verts, targets, 1, params, voters=[True])
    np.testing.assert_array_equal(keep, [False, True, True])
    np.testing.assert_array_equal(v[1:], nearest)
    for voters, prm, n in (([True], params, 2), ([False], params, 3), ([True], params.model_copy(update={"cloud_vote": False}), 3)):
        *_, v, _, keep = _inextensible(tpl, rest, [], [], [], verts[:n], targets[:n], 1, prm, voters=voters)
        assert keep.all() and v[0] == m and not np.isin(v[1:], nearest).any()


def test_a_soft_control_goes_first_on_a_tie_and_pairs_can_be_left_out():
    """Two controls whose targets stretch the cloth between them: one conflict each, and the
    first goes (ties: the summed excess, then the order); marked ``soft``, the second goes
    instead; a pair left out of ``pairs`` is no conflict."""
    rest = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    apart = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]])
    np.testing.assert_array_equal(inextensible_controls(rest, apart, 0.05, 0.01), [False, True])
    np.testing.assert_array_equal(inextensible_controls(rest, apart, 0.05, 0.01, soft=[False, True]), [True, False])
    assert inextensible_controls(rest, apart, 0.05, 0.01, pairs=np.zeros((2, 2), bool)).all()


def test_hfm_step_lets_the_cloud_outvote_a_match_but_not_the_hand(world):
    """The same through :func:`hfm_step`: the tie lies still and seen, one match holds its
    middle, and a patch of cloud 10 cm beside the middle is unexplained. Its cloud controls
    (each at another edge vertex) outvote the match; where the hand holds the matched vertex,
    or with ``cloud_vote`` off, the match stays."""
    _, tpl, sim, rest = world
    m = int(tpl.midline[len(tpl.midline) // 2])
    rng = np.random.default_rng(0)
    patch = rest[m] + [0.0, 0.10, 0.0] + rng.uniform(-1, 1, (60, 3)) * [0.05, 0.01, 0]  # 10 cm along the tie
    cloud = np.r_[cloud_of(tpl, rest), patch]
    matches = np.c_[np.zeros((1, 4)), rest[[m]], rest[[m]]]
    sw = replace(METHODS["no_kp"], use_cloud=True, use_hand=True)
    params = HFMParams(settle_steps=5)
    samples = surface_samples(tpl, 4000)
    _, n_matches, _, cv = hfm_step(sim, tpl, rest, matches, None, sw, params, cloud, samples)
    assert n_matches == 0 and len(cv) > 0
    _, n_matches, _, _ = hfm_step(sim, tpl, rest, matches, None, sw, params, cloud, samples, hand=(np.array([m]), rest[[m]]))
    assert n_matches == 1
    _, n_matches, _, _ = hfm_step(sim, tpl, rest, matches, None, sw, params.model_copy(update={"cloud_vote": False}), cloud, samples)
    assert n_matches == 1
