"""Perception metrics against the synthetic demo's ground truth (mask, per-pixel UV, mesh)."""

from __future__ import annotations

import numpy as np

from tiebot.cloth.material import MaterialLocator


def mask_iou(mask: np.ndarray, truth: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1.0 when both are empty)."""
    union = np.logical_or(mask, truth).sum()
    return float(np.logical_and(mask, truth).sum() / union) if union else 1.0


def match_errors(
    matches: np.ndarray, uv_truth0: np.ndarray, vertices1: np.ndarray, locator: MaterialLocator
) -> np.ndarray:
    """3-D error (M,) m of each match against the true correspondence.

    The true target of a match from pixel (u0, v0) of frame t-1 is the material point that
    pixel shows (``uv_truth0``), where it is in frame t (``vertices1``, the true mesh). A match
    that starts off the true cloth has error ``inf``.

    Args:
        matches: (M, 10) rows ``u0 v0 u1 v1 x0 y0 z0 x1 y1 z1``.
        uv_truth0: (H, W, 2) true UV of frame t-1 (NaN off the cloth).
        vertices1: (V, 3) true vertex positions at frame t, m.
        locator: UV → triangle lookup of the true mesh's template.
    """
    if len(matches) == 0:
        return np.zeros(0)
    H, W = uv_truth0.shape[:2]
    r = np.clip(np.rint(matches[:, 1]).astype(int), 0, H - 1)
    c = np.clip(np.rint(matches[:, 0]).astype(int), 0, W - 1)
    target = locator.points(vertices1, uv_truth0[r, c])
    err = np.linalg.norm(matches[:, 7:10] - target, axis=1)
    return np.where(np.isfinite(err), err, np.inf)
