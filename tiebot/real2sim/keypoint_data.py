"""Training data for the keypoint detector, made in the simulator near a given shape.

TieBot (Sec. 3.1, Table 3) trains the detector on shapes *near the current estimate*: random
shapes of the initial tie never reach knotting states. A shape is made by grasping one or
more keypoint vertices (the control vertices), moving them by a random amount, holding and
settling in the simulator (Newton VBD, self-contact on, so every shape is intersection-free),
and for a share of them letting go and settling again. Each shape is rendered as a point cloud
in PyBullet with the recording camera's intrinsics from a jittered pose, and every point is
labelled (:func:`tiebot.cloth.keypoint_frames.point_labels`).

Shapes of one call are simulated as batched worlds of one :class:`~tiebot.cloth.sim.ClothSim`
(on the GPU in one launch; on the CPU split over ``workers`` processes, one per core).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from tiebot.cloth.keypoint_frames import keypoint_poses, point_labels
from tiebot.cloth.sim import ClothSim, Pose
from tiebot.cloth.template import ClothTemplate
from tiebot.config import HandConfig, KeypointDataParams, MaterialConfig, RenderConfig, SimConfig
from tiebot.io.workers import process_pool
from tiebot.perception.hand import hand_pixels
from tiebot.perception.keypoints import sample_cloth_and_hand
from tiebot.render.camera import PinholeCamera, look_at


@dataclass
class Shapes:
    """Simulated shapes: ``positions`` (S, V, 3) m and ``controls`` (S, C, 3), the control
    keypoints' final positions (NaN rows pad to the largest C)."""

    positions: np.ndarray
    controls: np.ndarray


@dataclass
class CloudSet:
    """Labelled clouds, all of ``points`` points.

    Attributes:
        points, colours: (M, N, 3) world m; RGB in [0, 1].
        prob: (M, N, 5) keypoint labels; ``z``, ``x``: (M, N, 3) unit axes per point.
        poses: (M, 5, 4, 4) true keypoint poses.
        hand: (M, N) 1 on the demonstrator's hand points, 0 on the cloth's; ``None`` where the
            clouds are the cloth's alone (``keypoints.net.hand`` off).
    """

    points: np.ndarray
    colours: np.ndarray
    prob: np.ndarray
    z: np.ndarray
    x: np.ndarray
    poses: np.ndarray
    hand: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.points)

    @staticmethod
    def concat(sets: list[CloudSet]) -> CloudSet:
        fields = ("points", "colours", "prob", "z", "x", "poses") + (("hand",) if all(s.hand is not None for s in sets) else ())
        return CloudSet(*(np.concatenate([getattr(s, f) for s in sets]) for f in fields))


def _random_goals(sim: ClothSim, tpl: ClothTemplate, params: KeypointDataParams, rng: np.random.Generator, scale: float = 1.0):
    """Grasp 1..controls keypoints in every world and draw goals (moves, lifts and turns up to
    ``scale`` times the params') that do not stretch the cloth."""
    rest_s = tpl.midline_arclength()
    kp_s = {int(k): rest_s[int(np.flatnonzero(tpl.midline == k)[0])] for k in tpl.keypoints}
    grasps, goals = [], []
    pos = sim.positions
    for w in range(sim.num_worlds):
        k = int(rng.integers(1, params.controls + 1))
        chosen = rng.choice(tpl.keypoints, size=k, replace=False)
        for _ in range(20):
            angle = rng.uniform(0, 2 * np.pi, k)
            r = scale * params.move * np.sqrt(rng.uniform(0, 1, k))
            target = pos[w][chosen] + np.c_[r * np.cos(angle), r * np.sin(angle), rng.uniform(0, scale * params.lift, k)]
            # Two controls no farther apart than 97 % of the material between them.
            if all(
                np.linalg.norm(target[i] - target[j]) < 0.97 * abs(kp_s[int(chosen[i])] - kp_s[int(chosen[j])])
                for i in range(k)
                for j in range(i)
            ):
                break
        else:
            target = pos[w][chosen] + [0.0, 0.0, scale * params.lift]
        for v, t in zip(chosen, target):
            g = sim.grasp(tpl.grasp_region(int(v), params.grasp_radius), world=w)
            g_goal = t - pos[w][v] + g.centre
            g_goal[2] = max(g_goal[2], g.centre[2])
            grasps.append(g)
            goals.append(Pose(g_goal, [0.0, 0.0, scale * rng.uniform(-params.turn, params.turn)]))
    return grasps, goals


