"""Training shapes near a mesh: simulated, intersection-free, seeded; rendered and labelled."""

import numpy as np
import pytest

from tiebot.cloth.keypoint_frames import point_labels
from tiebot.cloth.template import make_tie
from tiebot.cloth.topology import count_self_intersections
from tiebot.config import Config, HandConfig, KeypointDataParams
from tiebot.real2sim.keypoint_data import CloudSet, ShapeMaker, Shapes, hide_span, render_clouds
from tiebot.render.camera import PinholeCamera

PARAMS = KeypointDataParams(shapes=2, views=2, hold_steps=20, release_steps=20, release_share=0.5, workers=1, move=0.08, lift=0.06)


@pytest.fixture(scope="module")
def made():
    cfg = Config()
    tpl = make_tie(cfg.template.tie)
    start = tpl.vertices + [0.0, 0.0, cfg.sim.particle_radius]
    with ShapeMaker(tpl, cfg.tie_material, cfg.sim, PARAMS) as maker:
        a = maker.make(start, 2, seed=3)
        b = maker.make(start, 2, seed=3)
        c = maker.make(start, 2, seed=4)
    return cfg, tpl, start, a, b, c


def test_shapes_move_stay_intersection_free_and_follow_the_seed(made):
    _, tpl, start, a, b, c = made
    assert a.positions.shape == (2, tpl.num_vertices, 3)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert not np.array_equal(a.positions, c.positions)
    for shape in a.positions:
        assert np.linalg.norm(shape - start, axis=1).max() > 0.02  # a control keypoint moved
        assert count_self_intersections(shape.astype(np.float64), tpl.faces) == 0
        assert shape[:, 2].min() > -0.003  # on the table, not through it
        # Inextensible enough: the midline keeps its length within 3 %.
        assert tpl.midline_arclength(shape.astype(np.float64))[-1] == pytest.approx(tpl.midline_arclength()[-1], rel=0.03)


def test_clouds_are_labelled(made):
    cfg, tpl, _, a, _, _ = made
    cam = PinholeCamera.from_config(cfg.camera)
    clouds = render_clouds(tpl, a, cam, PARAMS, 256, cfg.render, seed=0)
    assert len(clouds) == 4 and clouds.points.shape == (4, 256, 3) and clouds.poses.shape == (4, 5, 4, 4)
    assert clouds.prob.min() >= 0 and clouds.prob.max() <= 1 and clouds.prob.max() > 0.5
    np.testing.assert_allclose(np.linalg.norm(clouds.z, axis=-1), 1.0, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(clouds.x, axis=-1), 1.0, atol=1e-5)
    assert (clouds.colours >= 0).all() and (clouds.colours <= 1).all()
    # Points lie on the tie: within a few mm of its vertices' hull in height.
    assert clouds.points[..., 2].max() < a.positions[..., 2].max() + 0.01


@pytest.mark.parametrize("swap", [0.0, 1.0])
def test_swapped_sides_flip_z_with_the_colour(made, swap):
    """A flat tie front (red) up has z down; rendered turned over (back, blue, up) z points up
    and the midline direction x stays: the label follows the side the camera sees."""
    cfg, tpl, start, *_ = made
    flat = Shapes(start[None].astype(np.float32), np.full((1, 1, 3), np.nan, np.float32))
    params = PARAMS.model_copy(update={"views": 1, "side_swap": swap, "occlude_share": 0.0})
    clouds = render_clouds(tpl, flat, PinholeCamera.from_config(cfg.camera), params, 256, cfg.render, seed=1)
    sign = -1.0 if swap else 1.0
    np.testing.assert_allclose(clouds.z[0], np.tile([0.0, 0.0, -sign], (256, 1)), atol=1e-4)
    assert np.median(clouds.x[0, :, 0]) > 0.99  # along +u either way (the pointed tips bend it)
    np.testing.assert_allclose(clouds.poses[0, :, :3, 2], np.tile([0.0, 0.0, -sign], (5, 1)), atol=1e-4)
    red, blue = clouds.colours[0, :, 0].mean(), clouds.colours[0, :, 2].mean()
    assert (red > blue) == (swap == 0.0)
    # Right-handed frames either way.
    for pose in clouds.poses[0]:
        np.testing.assert_allclose(np.cross(pose[:3, 2], pose[:3, 0]), pose[:3, 1], atol=1e-5)


def test_a_rendered_hand_hides_the_held_control(made):
    """With ``occlude_share`` 1 the demo's hand is drawn holding each control: the cloth under
    it is not in the cloud, and the labels still cover the points that are."""
    cfg, tpl, start, *_ = made
    k = int(tpl.keypoints[2])
    held = Shapes(start[None].astype(np.float32), start[k][None, None].astype(np.float32))
    cam = PinholeCamera.from_config(cfg.camera)
    near = {}
    for share in (0.0, 1.0):
        params = PARAMS.model_copy(update={"views": 1, "side_swap": 0.0, "occlude_share": share})
        clouds = render_clouds(tpl, held, cam, params, 256, cfg.render, seed=2)
        near[share] = int((np.linalg.norm(clouds.points[0, :, :2] - start[k, :2], axis=1) < 0.02).sum())
        assert clouds.prob.max() > 0.5
    assert near[0.0] >= 3 and near[1.0] == 0


