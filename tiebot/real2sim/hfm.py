"""Hierarchical Feature Matching (TieBot Sec. 3.1): a mesh driven through the simulator so
that it follows the demonstration frame by frame.

For frame t, from the estimate Y_{t-1}:

* **local matches** (``use_matches``): each match point of frame t-1 takes its nearest mesh
  vertex of Y_{t-1} (within ``match_radius``); that vertex is pinned and moved by the match's
  displacement. Vertices with several matches take their median displacement; at most
  ``max_controls`` of them, spread by farthest-point sampling. With ``visible_layer`` (not in
  the paper) the point takes a vertex of the face the camera sees there instead
  (:func:`visible_layer`): at a fold the nearest vertex is often on the layer under the one seen;
* **cloud points the mesh does not explain** (``use_cloud``, not in the paper): cloud points
  of frame t farther than ``cloud_distance`` from Y_{t-1}'s surface are farthest-point
  sampled (``cloud_controls``), and each pulls its nearest free vertex onto itself. A part
  that moves too fast for the flow (a hand-carried tip: no match survives) would otherwise be
  left behind for good;
* **the hand** (``use_hand``, not in the paper): a part the hand carries is hidden by it, so
  neither of the above reaches it. A vertex of Y_{t-1} that frame t-1 does not see (no cloud
  point within ``hand.seen_distance``, or the depth of t-1 more than ``hand.hidden_margin`` in
  front of it: under the hand or a lifted layer) and that lies within ``hand.hold_radius`` of
  the hand's points is *held*; it stays held, frame after frame, while unseen and while the
  hand is in view, and each frame it is pinned and moved by the mean 3-D motion of the hand
  that holds it (``hand.motion: hand``; :mod:`tiebot.real2sim.hand_hold`, :mod:`tiebot.perception.hand`). The held set is the
  loop's only state from frame to frame;
* **keypoints** (``use_keypoints``): each key vertex's region is moved so that the key vertex
  reaches the detected keypoint, and (``use_frames``) turned so that its local frame becomes
  the detected one; detections farther than ``keypoint_max_jump`` from Y_{t-1} are dropped,
  and frames turned by more than ``keypoint_max_turn`` are used for position only. With
  ``gate_keypoints`` (not in the paper) a keypoint is used only where no match takes a vertex
  of its region: matches are the finer, more accurate level, and a detection pulling against
  them is most often a misdetection (measured: flip-0 0.0243 -> 0.0134 m, knot 0.0532 ->
  0.0477 m). With ``gate_unseen`` (not in the paper) it is also used only where frame t's
  cloud sees a vertex of its region on Y_{t-1}: the detector guesses where the cloth is
  hidden, and 22 of the 26 hidden-region detections Table 2's runs used were farther from the
  truth than Y_{t-1}'s own keypoint (docs/real2sim.md);
* **no stretch** (``max_strain``, not in the paper): pinned vertices move kinematically, so two
  controls whose targets lie farther apart than the cloth between them can reach stretch it,
  and the stretch stays (the next frame's controls start from it). A control whose target is
  farther from another's than ``(1 + max_strain)`` times their rest distance plus
  ``strain_tol`` is in conflict with it; the control in the most conflicts is dropped, again
  until none is (:func:`inextensible_controls`). Key regions, matches and the hand's controls
  are checked so; each cloud control then pulls the vertex nearest its point that can reach it
  without stretching the cloth, not simply the nearest (:func:`_inextensible`). Measured: the knot's narrow half was 8-53 %
  longer than the tie from frame 21 on, and its error came from there (docs/real2sim.md). With
  ``cloud_vote`` the cloud controls, at their nearest vertices, take part in that check against
  the matches (not the hand): without a say, five of them lost to one misplaced match and the
  knot's wide blade slid 3 cm for good (docs/real2sim.md). A blocked cloud control keeps to
  material within ``retarget_radius`` of its nearest vertex: where two strands cross, the
  nearest vertex that could reach was often the other strand, under the point (ring_lift);
* the simulator moves every pinned region to its target together, settles while they are
  held, and lets go: Y_t. Non-penetration keeps the free cloth intersection-free, but pinned
  regions are moved kinematically: a misdetected keypoint can pull its region through a layer.
  So (``keep_topology``) a fit that adds self-intersections is redone without the keypoints
  whose regions touch them, also without the cloud (and then the hand's) controls there,
  without any cloud control, without the cloud and the hand, then also without keypoint
  frames, without keypoints; the fit adding fewest, then nearest the cloud, is kept (:func:`_guard`);
* Chamfer distance of the cloud X_t to Y_t above ``chamfer_threshold``: back to Y_{t-1},
  retrain the detector on shapes near it (warm start), detect again and redo frame t.

The ablations of the paper's Table 2 are the same loop with switches (:data:`METHODS`);
the CPD baseline (:func:`cpd_step`) moves the vertices straight to a non-rigid registration.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from tiebot.cloth.keypoint_frames import keypoint_poses
from tiebot.cloth.sim import ClothSim, Pose
from tiebot.cloth.template import ClothTemplate
from tiebot.cloth.topology import count_self_intersections, self_intersections
from tiebot.config import HFMConfig as HFMParams
from tiebot.perception.hand import HandMotion
from tiebot.real2sim.hand_hold import hand_grasp, seen_vertices


@dataclass(frozen=True)
class Switches:
    """Which parts of HFM drive the mesh."""

    use_matches: bool = True
    use_keypoints: bool = True
    use_frames: bool = True
    use_cloud: bool = True  # pull the mesh toward cloud points it does not explain (see cloud_controls)
    use_hand: bool = True  # move the cloth the hand holds out of view with the hand (see hand_grasp)
    gate_keypoints: bool = True  # estimate drops a detection whose region a match takes (hfm_step itself never gates)
    gate_unseen: bool = True  # with gate_keypoints, also one whose region frame t's cloud does not see
    keep_topology: bool = True  # redo a fit with keypoints or cloud controls that adds self-intersections (see _guard)


METHODS: dict[str, Switches] = {
    "ours": Switches(),
    "no_fm": Switches(use_matches=False),  # keypoints and local frames only (and the cloud and hand terms)
    "no_kp": Switches(use_keypoints=False, use_frames=False),  # local matches only (and the cloud and hand terms)
    "no_lf": Switches(use_frames=False),  # local matches and keypoint positions (and the cloud and hand terms)
}


@dataclass
class StepResult:
    """One fitted frame. ``flag`` says why a frame could not be fitted as asked ('' if it was)."""

    index: int
    positions: np.ndarray
    chamfer: float
    chamfer_mesh_to_cloud: float
    intersections: int
    controls: int
    keypoints_used: int
    retrained: bool = False
    seconds: float = 0.0
    flag: str = ""
    extra: dict = field(default_factory=dict)


def surface_samples(tpl: ClothTemplate, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Fixed points on the template's faces: face indices (count,) and barycentric weights (count, 3),
    by area, so a mesh's Chamfer distance does not depend on its vertex density."""
    rng = np.random.default_rng(seed)
    area = tpl.triangle_areas()
    face = rng.choice(len(area), count, p=area / area.sum())
    return face, rng.dirichlet(np.ones(3), count)