def _simulate(tpl: ClothTemplate, material: MaterialConfig, sim_cfg: SimConfig, start: np.ndarray, count: int,
              params: KeypointDataParams, seed: int, rounds: int, device: str, scale: float) -> Shapes:
    rng = np.random.default_rng(seed)
    sim = ClothSim(tpl, material, sim_cfg, num_worlds=count, device=device, initial=start)
    held: list = []
    for r in range(rounds):
        grasps, goals = _random_goals(sim, tpl, params, rng, scale)
        sim.move(grasps, goals)
        sim.settle(max_steps=params.hold_steps)
        last = r == rounds - 1
        let_go = rng.random(count) < params.release_share if last else np.ones(count, bool)
        for g in grasps:
            if let_go[g.world]:
                sim.release(g)
        if let_go.any():
            sim.settle(max_steps=params.release_steps)
        held = grasps
    pos = sim.positions
    held = [g for g in held if g.active]
    most = max(1, max(sum(g.world == w for g in held) for w in range(count)))
    controls = np.full((count, most, 3), np.nan)
    filled = np.zeros(count, int)
    for g in held:
        controls[g.world, filled[g.world]] = pos[g.world][g.vertices].mean(axis=0)
        filled[g.world] += 1
    return Shapes(pos.astype(np.float32), controls.astype(np.float32))


class ShapeMaker:
    """Makes random shapes near a start shape; holds worker processes between calls.

    Args:
        template, material, sim_cfg: the estimator's cloth and simulator settings.
        params: counts and ranges of the random moves.
        device: simulator device; on ``"cpu"`` the worlds are split over ``params.workers``
            processes (Warp runs CPU kernels on one thread).
    """

    def __init__(self, template: ClothTemplate, material: MaterialConfig, sim_cfg: SimConfig,
                 params: KeypointDataParams, device: str = "cpu"):
        self.template, self.material, self.sim_cfg, self.params, self.device = template, material, sim_cfg, params, device
        self._pool = None
        if device == "cpu" and params.workers > 1:
            self._pool = process_pool(params.workers)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __enter__(self) -> ShapeMaker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def make(self, start: np.ndarray, count: int, seed: int, rounds: int = 1, scale: float = 1.0) -> Shapes:
        """``count`` shapes from ``start`` (V, 3), each after ``rounds`` random moves of up to
        ``scale`` times the params' sizes; the same seed gives the same shapes."""
        start = np.asarray(start, np.float64)
        if start.shape != (self.template.num_vertices, 3):
            raise ValueError(f"start shape must be ({self.template.num_vertices}, 3) for this template, got {start.shape}")
        args = (self.template, self.material, self.sim_cfg, start)
        if self._pool is None:
            return _simulate(*args, count, self.params, seed, rounds, self.device, scale)
        sizes = [len(c) for c in np.array_split(np.arange(count), self.params.workers) if len(c)]
        futures = [
            self._pool.submit(_simulate, *args, n, self.params, seed * 1000 + i, rounds, self.device, scale) for i, n in enumerate(sizes)
        ]
        parts = [f.result() for f in futures]
        most = max(p.controls.shape[1] for p in parts)
        pad = [np.pad(p.controls, ((0, 0), (0, most - p.controls.shape[1]), (0, 0)), constant_values=np.nan) for p in parts]
        return Shapes(np.concatenate([p.positions for p in parts]), np.concatenate(pad))


