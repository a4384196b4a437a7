"""Figures drawn over rendered views: projected vertex markers and contact sheets."""

from __future__ import annotations

import cv2
import numpy as np

from tiebot.render.camera import PinholeCamera

KEYPOINT_COLORS = [(255, 40, 40), (40, 200, 40), (40, 90, 255), (255, 210, 0), (220, 0, 220)]


def draw_vertices(
    img: np.ndarray, cam: PinholeCamera, points: np.ndarray, color, radius: int = 3, labels: list[str] | None = None
) -> np.ndarray:
    """Draw world points as filled circles (optionally labelled) on a copy of ``img``."""
    out = img.copy()
    uv, z = cam.project(points)
    for k, ((u, v), d) in enumerate(zip(uv, z)):
        if d <= 0:
            continue
        col = color[k % len(color)] if isinstance(color, list) else color
        cv2.circle(out, (int(round(u)), int(round(v))), radius, col, -1, lineType=cv2.LINE_AA)
        cv2.circle(out, (int(round(u)), int(round(v))), radius, (0, 0, 0), 1, lineType=cv2.LINE_AA)
        if labels:
            cv2.putText(out, labels[k], (int(u) + 4, int(v) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def draw_outline(img: np.ndarray, cam: PinholeCamera, vertices: np.ndarray, loop: np.ndarray, color=(0, 255, 0)) -> np.ndarray:
    """Draw the closed polyline ``vertices[loop]`` (e.g. a mesh's border) projected into ``img``."""
    out = img.copy()
    uv, _ = cam.project(vertices[loop])
    cv2.polylines(out, [np.round(uv).astype(np.int32).reshape(-1, 1, 2)], True, color, 1, cv2.LINE_AA)
    return out


def caption(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    cv2.rectangle(out, (0, 0), (8 + 8 * len(text), 22), (255, 255, 255), -1)
    cv2.putText(out, text, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def contact_sheet(images: list[np.ndarray], cols: int) -> np.ndarray:
    """Tile equally sized RGB images into a grid, row-major; empty cells are white."""
    h, w = images[0].shape[:2]
    rows = -(-len(images) // cols)
    sheet = np.full((rows * h, cols * w, 3), 255, dtype=np.uint8)
    for k, im in enumerate(images):
        r, c = divmod(k, cols)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = im
    return sheet


def write_png(path, rgb: np.ndarray) -> None:
    """Write an RGB image as PNG atomically."""
    from tiebot.io.atomic import atomic_path

    with atomic_path(path) as tmp:
        ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        if not ok:
            raise RuntimeError(f"{path}: PNG encoding failed")
        tmp.write_bytes(buf.tobytes())


def crop_around(img: np.ndarray, pixels: np.ndarray, size: tuple[int, int] = (400, 300), margin: int = 30) -> np.ndarray:
    """The part of ``img`` around ``pixels`` (N, 2) (u, v), with ``margin``, scaled to fit
    ``size`` (width, height) and padded white: a close-up of the cloth for figures."""
    h, w = img.shape[:2]
    p = np.asarray(pixels, float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) == 0:
        p = np.array([[0, 0], [w - 1, h - 1]], float)
    u0, v0 = np.clip(np.floor(p.min(axis=0)) - margin, 0, [w - 1, h - 1]).astype(int)
    u1, v1 = np.clip(np.ceil(p.max(axis=0)) + margin, 0, [w - 1, h - 1]).astype(int)
    crop = img[v0 : v1 + 1, u0 : u1 + 1]
    s = min(size[0] / crop.shape[1], size[1] / crop.shape[0])
    crop = cv2.resize(crop, (max(1, int(crop.shape[1] * s)), max(1, int(crop.shape[0] * s))), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    out = np.full((size[1], size[0], 3), 255, np.uint8)
    out[: crop.shape[0], : crop.shape[1]] = crop
    return out