def surface_points(positions: np.ndarray, faces: np.ndarray, samples) -> np.ndarray:
    """The fixed ``samples`` (see :func:`surface_samples`) on the mesh ``positions`` (V, 3): (S, 3) m."""
    face, bary = samples
    return np.einsum("nk,nkd->nd", bary, positions[faces[face]])


def chamfer(cloud: np.ndarray, positions: np.ndarray, faces: np.ndarray, samples) -> tuple[float, float]:
    """Mean distance (m) of the cloud's points to the mesh surface samples, and of the samples to
    the cloud. The first is the fit (what the camera sees must be on the mesh); the second
    also counts hidden parts of the mesh."""
    pts = surface_points(positions, faces, samples)
    d_cloud = cKDTree(pts).query(cloud)[0]
    d_mesh = cKDTree(cloud).query(pts)[0]
    return float(d_cloud.mean()), float(d_mesh.mean())


def matched_vertices(mesh: np.ndarray, matches: np.ndarray | None, params: HFMParams) -> tuple[np.ndarray, np.ndarray]:
    """The vertices (C,) of ``mesh`` that the matches (M, 10) of frame t take, and the median
    displacement (C, 3) m of each: every match point of t-1 within ``match_radius`` of a vertex
    takes its nearest one.

    Match rows are ``u0 v0 u1 v1 x0 y0 z0 x1 y1 z1`` (see :class:`tiebot.io.recording.Frame`).
    """
    none = np.zeros(0, np.int64), np.zeros((0, 3))
    if matches is None or len(matches) == 0:
        return none
    p0, p1 = matches[:, 4:7].astype(np.float64), matches[:, 7:10].astype(np.float64)
    disp = p1 - p0
    ok = np.isfinite(disp).all(axis=1) & (np.linalg.norm(disp, axis=1) < params.max_displacement)
    dist, vert = cKDTree(mesh).query(p0[ok])
    vert, disp = vert[dist < params.match_radius], disp[ok][dist < params.match_radius]
    if len(vert) == 0:
        return none
    order = np.argsort(vert, kind="stable")
    vert, disp = vert[order], disp[order]
    uniq, start = np.unique(vert, return_index=True)
    return uniq, np.stack([np.median(d, axis=0) for d in np.split(disp, start[1:])])


def visible_layer(mesh: np.ndarray, faces: np.ndarray, matches: np.ndarray | None, eye: np.ndarray,
                  radius: float) -> np.ndarray | None:
    """The matches (M', 10) of frame t, each moved onto the vertex of ``mesh`` (Y_{t-1}, (V, 3))
    that the camera sees at its point of t-1: its start ``x0 y0 z0`` becomes the nearest corner
    (to the point) of the first face on the ray from ``eye`` (the camera centre at t-1, m)
    through the point, its end moves with it, so :func:`matched_vertices` gives that vertex the
    match's displacement. A match whose ray hits no face within ``radius`` of its point is
    dropped: the estimate has no seen cloth there to take it.

    Why: the nearest vertex to a point seen on the upper layer of a fold or crossing is as often
    one of the layer under it; fold-0's crease (u 0.6-0.7) and the tip laid over u 0.2-0.45 had
    5-40 matches a frame with displacements 2 cm or more off the true ones, even on the true mesh,
    and the still layer was dragged along with the moving one.
    """
    if matches is None or len(matches) == 0:
        return matches
    from tiebot.render.ground_truth import cast_first_hits  # Open3D: only where the rule is on

    eye = np.asarray(eye, np.float64)
    p0 = matches[:, 4:7].astype(np.float64)
    ray = p0 - eye
    ray /= np.maximum(np.linalg.norm(ray, axis=1, keepdims=True), 1e-12)
    face, bary = cast_first_hits(mesh, faces, np.c_[np.broadcast_to(eye, p0.shape), ray])
    ok = (face >= 0) & np.isfinite(p0).all(axis=1)
    corners = np.asarray(faces, np.int64)[np.where(ok, face, 0)]
    hit = np.einsum("nk,nkd->nd", bary, mesh[corners])
    ok &= np.linalg.norm(hit - p0, axis=1) < radius
    corners = corners[ok]
    vert = corners[np.arange(len(corners)), np.linalg.norm(mesh[corners] - p0[ok, None], axis=2).argmin(axis=1)]
    out = np.array(matches[ok], np.float64, copy=True)
    shift = mesh[vert] - out[:, 4:7]
    out[:, 4:7] += shift
    out[:, 7:10] += shift
    return out


