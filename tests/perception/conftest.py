import pytest

from tiebot.cloth.template import make_tie
from tiebot.config import Config
from tiebot.io.recording import Calibration, Frame, write_recording
from tiebot.render.camera import PinholeCamera
from tiebot.render.rgbd import ClothMesh, Occluder, Renderer


def render_tie_frames(shifts, hands=None):
    """Frames of the demo tie slid along y by ``shifts`` (m); a shift of 5 m takes it out of view."""
    cfg = Config()
    tpl = make_tie(cfg.demo.tie)
    cam = PinholeCamera.from_config(cfg.camera)
    calib = Calibration(K=cam.K, width=cam.width, height=cam.height)
    frames = []
    with Renderer(cfg.render) as r:
        for i, dy in enumerate(shifts):
            verts = tpl.vertices * [0.8, 1.0, 1.0] + [0.0, dy, 0.002]
            occ = [Occluder(h) for h in (hands[i] if hands else [])]
            v = r.render(cam, [ClothMesh(verts, tpl.faces, tpl.uv, 20.0)], occ, uv=True)
            frames.append(Frame(index=i, t_ns=i * 100_000_000, color=v.color, depth=v.depth, camera_pose=cam.pose,
                                mesh_gt=(verts, tpl.faces), mask_gt=v.cloth_mask, uv_gt=v.uv))
    return calib, frames


@pytest.fixture(scope="session")
def occluded_recording(tmp_path_factory):
    """4 frames: the tie, the tie out of view (fully hidden), back again, slid 1 cm with a hand on it."""
    calib, frames = render_tie_frames([0.0, 5.0, 0.0, 0.01], hands=[[], [], [], [(0.1, 0.01, 0.002)]])
    path = tmp_path_factory.mktemp("rec") / "occluded.mcap"
    write_recording(path, calib, frames, metadata={"tiebot": {"case": "occluded", "cloth": "tie"}})
    return path
