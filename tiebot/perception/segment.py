"""Tie segmentation in RGB-D frames: a classical default and a SAM-family plug-in.

The classical segmenter needs no weights:

* **First frame.** The table plane is found by RANSAC (Open3D) on the depth points; the
  pixels standing above it (``seed_height``) and below ``max_first_height`` (so hands and
  arms are left out) form candidate regions, and the largest is the tie (or the regions
  that hold the prompt's points, inside its box). A colour model of the table (Gaussian
  mixture in Lab) is fitted to the plane's other pixels.
* **Every frame.** A pixel is a candidate when it is not table: off the plane, or of a
  colour the table model does not explain. Depth jumps (``depth_edge``) cut the candidates
  into regions, so a hand or gripper that touches the tie is a region of its own: it stands
  above the cloth it holds. The previous mask is carried into this frame by optical flow
  (OpenCV DIS, only where the flow passes a forward–backward check), and a region is the
  tie when enough of it (``keep_overlap``) is covered by the carried mask. An arm is a region
  reaching high above the table, with the hand it ends in even where a small depth jump
  (``hand_gap``) parts them; arms are never tie. Tie pixels are
  followed by the flow; a hand that moves over the tie covers pixels whose flow fails the
  check (what it hides is gone). The pixels on the near side of a cut are then given back.

A frame with no tie left (fully occluded, out of view) is flagged with its reason, and the
last good mask stays the prior for the next frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np
import open3d as o3d

from tiebot.config import SegmentConfig
from tiebot.io.recording import Calibration, Frame
from tiebot.nets.weights import local_weights
from tiebot.perception.colour import ColourModel, to_lab
from tiebot.perception.flow import TwoWayFlow
from tiebot.perception.flow import grey as to_grey
from tiebot.render.camera import frame_camera

_PROMPT_HINT = (
    "give a prompt in params.yaml: segment.prompt.box: [u0, v0, u1, v1] (pixels around the tie in the "
    "first frame) or segment.prompt.points: [[u, v], ...] (pixels on the tie)"
)


class SegmentationError(ValueError):
    """The tie cannot be found to start with, or a segmenter cannot be built."""


@dataclass
class SegmentResult:
    """One frame's segmentation.

    Attributes:
        mask: (H, W) bool tie pixels (empty when flagged).
        flag: why no tie was found in this frame, or ``None``.
    """

    mask: np.ndarray
    flag: str | None = None


class Segmenter(Protocol):
    """What the ``segment`` stage needs of a segmenter: frames in order, one mask each."""

    def segment(self, frame: Frame) -> SegmentResult: ...


def world_points(calib: Calibration, frame: Frame) -> np.ndarray:
    """(H, W, 3) world point of every pixel, NaN where depth has no reading."""
    cam = frame_camera(calib, frame)
    pts, rc = cam.backproject(frame.depth)
    out = np.full((calib.height, calib.width, 3), np.nan)
    out[rc[:, 0], rc[:, 1]] = pts
    return out


def far_side_of_jumps(depth: np.ndarray, jump: float) -> np.ndarray:
    """Pixels whose 4-neighbour is nearer to the camera by more than ``jump`` (m).

    These are the occluded sides of depth discontinuities; cutting them separates objects
    while the near side keeps its boundary pixels.
    """
    d = np.where(np.isfinite(depth), depth, np.inf)
    out = np.zeros(depth.shape, bool)
    for axis in (0, 1):
        a = np.take(d, np.arange(d.shape[axis] - 1), axis=axis)
        b = np.take(d, np.arange(1, d.shape[axis]), axis=axis)
        with np.errstate(invalid="ignore"):
            diff = b - a
        a_far = diff < -jump  # b nearer than a
        b_far = diff > jump
        if axis == 0:
            out[:-1] |= a_far
            out[1:] |= b_far
        else:
            out[:, :-1] |= a_far
            out[:, 1:] |= b_far
    return out


def _components(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=4)
    return n, labels, stats[:, cv2.CC_STAT_AREA]


def _grow_back(mask: np.ndarray, cand: np.ndarray, depth: np.ndarray, jump: float) -> np.ndarray:
    """Add candidate pixels 4-adjacent to ``mask`` whose depth continues a masked neighbour's."""
    add = np.zeros_like(mask)
    with np.errstate(invalid="ignore"):
        # Pairs of vertical, then horizontal neighbours (no wrap-around at the image border).
        for a, b in (((slice(1, None),), (slice(None, -1),)), ((slice(None), slice(1, None)), (slice(None), slice(None, -1)))):
            near = np.abs(depth[a] - depth[b]) <= jump
            add[a] |= mask[b] & near
            add[b] |= mask[a] & near
    return mask | (add & cand)