def match_controls(mesh: np.ndarray, matches: np.ndarray | None, params: HFMParams, exclude: np.ndarray = ()) -> tuple[np.ndarray, np.ndarray]:
    """Control vertices (C,) and their targets (C, 3) from the matches (M, 10) of frame t: the
    :func:`matched_vertices` not in ``exclude``, at most ``max_controls`` of them, spread by
    farthest-point sampling."""
    uniq, med = matched_vertices(mesh, matches, params)
    keep = ~np.isin(uniq, np.asarray(exclude, np.int64))
    uniq, med = uniq[keep], med[keep]
    if len(uniq) > params.max_controls:
        import fpsample

        pick = fpsample.bucket_fps_kdline_sampling(mesh[uniq].astype(np.float32), params.max_controls, h=5, start_idx=0)
        pick = np.sort(np.asarray(pick, np.int64))
        uniq, med = uniq[pick], med[pick]
    return uniq, mesh[uniq] + med


def cloud_controls(mesh: np.ndarray, cloud: np.ndarray, faces: np.ndarray, samples, exclude: np.ndarray = (),
                   count: int = 8, distance: float = 0.02,
                   max_displacement: float = 0.15) -> tuple[np.ndarray, np.ndarray]:
    """Control vertices (C,) and targets (C, 3) for the cloud points (N, 3) that ``mesh`` does not
    explain: those farther than ``distance`` from its surface (``samples``, see
    :func:`surface_samples`), farthest-point sampled to ``count``; each takes its nearest vertex
    not in ``exclude`` (within ``max_displacement``) and moves it onto itself."""
    none = np.zeros(0, np.int64), np.zeros((0, 3))
    if count <= 0 or cloud is None or len(cloud) == 0:
        return none
    far = cloud[cKDTree(surface_points(mesh, faces, samples)).query(cloud)[0] > distance]
    if len(far) < 2 * count:  # a few stray points (a segmentation speck) pull nothing
        return none
    import fpsample

    h = min(5, int(math.log2(len(far))))
    pick = np.asarray(fpsample.bucket_fps_kdline_sampling(far.astype(np.float32), count, h=h, start_idx=0), np.int64)
    free = np.setdiff1d(np.arange(len(mesh)), np.asarray(exclude, np.int64))
    dist, idx = cKDTree(mesh[free]).query(far[pick])
    ok = dist < max_displacement
    verts, targets = free[idx[ok]], far[pick][ok]
    verts, first = np.unique(verts, return_index=True)
    return verts, targets[first]


def stretch_excess(rest_a: np.ndarray, targets_a: np.ndarray, rest_b: np.ndarray, targets_b: np.ndarray,
                   max_strain: float, tol: float) -> np.ndarray:
    """(A, B) m by which each pair of controls' targets lie farther apart than the cloth between
    them can reach: ``|t_a - t_b| - (1 + max_strain) |r_a - r_b| - tol``; > 0: in conflict.

    Args:
        rest_a, rest_b: the controls' vertices in the flat template (A, 3) and (B, 3), m: on a
            flat, convex template the straight distance between two is their geodesic rest
            distance.
        targets_a, targets_b: where they are to go (A, 3) and (B, 3), m.
        max_strain: allowed relative stretch between two targets.
        tol: m allowed beyond it (the targets' noise).
    """
    g = np.linalg.norm(np.asarray(rest_a, np.float64)[:, None] - np.asarray(rest_b, np.float64)[None], axis=-1)
    d = np.linalg.norm(np.asarray(targets_a, np.float64)[:, None] - np.asarray(targets_b, np.float64)[None], axis=-1)
    return d - (1 + max_strain) * g - tol


