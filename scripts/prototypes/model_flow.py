"""PROTOTYPE (not used by the pipeline): matches from the estimate to frame t instead of from
frame t-1 to frame t.

Frame-to-frame matches give each vertex its *displacement*; once the estimate has slid along
the tie (material misplaced while the surface still lies on the cloud), they carry that error
forward for good: knot-2 with perfect frame-to-frame matches still drifts to 3 cm
(`replay_segment.py knot-2 --variant oracle_matches`: 0.0224 -> 0.0167 m). A match from the
*model* does not: the first frame's colours are painted onto the template's material
coordinates (an atlas, from the alignment, whose error is ~2 mm), Y_{t-1} is rendered with it
into frame t's camera, and optical flow from that render to frame t's image says where each
rendered material point is now.

Each side of the cloth has its own colours (a side is the sign of the template-oriented face
normal toward the camera); a cell keeps the colour of the first fit that saw it (frame 0's
alignment, then, with ``--atlas-grow`` in replay_segment.py, each fit). Pixels of a side whose
colours are not known yet are not rendered.

Measured 2026-12-17 (`replay_segment.py KEY --variant model_flow --atlas-grow`, Ours, stored
starts, one draw, this 2-core box; stored -> variant, m): knot-2 0.0224 -> 0.0221 (frames
13-21 better by 1-4 mm, then the same drift to 4.7 cm), flip-0 0.0096 -> 0.0097, ring_lift-0
0.0158 -> 0.0143; with the model's matches only (``--model-mode only``) knot-2 0.0334. The
model's matches are accurate where they exist (frames 20, 27, 30 of knot-2 from the stored fits:
target to the truth of the same material 0.17-0.19 cm median, Y_{t-1} 0.32-0.44 cm), but the
knot's drift is on the narrow end once it shows its back (u 0.6-0.9, frames 22-30): that side
is not seen before frame ~15 (1 % of its cells known at knot-2's start), the strip is a few
pixels wide and edge-on, and the estimate is 20-30 px off there, so flow from the render finds
0-9 matches in u > 0.5 at frames 27 and 30. Not adopted.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial import cKDTree

from tiebot.perception.flow import TwoWayFlow, grey
from tiebot.perception.match import depth_range, lift, motion_outliers
from tiebot.render.camera import PinholeCamera
from tiebot.render.ground_truth import cast_first_hits, pixel_rays


def face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    tri = v[f]
    return np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])


def _hits(cam: PinholeCamera, v: np.ndarray, faces: np.ndarray, rows, cols):
    face, bary = cast_first_hits(v, faces, pixel_rays(cam, rows, cols))
    ok = face >= 0
    return rows[ok], cols[ok], face[ok], bary[ok]


class Atlas:
    """Colours of both sides of the cloth on its material coordinates (``size`` = cells along u,
    across v). A side is the sign of the template-oriented face normal toward the camera. Each
    cell keeps the colour it had when first seen (:meth:`paint`), so later, less accurate fits
    do not repaint what the first frame saw."""

    def __init__(self, faces: np.ndarray, uv: np.ndarray, size: tuple[int, int] = (640, 40)):
        self.faces, self.uv, self.size = np.asarray(faces), np.asarray(uv), size
        au, av = size
        self.colour = {s: np.zeros((av, au, 3), np.uint8) for s in (1, -1)}
        self.known = {s: np.zeros((av, au), bool) for s in (1, -1)}
        self._image = {}

    def _cells(self, w: np.ndarray):
        au, av = self.size
        return (np.clip((w[:, 1] * (av - 1)).round().astype(int), 0, av - 1),
                np.clip((w[:, 0] * (au - 1)).round().astype(int), 0, au - 1))

    def _trace(self, cam: PinholeCamera, v: np.ndarray, rows, cols):
        """Pixels that hit ``v``: rows, cols, side, material uv, surface points."""
        rows, cols, face, bary = _hits(cam, v, self.faces, rows, cols)
        n = face_normals(v, self.faces)[face]
        cen = v[self.faces[face]].mean(axis=1)
        side = np.where(np.einsum("nd,nd->n", n, cam.pose[:3, 3] - cen) > 0, 1, -1)
        w = np.einsum("nk,nkc->nc", bary, self.uv[self.faces[face]])
        pts = np.einsum("nk,nkd->nd", bary, v[self.faces[face]])
        return rows, cols, side, w, pts

    def paint(self, cam: PinholeCamera, v: np.ndarray, color: np.ndarray, mask: np.ndarray) -> int:
        """Colour the cells not yet known from the cloth pixels (``mask``) of an image of ``v``;
        returns how many cells were new."""
        rows, cols = np.nonzero(mask)
        rows, cols, side, w, _ = self._trace(cam, v, rows, cols)
        new = 0
        for s in (1, -1):
            sel = side == s
            iv, iu = self._cells(w[sel])
            fresh = ~self.known[s][iv, iu]
            if not fresh.any():
                continue
            iv, iu, c = iv[fresh], iu[fresh], color[rows[sel][fresh], cols[sel][fresh]].astype(np.float64)
            acc = np.zeros(self.known[s].shape + (3,))
            cnt = np.zeros(self.known[s].shape)
            np.add.at(acc, (iv, iu), c)
            np.add.at(cnt, (iv, iu), 1)
            got = cnt > 0
            self.colour[s][got] = (acc[got] / cnt[got][:, None]).clip(0, 255).astype(np.uint8)
            self.known[s] |= got
            new += int(got.sum())
            self._image.pop(s, None)
        return new

    def image(self, s: int) -> tuple[np.ndarray, np.ndarray]:
        """Side ``s``'s colours with holes of up to two cells filled, and where they are known."""
        if s not in self._image:
            near = cv2.dilate(self.known[s].astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
            hole = (near & ~self.known[s]).astype(np.uint8)
            img = cv2.inpaint(self.colour[s], hole, 3, cv2.INPAINT_TELEA) if hole.any() else self.colour[s]
            self._image[s] = (img, near)
        return self._image[s]

    def filled(self, s: int) -> float:
        return float(self.known[s].mean())

    def render(self, cam: PinholeCamera, v: np.ndarray, background: np.ndarray):
        """``background`` (frame t's image) with ``v`` painted where its side's colours are
        known, and for those pixels: rows, cols and surface points (N, 3) m."""
        uvp, z = cam.project(v)
        ok = z > 0
        lo = np.floor(uvp[ok].min(axis=0)).astype(int) - 2
        hi = np.ceil(uvp[ok].max(axis=0)).astype(int) + 2
        c0, r0 = max(lo[0], 0), max(lo[1], 0)
        c1, r1 = min(hi[0], cam.width - 1), min(hi[1], cam.height - 1)
        rr, cc = np.mgrid[r0:r1 + 1, c0:c1 + 1]
        rows, cols, side, w, pts = self._trace(cam, v, rr.ravel(), cc.ravel())
        out = background.copy()
        au, av = self.size
        keep = np.zeros(len(rows), bool)
        for s in (1, -1):
            sel = np.nonzero(side == s)[0]
            if not len(sel):
                continue
            img, near = self.image(s)
            iv, iu = self._cells(w[sel])
            sel = sel[near[iv, iu]]
            if not len(sel):
                continue
            mx = (w[sel, 0] * (au - 1)).astype(np.float32).reshape(-1, 1)
            my = (w[sel, 1] * (av - 1)).astype(np.float32).reshape(-1, 1)
            out[rows[sel], cols[sel]] = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(-1, 3)
            keep[sel] = True
        return out, rows[keep], cols[keep], pts[keep]


def model_matches(atlas: Atlas, cam: PinholeCamera, v: np.ndarray, color: np.ndarray, depth: np.ndarray,
                  mask: np.ndarray, flow: TwoWayFlow, step: int = 3, fb_tolerance: float = 1.0,
                  depth_edge: float = 0.006, neighbours: int = 12, motion_tolerance: float = 0.004,
                  max_matches: int = 2000) -> np.ndarray:
    """(M, 10) match rows from the estimate ``v`` (Y_{t-1}) to frame t (``color``, ``depth``,
    ``mask``), in the match stage's layout: x0 is the rendered surface point of Y_{t-1}, x1 the
    point of frame t that flow from the render takes it to."""
    # The real cloth is taken out of the background: left beside the render, a strip the
    # estimate is off by would show twice, and flow would take either copy.
    gone = cv2.dilate(mask.astype(np.uint8), np.ones((7, 7), np.uint8))
    synth, rows, cols, pts = atlas.render(cam, v, cv2.inpaint(color, gone, 5, cv2.INPAINT_TELEA))
    on = (rows % step == 0) & (cols % step == 0)
    rows, cols, pts = rows[on], cols[on], pts[on]
    if not len(rows):
        return np.zeros((0, 10), np.float32)
    p0 = np.stack([cols, rows], axis=1).astype(np.float64)
    p1, err = flow.follow(grey(synth), grey(color), p0)
    H, W = mask.shape
    ok = np.isfinite(p1).all(axis=1) & (err < fb_tolerance)
    r1 = np.clip(np.rint(np.nan_to_num(p1[:, 1])).astype(int), 0, H - 1)
    c1 = np.clip(np.rint(np.nan_to_num(p1[:, 0])).astype(int), 0, W - 1)
    ok &= mask[r1, c1] & (depth_range(depth)[r1, c1] <= depth_edge)
    p0, p1, x0 = p0[ok], p1[ok], pts[ok]
    x1 = lift(cam, p1, depth)
    good = np.isfinite(x1).all(axis=1)
    p0, p1, x0, x1 = p0[good], p1[good], x0[good], x1[good]
    for _ in range(2):
        keep = ~motion_outliers(x0, x1, neighbours, motion_tolerance)
        p0, p1, x0, x1 = p0[keep], p1[keep], x0[keep], x1[keep]
    if len(p0) > max_matches:
        pick = np.linspace(0, len(p0) - 1, max_matches).round().astype(int)
        p0, p1, x0, x1 = p0[pick], p1[pick], x0[pick], x1[pick]
    return np.concatenate([p0, p1, x0, x1], axis=1).astype(np.float32)


def merge(model: np.ndarray, frame: np.ndarray | None, mesh: np.ndarray, radius: float) -> np.ndarray:
    """The model's rows, plus the frame-to-frame rows of vertices no model row takes."""
    if frame is None or not len(frame):
        return model
    if not len(model):
        return frame
    tree = cKDTree(mesh)
    dm, vm = tree.query(model[:, 4:7].astype(np.float64))
    df, vf = tree.query(frame[:, 4:7].astype(np.float64))
    taken = np.unique(vm[dm < radius])
    return np.concatenate([model, frame[~np.isin(vf, taken)]]).astype(np.float32)
