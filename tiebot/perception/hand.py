"""The demonstrator's hand between two frames: its 3-D points and where they moved.

A hand that carries a part of the cloth hides it: neither the matches nor the cloud reach that
part, so Real2Sim would leave it behind (docs/real2sim.md, "Where it still fails"). What the
camera does see is the hand itself. Its pixels are the ones the segmentation did not take as
cloth, standing more than ``min_height`` above the table (the recording's world frame has the
table at z = 0) and within ``reach`` of the cloth; DIS optical flow (checked both ways, as the
matches are) carries them to the next frame and depth lifts both ends to 3-D.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from tiebot.config import HandConfig
from tiebot.io.recording import Calibration, Frame
from tiebot.perception.flow import TwoWayFlow, grey
from tiebot.perception.match import lift
from tiebot.render.camera import PinholeCamera, frame_camera


@dataclass
class HandMotion:
    """The hand from frame t-1 to t: points ``start`` (H, 3) m of frame t-1 and the same points
    ``end`` (H, 3) in frame t (H may be 0: no hand seen), and ``cloth`` (N, 3), the segmented
    cloud of frame t-1 (what of the cloth was seen while the hand was there); ``camera`` and
    ``depth`` (rows, cols) m are frame t-1's view, for :meth:`hidden`."""

    start: np.ndarray
    end: np.ndarray
    cloth: np.ndarray
    camera: PinholeCamera | None = None
    depth: np.ndarray | None = None

    @property
    def seen(self) -> bool:
        return len(self.start) > 0

    def hands(self, gap: float, min_points: int = 1) -> np.ndarray:
        """(H,) a label per hand point: single-linkage clusters of ``start`` whose points lie
        within ``gap`` m of another of theirs, one per hand (two hands, or a hand and a far arm
        part, come apart).

        A cluster of fewer than ``min_points`` points is no hand: each of its points takes the
        label of the nearest point of a cluster that is one (labels unchanged where none is).
        Why: in the knot a lone point 1.7-3.4 cm above the table, 5-6 cm below the gripper,
        came apart as a second "hand" in knot-2's frames 23-26; the held cloth nearest it moved
        by that one point's flow (3-7 mm off the gripper's motion, which the held cloth truly
        followed to 2 mm), was sheared against the rest of the carried tip, and the topology
        guard dropped the hand's controls, leaving the tip 10-17 cm behind (docs/real2sim.md).
        """
        label = point_clusters(self.start, gap)
        ids, counts = np.unique(label, return_counts=True)
        real = np.isin(label, ids[counts >= min_points])
        if real.any() and not real.all():
            stray = np.nonzero(~real)[0]
            label[stray] = label[np.nonzero(real)[0][cKDTree(self.start[real]).query(self.start[stray])[1]]]
        return label

    def hidden(self, points: np.ndarray, margin: float) -> np.ndarray:
        """(N,) whether frame t-1's depth lies more than ``margin`` m in front of each point
        (N, 3): something (the hand, a lifted layer) stood between it and the camera. False
        where that cannot be told (no view, outside the image, no depth)."""
        z, d = self._depth_at(points)
        return d < z - margin  # NaN where it cannot be told: False

    def seen_through(self, points: np.ndarray, margin: float) -> np.ndarray:
        """(N,) whether frame t-1's depth lies more than ``margin`` m behind each point (N, 3):
        the camera saw past it, so nothing (no hand) hid it there. False where that cannot be
        told (no view, outside the image, no depth)."""
        z, d = self._depth_at(points)
        return d > z + margin  # NaN where it cannot be told: False

    def under_cloth(self, points: np.ndarray, margin: float) -> np.ndarray:
        """(N,) whether what hides each point (N, 3) from frame t-1's camera (depth more than
        ``margin`` m in front of it, as :meth:`hidden`) is seen cloth rather than the hand:
        the surface point there lies nearer a ``cloth`` point than a hand point. False where
        nothing hides the point or that cannot be told."""
        points = np.asarray(points, np.float64).reshape(-1, 3)
        z, d = self._depth_at(points)
        hid = np.nonzero(d < z - margin)[0]
        out = np.zeros(len(points), bool)
        if not len(hid) or not len(self.cloth):
            return out
        eye = self.camera.pose[:3, 3]
        # The surface on the point's ray at the depth read there (depth is along the optical
        # axis, so the ray scales by d / z).
        front = eye + (points[hid] - eye) * (d[hid] / z[hid])[:, None]
        to_cloth = cKDTree(self.cloth).query(front)[0]
        to_hand = cKDTree(self.start).query(front)[0] if len(self.start) else np.full(len(hid), np.inf)
        out[hid] = to_cloth < to_hand
        return out

    def _depth_at(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each point's depth along frame t-1's optical axis and the depth image's reading at
        its pixel, (N,) each, m; the reading is NaN where there is none (no view, outside the
        image, behind the camera, no depth)."""
        points = np.asarray(points, np.float64).reshape(-1, 3)
        read = np.full(len(points), np.nan)
        if self.camera is None or self.depth is None:
            return np.full(len(points), np.nan), read
        uv, z = self.camera.project(points)
        c, r = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        inside = np.nonzero((c >= 0) & (c < self.camera.width) & (r >= 0) & (r < self.camera.height) & (z > 0))[0]
        d = np.asarray(self.depth, np.float64)[r[inside], c[inside]]
        ok = np.isfinite(d) & (d > 0)
        read[inside[ok]] = d[ok]
        return z, read


def hand_pixels(camera: PinholeCamera, depth: np.ndarray, cloth_mask: np.ndarray, cloth: np.ndarray,
                params: HandConfig) -> tuple[np.ndarray, np.ndarray]:
    """The hand in one view: points (H, 3) m and their pixels (H, 2) (row, col).

    A pixel outside ``cloth_mask`` whose depth lifts it between ``min_height`` and
    ``max_height`` above the table (z = 0) and within ``reach`` of a ``cloth`` point (N, 3) m.
    The same rule serves the demo's frames and the detector's training renders, so that the
    hand points the detector learns from are the ones it is given.
    """
    pts, rc = camera.backproject(depth, mask=~np.asarray(cloth_mask, bool))
    keep = (pts[:, 2] > params.min_height) & (pts[:, 2] < params.max_height)
    pts, rc = pts[keep], rc[keep]
    if len(pts) == 0 or len(cloth) == 0:
        return np.zeros((0, 3)), np.zeros((0, 2), np.int64)
    near = cKDTree(np.asarray(cloth, np.float64)).query(pts, distance_upper_bound=params.reach)[0] < params.reach
    return pts[near], rc[near]


def frame_hand_pixels(calib: Calibration, frame: Frame, params: HandConfig) -> tuple[np.ndarray, np.ndarray]:
    """:func:`hand_pixels` of one segmented frame: the hand's points (H, 3) m and pixels (H, 2).

    Raises:
        ValueError: the frame lacks its depth, cloth mask or segmented cloud (names the frame).
    """
    if frame.mask is None or frame.points is None or frame.depth is None:
        raise ValueError(f"frame {frame.index}: no depth, cloth mask or segmented cloud (run the segment stage)")
    return hand_pixels(frame_camera(calib, frame), frame.depth, frame.mask, np.asarray(frame.points, np.float64), params)


def frame_hand(calib: Calibration, frame: Frame, params: HandConfig,
               pixels: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The hand's points (H, 3) m and colours (H, 3) in [0, 1] in one segmented frame.

    Args:
        pixels: the frame's :func:`frame_hand_pixels`, if already at hand (they are computed otherwise).

    Raises:
        ValueError: the frame lacks its depth, cloth mask or segmented cloud (names the frame).
    """
    pts, rc = pixels if pixels is not None else frame_hand_pixels(calib, frame, params)
    return pts, np.asarray(frame.color)[rc[:, 0], rc[:, 1]].astype(np.float64) / 255.0


def hand_motion(calib: Calibration, before: Frame, after: Frame, params: HandConfig, flow: TwoWayFlow | None = None,
                pixels: tuple[tuple[np.ndarray, np.ndarray] | None, tuple[np.ndarray, np.ndarray] | None] = (None, None)) -> HandMotion:
    """The hand's points in ``before`` and where the flow carries them in ``after``.

    Args:
        calib: the recording's intrinsics.
        before, after: consecutive frames with colour, depth, cloth mask and segmented cloud.
        params: heights and distances, m.
        flow: a flow object to reuse (one is made otherwise).
        pixels: ``before``'s and ``after``'s :func:`frame_hand_pixels` where the caller has them
            (``None`` each: computed here). A sequence's caller passes them on from frame to frame,
            so that each frame's depth is back-projected once (about 30 ms for 800x600 on CPU).

    Raises:
        ValueError: a frame lacks its cloth mask or segmented cloud (names the frame).
    """
    for f in (before, after):
        if f.mask is None or f.points is None:
            raise ValueError(f"frame {f.index}: no cloth mask or segmented cloud (run the segment stage)")
    cloth = np.asarray(before.points, np.float64)
    cam0, cam1 = frame_camera(calib, before), frame_camera(calib, after)
    none = HandMotion(np.zeros((0, 3)), np.zeros((0, 3)), cloth, cam0, before.depth)
    pts, rc = pixels[0] if pixels[0] is not None else hand_pixels(cam0, before.depth, before.mask, cloth, params)
    if len(pts) < params.min_points:
        return none
    flow = flow or TwoWayFlow()
    p1, err = flow.follow(grey(before.color), grey(after.color), rc[:, ::-1].astype(np.float32))
    x1 = np.full((len(pts), 3), np.nan)
    ok = np.nonzero(np.isfinite(err) & (err < params.flow_check))[0]
    x1[ok] = lift(cam1, p1[ok], after.depth)
    with np.errstate(invalid="ignore"):
        kept = np.isfinite(x1).all(axis=1) & (np.linalg.norm(x1 - pts, axis=1) < params.max_step)  # a flow jump onto the background
    if params.track_share is not None:
        after_pts = pixels[1][0] if pixels[1] is not None else hand_pixels(cam1, after.depth, after.mask, np.asarray(after.points, np.float64), params)[0]
        x1, kept = _track_lost_hands(pts, x1, kept, after_pts, params)
    if kept.sum() < params.min_points:
        return none
    return HandMotion(pts[kept], x1[kept], cloth, cam0, before.depth)


class FrameHands:
    """The hand of each frame of one recording, each frame's depth back-projected once.

    :func:`hand_motion` from t-1 to t needs frame t-1's hand pixels and, with ``track_share``,
    frame t's; the detector's hand input is frame t's too. Walking a sequence forward, each
    frame's pixels serve all three; the cache keeps frames t-1 and t only.

    Args:
        calib: the recording's intrinsics.
        frames: the recording's segmented frames (colour, depth, cloth mask, cloud).
        params: heights and distances, m.
        flow: the flow object every motion reuses (one is made otherwise).
    """

    def __init__(self, calib: Calibration, frames: list[Frame], params: HandConfig, flow: TwoWayFlow | None = None):
        self.calib, self.frames, self.params = calib, frames, params
        self.flow = flow or TwoWayFlow()
        self._pixels: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def pixels(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``t``'s :func:`frame_hand_pixels`: points (H, 3) m and pixels (H, 2)."""
        if t not in self._pixels:
            for old in [i for i in self._pixels if i < t - 1]:
                del self._pixels[old]
            self._pixels[t] = frame_hand_pixels(self.calib, self.frames[t], self.params)
        return self._pixels[t]

    def points(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``t``'s :func:`frame_hand`: points (H, 3) m and colours (H, 3) in [0, 1]."""
        return frame_hand(self.calib, self.frames[t], self.params, self.pixels(t))

    def motion(self, t: int) -> HandMotion:
        """:func:`hand_motion` from frame ``t`` - 1 to ``t`` (t >= 1)."""
        after = self.pixels(t) if self.params.track_share is not None else None
        return hand_motion(self.calib, self.frames[t - 1], self.frames[t], self.params, self.flow, (self.pixels(t - 1), after))


def point_clusters(points: np.ndarray, gap: float) -> np.ndarray:
    """(N,) labels of the single-linkage clusters of ``points`` (N, 3) m: points within ``gap`` m
    of another of theirs share a label (scipy's ``fclusterdata``); :meth:`HandMotion.hands` builds on it."""
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if len(points) < 2:
        return np.zeros(len(points), np.int64)
    from scipy.cluster.hierarchy import fclusterdata

    return fclusterdata(points, gap, criterion="distance", method="single").astype(np.int64) - 1


def _track_lost_hands(pts: np.ndarray, x1: np.ndarray, kept: np.ndarray, after: np.ndarray,
                      params: HandConfig) -> tuple[np.ndarray, np.ndarray]:
    """Where frame t-1's hand points ``pts`` (H, 3) m went (``x1``, ``kept``) once each hand the flow
    lost moves by the shift of its centroid to the nearest hand among frame t's points ``after``.

    Why: the flow's round trip fails on a fast, plain hand. In the knot the gripper carrying the
    tip moves 8-9 cm a frame at frames 43-44; the flow kept 3 % and 0 % of its points, so the
    held tip followed the other, still hand and fell 13 cm behind. The shift of the hand's
    centroid was 9.0 and 7.6 cm against the tip's true 9.2 and 8.3 (docs/real2sim.md). A hand is
    lost when the flow keeps less than ``params.track_share`` of its points; its match at t is
    the nearest hand within ``max_step``, taken only with between half and twice its points
    (a hand that leaves the view shows a part of itself, whose centroid is elsewhere).
    """
    lab0 = point_clusters(pts, params.hand_gap)
    lab1 = point_clusters(after, params.hand_gap)
    if not len(lab1):
        return x1, kept
    size1 = np.bincount(lab1)
    centre1 = np.stack([after[lab1 == c].mean(axis=0) for c in range(len(size1))])
    x1, kept = x1.copy(), kept.copy()
    for c in range(lab0.max() + 1):
        mine = lab0 == c
        n = int(mine.sum())
        if n < params.min_points or kept[mine].mean() >= params.track_share:
            continue
        centre0 = pts[mine].mean(axis=0)
        gap = np.linalg.norm(centre1 - centre0, axis=1)
        j = int(np.argmin(gap))
        if gap[j] > params.max_step or not 0.5 <= size1[j] / n <= 2.0:
            continue
        x1[mine] = pts[mine] + (centre1[j] - centre0)
        kept[mine] = True
    return x1, kept
