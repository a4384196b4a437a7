import numpy as np

from tiebot.config import CameraConfig
from tiebot.io.recording import Calibration, Frame
from tiebot.render.camera import PinholeCamera, frame_camera


def _frame(pose):
    return Frame(index=3, t_ns=0, color=np.zeros((6, 8, 3), np.uint8), depth=np.ones((6, 8), np.float32), camera_pose=pose)


def test_frame_camera_has_the_recordings_intrinsics_and_the_frames_pose():
    cam = PinholeCamera.from_config(CameraConfig())
    calib = Calibration(K=cam.K, width=cam.width, height=cam.height)
    got = frame_camera(calib, _frame(cam.pose))
    np.testing.assert_array_equal(got.K, cam.K)
    np.testing.assert_array_equal(got.pose, cam.pose)
    assert (got.width, got.height) == (cam.width, cam.height)
    # A world point projects to the same pixel through both.
    p = np.array([[0.1, -0.05, 0.02]])
    np.testing.assert_allclose(got.project(p)[0], cam.project(p)[0])


def test_frame_camera_without_a_pose_sits_at_the_world_origin():
    K = np.array([[500.0, 0, 3.5], [0, 500.0, 2.5], [0, 0, 1]])
    got = frame_camera(Calibration(K=K, width=8, height=6), _frame(None))
    np.testing.assert_array_equal(got.pose, np.eye(4))
