"""Intersection-free cloth on a table: a small API over NVIDIA Newton's ``SolverVBD``.

:class:`ClothSim` holds one cloth template replicated in ``num_worlds`` independent worlds
(they share nothing and do not collide), lying on a table (the plane z = 0). Grippers are
modelled as the paper does ("How to Control Tie"): a grasp pins a region — a centre vertex
and its neighbours — which then moves rigidly, translating and rotating about its centre,
while the rest of the cloth is simulated with particle self-contact.

Units are SI: metres, seconds, radians; positions are in the world frame (z up).

Example:
    >>> sim = ClothSim(tie, cfg.tie_material, cfg.sim)
    >>> g = sim.grasp(tie.grasp_region(tie.candidates[39], radius=0.015))
    >>> sim.move([g], [Pose(position=(0.2, 0.3, 0.1))])
    >>> sim.release(g); sim.settle()
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from tiebot.cloth.template import ClothTemplate
from tiebot.config import MaterialConfig, SimConfig

log = logging.getLogger(__name__)

_wp = None
_newton = None


def _import_newton():
    """Import warp and newton lazily: ``import newton`` costs seconds, and many users of
    :mod:`tiebot.cloth` never simulate."""
    global _wp, _newton
    if _newton is None:
        import warp as wp

        wp.config.quiet = True
        # Warp reports every kernel-module load at INFO level; keep its log to warnings.
        wp.config.log_level = max(getattr(wp.config, "log_level", 30), 30)
        import newton

        _wp, _newton = wp, newton
    return _wp, _newton


def resolve_device(device: str) -> str:
    """``"auto"`` → ``"cuda"`` when a CUDA device exists, else ``"cpu"``."""
    wp, _ = _import_newton()
    if device == "auto":
        return "cuda" if wp.get_cuda_device_count() > 0 else "cpu"
    if device == "cuda" and wp.get_cuda_device_count() == 0:
        raise RuntimeError("device 'cuda' was asked for, but no CUDA device is available (use 'auto' or 'cpu')")
    return device


@dataclass
class Pose:
    """Target of a grasped region: its centre's position (m, world) and rotation.

    ``rotation`` is relative to the region's orientation when it was grasped, as a rotation
    vector (axis × angle, rad); ``None`` keeps the current rotation.
    """

    position: Sequence[float]
    rotation: Sequence[float] | None = None


@dataclass
class Grasp:
    """A pinned region of one world. Create with :meth:`ClothSim.grasp`."""

    world: int
    vertices: np.ndarray
    particles: np.ndarray
    offsets: np.ndarray  # (n, 3) rest offsets from the centre at grasp time
    centre: np.ndarray  # (3,) current centre position
    rotation: Rotation = field(default_factory=Rotation.identity)
    active: bool = True

    def targets(self) -> np.ndarray:
        return self.centre + self.rotation.apply(self.offsets)


def _pin_kernel():
    wp, _ = _import_newton()

    @wp.kernel
    def pin(
        idx: wp.array(dtype=wp.int32),
        target: wp.array(dtype=wp.vec3),
        count: wp.array(dtype=wp.int32),
        inv_dt: float,
        q0: wp.array(dtype=wp.vec3),
        q1: wp.array(dtype=wp.vec3),
        qd0: wp.array(dtype=wp.vec3),
        qd1: wp.array(dtype=wp.vec3),
    ):
        # Launched over the whole capacity with the live count in an array, so that one
        # captured graph serves every grasp set.
        t = wp.tid()
        if t >= count[0]:
            return
        i = idx[t]
        v = (target[t] - q0[i]) * inv_dt
        q0[i] = target[t]
        q1[i] = target[t]
        qd0[i] = v
        qd1[i] = v

    return pin


class ClothSim:
    """A cloth template in ``num_worlds`` independent worlds on a table, simulated by VBD.

    Args:
        template: the cloth (rest shape, faces).
        material: density, stiffnesses, friction.
        sim: time step, iterations, self-contact and settling settings.
        num_worlds: identical copies simulated together (batched on the GPU).
        device: ``"cpu"``, ``"cuda"`` or ``"auto"``.
        initial: start positions, (V, 3) for every world or (num_worlds, V, 3); default: the
            template's rest shape lifted to ``particle_radius`` above the table.
        self_contact: particle self-contact (off only to measure its cost: without it the
            cloth passes through itself).

    With ``sim.graph_capture`` a step (pin, clear forces, one VBD step) is captured once per
    parity of the two states' roles into a Warp graph (``wp.ScopedCapture``, as Newton's
    examples do) and replayed from then on: Warp's per-kernel Python launch cost dominated a
    step of a small cloth (docs/real2sim.md, "Seconds per frame"). Grasps only change the
    contents of preallocated arrays, so the graphs stay valid; results are bit-identical to
    launching kernel by kernel on the CPU (tests/cloth/test_sim.py).
    """

    def __init__(
        self,
        template: ClothTemplate,
        material: MaterialConfig,
        sim: SimConfig,
        num_worlds: int = 1,
        device: str = "cpu",
        initial: np.ndarray | None = None,
        self_contact: bool = True,
    ):
        wp, newton = _import_newton()
        self.template, self.material, self.cfg = template, material, sim
        self.num_worlds = num_worlds
        self.device = resolve_device(device)
        self.nv = template.num_vertices
        rest = template.vertices + [0.0, 0.0, sim.particle_radius]
        edge_len = float(np.linalg.norm(np.diff(template.vertices[template.edges], axis=1), axis=2).mean())
        cloth = newton.ModelBuilder()
        cloth.add_cloth_mesh(
            pos=wp.vec3(0.0, 0.0, 0.0),
            rot=wp.quat_identity(),
            scale=1.0,
            vel=wp.vec3(0.0, 0.0, 0.0),
            vertices=[wp.vec3(*p) for p in rest],
            indices=template.faces.astype(np.int32).ravel().tolist(),
            density=material.density,
            tri_ke=material.tri_ke,
            tri_ka=material.tri_ka,
            tri_kd=material.tri_kd,
            # Newton's bending energy is 0.5·edge_ke·L·Δθ², so edge_ke = B / h for a bending
            # stiffness B independent of the resolution.
            edge_ke=material.bending / edge_len,
            edge_kd=material.edge_kd,
            particle_radius=sim.particle_radius,
        )
        cloth.color(include_bending=True)
        scene = newton.ModelBuilder()
        scene.replicate(cloth, num_worlds)
        scene.add_ground_plane()
        self.model = scene.finalize(device=self.device)
        self.model.soft_contact_ke = sim.table_contact_ke
        self.model.soft_contact_kd = sim.table_contact_kd
        self.model.soft_contact_mu = material.friction
        pipeline = newton.CollisionPipeline(self.model, broad_phase="nxn", soft_contact_gap=sim.particle_radius * 2)
        self.solver = newton.solvers.SolverVBD(
            self.model,
            iterations=sim.iterations,
            particle_enable_self_contact=self_contact,
            particle_self_contact_margin=sim.self_contact_margin,
            particle_self_contact_gap=sim.self_contact_gap,
            particle_topological_contact_filter_threshold=sim.contact_filter_rings,
            particle_vertex_contact_buffer_size=sim.vertex_contact_buffer,
            particle_edge_contact_buffer_size=sim.edge_contact_buffer,
            collision_pipeline=pipeline,
        )
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.control = self.model.control()
        self._flags = self.model.particle_flags.numpy()
        self._active_flag = int(newton.ParticleFlags.ACTIVE)
        self._pin = _pin_kernel()
        capacity = self.nv * num_worlds
        self._pin_idx = wp.zeros(capacity, dtype=wp.int32, device=self.device)
        self._pin_target = wp.zeros(capacity, dtype=wp.vec3, device=self.device)
        self._pin_count = wp.zeros(1, dtype=wp.int32, device=self.device)
        self._grasp_epoch = 0  # bumped by grasp() and release(): the pin set changed
        self._pinned_epoch = -1  # the epoch whose particle ids are in _pin_idx
        self._graphs: dict[int, object] = {}  # id(state_0) at capture -> its graph
        self._use_graphs = sim.graph_capture
        self.grasps: list[Grasp] = []
        self.steps = 0
        if initial is not None:
            self.set_positions(initial)

    # --- state ------------------------------------------------------------------------------

    @property
    def positions(self) -> np.ndarray:
        """(num_worlds, V, 3) vertex positions, m."""
        return self.state_0.particle_q.numpy().reshape(self.num_worlds, self.nv, 3).astype(np.float64)

    @property
    def velocities(self) -> np.ndarray:
        """(num_worlds, V, 3) vertex velocities, m/s."""
        return self.state_0.particle_qd.numpy().reshape(self.num_worlds, self.nv, 3).astype(np.float64)

    def set_positions(self, positions: np.ndarray, zero_velocity: bool = True) -> None:
        """Overwrite vertex positions, (V, 3) for all worlds or (num_worlds, V, 3)."""
        p = np.broadcast_to(np.asarray(positions, dtype=np.float32), (self.num_worlds, self.nv, 3)).reshape(-1, 3)
        for st in (self.state_0, self.state_1):
            st.particle_q.assign(p)
            if zero_velocity:
                st.particle_qd.zero_()
        self.solver.rebuild_bvh(self.state_0)

    def set_state(self, positions: np.ndarray, velocities: np.ndarray) -> None:
        """Overwrite positions and velocities (as (V, 3) or (num_worlds, V, 3)) exactly."""
        self.set_positions(positions)
        qd = np.broadcast_to(np.asarray(velocities, dtype=np.float32), (self.num_worlds, self.nv, 3)).reshape(-1, 3)
        self.state_0.particle_qd.assign(qd)
        self.state_1.particle_qd.assign(qd)

    def mean_speed(self) -> np.ndarray:
        """Mean speed (m/s) of the free vertices of each world."""
        v = np.linalg.norm(self.velocities, axis=2)
        free = (self._flags.reshape(self.num_worlds, self.nv) & self._active_flag) != 0
        return np.array([v[w][free[w]].mean() if free[w].any() else 0.0 for w in range(self.num_worlds)])

    # --- grasps -----------------------------------------------------------------------------

    def grasp(self, vertices: Sequence[int], world: int = 0, centre: Sequence[float] | None = None) -> Grasp:
        """Pin a region of world ``world`` where it is now; it moves rigidly with the grasp.

        Args:
            vertices: template vertex indices of the region (e.g. ``template.grasp_region(c)``).
            centre: the point the region turns about; default: the region's centroid.
        """
        vertices = np.unique(np.asarray(vertices, dtype=np.int64))
        if vertices.size == 0 or vertices.min() < 0 or vertices.max() >= self.nv:
            raise ValueError(f"grasp vertices must be indices in [0, {self.nv}), got {vertices.tolist()}")
        particles = vertices + world * self.nv
        taken = {int(p) for g in self.grasps if g.active for p in g.particles}
        if taken & set(particles.tolist()):
            raise ValueError("grasp overlaps a region already held")
        p = self.positions[world][vertices]
        c = p.mean(axis=0) if centre is None else np.asarray(centre, dtype=np.float64)
        g = Grasp(world, vertices, particles, p - c, c.copy())
        self._flags[particles] &= ~self._active_flag
        self.model.particle_flags.assign(self._flags)  # in place: the solver keeps this array
        self.grasps.append(g)
        self._grasp_epoch += 1
        return g

    def release(self, grasp: Grasp) -> None:
        """Let go: the region is simulated again, starting at rest."""
        if not grasp.active:
            return
        grasp.active = False
        self._flags[grasp.particles] |= self._active_flag
        self.model.particle_flags.assign(self._flags)
        qd = self.state_0.particle_qd.numpy()
        qd[grasp.particles] = 0.0
        self.state_0.particle_qd.assign(qd)
        self.state_1.particle_qd.assign(qd)
        self.grasps = [g for g in self.grasps if g.active]
        self._grasp_epoch += 1

    # --- stepping ---------------------------------------------------------------------------

    def step(self, n: int = 1, observer: Callable[[ClothSim], None] | None = None) -> None:
        """Advance ``n`` time steps; ``observer(sim)`` is called after each."""
        for _ in range(n):
            self._load_pins()
            if self._use_graphs:
                self._replay()
            else:
                self._advance()
            self.state_0, self.state_1 = self.state_1, self.state_0
            self.steps += 1
            if self.steps % self.cfg.bvh_rebuild_interval == 0:
                self.solver.rebuild_bvh(self.state_0)
            if observer is not None:
                observer(self)

    def _load_pins(self) -> None:
        """Copy the active grasps' particles (when they changed) and this step's targets into
        the pin arrays."""
        held = [g for g in self.grasps if g.active]
        n = sum(len(g.particles) for g in held)
        if self._pinned_epoch != self._grasp_epoch:
            self._pin_count.assign(np.array([n], dtype=np.int32))
            if n:
                self._pin_idx[:n].assign(np.concatenate([g.particles for g in held]).astype(np.int32))
            self._pinned_epoch = self._grasp_epoch
        if n:
            tgt = np.concatenate([g.targets() for g in held]).astype(np.float32)
            self._pin_target[:n].assign(tgt)

    def _advance(self) -> None:
        """One step from state_0 into state_1: pin the grasped particles, clear forces, VBD."""
        wp, _ = _import_newton()
        wp.launch(
            self._pin,
            dim=self._pin_idx.shape[0],
            inputs=[self._pin_idx, self._pin_target, self._pin_count, 1.0 / self.cfg.dt],
            outputs=[self.state_0.particle_q, self.state_1.particle_q, self.state_0.particle_qd, self.state_1.particle_qd],
            device=self.device,
        )
        self.state_0.clear_forces()
        self.solver.step(self.state_0, self.state_1, self.control, None, self.cfg.dt)

    def _replay(self) -> None:
        """:meth:`_advance` from this parity's captured graph, capturing it the first time.

        A capture that fails (a CUDA driver or Warp build that cannot capture the solver's
        kernels) falls back to launching kernel by kernel for the rest of this simulator's
        life, with a warning: a capture only records, so nothing ran and the step is redone.
        """
        wp, _ = _import_newton()
        graph = self._graphs.get(id(self.state_0))
        if graph is not None:
            wp.capture_launch(graph)
            return
        try:
            with wp.ScopedCapture(device=self.device) as capture:
                self._advance()
        except Exception as err:  # noqa: BLE001 -- any capture failure has the same remedy
            log.warning("Warp graph capture failed on %s (%s: %s); stepping kernel by kernel", self.device, type(err).__name__, err)
            self._use_graphs = False
            self._graphs.clear()
            self._advance()
            return
        self._graphs[id(self.state_0)] = capture.graph
        # A capture only records (on the CPU too, measured with Warp 1.19): run it now.
        wp.capture_launch(capture.graph)

    def move(
        self,
        grasps: Sequence[Grasp],
        goals: Sequence[Pose],
        observer: Callable[[ClothSim], None] | None = None,
        speed: float | None = None,
    ) -> int:
        """Move grasped regions together, in a straight line and a uniform turn, to ``goals``.

        All grasps start and arrive together; the duration is set by the one with the longest
        way at ``sim.max_speed`` / ``sim.max_angular_speed`` (or ``speed``, m/s).

        Returns:
            The number of steps taken.
        """
        if len(grasps) != len(goals):
            raise ValueError(f"{len(grasps)} grasps but {len(goals)} goals")
        v = speed or self.cfg.max_speed
        plans, duration = [], 0.0
        for g, goal in zip(grasps, goals):
            if not g.active:
                raise ValueError("cannot move a released grasp")
            p1 = np.asarray(goal.position, dtype=np.float64)
            r1 = g.rotation if goal.rotation is None else Rotation.from_rotvec(goal.rotation)
            angle = (r1 * g.rotation.inv()).magnitude()
            duration = max(duration, np.linalg.norm(p1 - g.centre) / v, angle / self.cfg.max_angular_speed)
            plans.append((g, g.centre.copy(), p1, Slerp([0.0, 1.0], Rotation.concatenate([g.rotation, r1]))))
        n = max(1, int(np.ceil(duration / self.cfg.dt)))
        # Smooth start and stop (cosine ramp) keep the quasi-static moves quasi-static. The
        # whole path is computed up front: one Slerp call per grasp, not one per grasp per step.
        s = 0.5 - 0.5 * np.cos(np.pi * np.arange(1, n + 1) / n)
        paths = [(g, p0 + s[:, None] * (p1 - p0), slerp(s)) for g, p0, p1, slerp in plans]
        for k in range(n):
            for g, centres, turns in paths:
                g.centre = centres[k]
                g.rotation = turns[k]
            self.step(1, observer)
        return n

    def settle(self, max_steps: int | None = None, speed: float | None = None, observer=None) -> int:
        """Step until every world's mean free-vertex speed is below ``speed`` (m/s).

        Returns:
            The number of steps taken (``max_steps`` if it did not settle).
        """
        budget = max_steps or self.cfg.settle_max_steps
        tol = speed or self.cfg.settle_speed
        for k in range(1, budget + 1):
            self.step(1, observer)
            if k >= 5 and (self.mean_speed() < tol).all():
                return k
        log.debug("settle: step budget %d exhausted (mean speed %s)", budget, self.mean_speed())
        return budget