def inextensible_controls(rest: np.ndarray, targets: np.ndarray, max_strain: float, tol: float,
                          soft: np.ndarray | None = None, pairs: np.ndarray | None = None) -> np.ndarray:
    """(C,) which controls to keep so that no two targets stretch the cloth between them.

    Args:
        rest: the controls' vertices in the flat template (C, 3), m.
        targets: where the controls are to go (C, 3), m.
        max_strain: allowed relative stretch between two targets.
        tol: m allowed beyond it (the targets' noise).
        soft: (C,) controls that go first among those in the most conflicts (None: none).
        pairs: (C, C) symmetric, which pairs may conflict at all (None: every pair).

    Two controls conflict when their targets lie more than ``(1 + max_strain) * rest + tol``
    apart (:func:`stretch_excess`): the cloth cannot reach, and the pinned vertices would
    stretch it. The control in the most conflicts (ties: a ``soft`` one, then the larger summed
    excess) is dropped, and so on until none is left: a misplaced control conflicts with the
    many right ones around it, each of those only with it. (Greedy, as an outlier rejection on
    pairwise consistency: a maximum clique would be exact but is exponential in the worst case.)
    """
    excess = np.clip(stretch_excess(rest, targets, rest, targets, max_strain, tol), 0, None)
    if pairs is not None:
        excess = excess * np.asarray(pairs, bool)
    soft = np.zeros(len(excess), bool) if soft is None else np.asarray(soft, bool)
    keep = np.ones(len(excess), bool)
    while True:
        bad = (excess > 0) & keep[:, None] & keep[None]
        count = bad.sum(axis=1)
        if not count.any():
            return keep
        over = (excess * bad).sum(axis=1)
        score = count + over / (1.0 + over.sum())  # the summed excess only breaks ties
        first = soft & (count == count.max())
        keep[np.argmax(np.where(first, score + 1.0, score) if first.any() else score)] = False


def _inextensible(tpl: ClothTemplate, previous: np.ndarray, regions, centres, goals, verts, targets, checked: int,
                  params: HFMParams, cloud_drop: np.ndarray = (), voters: np.ndarray | None = None):
    """The controls of one fit made consistent with a cloth that cannot stretch.

    Key regions (by their key vertices), the first ``checked`` of ``verts`` / ``targets``
    (matches and the hand) and, with ``params.cloud_vote``, the rest (the cloud controls, at the
    vertices they propose) are filtered by :func:`inextensible_controls`. A cloud control only
    says that some cloth is at its point: it conflicts only with the controls ``voters`` (a mask
    over the first ``checked``; None: all of them) allows, goes first on a tie, and is never
    dropped by the check. Each cloud control, in order, then pulls, onto its target, the vertex
    of ``previous`` (Y_{t-1}) nearest it among those whose rest distances to every control kept
    so far allow it, none of them a control, in a key region or in ``cloud_drop`` and (with
    ``params.retarget_radius``) none farther than that in the rest shape from the vertex it
    proposed; with none within ``max_displacement``, it is dropped.

    Returns:
        ``(regions, centres, goals, verts, targets, keep)``: ``keep`` masks the input ``verts``
        (``verts`` out has the cloud controls' vertices replaced).
    """
    verts = np.asarray(verts, np.int64).copy()
    targets = np.reshape(np.asarray(targets, np.float64), (-1, 3))
    keep = np.ones(len(verts), bool)
    if params.max_strain is None:
        return regions, centres, goals, verts, targets, keep
    strain = (params.max_strain, params.strain_tol)
    rest = tpl.vertices
    keys = np.array([np.intersect1d(r, tpl.keypoints)[0] for r in regions], np.int64)
    nk, end = len(keys), len(keys) + (len(verts) if params.cloud_vote else checked)
    allv = np.r_[keys, verts][:end]
    allt = np.r_[np.reshape([g.position for g in goals], (-1, 3)), targets][:end]
    soft = np.zeros(end, bool)
    soft[nk + checked:] = True
    voter = np.zeros(end, bool)
    voter[nk:nk + checked] = True if voters is None else np.asarray(voters, bool)
    # cloud controls conflict with the voters alone: not with key regions, the hand, cloth it holds or each other
    pairs = (~soft[:, None] & ~soft[None]) | (soft[:, None] & voter[None]) | (voter[:, None] & soft[None])
    ok = inextensible_controls(rest[allv], allt, *strain, soft=soft, pairs=pairs)
    keep[:checked] = ok[nk:nk + checked]
    hard = ok & ~soft
    kept_v, kept_t = allv[hard], allt[hard]
    taken = np.zeros(len(previous), bool)
    taken[np.r_[kept_v, np.concatenate(regions) if regions else np.zeros(0, np.int64), np.asarray(cloud_drop, np.int64)]] = True
    for i in range(checked, len(verts)):
        # the vertices this cloud control could pull: each one's rest distance to every kept control reaches that one's target
        reach = (stretch_excess(rest, np.broadcast_to(targets[i], rest.shape), rest[kept_v], kept_t, *strain) <= 0).all(axis=1)
        if params.retarget_radius is not None:  # and near its nearest vertex in the material: not another layer under the point
            reach &= np.linalg.norm(rest - rest[verts[i]], axis=1) <= params.retarget_radius
        cand = np.nonzero(~taken & reach)[0]
        w = int(cand[np.argmin(np.linalg.norm(previous[cand] - targets[i], axis=1))]) if len(cand) else -1
        if w < 0 or np.linalg.norm(previous[w] - targets[i]) >= params.max_displacement:  # as cloud_controls' own choice
            keep[i] = False
            continue
        verts[i], taken[w] = w, True
        kept_v, kept_t = np.r_[kept_v, w], np.r_[kept_t, targets[i][None]]
    used = ok[:nk]
    return ([x for x, y in zip(regions, used) if y], [x for x, y in zip(centres, used) if y],
            [x for x, y in zip(goals, used) if y], verts, targets, keep)


