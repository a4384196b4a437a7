"""Figures drawn over rendered views: projected vertex markers, close-ups and contact sheets."""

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
    ``size`` (width, height): a close-up of the cloth for figures.

    The window is widened to the tile's aspect with more of the image around the pixels, so
    the tile is padded (white) only where the image itself ends.
    """
    h, w = img.shape[:2]
    p = np.asarray(pixels, float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) == 0:
        p = np.array([[0, 0], [w - 1, h - 1]], float)
    lo = np.clip(np.floor(p.min(axis=0)) - margin, 0, [w - 1, h - 1])
    hi = np.clip(np.ceil(p.max(axis=0)) + margin, 0, [w - 1, h - 1])
    box = hi - lo + 1
    aspect = size[0] / size[1]
    want = np.array([max(box[0], box[1] * aspect), max(box[1], box[0] / aspect)])
    want = np.minimum(np.round(want), [w, h]).astype(int)
    # Centred on the pixels, shifted back inside the image: it still holds every pixel.
    start = np.clip(np.round((lo + hi) / 2 - (want - 1) / 2), 0, [w, h] - want).astype(int)
    crop = img[start[1] : start[1] + want[1], start[0] : start[0] + want[0]]
    s = min(size[0] / crop.shape[1], size[1] / crop.shape[0])
    crop = cv2.resize(crop, (max(1, int(crop.shape[1] * s)), max(1, int(crop.shape[0] * s))), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    out = np.full((size[1], size[0], 3), 255, np.uint8)
    out[: crop.shape[0], : crop.shape[1]] = crop
    return out


def tile_size(pixels: np.ndarray, width: int = 640, margin: int = 30, heights: tuple[int, int] = (160, 480)) -> tuple[int, int]:
    """A tile ``width`` wide with the aspect of the pixels' (N, 2) bounding box plus ``margin``
    (a long tie makes a wide, low tile), its height kept within ``heights``."""
    span = np.ptp(pixels, axis=0) + 2 * margin if len(pixels) else np.array([4.0, 3.0])
    return width, int(np.clip(width * span[1] / max(span[0], 1), *heights))


def closeups(tiles: list[tuple[np.ndarray, np.ndarray, str]], shared_window: bool = True) -> list[np.ndarray]:
    """Captioned close-ups of (image, pixels (N, 2), caption) tiles, all of one size (for
    :func:`contact_sheet`), shaped by all the pixels together; each cropped around every
    tile's pixels (``shared_window``: one window, so motion shows) or around its own."""
    if not tiles:
        return []
    pix = np.concatenate([np.asarray(p, float).reshape(-1, 2) for _, p, _ in tiles])
    own = [np.asarray(p, float).reshape(-1, 2) for _, p, _ in tiles]
    if shared_window:
        size = tile_size(pix)
    else:  # the largest tile's box, so that no tile is cut
        largest = np.max([np.ptp(p, axis=0) for p in own if len(p)] or [np.array([4.0, 3.0])], axis=0)
        size = tile_size(np.array([[0.0, 0.0], largest]))
    return [caption(crop_around(img, pix if shared_window else p, size), text) for (img, _, text), p in zip(tiles, own)]
