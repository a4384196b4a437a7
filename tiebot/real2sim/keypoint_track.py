"""Keypoints the camera does not see, carried from the estimate Y_{t-1} (not in the paper).

A detector sees only the cloud: a keypoint under the demonstrator's hand or under another layer
has no point near it, and the net's answer there is a guess from the cloth around it (Table 3:
the four hidden keypoints 4.3-13.4 cm off, against 1.2 cm for those in view). Real2Sim knows
more than the cloud: the estimate of frame t-1 and the hand's motion from t-1 to t. HFM uses
both for every vertex (:func:`tiebot.real2sim.hand_hold.hand_grasp`, the hand term, and
:func:`tiebot.real2sim.hfm.gate_keypoints`, which drops detections of cloth out of view);
:func:`track_keypoints` applies the same rules to the keypoint poses, so that a detector's
output can be scored with its hidden keypoints filled in (Table 3's tracked rows):

* a keypoint is **out of view** when no vertex of its region (``keypoint_radius`` around the
  key vertex) was seen at t-1 (nothing of frame t-1's cloud within ``hand.seen_distance``, or
  its depth ``hand.hidden_margin`` in front: HFM's rule) and none is seen at t either (Y_{t-1}'s
  region, moved with the hand where the hand holds it, against frame t's cloud). Cloth seen at
  t-1 that frame t's cloud has left moved: the detection stands;
* an out-of-view keypoint whose region the hand holds (:func:`hand_grasp`, with the held set
  carried from frame to frame as in HFM) takes Y_{t-1}'s pose moved by the mean motion of the
  held vertices of its region; one the hand does not hold keeps Y_{t-1}'s pose (nothing the
  camera sees moved it);
* every other keypoint keeps the detection.

The orientation is carried unchanged: the hand's mean motion is a translation (as in HFM).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tiebot.cloth.keypoint_frames import keypoint_poses
from tiebot.cloth.template import ClothTemplate
from tiebot.config import HFMConfig as HFMParams
from tiebot.perception.hand import HandMotion
from tiebot.real2sim.hand_hold import hand_grasp, seen_vertices

DETECTED, CARRIED, KEPT = "detected", "carried", "kept"


@dataclass
class TrackedKeypoints:
    """``poses`` (K, 4, 4) m; per keypoint where its pose came from (``source``: 'detected',
    'carried' by the hand, 'kept' from Y_{t-1}); and ``held``, the vertices the hand holds
    after this frame (the next call's ``held``)."""

    poses: np.ndarray
    source: list[str]
    held: np.ndarray


def track_keypoints(detected: np.ndarray, prev: np.ndarray, tpl: ClothTemplate, cloud: np.ndarray,
                    motion: HandMotion, params: HFMParams, held: np.ndarray | None = None) -> TrackedKeypoints:
    """The detected keypoint poses with those out of view replaced by Y_{t-1}'s, carried by the hand.

    Args:
        detected: the detector's poses (K, 4, 4) in frame t, m.
        prev: Y_{t-1}, the estimate of frame t-1 (V, 3) m, in ``tpl``'s topology.
        tpl: the template (its key vertices and rest positions give the regions).
        cloud: frame t's segmented points (N, 3) m.
        motion: the hand from t-1 to t (:func:`tiebot.perception.hand.hand_motion`; with no
            hand seen it still carries frame t-1's cloud and view, so nothing is carried but
            out-of-view keypoints are still told).
        params: HFM settings (``keypoint_radius`` and ``hand``), the same as the fit's.
        held: vertices the hand held after frame t-1 (the previous call's ``held``, or
            :func:`held_sets`); None: none.

    Raises:
        ValueError: ``detected`` does not have one pose per key vertex, or ``prev`` not one
            point per template vertex.
    """
    detected = np.asarray(detected, np.float64)
    prev = np.asarray(prev, np.float64)
    if detected.shape != (len(tpl.keypoints), 4, 4):
        raise ValueError(f"detected poses: shape {detected.shape}, the template has {len(tpl.keypoints)} keypoints")
    if prev.shape != (tpl.num_vertices, 3):
        raise ValueError(f"Y_t-1: shape {prev.shape}, the template has {tpl.num_vertices} vertices")
    hp = params.hand
    held, targets = hand_grasp(prev, motion, np.zeros(0, np.int64) if held is None else held, hp, tpl.vertices)
    moved = prev.copy()
    moved[held] = targets
    seen_before = seen_vertices(prev, motion.cloth, hp.seen_distance)
    if hp.hidden_margin is not None:
        seen_before &= ~motion.hidden(prev, hp.hidden_margin)
    seen_now = seen_vertices(moved, np.asarray(cloud, np.float64), hp.seen_distance)
    prior = keypoint_poses(prev, tpl.faces, tpl.uv, tpl.keypoints)
    out, source = detected.copy(), []
    for k, kv in enumerate(tpl.keypoints):
        region = tpl.grasp_region(int(kv), params.keypoint_radius)
        if seen_before[region].any() or seen_now[region].any():
            source.append(DETECTED)
            continue
        out[k] = prior[k]
        grip = np.intersect1d(region, held)
        if len(grip):
            out[k, :3, 3] += (moved[grip] - prev[grip]).mean(axis=0)
            source.append(CARRIED)
        else:
            source.append(KEPT)
    return TrackedKeypoints(out, source, held)


def held_sets(shapes, motions, params: HFMParams, rest: np.ndarray | None = None) -> list[np.ndarray]:
    """The vertices the hand holds after each frame of a run, as HFM's loop carries them.

    Args:
        shapes: Y_{t-1} (V, 3) m for each frame t of the run, in order.
        motions: the hand from t-1 to t for the same frames (:class:`HandMotion`).
        params: HFM settings (``hand``).
        rest: the template's rest positions (V, 3) m, for ``hand.seen_rest``.
    """
    held, out = np.zeros(0, np.int64), []
    for prev, motion in zip(shapes, motions, strict=True):
        held, _ = hand_grasp(np.asarray(prev, np.float64), motion, held, params.hand, rest)
        out.append(held)
    return out