class ClassicalSegmenter:
    """Plane removal, largest region, colour model, temporal propagation. See module doc.

    Args:
        cfg: the ``segment`` parameters.
        calib: the recording's calibration.
        seed: seeds RANSAC and the colour model's EM.
        source: name of the recording, for error messages.
    """

    def __init__(self, cfg: SegmentConfig, calib: Calibration, seed: int = 0, source: str = "recording"):
        self.cfg, self.calib, self.seed, self.source = cfg, calib, seed, source
        self.plane: np.ndarray | None = None  # (4,) n·p + d, n towards the camera, world
        self.table: ColourModel | None = None
        self.tie: ColourModel | None = None
        self.distractor: ColourModel | None = None  # hands and arms seen so far
        self._distractor_samples = np.zeros((0, 3), np.float32)
        self._frames_since_fit = 0
        self.prior: np.ndarray | None = None  # the last good mask
        self._prior_grey: np.ndarray | None = None
        self._flow = TwoWayFlow()

    # -- first frame -------------------------------------------------------------------------

    def _fit_plane(self, pts: np.ndarray, frame: Frame) -> np.ndarray:
        valid = np.isfinite(pts[..., 0])
        sub = pts[::2, ::2][valid[::2, ::2]]
        if len(sub) < 100:
            raise SegmentationError(f"{self.source}: frame {frame.index}: too few depth readings to find the table plane")
        o3d.utility.random.seed(self.seed)
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sub))
        model, inliers = pc.segment_plane(self.cfg.plane_threshold, 3, self.cfg.plane_iterations)
        # Least squares on the inliers: RANSAC's plane is only as good as its 3 points.
        p = sub[np.asarray(inliers)]
        c = p.mean(axis=0)
        n = np.linalg.svd(p - c, full_matrices=False)[2][-1]
        eye = frame_camera(self.calib, frame).pose[:3, 3]
        if np.dot(eye - c, n) < 0:
            n = -n
        return np.array([*n, -np.dot(n, c)])

    def _heights(self, pts: np.ndarray) -> np.ndarray:
        return pts @ self.plane[:3] + self.plane[3]

    def _detect(self, frame: Frame, h: np.ndarray) -> np.ndarray:
        cfg, H, W = self.cfg, self.calib.height, self.calib.width
        with np.errstate(invalid="ignore"):
            cand = (h > cfg.seed_height) & (h < cfg.max_first_height)
        prompt = cfg.prompt
        if prompt is not None and prompt.box is not None:
            u0, v0, u1, v1 = prompt.box
            box = np.zeros((H, W), bool)
            box[max(0, int(v0)) : int(np.ceil(v1)) + 1, max(0, int(u0)) : int(np.ceil(u1)) + 1] = True
            cand &= box
        cand = cv2.morphologyEx(cand.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)).astype(bool)
        n, labels, area = _components(cand)
        if prompt is not None and prompt.points:
            keep = {int(labels[int(round(v)), int(round(u))]) for u, v in prompt.points if 0 <= u < W and 0 <= v < H}
            keep.discard(0)
            mask = np.isin(labels, sorted(keep))
        else:
            # The largest region, and those of comparable size: an occluder or a gap may split the tie.
            big = np.nonzero(area >= cfg.first_region_share * area[1:].max())[0] if n > 1 else []
            mask = np.isin(labels, [b for b in big if b > 0])
        if mask.sum() < cfg.min_area:
            raise SegmentationError(
                f"{self.source}: frame {frame.index}: no tie found ({int(mask.sum())} pixels stand "
                f"{cfg.seed_height * 1e3:.1f}–{cfg.max_first_height * 1e3:.0f} mm above the table plane "
                f"in the largest region, fewer than segment.min_area = {cfg.min_area}); {_PROMPT_HINT}"
            )
        return mask

    def _fit_table(self, frame: Frame, h: np.ndarray, tie: np.ndarray) -> None:
        near = cv2.dilate(tie.astype(np.uint8), np.ones((31, 31), np.uint8)).astype(bool)
        with np.errstate(invalid="ignore"):
            table = (np.abs(h) < self.cfg.plane_threshold) & ~near
        self.table = ColourModel(self.cfg.table_components, self.seed).fit(to_lab(frame.color[table]))

    # -- every frame -------------------------------------------------------------------------

    def _candidates(self, frame: Frame, h: np.ndarray) -> np.ndarray:
        valid = np.isfinite(h)
        lab = to_lab(frame.color[valid])
        table_like = np.zeros(h.shape, bool)
        table_like[valid] = self.table.mahalanobis(lab) < self.cfg.table_sigma
        with np.errstate(invalid="ignore"):
            on_plane = np.abs(h) < self.cfg.plane_threshold
        return valid & ~(table_like & on_plane)

    def _carry_prior(self, grey: np.ndarray) -> np.ndarray:
        """The prior mask moved into the current image by forward–backward-checked flow."""
        if self._prior_grey is None:
            return self.prior
        rows, cols = np.nonzero(self.prior)
        p1, err = self._flow.follow(self._prior_grey, grey, np.stack([cols, rows], axis=1).astype(np.float64))
        ok = err < self.cfg.fb_tolerance
        c1, r1 = np.rint(p1[ok]).astype(int).T
        inside = (r1 >= 0) & (r1 < grey.shape[0]) & (c1 >= 0) & (c1 < grey.shape[1])
        out = np.zeros(grey.shape, np.uint8)
        out[r1[inside], c1[inside]] = 1
        return cv2.dilate(out, np.ones((3, 3), np.uint8)).astype(bool)

    def segment(self, frame: Frame) -> SegmentResult:
        """Segment the next frame (frames must come in order, the first one first)."""
        pts = world_points(self.calib, frame)
        first = self.plane is None
        if first:
            self.plane = self._fit_plane(pts, frame)
        h = self._heights(pts)
        if first:
            self.prior = self._detect(frame, h)
            self._fit_table(frame, h, self.prior)
        cand = self._candidates(frame, h)
        cut = far_side_of_jumps(frame.depth, self.cfg.depth_edge)
        n, labels, area = _components(cand & ~cut)
        grey = to_grey(frame.color)
        carried = self._carry_prior(grey)
        on_prior = np.bincount(labels[carried], minlength=n)
        share = on_prior / np.maximum(area, 1)
        # Regions that reach high above the table are arms (with the hand they end in).
        top = np.full(n, -np.inf)
        valid = labels > 0
        np.maximum.at(top, labels[valid], np.nan_to_num(h[valid], nan=-np.inf))
        arm = top > self.cfg.max_tie_height
        arm[0] = False
        keep = (share >= self.cfg.keep_overlap) & ~arm
        arm |= self._hands(labels, n, arm, h) & ~keep  # also where a depth cut parts the hand from its arm
        if arm.any():
            self._learn_distractors(frame, np.isin(labels, np.nonzero(arm)[0]) & valid)
        keep |= self._recovered(frame, labels, n, area, keep | arm)
        keep[0] = False
        mask = _grow_back(np.isin(labels, np.nonzero(keep)[0]), cand, frame.depth, self.cfg.depth_edge)
        if mask.sum() < self.cfg.min_area:
            reason = (
                f"occluded or out of view: {int(mask.sum())} tie pixels found near the previous mask "
                f"(segment.min_area = {self.cfg.min_area})"
            )
            return SegmentResult(np.zeros_like(mask), reason)
        self.prior, self._prior_grey = mask, grey
        self._frames_since_fit += 1
        if self.tie is None or self._frames_since_fit >= self.cfg.refit_every:
            self.tie = ColourModel(self.cfg.tie_components, self.seed).fit(to_lab(frame.color[mask]))
            self._frames_since_fit = 0
        return SegmentResult(mask)

    def _hands(self, labels: np.ndarray, n: int, arm: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Regions that continue an ``arm`` region across a small depth jump: the hand it ends in.

        A palm lies just below the end of its arm, so the far side of that jump is cut and the
        two are regions of their own; a palm that first appears over the tie is not on the
        carried mask and, coloured unlike the arm, came back as tie (ring_lift frame 1, 825 px).
        A region is the arm's hand when, where it touches the arm (within 2 px), it lies less than
        ``hand_gap`` below it (median; the palm 1.1 cm, cloth beside or under an arm 6-11 cm in
        the demos). ``h``: (H, W) height above the table, m.
        """
        from scipy import ndimage

        out = np.zeros(n, bool)
        arm_px = np.isin(labels, np.nonzero(arm)[0])
        # The highest arm pixel within 2 px; -1 km where there is none (cv2 clamps infinities).
        arm_h = cv2.dilate(np.where(arm_px & np.isfinite(h), h, -1e3).astype(np.float32), np.ones((5, 5), np.uint8))
        ring = (arm_h > -1e2) & ~arm_px & (labels > 0) & np.isfinite(h)
        ids = np.unique(labels[ring])
        if len(ids):
            out[ids] = ndimage.median(arm_h - h, labels=np.where(ring, labels, 0), index=ids) < self.cfg.hand_gap
        return out

    def _learn_distractors(self, frame: Frame, region: np.ndarray) -> None:
        lab = to_lab(frame.color[region])
        if len(lab) >= 50:
            self._distractor_samples = np.concatenate([self._distractor_samples, lab])[-20000:]
            self.distractor = ColourModel(self.cfg.table_components, self.seed).fit(self._distractor_samples)

    def _recovered(self, frame: Frame, labels: np.ndarray, n: int, area: np.ndarray, kept: np.ndarray) -> np.ndarray:
        """Regions the flow lost but that are tie-coloured and near the tie (by ``recover_radius``)."""
        out = np.zeros(n, bool)
        if self.tie is None:
            return out
        r = 2 * self.cfg.recover_radius + 1
        near = cv2.dilate(self.prior.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (r, r))).astype(bool)
        cand = (labels > 0) & near & ~kept[labels]
        if not cand.any():
            return out
        lab = to_lab(frame.color[cand])
        if self.distractor is not None:
            # Anything near the tie that is not table and not coloured like a hand or arm.
            tie_like = (self.distractor.mahalanobis(lab) > self.cfg.tie_sigma) | (self.tie.mahalanobis(lab) < self.cfg.tie_sigma)
        else:
            tie_like = self.tie.mahalanobis(lab) < self.cfg.tie_sigma
        votes = np.bincount(labels[cand][tie_like], minlength=n)
        return (votes >= self.cfg.recover_share * area) & (area >= self.cfg.min_region)


class SamSegmenter:
    """A SAM-family model prompted with boxes and points from the classical segmenter.

    The first frame's prompt is the classical detection (or the params' prompt); later
    frames are prompted with the box around the previous mask and points sampled on it.
    Needs the ``segment_anything`` package and a checkpoint on local disk
    (``segment.weights``, of registry type ``segment.model_type``).
    """

    def __init__(self, cfg: SegmentConfig, calib: Calibration, seed: int = 0, source: str = "recording"):
        path = local_weights(cfg.weights, "segment.weights", "SAM", "classical", SegmentationError)
        try:
            from segment_anything import SamPredictor, sam_model_registry
        except ImportError as exc:
            raise SegmentationError(f"segment.method 'sam' needs the segment_anything package ({exc})") from None
        if cfg.model_type not in sam_model_registry:
            raise SegmentationError(f"segment.model_type {cfg.model_type!r} unknown; have {sorted(sam_model_registry)}")
        self.predictor = SamPredictor(sam_model_registry[cfg.model_type](checkpoint=str(path)))
        self.classical = ClassicalSegmenter(cfg, calib, seed, source)
        self.rng = np.random.default_rng(seed)
        self.prior: np.ndarray | None = None

    def segment(self, frame: Frame) -> SegmentResult:
        if self.prior is None:
            res = self.classical.segment(frame)
            self.prior = res.mask
        rows, cols = np.nonzero(self.prior)
        pick = self.rng.choice(len(rows), min(8, len(rows)), replace=False)
        box = np.array([cols.min(), rows.min(), cols.max(), rows.max()], float) + [-10, -10, 10, 10]
        self.predictor.set_image(frame.color)
        masks, _, _ = self.predictor.predict(
            point_coords=np.stack([cols[pick], rows[pick]], axis=1).astype(float),
            point_labels=np.ones(len(pick)),
            box=box,
            multimask_output=False,
        )
        mask = masks[0].astype(bool) & np.isfinite(frame.depth)
        if mask.sum() < self.classical.cfg.min_area:
            return SegmentResult(np.zeros_like(mask), f"occluded or out of view: SAM returned {int(mask.sum())} pixels")
        self.prior = mask
        return SegmentResult(mask)


SEGMENTERS = {"classical": ClassicalSegmenter, "sam": SamSegmenter}


def make_segmenter(cfg: SegmentConfig, calib: Calibration, seed: int = 0, source: str = "recording") -> Segmenter:
    """The segmenter named by ``cfg.method``."""
    return SEGMENTERS[cfg.method](cfg, calib, seed, source)
