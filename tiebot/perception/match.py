"""Frame-to-frame correspondences on the tie, lifted to 3-D: dense flow by default, LoFTR plug-in.

A backend proposes pixel pairs (t-1 → t); :func:`filter_and_lift` keeps the pairs that both
masks hold, lifts them with depth and rejects

* pairs on a depth edge (the depth within one pixel varies more than ``depth_edge``), where
  a pixel's depth may belong to the other surface;
* pairs whose 3-D motion disagrees with that of their 3-D neighbours at t-1 (median of the
  ``neighbours`` nearest). Cloth moves non-rigidly, so there is no global model to fit with
  RANSAC, but nearby material moves alike.

The default backend is OpenCV's DIS optical flow computed both ways: a grid of pixels on the
mask is followed forward, and kept when following the result backward returns within
``fb_tolerance`` pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import cv2
import numpy as np
from scipy.spatial import cKDTree

from tiebot.config import MatchConfig
from tiebot.nets.weights import local_weights
from tiebot.perception.flow import TwoWayFlow, grey
from tiebot.render.camera import PinholeCamera


class MatcherError(ValueError):
    """A matcher cannot be built (missing weights or package)."""


@dataclass
class MatchResult:
    """Matches of one pair of frames.

    Attributes:
        matches: (M, 10) float32 rows ``u0 v0 u1 v1 x0 y0 z0 x1 y1 z1`` (pixels, world m).
        counts: how many pairs survived each step, in order.
        flag: why there is no match, or ``None``.
    """

    matches: np.ndarray
    counts: dict[str, int] = field(default_factory=dict)
    flag: str | None = None


class Matcher(Protocol):
    def propose(self, color0: np.ndarray, color1: np.ndarray, mask0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidate pairs: pixels (N, 2) (u, v) in frame t-1 and (N, 2) in frame t."""
        ...


class FlowMatcher:
    """Dense DIS optical flow with a forward–backward check, sampled on a grid of the mask."""

    def __init__(self, cfg: MatchConfig):
        self.cfg = cfg
        self.flow = TwoWayFlow()

    def propose(self, color0, color1, mask0):
        s = self.cfg.grid_step
        grid = np.zeros(mask0.shape, bool)
        grid[::s, ::s] = True
        rows, cols = np.nonzero(mask0 & grid)
        p0 = np.stack([cols, rows], axis=1).astype(np.float64)
        p1, err = self.flow.follow(grey(color0), grey(color1), p0)
        ok = err < self.cfg.fb_tolerance
        return p0[ok].astype(np.float32), p1[ok]


class LoftrMatcher:
    """LoFTR (kornia) on the grey images, from a local checkpoint (``match.weights``)."""

    def __init__(self, cfg: MatchConfig):
        path = local_weights(cfg.weights, "match.weights", "LoFTR", "flow", MatcherError)
        try:
            import torch
            from kornia.feature import LoFTR
        except ImportError as exc:
            raise MatcherError(f"match.method 'loftr' needs the kornia package ({exc})") from None
        self.torch = torch
        self.model = LoFTR(pretrained=None)
        state = torch.load(path, map_location="cpu", weights_only=True)
        self.model.load_state_dict(state.get("state_dict", state))
        self.model.eval()

    def propose(self, color0, color1, mask0):
        t = self.torch
        batch = {
            "image0": t.from_numpy(grey(color0)).float()[None, None] / 255.0,
            "image1": t.from_numpy(grey(color1)).float()[None, None] / 255.0,
        }
        with t.inference_mode():
            out = self.model(batch)
        return out["keypoints0"].numpy().astype(np.float32), out["keypoints1"].numpy().astype(np.float32)


MATCHERS = {"flow": FlowMatcher, "loftr": LoftrMatcher}


def make_matcher(cfg: MatchConfig) -> Matcher:
    """The matcher named by ``cfg.method``."""
    return MATCHERS[cfg.method](cfg)


def depth_range(depth: np.ndarray) -> np.ndarray:
    """Max minus min depth over each pixel's 3×3 neighbourhood (inf next to a missing reading)."""
    d = np.where(np.isfinite(depth), depth, np.nan).astype(np.float32)
    hi = cv2.dilate(np.nan_to_num(d, nan=np.inf), np.ones((3, 3), np.uint8))
    lo = cv2.erode(np.nan_to_num(d, nan=-np.inf), np.ones((3, 3), np.uint8))
    return hi - lo