def jittered_camera(cam: PinholeCamera, target: np.ndarray, shift: float, tilt: float, rng: np.random.Generator) -> PinholeCamera:
    """The camera moved by up to ``shift`` (m) and turned to look near ``target`` (tilted by up to ``tilt`` rad)."""
    eye = cam.pose[:3, 3] + rng.uniform(-shift, shift, 3)
    dist = np.linalg.norm(target - eye)
    aim = target + rng.normal(0.0, tilt, 3) * dist * [1, 1, 0]
    up = -cam.pose[:3, 1]  # image up = -y of the optical frame
    return cam.with_pose(look_at(eye, aim, up))


def hide_span(points: np.ndarray, colours: np.ndarray, verts: np.ndarray, u: np.ndarray, length: tuple[float, float],
              keep_at_least: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Cut one span of the cloth along u from a rendered cloud, as a hand or an upper layer hides it.

    The span's length is drawn from ``length`` (shares of u) and its start so that it may run off
    either end (a hidden tip) or lie inside. Why: a net trained on whole ties places keypoints by
    the cloth's visible extent, and the demonstrator's hand hides the narrow end. Measured on
    Table 3's frame-20 detector (a clean render of the true shape, docs/keypoints.md): with the
    tie whole every keypoint is within 2 cm; with u > 0.85 cut away keypoints 1-4 slide 3, 7,
    11 and 19 cm towards the wide tip. The labels stay those of the whole mesh. Training with
    it did not help (``hide_share`` 1.0 on frame 20's retrain: its demo cloud 0.0369 -> 0.0398 m),
    so it is off by default; the ruler decoding (:mod:`tiebot.perception.keypoint_ruler`) is
    what fixed the slide. Each call builds its own k-d tree of ``verts`` (one per view).

    Args:
        points, colours: (N, 3) the cloud, m, and its RGB.
        verts: (V, 3) m, the rendered mesh; ``u``: (V,) its material coordinate along the tie.
        length: the span's (low, high) share of the tie's length.
        keep_at_least: a cut that would leave fewer points is not made.
        rng: the draw.
    """
    span = rng.uniform(*length)
    start = rng.uniform(-0.5 * span, 1.0 - 0.5 * span)
    pu = u[cKDTree(verts).query(points)[1]]
    keep = (pu < start) | (pu > start + span)
    if keep.sum() < keep_at_least:
        return points, colours
    return points[keep], colours[keep]


def render_clouds(tpl: ClothTemplate, shapes: Shapes, cam: PinholeCamera, params: KeypointDataParams, points: int,
                  render_cfg: RenderConfig, seed: int, progress=None, hand: HandConfig | None = None,
                  hand_points: int = 0) -> CloudSet:
    """Render every shape ``params.views`` times and label ``points`` points of each cloud.

    With ``hand`` (``keypoints.net.hand``), the rendered hand's points join each cloud, found by
    the rule that finds them in the demo's frames (:func:`tiebot.perception.hand.hand_pixels`)
    and flagged in :attr:`CloudSet.hand`; each is labelled as the cloth surface nearest it, the
    cloth it holds. With ``hand_points`` too, that many hand points are sampled on top of the
    ``points`` of cloth (:func:`tiebot.perception.keypoints.sample_cloth_and_hand`).

    A share ``params.side_swap`` of the views shows the shape with its sides swapped (the tie
    turned over about its midline): without them, data near a mostly front-up tie teaches the
    net that z points down, whatever the colour it sees (measured: 160° errors where the back
    shows). Clouds are farthest-point sampled, as the detector samples them.
    """
    from tiebot.render.rgbd import ClothMesh, Occluder, Renderer  # PyBullet: only where clouds are rendered

    if hand_points and hand is None:
        raise ValueError(f"hand_points ({hand_points}) samples the hand's points: it needs hand (keypoints.net.hand)")
    rng = np.random.default_rng(seed)
    aspect = float(np.ptp(tpl.vertices[:, 0]) / np.ptp(tpl.vertices[:, 1]))
    out: dict[str, list] = {k: [] for k in ("points", "colours", "prob", "z", "x", "poses", "hand")}
    with Renderer(render_cfg, seed=seed) as renderer:
        for s, verts in enumerate(shapes.positions.astype(np.float64)):
            poses = keypoint_poses(verts, tpl.faces, tpl.uv, tpl.keypoints)
            cloth = ClothMesh(verts, tpl.faces, tpl.uv, aspect)
            # The same surface with the other side up: the tie turned over about its midline
            # (its outline is symmetric in v), so front and back swap and v mirrors.
            swapped_sides = ClothMesh(verts, tpl.faces[:, ::-1], tpl.uv * [1.0, -1.0] + [0.0, 1.0], aspect)
            controls = shapes.controls[s][np.isfinite(shapes.controls[s]).all(axis=1)]
            clouds = []
            for _ in range(params.views):
                view_cam = jittered_camera(cam, verts.mean(axis=0), params.camera_shift, params.camera_tilt, rng)
                swapped = bool(rng.random() < params.side_swap)
                drawn = [swapped_sides if swapped else cloth]
                # The demonstrator's hand, drawn as the demo draws it, holds every control: it hides
                # what lies under it *and* whatever it hides of a lifted part from this camera. A
                # cylindrical hole of its size (before) left the demo's clouds unlike any training
                # cloud (docs/keypoints.md: Table 3 frame 58, hole 0.069 m; hands 0.032-0.064 m
                # with 16 shapes, 0.032 m with 48).
                hands = []
                if len(controls) and rng.random() < params.occlude_share:
                    hands = [Occluder(tuple(c), params.occluder, float(rng.uniform(-np.pi, np.pi))) for c in controls]
                view = renderer.render(view_cam, drawn, hands)
                if hands and view.cloth_mask.sum() < points // 4:
                    view = renderer.render(view_cam, drawn)  # the hands hid nearly all of it: no use
                depth = view.depth + rng.normal(0.0, params.depth_noise, view.depth.shape).astype(np.float32)
                pts, rc = view_cam.backproject(depth, view.cloth_mask)
                col = view.color[rc[:, 0], rc[:, 1]].astype(np.float32) / 255.0
                if params.hide_share and rng.random() < params.hide_share:
                    pts, col = hide_span(pts, col, verts, tpl.uv[:, 0], params.hide_length, points, rng)
                if len(pts) < 16:
                    continue
                flag = np.zeros(len(pts), np.float32)
                if hand is not None:
                    hp, hrc = hand_pixels(view_cam, depth, view.cloth_mask, pts, hand)
                    pts = np.concatenate([pts, hp])
                    col = np.concatenate([col, view.color[hrc[:, 0], hrc[:, 1]].astype(np.float32) / 255.0])
                    flag = np.r_[flag, np.ones(len(hp), np.float32)]
                pick = sample_cloth_and_hand(pts, flag > 0, points, hand_points, rng, random_start=True)
                clouds.append((pts[pick], col[pick], swapped, flag[pick]))
            if clouds:
                # One labelling per shape: geodesics, the closest-point scene and the axes once.
                pts = np.concatenate([c[0] for c in clouds])
                prob, z, x = point_labels(verts, tpl.faces, tpl.uv, tpl.keypoints, pts, params.sigma)
                for i, (p, col, swapped, flag) in enumerate(clouds):
                    rows = slice(i * len(p), (i + 1) * len(p))
                    # The turned-over material: z (front to back) and y flip, x (along u) stays.
                    sign = -1.0 if swapped else 1.0
                    view_poses = poses * ([1.0, sign, sign, 1.0] if swapped else 1.0)
                    for k, v in zip(out, (p, col, prob[rows], sign * z[rows], x[rows], view_poses, flag)):
                        out[k].append(np.asarray(v, np.float32))
            if progress is not None:
                progress.update(1)
    arrays = {k: np.stack(v) for k, v in out.items()}
    if hand is None:
        arrays["hand"] = None
    return CloudSet(**arrays)