def gate_keypoints(mesh: np.ndarray, tpl: ClothTemplate, poses: np.ndarray, matches: np.ndarray | None,
                   params: HFMParams, cloud: np.ndarray | None = None) -> np.ndarray:
    """The detected keypoint ``poses`` (K, 4, 4), NaN where a match takes a vertex of the
    keypoint's region on ``mesh`` (Y_{t-1}): matches first, keypoints only where none holds the
    cloth. With ``cloud`` (N, 3), frame t's points, also NaN where no vertex of the region lies
    within ``hand.seen_distance`` of the cloud: a detection of cloth the camera does not see is
    the net's guess, and the hand term or the simulator carries hidden cloth better. Done once
    per frame on the detections, so the fit and the topology guard see the same keypoints."""
    taken = matched_vertices(mesh, matches, params)[0]
    seen = None if cloud is None else seen_vertices(mesh, cloud, params.hand.seen_distance)
    out = np.array(poses, np.float64, copy=True)
    for k, kv in enumerate(tpl.keypoints):
        region = tpl.grasp_region(int(kv), params.keypoint_radius)
        if np.isin(region, taken).any() or (seen is not None and not seen[region].any()):
            out[k] = np.nan
    return out


def keypoint_goals(mesh: np.ndarray, tpl: ClothTemplate, poses: np.ndarray, params: HFMParams, use_frames: bool):
    """Regions (list of vertex arrays), their turn centres (key vertices) and goals, for the
    detected keypoint ``poses`` (K, 4, 4); detections too far from the mesh are left out."""
    current = keypoint_poses(mesh, tpl.faces, tpl.uv, tpl.keypoints)
    regions, centres, goals = [], [], []
    for k, kv in enumerate(tpl.keypoints):
        target = poses[k, :3, 3]
        if not np.isfinite(poses[k]).all() or np.linalg.norm(target - mesh[kv]) > params.keypoint_max_jump:
            continue
        rot = None
        if use_frames:
            delta = Rotation.from_matrix(poses[k, :3, :3] @ current[k, :3, :3].T)
            # A frame turned further than a frame's motion can turn cloth is a misdetection
            # (a flipped normal would fold the region through its neighbours): position only.
            rot = delta.as_rotvec() if delta.magnitude() <= params.keypoint_max_turn else None
        regions.append(tpl.grasp_region(int(kv), params.keypoint_radius))
        centres.append(mesh[kv].copy())
        goals.append(Pose(target, rot))
    return regions, centres, goals


def hfm_step(sim: ClothSim, tpl: ClothTemplate, previous: np.ndarray, matches: np.ndarray | None,
             keypoints: np.ndarray | None, switches: Switches, params: HFMParams,
             cloud: np.ndarray | None = None, samples=None, cloud_drop: np.ndarray = (),
             hand: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, int, int, np.ndarray]:
    """One frame: from ``previous`` (V, 3), pull the controls and key regions to their targets,
    settle while held, let go. Returns Y_t, the number of match controls and of keypoints used,
    and the cloud and hand control vertices (the cloud term needs ``cloud`` (N, 3) and
    ``samples``; the hand term ``hand``, vertices and targets from :func:`hand_grasp`; vertices
    in ``cloud_drop`` are neither)."""
    sim.set_positions(previous)
    sim.steps = 0  # each frame a function of its start alone: a resumed run repeats it exactly
    regions, centres, goals = ([], [], [])
    if switches.use_keypoints and keypoints is not None:
        regions, centres, goals = keypoint_goals(previous, tpl, keypoints, params, switches.use_frames)
    held = np.concatenate(regions) if regions else np.zeros(0, np.int64)
    verts, targets = (np.zeros(0, np.int64), np.zeros((0, 3)))
    if switches.use_matches and matches is not None:
        verts, targets = match_controls(previous, matches, params, exclude=held)
    cv, ct = np.zeros(0, np.int64), np.zeros((0, 3))
    if switches.use_hand and hand is not None and len(hand[0]):
        # Cloth under a key region or a match is driven by those; the rest of what the hand holds follows the hand.
        keep = ~np.isin(hand[0], np.r_[held, verts, np.asarray(cloud_drop, np.int64)])
        cv, ct = np.asarray(hand[0], np.int64)[keep], np.asarray(hand[1], np.float64)[keep]
    checked = len(verts) + len(cv)  # matches and the hand: the controls that say which cloth goes where
    if switches.use_cloud and cloud is not None and samples is not None:
        v, t = cloud_controls(previous, cloud, tpl.faces, samples, exclude=np.r_[held, verts, cv],
                              count=params.cloud_controls, distance=params.cloud_distance,
                              max_displacement=params.max_displacement)
        keep = ~np.isin(v, np.asarray(cloud_drop, np.int64))
        cv, ct = np.r_[cv, v[keep]].astype(np.int64), np.r_[ct, t[keep]]
    n_all = len(verts)
    verts, targets = np.r_[verts, cv].astype(np.int64), np.r_[targets, ct]
    # Key regions, matches and the hand are checked together: any of them can be the misplaced one. A cloud
    # control only says that some cloth is at its point: dropped when it stretches the cloth, it left the
    # fold's lifted half behind (fold-0, stored start: 0.067 -> 0.128 m); it takes instead the nearest vertex
    # that can reach the point (0.027 m), often one farther along the tie, as the cloth that slid there.
    # A match can lose to the cloud controls in the check (cloud_vote); the hand's controls, and matches on cloth
    # the hand holds, never do: a carried part has cloud near it that other cloth explains (voted on too, knot-2
    # 0.0183 -> 0.0359 m in the prototype).
    held_now = np.asarray(hand[0], np.int64) if switches.use_hand and hand is not None else np.zeros(0, np.int64)
    voters = ~np.isin(verts[:checked], held_now)
    regions, centres, goals, verts, targets, keep = _inextensible(tpl, previous, regions, centres, goals, verts, targets,
                                                                  checked, params, cloud_drop, voters)
    n_matches = int(keep[:n_all].sum())
    cv = verts[n_all:][keep[n_all:]]
    verts, targets = verts[keep], targets[keep]
    grasps, poses = [], []
    for region, c, g in zip(regions, centres, goals):
        grasps.append(sim.grasp(region, centre=c))
        poses.append(g)
    for v, t in zip(verts, targets):
        grasps.append(sim.grasp([int(v)]))
        poses.append(Pose([t[0], t[1], max(t[2], sim.cfg.particle_radius)]))  # never into the table
    if grasps:
        sim.move(grasps, poses)
    sim.settle(max_steps=params.settle_steps)
    out = sim.positions[0]
    for g in grasps:
        sim.release(g)
    return out, n_matches, len(regions), cv


