"""Dense optical flow (OpenCV DIS) followed both ways, for pixels to carry across frames."""

from __future__ import annotations

import cv2
import numpy as np
from scipy.ndimage import map_coordinates


def grey(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


class TwoWayFlow:
    """Follows pixels from one grey image to the next and checks the round trip."""

    def __init__(self) -> None:
        self._dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)

    def follow(self, grey0: np.ndarray, grey1: np.ndarray, px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions in image 1 of pixels ``px`` (N, 2) (u, v) of image 0, and round-trip errors (N,) px."""
        fwd = self._dis.calc(grey0, grey1, None)
        bwd = self._dis.calc(grey1, grey0, None)
        p1 = px + sample(fwd, px)
        err = np.linalg.norm(p1 + sample(bwd, p1) - px, axis=1)
        return p1.astype(np.float32), err


def sample(field: np.ndarray, px: np.ndarray) -> np.ndarray:
    """Bilinear samples (N, C) of an (H, W, C) field at sub-pixel (u, v) positions; NaN outside."""
    coords = [np.asarray(px[:, 1], np.float64), np.asarray(px[:, 0], np.float64)]
    return np.stack(
        [map_coordinates(field[..., c], coords, order=1, mode="constant", cval=np.nan) for c in range(field.shape[2])],
        axis=1,
    )
