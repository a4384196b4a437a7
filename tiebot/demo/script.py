"""Scripted demonstrations: phases of one- or two-handed grasp-and-move actions.

A :class:`Phase` names the vertices that each hand grasps and the waypoints it moves
through. Waypoints are either absolute (``To``), relative to where the hand is (``By``),
or a turn of the grasped region (``Turn``). After the last waypoint the hands let go and
the cloth settles. :func:`perform` plays phases on a :class:`~tiebot.cloth.sim.ClothSim`
and keeps a :class:`Trajectory`: vertex positions and hand positions at fixed intervals.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import logging

import numpy as np
from tqdm import tqdm

from tiebot.cloth.sim import ClothSim, Pose

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class To:
    """Move the grasp centre to (x, y, z), m, world frame."""

    x: float
    y: float
    z: float


@dataclass(frozen=True)
class By:
    """Move the grasp centre by (dx, dy, dz), m."""

    dx: float = 0.0
    dy: float = 0.0
    dz: float = 0.0


@dataclass(frozen=True)
class Turn:
    """Turn the grasped region to ``angle`` (rad) about world ``axis`` (relative to its grasped
    orientation), optionally moving by (dx, dy, dz) at the same time."""

    axis: tuple[float, float, float]
    angle: float
    dx: float = 0.0
    dy: float = 0.0
    dz: float = 0.0


Waypoint = To | By | Turn


@dataclass(frozen=True)
class Hand:
    """One hand: the region it grasps (template vertex indices) and its waypoints."""

    region: tuple[int, ...]
    waypoints: tuple[Waypoint, ...]


@dataclass(frozen=True)
class Phase:
    """Hands act together, waypoint by waypoint (each hand has as many), then let go."""

    name: str
    hands: tuple[Hand, ...]
    settle: bool = True
    release: bool = True  # False: the hands still hold when the phase (and the case) ends

    def __post_init__(self) -> None:
        counts = {len(h.waypoints) for h in self.hands}
        if len(counts) != 1:
            raise ValueError(f"phase {self.name!r}: hands have different numbers of waypoints {sorted(counts)}")


@dataclass
class Trajectory:
    """Samples of a demonstration every ``sample_every`` simulation steps.

    Attributes:
        positions: list of (V, 3) vertex positions, m.
        hands: list (per sample) of hand centres [(x, y, z), ...] held at that moment.
        phase_starts: sample index at which each phase begins.
        phase_names: the phases' names.
        steps: simulation steps per phase.
    """

    sample_every: int
    positions: list[np.ndarray] = field(default_factory=list)
    sample_steps: list[int] = field(default_factory=list)
    hands: list[list[tuple[float, float, float]]] = field(default_factory=list)
    phase_starts: list[int] = field(default_factory=list)
    phase_names: list[str] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    attempts: list[int] = field(default_factory=list)
    accepted: list[bool] = field(default_factory=list)
    max_intersections: list[int] = field(default_factory=list)

    def record(self, sim: ClothSim) -> None:
        self.positions.append(sim.positions[0].copy())
        self.sample_steps.append(sim.steps)
        self.hands.append([tuple(map(float, g.centre)) for g in sim.grasps if g.active and g.world == 0])


def _goal(sim_grasp, wp: Waypoint) -> Pose:
    c = sim_grasp.centre
    if isinstance(wp, To):
        return Pose((wp.x, wp.y, wp.z))
    if isinstance(wp, By):
        return Pose(c + [wp.dx, wp.dy, wp.dz])
    axis = np.asarray(wp.axis, dtype=np.float64)
    return Pose(c + [wp.dx, wp.dy, wp.dz], rotation=axis / np.linalg.norm(axis) * wp.angle)


@dataclass(frozen=True)
class Retry:
    """Try ``variants`` in order until one is accepted, as a demonstrator redoes a move.

    An attempt is accepted when the cloth never self-intersected during it (per the check
    given to :func:`perform`) and ``accept(positions)`` holds for the state it left. A failed
    attempt is undone: the simulation state and the samples return to where they were.
    If no variant is accepted, the last attempt is kept and flagged in the trajectory.
    """

    name: str
    variants: tuple
    accept: Callable[[np.ndarray], bool]


PhaseSpec = Phase | Retry | Callable[[np.ndarray], Phase]


def perform(
    sim: ClothSim,
    phases: list[PhaseSpec],
    sample_every: int,
    progress: str | None = None,
    check: Callable[[ClothSim], int] | None = None,
) -> Trajectory:
    """Play ``phases`` on world 0 of ``sim``, sampling every ``sample_every`` steps.

    A phase may be given as a function of the current vertex positions (V, 3) that returns
    the :class:`Phase` (later phases of a knot grasp where earlier ones left the cloth), or
    as a :class:`Retry`. ``check(sim)`` is called after every step and returns the number of
    self-intersections it found (0 when it did not look); each phase keeps the maximum.
    """
    import time

    traj = Trajectory(sample_every)
    traj.record(sim)
    worst = [0]

    def observe(s: ClothSim) -> None:
        if check is not None:
            worst[0] = max(worst[0], check(s))
        if s.steps % sample_every == 0:
            traj.record(s)

    def play(phase: Phase) -> None:
        grasps = [sim.grasp(h.region) for h in phase.hands]
        for k in range(len(phase.hands[0].waypoints)):
            goals = [_goal(g, h.waypoints[k]) for g, h in zip(grasps, phase.hands)]
            sim.move(grasps, goals, observer=observe)
        if phase.release:
            for g in grasps:
                sim.release(g)
        if phase.settle:
            sim.settle(observer=observe)

    for spec in tqdm(phases, desc=progress or "phases", disable=progress is None, leave=False):
        t0, s0 = time.perf_counter(), sim.steps
        start = len(traj.positions) - 1
        variants = spec.variants if isinstance(spec, Retry) else (spec,)
        snapshot = (sim.positions[0].copy(), sim.velocities[0].copy(), sim.steps)
        for attempt, variant in enumerate(variants, start=1):
            if attempt > 1:  # undo the failed attempt
                sim.set_state(snapshot[0], snapshot[1])
                sim.steps = snapshot[2]
                del traj.positions[start + 1 :], traj.hands[start + 1 :], traj.sample_steps[start + 1 :]
            worst[0] = 0
            try:
                phase = variant if isinstance(variant, Phase) else variant(sim.positions[0])
            except RuntimeError as exc:  # the variant cannot be made from this state
                log.warning("phase %s, attempt %d: %s", getattr(spec, "name", "?"), attempt, exc)
                phase, ok = None, False
                continue
            play(phase)
            ok = worst[0] == 0 and (not isinstance(spec, Retry) or spec.accept(sim.positions[0]))
            if ok:
                break
        if traj.sample_steps[-1] != sim.steps:
            traj.record(sim)  # every phase ends on a sample: its final, settled state
        traj.phase_starts.append(start)
        name = spec.name if isinstance(spec, Retry | Phase) else (phase.name if phase is not None else getattr(spec, "__name__", "phase"))
        traj.phase_names.append(name)
        if phase is None:
            log.warning("phase %s: no variant could be played; the cloth is left as it was", name)
        traj.attempts.append(attempt)
        traj.accepted.append(bool(ok))
        traj.max_intersections.append(worst[0])
        traj.steps.append(sim.steps - s0)
        traj.seconds.append(time.perf_counter() - t0)
    return traj