def lift(cam: PinholeCamera, px: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """World points (N, 3) of sub-pixel positions (N, 2) (u, v) with depth read at the nearest pixel."""
    r = np.clip(np.rint(px[:, 1]).astype(int), 0, depth.shape[0] - 1)
    c = np.clip(np.rint(px[:, 0]).astype(int), 0, depth.shape[1] - 1)
    z = depth[r, c].astype(np.float64)
    x = (px[:, 0] - cam.K[0, 2]) / cam.K[0, 0] * z
    y = (px[:, 1] - cam.K[1, 2]) / cam.K[1, 1] * z
    return np.stack([x, y, z], axis=1) @ cam.pose[:3, :3].T + cam.pose[:3, 3]


def motion_outliers(x0: np.ndarray, x1: np.ndarray, k: int, tol: float) -> np.ndarray:
    """True where a pair's motion differs from its ``k`` nearest neighbours' median by > ``tol`` m."""
    if len(x0) <= k:
        return np.zeros(len(x0), bool)
    disp = x1 - x0
    _, idx = cKDTree(x0).query(x0, k + 1)
    med = np.median(disp[idx[:, 1:]], axis=1)
    return np.linalg.norm(disp - med, axis=1) > tol


def filter_and_lift(
    cfg: MatchConfig,
    p0: np.ndarray,
    p1: np.ndarray,
    cam0: PinholeCamera,
    cam1: PinholeCamera,
    depth0: np.ndarray,
    depth1: np.ndarray,
    mask0: np.ndarray,
    mask1: np.ndarray,
) -> MatchResult:
    """Keep the proposed pairs that the masks hold, lift them, reject depth edges and motion outliers."""
    H, W = mask0.shape
    counts = {"proposed": len(p0)}

    def px_index(p):
        inside = np.isfinite(p).all(axis=1) & (p[:, 0] > -0.5) & (p[:, 0] < W - 0.5) & (p[:, 1] > -0.5) & (p[:, 1] < H - 0.5)
        r = np.clip(np.rint(np.nan_to_num(p[:, 1])).astype(int), 0, H - 1)
        c = np.clip(np.rint(np.nan_to_num(p[:, 0])).astype(int), 0, W - 1)
        return inside, r, c

    in0, r0, c0 = px_index(p0)
    in1, r1, c1 = px_index(p1)
    ok = in0 & in1 & mask0[r0, c0] & mask1[r1, c1]
    counts["on_masks"] = int(ok.sum())
    rng0, rng1 = depth_range(depth0), depth_range(depth1)
    ok &= (rng0[r0, c0] <= cfg.depth_edge) & (rng1[r1, c1] <= cfg.depth_edge)
    counts["off_depth_edges"] = int(ok.sum())
    p0, p1 = p0[ok], p1[ok]
    x0, x1 = lift(cam0, p0, depth0), lift(cam1, p1, depth1)
    good = np.isfinite(x0).all(axis=1) & np.isfinite(x1).all(axis=1)
    p0, p1, x0, x1 = p0[good], p1[good], x0[good], x1[good]
    # Twice: the first pass removes gross outliers that bias their neighbours' median.
    for _ in range(2):
        keep = ~motion_outliers(x0, x1, cfg.neighbours, cfg.motion_tolerance)
        p0, p1, x0, x1 = p0[keep], p1[keep], x0[keep], x1[keep]
    counts["motion_consistent"] = len(p0)
    if len(p0) > cfg.max_matches:
        pick = np.linspace(0, len(p0) - 1, cfg.max_matches).round().astype(int)
        p0, p1, x0, x1 = p0[pick], p1[pick], x0[pick], x1[pick]
    rows = np.concatenate([p0, p1, x0, x1], axis=1).astype(np.float32)
    flag = None
    if len(rows) == 0:
        flag = "no match survived: " + ", ".join(f"{k} {v}" for k, v in counts.items())
    return MatchResult(rows, counts, flag)
