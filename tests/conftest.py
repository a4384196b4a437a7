from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tiebot.config import Config
from tiebot.io.recording import Calibration, Frame

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def cfg() -> Config:
    return Config()


@pytest.fixture
def calib() -> Calibration:
    K = np.array([[300.0, 0.0, 79.5], [0.0, 310.0, 59.5], [0.0, 0.0, 1.0]])
    return Calibration(K=K, width=160, height=120)


def make_frames(calib: Calibration, n: int = 3, seed: int = 0) -> list[Frame]:
    """Small synthetic frames with every optional annotation filled in."""
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n):
        color = rng.integers(0, 256, (calib.height, calib.width, 3), dtype=np.uint8)
        depth = rng.uniform(0.8, 1.2, (calib.height, calib.width)).astype(np.float32)
        depth[0, :5] = np.nan
        pose = np.eye(4)
        pose[:3, 3] = [0.1 * i, 0.0, 1.0]
        kp = np.tile(np.eye(4), (5, 1, 1))
        kp[:, :3, 3] = rng.normal(size=(5, 3))
        verts = rng.normal(size=(6, 3))
        faces = np.array([[0, 1, 2], [2, 3, 4], [3, 4, 5]])
        frames.append(
            Frame(
                index=i,
                t_ns=i * 33_333_333,
                color=color,
                depth=depth,
                camera_pose=pose,
                mask=depth > 1.0,
                points=rng.normal(size=(50, 3)).astype(np.float32),
                point_colors=rng.integers(0, 256, (50, 3), dtype=np.uint8),
                matches=rng.normal(size=(20, 10)).astype(np.float32),
                keypoints=kp,
                mesh=(verts, faces),
                mesh_gt=(verts + 0.01, faces),
                mask_gt=depth < 1.0,
                uv_gt=np.where((depth < 1.0)[..., None], rng.uniform(0, 1, depth.shape + (2,)), np.nan).astype(np.float32),
            )
        )
    return frames