def _vertices_near(fit: np.ndarray, pairs: np.ndarray, tpl: ClothTemplate, radius: float) -> np.ndarray:
    """Vertices of ``fit`` within ``radius`` of a vertex of the intersecting triangle ``pairs``."""
    at = fit[np.unique(tpl.faces[pairs.ravel()])]
    return np.nonzero(cKDTree(at).query(fit, distance_upper_bound=radius)[0] < radius)[0]


def _keypoints_at(near: np.ndarray, tpl: ClothTemplate, poses: np.ndarray, radius: float) -> list[int]:
    """Keypoints (indices) detected in ``poses`` whose regions (``radius``) hold a vertex of
    ``near`` (see :func:`_vertices_near`)."""
    return [k for k, kv in enumerate(tpl.keypoints)
            if np.isfinite(poses[k]).all() and np.isin(tpl.grasp_region(int(kv), radius), near).any()]


def _guard(sim, tpl, prev, matches, kp, switches: Switches, params: HFMParams, first, base: int, cloud=None, samples=None,
           hand=None):
    """``(fit, intersections, note)``: the fit ``first`` if it has no more self-intersections
    than ``prev`` (``base``); else the best of ``first`` and its redos: without the keypoints at
    the new intersections; also without the cloud controls there; also without the hand's
    controls there; without any cloud control; without the cloud and the hand; then also
    without keypoint frames; without keypoints. The hand's controls are dropped only where a
    vertex it holds is near the new intersections (within ``keypoint_radius`` of one of their
    triangles); else every redo keeps them. Best is fewest intersections added, then the
    smallest symmetric Chamfer distance to ``cloud`` (earlier in that list on a tie); a redo that
    would repeat the fit before it is skipped. ``note`` names the fit kept ('' for ``first`` with
    none added, 'kept' for ``first`` with some).

    Pinned regions are moved kinematically, so the simulator cannot stop a misdetected keypoint
    (or a cloud control on the wrong layer) from pulling its region through a layer. Until
    2026-12-18 the first redo that added none was kept, in that order; which one that is says
    nothing about the fit: at the fold it dropped the keypoints where dropping the hand too fitted
    better (fold-0 0.046 -> 0.022 m with the best one), at ring_lift-0 frames 9-14 the
    cloud controls where dropping the cloud and the hand fitted better (docs/real2sim.md). Keeping
    the hand's controls whatever the intersections (so keeping a fit that adds some) helped the
    knot's carried tip but left 170-360 intersecting pairs by knot-4: not done."""
    pairs = self_intersections(first[0], tpl.faces)
    if len(pairs) <= base:
        return first, len(pairs), ""
    near = _vertices_near(first[0], pairs, tpl, params.keypoint_radius)
    dropped = _keypoints_at(near, tpl, kp, params.keypoint_radius) if kp is not None else []
    kept = None if kp is None else np.array(kp, np.float64, copy=True)
    if dropped:
        kept[dropped] = np.nan
    named = f" and keypoints {','.join(map(str, dropped))}" if dropped else ""
    held = np.asarray(hand[0] if hand is not None else (), np.int64)
    there = np.setdiff1d(near, held)
    # The hand's controls are dropped only where the cloth it holds is near the new intersections: held
    # cloth away from them did not pull a layer through, and the grip is the surest evidence a frame has
    # (fold-0 frame 13: intersections at u 0.72-0.75, the hand holding u > 0.9; dropping the hand fitted
    # the cloud 0.6 mm better and the truth 8 mm worse).
    hand_near = bool(np.isin(held, near).any())
    off = replace(switches, use_cloud=False, use_hand=switches.use_hand and not hand_near)
    # Each redo: (note, switches, keypoints, vertices that may not be cloud or hand controls, when it repeats
    # the last fit with the cloud (and the hand near) off: "no region kept" or "none proposed").
    redos = []
    if dropped:  # the keypoints there alone, every cloud and hand control kept
        redos.append((f"keypoints {','.join(map(str, dropped))} dropped", switches, kept, (), None))
    if np.isin(first[3], there).any():
        redos.append((f"cloud controls there{named} dropped", switches, kept, there, None))
    if hand_near:
        redos.append((f"cloud and hand controls there{named} dropped", switches, kept, near, None))
    if len(np.setdiff1d(first[3], held)):
        redos.append((f"cloud{named} dropped", replace(switches, use_cloud=False), kept, (), None))
    if len(first[3]) and hand_near:
        redos.append((f"cloud and hand{named} dropped", off, kept, (), None))
    lead = ("cloud and hand, " if hand_near else "cloud, ") if len(first[3]) else ""
    if kp is not None and switches.use_frames:
        redos.append((f"{lead}frames{named} dropped", replace(off, use_frames=False), kept, (), "no region kept"))
    if kp is not None and switches.use_matches:
        redos.append((f"{lead}keypoints dropped", replace(off, use_keypoints=False, use_frames=False), None, (), "none proposed"))
    # Two redos with the cloud (and the hand near) off can be the same fit: without frames where the one before
    # kept no key region (frames only turn regions), without keypoints where no key region was even
    # proposed (then no match gives way to one). Skipped, not refitted: the earlier one wins a tie anyway.
    proposed = kp is not None and bool(keypoint_goals(prev, tpl, kept, params, False)[0])

    def score(fit, n):
        fitted = 0.0 if cloud is None or samples is None else sum(chamfer(cloud, fit[0], tpl.faces, samples))
        return max(0, n - base), fitted

    best, best_n, note = first, len(pairs), "kept"
    best_score = score(first, best_n)
    last_off = None  # the last fit with the cloud (and the hand near) off
    for name, sw, poses, drop, repeats in redos:
        if last_off is not None and ((repeats == "no region kept" and last_off[2] == 0)
                                     or (repeats == "none proposed" and not proposed)):
            continue
        cand = hfm_step(sim, tpl, prev, matches, poses, sw, params, cloud, samples, cloud_drop=drop, hand=hand)
        if not sw.use_cloud and sw.use_hand == off.use_hand:
            last_off = cand
        n = count_self_intersections(cand[0], tpl.faces)
        sc = score(cand, n)
        if sc < best_score:
            best, best_n, best_score, note = cand, n, sc, name
    return best, best_n, note


