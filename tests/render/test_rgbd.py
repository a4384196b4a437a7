import numpy as np
import pytest

from tiebot.cloth.template import make_tie, make_towel
from tiebot.config import CameraConfig, RenderConfig, TieConfig, TowelConfig
from tiebot.render.camera import PinholeCamera, look_at
from tiebot.render.rgbd import ClothMesh, Occluder, Renderer


@pytest.fixture(scope="module")
def renderer():
    with Renderer(RenderConfig(texture_size=256), seed=0) as r:
        yield r


def _cam(eye=(0.0, 0.0, 1.0), target=(0.0, 0.0, 0.0), **kw):
    c = CameraConfig(**kw)
    K = np.array([[c.fx, 0, c.cx], [0, c.fy, c.cy], [0, 0, 1.0]])
    return PinholeCamera(K, c.width, c.height, look_at(eye, target, (0, 1, 0)), c.near, c.far)


@pytest.mark.parametrize("eye", [(0.0, 0.0, 1.0), (0.0, -0.45, 1.05), (0.3, 0.2, 0.7)])
def test_table_plane_back_projects_within_1mm(renderer, eye):
    cam = _cam(eye)
    view = renderer.render(cam, [])
    pts, _ = cam.backproject(view.depth)
    assert len(pts) > 0.95 * cam.width * cam.height  # the table fills the view
    assert np.abs(pts[:, 2]).max() < 1e-3


def test_depth_is_distance_along_the_optical_axis(renderer):
    cam = _cam((0.0, 0.0, 0.8))
    view = renderer.render(cam, [])
    assert np.nanmedian(view.depth) == pytest.approx(0.8, abs=1e-4)
    assert np.nanmax(view.depth) - np.nanmin(view.depth) < 1e-3  # z-depth, not ray length


def test_intrinsics_are_honoured(renderer):
    # Off-centre principal point and fx != fy; a square patch parallel to the image plane.
    cam = _cam((0.0, 0.0, 1.0), width=320, height=240, fx=400.0, fy=300.0, cx=140.0, cy=130.0)
    tpl = make_towel(TowelConfig(width=0.06, length=0.06, rows=5, cols=5, num_candidates=8))
    centre = np.array([0.12, -0.05, 0.01])
    verts = tpl.vertices + centre
    view = renderer.render(cam, [ClothMesh(verts, tpl.faces, tpl.uv)])
    rows, cols = np.nonzero(view.cloth_mask)
    (u_exp, v_exp), z = cam.project(centre[None])[0][0], cam.project(centre[None])[1][0]
    assert cols.mean() == pytest.approx(u_exp, abs=0.6)
    assert rows.mean() == pytest.approx(v_exp, abs=0.6)
    assert np.ptp(cols) + 1 == pytest.approx(400.0 * 0.06 / z, abs=1.5)
    assert np.ptp(rows) + 1 == pytest.approx(300.0 * 0.06 / z, abs=1.5)
    pts, _ = cam.backproject(view.depth, view.cloth_mask)
    assert np.abs(pts[:, 2] - 0.01).max() < 1e-3


def test_two_sides_two_colours(renderer):
    cam = _cam((0.0, 0.0, 1.6))
    tie = make_tie(TieConfig())
    up = tie.vertices + [0, 0, 0.001]
    down = up * [1, -1, -1] + [0, 0, 0.002]
    front = renderer.render(cam, [ClothMesh(up, tie.faces, tie.uv, 17)])
    back = renderer.render(cam, [ClothMesh(down, tie.faces, tie.uv, 17)])
    f = front.color[front.cloth_mask].mean(axis=0)
    b = back.color[back.cloth_mask].mean(axis=0)
    assert f[0] > 1.5 * f[2] and b[2] > 1.5 * b[0]


def test_occluders_hide_the_cloth_and_are_masked(renderer):
    cam = _cam((0.0, -0.45, 1.05))
    tie = make_tie(TieConfig())
    verts = tie.vertices + [0, 0, 0.001]
    free = renderer.render(cam, [ClothMesh(verts, tie.faces, tie.uv, 17)])
    grasp = verts[tie.candidates[10]]
    occl = renderer.render(
        cam, [ClothMesh(verts, tie.faces, tie.uv, 17)], [Occluder(tuple(grasp), "hand"), Occluder((0.4, 0, 0.0), "gripper")]
    )
    assert occl.occluder_mask.sum() > 1000
    assert not (occl.cloth_mask & occl.occluder_mask).any()
    assert occl.cloth_mask.sum() < free.cloth_mask.sum()
    with pytest.raises(ValueError, match="occluder kind"):
        renderer.render(cam, [], [Occluder((0, 0, 0), "robot")])


def test_backproject_mask_and_frames():
    cam = _cam((0.0, 0.0, 1.0), width=8, height=6, fx=10.0, fy=10.0, cx=3.5, cy=2.5)
    depth = np.full((6, 8), 2.0, np.float32)
    depth[0, 0] = np.nan
    mask = np.zeros((6, 8), bool)
    mask[:, :4] = True
    pts, pix = cam.backproject(depth, mask, world=False)
    assert len(pts) == 6 * 4 - 1 and np.allclose(pts[:, 2], 2.0)
    uv, z = cam.project(cam.backproject(depth, mask)[0])
    assert np.allclose(uv, pix[:, ::-1]) and np.allclose(z, 2.0)


def test_look_at_rejects_parallel_up():
    with pytest.raises(ValueError, match="parallel"):
        look_at((0, 0, 1), (0, 0, 0), (0, 0, 1))
