"""The hand term of HFM: cloth the demonstrator's hand holds out of the camera's view.

Neither the matches nor the cloud reach cloth the hand hides, so HFM (:mod:`tiebot.real2sim.hfm`)
moves it with the hand. Kept apart from the HFM loop because the keypoint stage's tracked rows
(:mod:`tiebot.real2sim.keypoint_track`) use the same rule: a change to the loop does not touch
them, and DVC does not rerun the keypoint table for one.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from tiebot.config import HandConfig as HandParams
from tiebot.perception.hand import HandMotion


def seen_vertices(mesh: np.ndarray, cloud: np.ndarray, distance: float) -> np.ndarray:
    """(V,) whether each vertex of ``mesh`` (V, 3) has a point of ``cloud`` (N, 3) within
    ``distance`` m: what of the mesh the camera sees (none, for an empty cloud)."""
    if not len(cloud):
        return np.zeros(len(mesh), bool)
    return cKDTree(cloud).query(mesh)[0] <= distance


def hand_grasp(mesh: np.ndarray, motion: HandMotion, held: np.ndarray, params: HandParams,
               rest: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The vertices the hand holds after frame t-1, and their targets (H, 3) for frame t.

    Args:
        mesh: Y_{t-1} (V, 3).
        motion: the hand from t-1 to t (:func:`tiebot.perception.hand.hand_motion`).
        held: vertices held after frame t-2 (the previous call's first output).
        params: radii, m.
        rest: the template's rest positions (V, 3) m; needed with ``params.seen_rest`` or ``params.grow_rest``.

    Raises:
        ValueError: ``params.seen_rest`` or ``params.grow_rest`` is set and ``rest`` is not given.

    A vertex is held when the cloud of t-1 does not see it (nothing within ``seen_distance``,
    or, with ``hidden_margin``, the depth of t-1 that much in front of it) and a hand point lies
    within ``hold_radius``; once held it stays held while unseen and while
    the hand is in view. With ``motion`` 'hand' the held vertices nearest one hand (its points
    clustered, :meth:`HandMotion.hands`; a cluster of fewer than ``min_points`` points is no
    hand) all move by that hand's mean motion; with 'local' each
    by the median motion of the hand points within ``motion_radius`` (all the hand's points if
    none is). A frame with no hand in view lets go
    of everything: a vertex held then would be pinned where Y_{t-1} has it with nothing to
    vouch for that, and in the knot the vertices held so were mostly ones the estimate had
    misplaced (unseen *because* misplaced: 15–34 cm from the truth, pinned while the truth
    moved 1–8 cm a frame; docs/real2sim.md).

    With ``grow_rest``, a hand that holds cloth already starts holding more only within
    ``grow_rest`` (rest distance) of what it held: hidden cloth of another strand under the
    carried part is not taken along. The first grasp (nothing held) is not limited.

    With ``seen_rest``, cloth the cloud does see moves with the hand too where it lies within
    ``hold_radius`` of a hand point and within ``seen_rest`` (rest distance) of a vertex held as
    above: the seen end of a carried part, which the flow loses when it moves fast. It is not
    kept held into the next frame unless it is unseen then.

    With ``free_margin``, a held vertex farther than ``hold_radius`` from every hand point is
    let go where frame t-1's depth lies more than ``free_margin`` behind it: the camera saw past
    it, so no hand hid it; it was unseen because the estimate had it in the wrong place.
    """
    for key in ("seen_rest", "grow_rest"):
        if getattr(params, key) is not None and rest is None:
            raise ValueError(f"mesh_sequence.hfm.hand.{key} needs the template's rest positions (hand_grasp(rest=...))")
    held = np.asarray(held, np.int64)
    rest = None if rest is None else np.asarray(rest, np.float64)
    if not motion.seen:
        return np.zeros(0, np.int64), np.zeros((0, 3))
    unseen = ~seen_vertices(mesh, motion.cloth, params.seen_distance)
    if params.hidden_margin is not None:
        # A vertex under the hand or a lifted layer is not seen, though the cloud may pass near
        # it: an estimate lagging below the carried part has its vertices on the layer under it.
        unseen |= motion.hidden(mesh, params.hidden_margin)
    hand = cKDTree(motion.start)
    near = hand.query(mesh)[0] < params.hold_radius
    new = np.setdiff1d(np.nonzero(near & unseen)[0], held)
    if params.grow_rest is not None and len(held) and len(new):
        # Why: ring_lift-0, the hand lifting u 0.63-0.74 came to hold u 0.47 and 0.9 by frame 4,
        # the strands at the crossing under the lifted side, and carried them: the tail dragged.
        new = new[cKDTree(rest[held]).query(rest[new])[0] < params.grow_rest]
    if params.grow_hand_hidden and len(held) and len(new):
        # Why: ring_lift-0's other strands under the lifted side are hidden by that (seen) cloth,
        # the hanging part of fold-0's lifted tip by the hand; rest distance cannot tell them
        # apart (0.23 m against 0.2 m).
        new = new[~motion.under_cloth(mesh[new], params.hidden_margin or 0.0)]
    held = np.union1d(held, new)
    held = held[unseen[held]]  # seen again: the cloud has it, the hand lets go
    if params.free_margin is not None and len(held):
        # Why: knot-2 frames 25-31, held vertices at u 0.88 lay 8.7 cm off, in free space (the
        # camera saw the table behind them) and away from the hand: unseen because misplaced,
        # yet their controls outvoted the cloud's on the strand in plain view (docs/real2sim.md).
        free = motion.seen_through(mesh[held], params.free_margin) & ~near[held]
        held = held[~free]
    if params.seen_rest is not None and len(held):
        # Why: knot-4 frame 57, the hand moved 8.8 cm; the held tip went with it, its seen end
        # (no match left: the flow loses cloth that fast) stayed, and the tip folded over it.
        seen = np.nonzero(near & ~unseen)[0]
        held = np.r_[held, seen[cKDTree(rest[held]).query(rest[seen])[0] < params.seen_rest]].astype(np.int64)
    if not len(held):
        return held, np.zeros((0, 3))
    return held, held_targets(mesh, motion, held, params, hand)