def cpd_step(cloud: np.ndarray, previous: np.ndarray, alpha: float, beta: float, iterations: int, seed: int,
             points: int) -> np.ndarray:
    """The CPD baseline: non-rigid coherent point drift (pycpd) of the mesh vertices onto the
    cloud, the vertices moved straight to the registered positions (as in the paper)."""
    from pycpd import DeformableRegistration

    rng = np.random.default_rng(seed)
    x = cloud[rng.choice(len(cloud), min(points, len(cloud)), replace=False)]
    reg = DeformableRegistration(X=x, Y=np.asarray(previous, np.float64), alpha=alpha, beta=beta, max_iterations=iterations)
    ty, _ = reg.register()
    return np.asarray(ty, np.float64)


def measure(tpl: ClothTemplate, index: int, positions: np.ndarray, cloud: np.ndarray, samples, t0: float,
            distances: tuple[float, float] | None = None, intersections: int | None = None, **kw) -> StepResult:
    """A :class:`StepResult` with the frame's Chamfer distances and self-intersection count
    (computed here unless given)."""
    c, m = distances if distances is not None else chamfer(cloud, positions, tpl.faces, samples)
    n = intersections if intersections is not None else count_self_intersections(positions, tpl.faces)
    return StepResult(index, positions, c, m, n, seconds=time.perf_counter() - t0, **kw)


@dataclass
class FrameInput:
    """What HFM sees of frame t: the segmented cloud (N, 3) m and colours (N, 3) in [0, 1], the
    matches (M, 10) from frame t-1 to t (None for frame 0 or where there are none), the
    hand's motion from t-1 to t (None: not known, e.g. frame 0), and the hand's points (H, 3) m
    and colours (H, 3) in frame t, for a detector that takes them (``keypoints.net.hand``;
    None: not gathered)."""

    index: int
    points: np.ndarray
    colours: np.ndarray
    matches: np.ndarray | None
    hand: HandMotion | None = None
    hand_points: tuple[np.ndarray, np.ndarray] | None = None
    eye: np.ndarray | None = None  # the camera centre (3,) m at frame t-1, for ``visible_layer``; None: unknown


def static_frame(frame: FrameInput, limit: float | None) -> bool:
    """Whether ``frame`` is one that ``hfm.static_matches`` also fits without its matches: no
    hand in view (its motion is known and shows no hand) and the 95th percentile of its matches'
    displacements under ``limit`` (m). Such matches only say "stay"; pinned, they hold cloth
    that the estimate misplaced earlier (a slide along the tie) against the cloud and keypoint
    terms, which can move it back. ``limit`` None: never. (:func:`estimate` asks this only of a
    frame right after a hand let go: before any hold the estimate is the alignment's.)"""
    if limit is None or frame.matches is None or len(frame.matches) == 0 or frame.hand is None or frame.hand.seen:
        return False
    m = np.asarray(frame.matches, np.float64)
    return bool(np.percentile(np.linalg.norm(m[:, 7:10] - m[:, 4:7], axis=1), 95) < limit)


