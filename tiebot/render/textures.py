"""Procedural cloth textures: a base colour with a fine, non-repeating pattern.

The pattern gives feature matchers (ORB, optical flow, LoFTR) texture to lock on to, as
the weave and print of a real tie do. It is generated from a seed, so renders are
reproducible, and differs between the front and the back side.
"""

from __future__ import annotations

import cv2
import numpy as np


def cloth_texture(base_rgb: tuple[int, int, int], size: int, seed: int, aspect: int = 4) -> np.ndarray:
    """An (size // aspect, size, 3) uint8 RGB texture; columns follow u (along the cloth), as
    texture coordinates map u to the image's x axis.

    The pattern mixes diagonal stripes (as on a rep tie), random dots of two shades and
    band-limited noise, all within about ±35 % of the base colour.
    """
    rng = np.random.default_rng(seed)
    h, w = size, max(8, size // aspect)
    base = np.asarray(base_rgb, dtype=np.float32) / 255.0
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    stripes = 0.5 + 0.5 * np.sign(np.sin((xx + yy) * (2 * np.pi / (size / 24))))
    noise = rng.standard_normal((h // 6 + 1, w // 6 + 1)).astype(np.float32)
    noise = cv2.resize(noise, (w, h), interpolation=cv2.INTER_CUBIC)
    noise = (noise - noise.min()) / (np.ptp(noise) + 1e-6)
    shade = 0.75 + 0.18 * stripes + 0.25 * noise
    img = np.clip(base[None, None, :] * shade[..., None], 0, 1)
    img = (img * 255).astype(np.uint8)
    n_dots = int(h * w / 60)
    centres = np.stack([rng.integers(0, w, n_dots), rng.integers(0, h, n_dots)], axis=1)
    light = tuple(int(c) for c in np.clip(np.asarray(base_rgb) * 1.6 + 40, 0, 255))
    dark = tuple(int(c) for c in np.asarray(base_rgb) * 0.35)
    for k, (x, y) in enumerate(centres):
        cv2.circle(img, (int(x), int(y)), int(rng.integers(1, 3)), light if k % 2 else dark, -1, lineType=cv2.LINE_AA)
    return np.ascontiguousarray(img.transpose(1, 0, 2))
