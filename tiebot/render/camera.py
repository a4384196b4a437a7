"""Pinhole camera model: intrinsics, pose, projection and back-projection.

Conventions: the optical frame has x right, y down, z forward (OpenCV, ROS
``*_optical_frame``). ``pose`` maps optical-frame coordinates into the world frame
(z up, table at z = 0). Pixel (u, v) = (column, row), with integer values at pixel centres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tiebot.config import CameraConfig


def look_at(eye, target, up) -> np.ndarray:
    """Pose (4, 4) of an optical frame at ``eye`` whose z axis points at ``target``.

    ``up`` is the world direction that should appear upwards in the image (-y of the optical
    frame). It must not be parallel to the viewing direction.
    """
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    n = np.linalg.norm(x)
    if n < 1e-9:
        raise ValueError(f"camera up {up.tolist()} is parallel to the viewing direction {z.tolist()}")
    x /= n
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


@dataclass
class PinholeCamera:
    """Intrinsics (pixels), image size, clip range (m) and pose in the world."""

    K: np.ndarray
    width: int
    height: int
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    near: float = 0.05
    far: float = 5.0

    @classmethod
    def from_config(cls, cfg: CameraConfig) -> PinholeCamera:
        K = np.array([[cfg.fx, 0.0, cfg.cx], [0.0, cfg.fy, cfg.cy], [0.0, 0.0, 1.0]])
        return cls(K, cfg.width, cfg.height, look_at(cfg.eye, cfg.target, cfg.up), cfg.near, cfg.far)

    def with_pose(self, pose: np.ndarray) -> PinholeCamera:
        return PinholeCamera(self.K.copy(), self.width, self.height, np.asarray(pose, float), self.near, self.far)

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) and depths (N,) along the optical axis of world points (N, 3)."""
        p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        R, t = self.pose[:3, :3], self.pose[:3, 3]
        pc = (p - t) @ R  # world → optical frame: R^T (p - t)
        z = pc[:, 2]
        uv = (pc[:, :2] / z[:, None]) * [self.K[0, 0], self.K[1, 1]] + [self.K[0, 2], self.K[1, 2]]
        return uv, z

    def backproject(self, depth: np.ndarray, mask: np.ndarray | None = None, world: bool = True):
        """Lift a depth image to 3-D points.

        Args:
            depth: (H, W) metres along the optical axis; NaN or <= 0 means no reading.
            mask: optional (H, W) bool; only these pixels are lifted.
            world: return world coordinates (else the optical frame).

        Returns:
            points (N, 3) float64 and their pixel indices (N, 2) as (row, column).
        """
        valid = np.isfinite(depth) & (depth > 0)
        if mask is not None:
            valid &= mask
        rows, cols = np.nonzero(valid)
        z = depth[rows, cols].astype(np.float64)
        x = (cols - self.K[0, 2]) / self.K[0, 0] * z
        y = (rows - self.K[1, 2]) / self.K[1, 1] * z
        pts = np.stack([x, y, z], axis=1)
        if world:
            pts = pts @ self.pose[:3, :3].T + self.pose[:3, 3]
        return pts, np.stack([rows, cols], axis=1)

    def fit_view(self, points_world: np.ndarray, margin: float = 1.15) -> PinholeCamera:
        """A straight-down camera (image up = world +y) that frames the points' bounding box."""
        p = np.asarray(points_world, dtype=np.float64)
        lo, hi = p.min(axis=0), p.max(axis=0)
        centre = 0.5 * (lo + hi)
        half_x, half_y = 0.5 * (hi - lo)[:2] * margin
        # Distance at which the half-extent fits the smaller side of the image about the centre.
        h = max(
            half_x * self.K[0, 0] / min(self.K[0, 2], self.width - self.K[0, 2]),
            half_y * self.K[1, 1] / min(self.K[1, 2], self.height - self.K[1, 2]),
        )
        eye = centre + [0.0, 0.0, hi[2] - centre[2] + max(h, self.near * 2)]
        return self.with_pose(look_at(eye, centre, (0.0, 1.0, 0.0)))


def frame_camera(calib, frame) -> PinholeCamera:
    """The camera of one recorded frame: the recording's intrinsics (``calib``, a
    :class:`tiebot.io.recording.Calibration`) at the frame's ``camera_pose`` (identity when the
    recording has none)."""
    pose = frame.camera_pose if frame.camera_pose is not None else np.eye(4)
    return PinholeCamera(np.asarray(calib.K, float), calib.width, calib.height, pose)