def estimate(sim: ClothSim, tpl: ClothTemplate, frames, start: np.ndarray, switches: Switches, params: HFMParams,
             detect=None, retrain=None, samples=None, retrains_done: int = 0, held: np.ndarray = ()):
    """Fit the mesh to each of ``frames`` (:class:`FrameInput`) in turn, from ``start`` (V, 3),
    the estimate of the frame before the first. Yields a :class:`StepResult` per frame.

    Args:
        detect: ``f(points, colours) -> (5, 4, 4) poses or None``, the current keypoint
            detector; called with a third argument, :attr:`FrameInput.hand_points`, where the
            frames carry them (``keypoints.net.hand``).
        retrain: ``f(mesh)``: retrain the detector near ``mesh`` (V, 3) (warm start); the next
            ``detect`` uses it. ``None``: never retrain.
        retrains_done: retrains already spent (a resumed run keeps its budget).
        held: vertices the hand holds at ``start`` (:func:`hand_grasp`; a resumed run or the
            next segment passes the last result's ``extra["held"]``).
    """
    samples = samples if samples is not None else surface_samples(tpl, 4000)
    prev = np.asarray(start, np.float64)
    prev_n = count_self_intersections(prev, tpl.faces)
    retrains = retrains_done
    uses_kp = switches.use_keypoints and detect is not None
    held = np.asarray(held, np.int64)
    for f in frames:
        t0 = time.perf_counter()
        cloud = np.asarray(f.points, np.float64)
        flags = []
        hand = None
        released = len(held) > 0  # held cloth at t-1: if nothing is held at t, a hand let go
        if switches.use_hand and f.hand is not None:
            held, targets = hand_grasp(prev, f.hand, held, params.hand, tpl.vertices)
            hand = (held, targets)

        matches = f.matches
        if params.visible_layer and f.eye is not None:
            matches = visible_layer(prev, tpl.faces, matches, f.eye, params.match_radius)

        def detected():
            """The current detector's keypoints for frame t, gated by all its matches (None: none)."""
            # Hand points go only where the frames carry them (keypoints.net.hand): any other
            # detector keeps the two-argument call.
            seen = (cloud, f.colours) if f.hand_points is None else (cloud, f.colours, f.hand_points)
            kp = detect(*seen) if uses_kp else None
            if uses_kp and kp is None:
                flags.append("no keypoints detected")
            if kp is not None and switches.gate_keypoints and switches.use_matches:
                kp = gate_keypoints(prev, tpl, kp, matches, params, cloud if switches.gate_unseen else None)
            return kp

        def fit(kp, pins=matches):
            """``(Y_t, matches, keypoints, cloud controls used, intersections or None, guard note)``
            from keypoints ``kp``; ``pins``: the matches that pull (None: none)."""
            y = hfm_step(sim, tpl, prev, pins, kp, switches, params, cloud, samples, hand=hand)
            if switches.keep_topology and ((kp is not None and y[2] > 0) or len(y[3]) > 0):
                y, n, note = _guard(sim, tpl, prev, pins, kp, switches, params, y, prev_n, cloud, samples, hand)
                return (*y, n, note)
            return (*y, None, "")

        kp = detected()
        y, nc, nk, cloud_verts, n, note = fit(kp)
        dist = chamfer(cloud, y, tpl.faces, samples)
        unpinned = False  # the fit kept is the one without matches
        if released and len(held) == 0 and static_frame(f, params.static_matches):
            # Still matches only say "stay", and pinned they hold cloth the estimate misplaced
            # earlier: the fit without them is kept where it explains the cloud better. The
            # keypoints stay gated by them (where matches see the cloth the detector is worst).
            # Only right after a release: the slide is cloth a hand carried out of view, and
            # before any hold the alignment's estimate is right (knot-0 frame 4 lost 1.3 mm).
            # A margin on the gain: a slightly lower Chamfer mean is not a smaller error.
            alt = fit(kp, None)
            alt_dist = chamfer(cloud, alt[0], tpl.faces, samples)
            if alt_dist[0] < (1.0 - params.static_gain) * dist[0]:
                (y, nc, nk, cloud_verts, n, note), dist, unpinned = alt, alt_dist, True
                note = "; ".join(x for x in (note, "still matches left out") if x)
        redone = False
        if dist[0] > params.chamfer_threshold and uses_kp and retrain is not None and retrains < params.max_retrains:
            retrain(prev)  # backtrack to Y_{t-1}: shapes near it, warm-started detector
            retrains += 1
            redone, unpinned = True, False
            y, nc, nk, cloud_verts, n, note = fit(detected())
            dist = chamfer(cloud, y, tpl.faces, samples)
        res = measure(tpl, f.index, y, cloud, samples, t0, distances=dist, intersections=n, controls=nc, keypoints_used=nk, retrained=redone)
        if res.chamfer > params.chamfer_threshold:
            flags.append(f"Chamfer {res.chamfer:.4f} m above the threshold {params.chamfer_threshold} m")
        if nc == 0 and nk == 0 and len(cloud_verts) == 0 and not unpinned:
            flags.append("nothing to pull the mesh by (no matches, no keypoints)")
        res.flag = "; ".join(flags)
        res.extra["retrains"] = retrains
        res.extra["guard"] = note
        res.extra["cloud_controls"] = len(cloud_verts)
        res.extra["held"] = held.tolist()
        yield res
        prev, prev_n = res.positions, res.intersections