def test_a_hidden_span_leaves_no_points_of_it_and_keeps_the_labels_of_the_whole_mesh(made):
    """With ``hide_share`` 1 each view loses one span of the tie along u: no point of that span
    is left, and the remaining points keep the labels of the whole mesh (a keypoint in the gap
    keeps its pose; the points beside it still say how far it is)."""
    cfg, tpl, start, *_ = made
    flat = Shapes(start[None].astype(np.float32), np.full((1, 1, 3), np.nan, np.float32))
    cam = PinholeCamera.from_config(cfg.camera)
    base = PARAMS.model_copy(update={"views": 1, "side_swap": 0.0, "occlude_share": 0.0})
    whole = render_clouds(tpl, flat, cam, base, 256, cfg.render, seed=3)
    cut = render_clouds(tpl, flat, cam, base.model_copy(update={"hide_share": 1.0, "hide_length": (0.2, 0.2)}), 256, cfg.render, seed=3)
    u_of = lambda pts: tpl.uv[np.linalg.norm(pts[:, None] - start[None], axis=-1).argmin(1), 0]  # noqa: E731
    u_whole, u_cut = u_of(whole.points[0]), u_of(cut.points[0])
    assert np.ptp(u_whole) > 0.95
    # One gap of 0.2 in u (or a tip cut by up to 0.2) that the whole cloud has no gap at.
    gaps = np.diff(np.r_[0.0, np.sort(u_cut), 1.0])
    assert gaps.max() > 0.15 and np.diff(np.r_[0.0, np.sort(u_whole), 1.0]).max() < 0.05
    np.testing.assert_allclose(cut.poses, whole.poses)
    # Labels are the whole mesh's geodesics at the points left (not those of a cut mesh).
    prob, _, _ = point_labels(start, tpl.faces, tpl.uv, tpl.keypoints, cut.points[0].astype(np.float64), PARAMS.sigma)
    np.testing.assert_allclose(cut.prob[0], prob, atol=1e-5)


def test_hide_span_keeps_a_cloud_that_would_get_too_small():
    rng = np.random.default_rng(0)
    verts = np.c_[np.linspace(0.0, 1.45, 80), np.zeros((80, 2))]
    u = np.linspace(0.0, 1.0, 80)
    pts = np.c_[rng.uniform(0.0, 1.45, 500), np.zeros((500, 2))]
    kept, _ = hide_span(pts, pts, verts, u, (0.2, 0.2), 10, np.random.default_rng(1))
    assert 300 < len(kept) < 450  # a fifth of the tie, or less at a tip
    same, _ = hide_span(pts, pts, verts, u, (0.2, 0.2), 480, np.random.default_rng(1))
    assert len(same) == 500


def test_hide_length_is_checked():
    with pytest.raises(ValueError, match="hide_length"):
        KeypointDataParams(hide_length=(0.3, 0.1))


def test_hand_points_join_the_cloud_flagged_and_labelled_as_the_cloth_they_hold(made):
    """``hand`` given: the rendered hand's points above the table join the cloud, flagged in
    ``CloudSet.hand``, each labelled as the cloth surface nearest it (the held keypoint's)."""
    cfg, tpl, start, *_ = made
    k = int(tpl.keypoints[2])
    held = Shapes(start[None].astype(np.float32), start[k][None, None].astype(np.float32))
    cam = PinholeCamera.from_config(cfg.camera)
    params = PARAMS.model_copy(update={"views": 1, "side_swap": 0.0, "occlude_share": 1.0})
    plain = render_clouds(tpl, held, cam, params, 256, cfg.render, seed=2)
    clouds = render_clouds(tpl, held, cam, params, 256, cfg.render, seed=2, hand=HandConfig())
    assert plain.hand is None and clouds.hand.shape == (1, 256)
    on = clouds.hand[0] > 0
    assert on.sum() >= 10 and (clouds.points[0, on, 2] > HandConfig().min_height).all()
    near = np.linalg.norm(clouds.points[0, on] - start[k], axis=1) < 0.06
    assert near.any() and clouds.prob[0, on][near, 2].max() > 0.5  # the hand over keypoint 2 stands for it
    assert len(CloudSet.concat([clouds, clouds]).hand) == 2


def test_hand_points_on_top_keep_the_cloths_samples(made):
    """``hand_points`` given: each cloud has ``points`` of cloth and then that many of the hand,
    every point labelled (the hand's as the cloth it holds)."""
    cfg, tpl, start, *_ = made
    k = int(tpl.keypoints[2])
    held = Shapes(start[None].astype(np.float32), start[k][None, None].astype(np.float32))
    cam = PinholeCamera.from_config(cfg.camera)
    params = PARAMS.model_copy(update={"views": 1, "side_swap": 0.0, "occlude_share": 1.0})
    clouds = render_clouds(tpl, held, cam, params, 256, cfg.render, seed=2, hand=HandConfig(), hand_points=32)
    assert clouds.points.shape == (1, 288, 3) and clouds.prob.shape == (1, 288, 5)
    assert not clouds.hand[0, :256].any() and clouds.hand[0, 256:].all()
    assert (clouds.points[0, 256:, 2] > HandConfig().min_height).all()
    assert clouds.prob[0, 256:, 2].max() > 0.5  # the hand over keypoint 2 stands for it