def held_targets(mesh: np.ndarray, motion: HandMotion, held: np.ndarray, params: HandParams,
                 tree: cKDTree | None = None) -> np.ndarray:
    """(H, 3) targets for frame t of the ``held`` vertices of ``mesh`` (Y_{t-1}), m: each moved
    by its hand's motion (``params.motion``, as :func:`hand_grasp` describes).

    Args:
        mesh: Y_{t-1} (V, 3).
        motion: the hand from t-1 to t, in view (``motion.seen``).
        held: vertex indices (H,), at least one.
        params: ``motion``, ``hand_gap``, ``min_points``, ``motion_radius``.
        tree: a KD-tree of ``motion.start`` to reuse (one is built otherwise).
    """
    held = np.asarray(held, np.int64)
    hand = cKDTree(motion.start) if tree is None else tree
    step = motion.end - motion.start
    if params.motion == "hand":
        # One motion per hand: per-vertex medians differ across a hand (fingers, palm and arm
        # move apart as it turns), and pinning neighbours to them tears the held cloth apart
        # (ring_lift: held edges 6.8x their rest length, frame after frame; docs/real2sim.md).
        label = motion.hands(params.hand_gap, params.min_points)
        owner = label[hand.query(mesh[held])[1]]
        disp = np.zeros((len(held), 3))
        for c in np.unique(owner):
            disp[owner == c] = step[label == c].mean(axis=0)
        return mesh[held] + disp
    fallback = np.median(step, axis=0)
    near = hand.query_ball_point(mesh[held], params.motion_radius)
    disp = np.stack([np.median(step[i], axis=0) if len(i) else fallback for i in near])
    return mesh[held] + disp
