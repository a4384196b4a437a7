"""Colour models: Gaussian mixtures in CIE Lab.

OpenCV 5 dropped its ``ml`` module (EM) and scikit-learn is not a dependency, so the mixture
is fitted in the classic way: k-means++ clusters (SciPy), one Gaussian per cluster. Only the
distance to the nearest cluster, in its sigmas, is used.
"""

from __future__ import annotations

import warnings

import cv2
import numpy as np
from scipy.cluster.vq import kmeans2


def to_lab(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 RGB → (..., 3) float32 Lab (L 0…100, a and b about -128…127)."""
    rgb = np.asarray(rgb, np.uint8)
    flat = rgb.reshape(-1, 1, 3).astype(np.float32) / 255.0
    return cv2.cvtColor(flat, cv2.COLOR_RGB2Lab).reshape(rgb.shape).astype(np.float32)


class ColourModel:
    """A Gaussian mixture over Lab colours.

    Args:
        components: number of Gaussians.
        seed: seeds the subsample and k-means++, for determinism.
    """

    def __init__(self, components: int = 3, seed: int = 0):
        self.components = components
        self.seed = seed
        self.means: np.ndarray | None = None
        self._inv: np.ndarray | None = None

    def fit(self, lab: np.ndarray, max_samples: int = 20000) -> ColourModel:
        """Fit to (N, 3) Lab samples (a seeded subsample of at most ``max_samples``)."""
        x = np.asarray(lab, np.float64).reshape(-1, 3)
        if len(x) < 3 * self.components:
            raise ValueError(f"colour model needs at least {3 * self.components} samples, got {len(x)}")
        rng = np.random.default_rng(self.seed)
        if len(x) > max_samples:
            x = x[rng.choice(len(x), max_samples, replace=False)]
        with warnings.catch_warnings():
            # A flat rendered colour leaves clusters empty; those are dropped below.
            warnings.simplefilter("ignore")
            centres, label = kmeans2(x, self.components, minit="++", seed=rng)
        used = [k for k in range(self.components) if (label == k).sum() >= 3]
        self.means = centres[used]
        # A floor on the covariance: a flat rendered colour must not give a singular Gaussian.
        covs = np.stack([np.cov(x[label == k].T) for k in used]) + np.eye(3) * 1.0
        self._inv = np.linalg.inv(covs)
        return self

    def mahalanobis(self, lab: np.ndarray) -> np.ndarray:
        """Distance (N,) of each colour to its nearest component, in that component's sigmas."""
        x = np.asarray(lab, np.float64).reshape(-1, 3)
        d = x[:, None, :] - self.means[None]
        m2 = np.einsum("nki,kij,nkj->nk", d, self._inv, d)
        return np.sqrt(m2.min(axis=1))
