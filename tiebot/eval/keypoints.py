"""Errors of oriented keypoints against the truth (the paper's Table 3 metrics)."""

from __future__ import annotations

import numpy as np

from tiebot.cloth.keypoint_frames import interpolated_poses
from tiebot.cloth.material import MaterialLocator
from tiebot.cloth.template import ClothTemplate


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = (a * b).sum(-1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-12)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def pose_errors(pred: np.ndarray, truth: np.ndarray) -> dict[str, np.ndarray]:
    """Per-keypoint errors of poses (K, 4, 4) (columns x, y, z, position).

    Returns:
        ``position`` (K,) m, ``z`` (K,) and ``x`` (K,) axis angles in degrees.
    """
    return {
        "position": np.linalg.norm(pred[:, :3, 3] - truth[:, :3, 3], axis=1),
        "z": _angle_deg(pred[:, :3, 2], truth[:, :3, 2]),
        "x": _angle_deg(pred[:, :3, 0], truth[:, :3, 0]),
    }


def true_keypoint_poses(truth_tpl: ClothTemplate, positions: np.ndarray, keypoint_uv: np.ndarray) -> np.ndarray:
    """(K, 4, 4) true poses of the material points ``keypoint_uv`` (K, 2) on a true mesh.

    The true mesh (``truth_tpl`` topology, vertices at ``positions``) may be another
    triangulation than the estimator's: the keypoints are the same material points (UV).
    """
    face, bary = MaterialLocator(truth_tpl.uv, truth_tpl.faces).locate(keypoint_uv)
    if (face < 0).any():
        raise ValueError(f"keypoint UVs {np.asarray(keypoint_uv)[face < 0].tolist()} lie outside the true cloth")
    return interpolated_poses(positions, truth_tpl.faces, truth_tpl.uv, face, bary)
