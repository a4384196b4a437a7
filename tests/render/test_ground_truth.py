"""Ground-truth UV images: a pixel's UV names the material point that the depth shows."""

import numpy as np

from tiebot.cloth.material import MaterialLocator
from tiebot.cloth.template import make_tie
from tiebot.config import Config
from tiebot.render.camera import PinholeCamera
from tiebot.render.rgbd import ClothMesh, Renderer


def test_uv_of_each_pixel_locates_the_surface_point_it_shows():
    cfg = Config()
    tpl = make_tie(cfg.demo.tie)
    # Bend the tie so that the check is not just a plane: lift one half along a ramp.
    verts = tpl.vertices.copy()
    verts[:, 2] += np.clip(verts[:, 0], 0, None) * 0.2
    cam = PinholeCamera.from_config(cfg.camera)
    with Renderer(cfg.render) as r:
        view = r.render(cam, [ClothMesh(verts, tpl.faces, tpl.uv, 20.0)], uv=True)
    assert view.uv.shape == (cam.height, cam.width, 2)
    assert np.isnan(view.uv[~view.cloth_mask]).all()
    has = np.isfinite(view.uv[..., 0])
    assert has.sum() > 0.98 * view.cloth_mask.sum() > 1000
    pts, rc = cam.backproject(view.depth, has)
    X = MaterialLocator(tpl.uv, tpl.faces).points(verts, view.uv[rc[:, 0], rc[:, 1]])
    err = np.linalg.norm(X - pts, axis=1)
    # The rendered layers sit 0.3 mm off the mid-surface; rasterisation adds a fraction of a pixel.
    assert np.median(err) < 0.001 and np.percentile(err, 99) < 0.003


def test_locator_reproduces_vertices_and_rejects_outside_points():
    tpl = make_tie(Config().demo.tie)
    loc = MaterialLocator(tpl.uv, tpl.faces)
    inner = tpl.uv[:, 1] > 0  # a ray exactly on a border edge may miss; keep to the inside
    X = loc.points(tpl.vertices * 2.0, tpl.uv[inner] * 0.999 + 0.0005)
    assert np.nanmax(np.linalg.norm(X - tpl.vertices[inner] * 2.0, axis=1)) < 0.01
    out = loc.points(tpl.vertices, np.array([[1.5, 0.5], [np.nan, 0.2]]))
    assert np.isnan(out).all()
