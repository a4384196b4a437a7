"""ClothSim on CPU: grasp, move, rotate, release, settle, batched worlds, determinism."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tiebot.cloth.sim import ClothSim, Pose
from tiebot.cloth.template import make_tie
from tiebot.cloth.topology import count_self_intersections
from tiebot.config import Config, TieConfig


@pytest.fixture(scope="module")
def cfg():
    return Config()


@pytest.fixture(scope="module")
def tie():
    return make_tie(TieConfig(rows=40, cols=3))  # 120 vertices: fast


def _lift_and_turn(sim, tie, world=0):
    g = sim.grasp(tie.grasp_rows(int(tie.candidates[30])), world=world)
    start = g.centre.copy()
    sim.move([g], [Pose(start + [0, 0, 0.06])])
    sim.move([g], [Pose(start + [-0.1, 0.1, 0.06], rotation=[0, 0, np.pi / 3])])
    return g, start


def test_grasp_follows_its_path_and_turn(cfg, tie):
    sim = ClothSim(tie, cfg.tie_material, cfg.sim)
    g, start = _lift_and_turn(sim, tie)
    p = sim.positions[0][g.vertices]
    assert np.allclose(p.mean(axis=0), start + [-0.1, 0.1, 0.06], atol=1e-5)
    # The region moved rigidly: turned by 60° about z relative to its grasped shape.
    expected = g.centre + Rotation.from_rotvec([0, 0, np.pi / 3]).apply(g.offsets)
    assert np.allclose(p, expected, atol=1e-5)
    assert count_self_intersections(sim.positions[0], tie.faces) == 0
    sim.move([g], [Pose(g.centre - [0, 0, 0.03])])
    sim.release(g)
    n = sim.settle(max_steps=400)
    assert n < 400 and sim.mean_speed()[0] < cfg.sim.settle_speed
    q = sim.positions[0]
    assert q[:, 2].min() > 0 and q[:, 2].max() < 0.05  # back on the table, not through it
    assert count_self_intersections(q, tie.faces) == 0


def test_cpu_runs_are_bitwise_deterministic(cfg, tie):
    runs = []
    for _ in range(2):
        sim = ClothSim(tie, cfg.tie_material, cfg.sim)
        _lift_and_turn(sim, tie)
        runs.append(sim.positions)
    assert np.array_equal(runs[0], runs[1])


def test_graph_replay_equals_kernel_by_kernel(cfg, tie):
    """Captured graphs (the default) and kernel-by-kernel launches give the same bits through
    grasps that change between steps: a new grasp, two moving together, a release, settling."""
    runs = []
    for graphs in (False, True):
        sim = ClothSim(tie, cfg.tie_material, cfg.sim.model_copy(update={"graph_capture": graphs}), num_worlds=2)
        sim.step(3)
        g, start = _lift_and_turn(sim, tie, world=1)
        h = sim.grasp(tie.grasp_rows(int(tie.candidates[2])), world=1)
        sim.move([g, h], [Pose(start + [0, 0, 0.03]), Pose(h.centre + [0.02, 0, 0.01])])
        sim.release(g)
        sim.step(20)
        runs.append((sim.positions, sim.velocities, sim.steps))
    assert runs[0][2] == runs[1][2]
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    assert np.abs(runs[1][0][1] - runs[1][0][0]).max() > 0.02  # world 1 was moved, world 0 not


def test_failed_capture_falls_back_to_kernel_by_kernel(cfg, tie, monkeypatch, caplog):
    """A capture that raises (as a CUDA build that cannot capture would) warns once and steps
    kernel by kernel, giving the same bits as a simulator that never tried."""
    import tiebot.cloth.sim as sim_module

    wp, _ = sim_module._import_newton()

    class _Refuse(wp.ScopedCapture):
        def __enter__(self):
            raise RuntimeError("capture not supported here")

    runs = []
    for graphs in (False, True):
        sim = ClothSim(tie, cfg.tie_material, cfg.sim.model_copy(update={"graph_capture": graphs}))
        with monkeypatch.context() as m, caplog.at_level("WARNING", logger="tiebot.cloth.sim"):
            m.setattr(wp, "ScopedCapture", _Refuse)
            _lift_and_turn(sim, tie)
            sim.step(5)
        runs.append(sim.positions)
        if graphs:
            assert not sim._use_graphs and not sim._graphs
            warned = [r for r in caplog.records if "graph capture failed" in r.getMessage()]
            assert len(warned) == 1 and "capture not supported here" in warned[0].getMessage()
    assert np.array_equal(runs[0], runs[1])


def test_batched_worlds_are_independent(cfg, tie):
    batch = ClothSim(tie, cfg.tie_material, cfg.sim, num_worlds=3)
    grasps = [batch.grasp(tie.grasp_rows(int(tie.candidates[30])), world=w) for w in (0, 2)]  # world 1 idle
    start = grasps[0].centre.copy()
    batch.move(grasps, [Pose(start + [0, 0, 0.06])] * 2)
    batch.move(grasps, [Pose(start + [-0.1, 0.1, 0.06], rotation=[0, 0, np.pi / 3])] * 2)
    q = batch.positions
    # Identical worlds agree closely but not bitwise when another world differs (measured:
    # 4.8 mm at most, at vertices sliding on the table; see the notes on issue 3).
    assert np.abs(q[0] - q[2]).max() < 1e-2
    assert np.median(np.abs(q[0] - q[2])) < 1e-4
    assert np.abs(q[1] - (tie.vertices + [0, 0, cfg.sim.particle_radius])).max() < 1e-3
    assert q[0][:, 2].max() > 0.05


def test_set_positions_and_errors(cfg, tie):
    sim = ClothSim(tie, cfg.tie_material, cfg.sim)
    shifted = tie.vertices + [0.1, 0.0, 0.05]
    sim.set_positions(shifted)
    assert np.allclose(sim.positions[0], shifted, atol=1e-6)
    g = sim.grasp([0, 1, 2])
    with pytest.raises(ValueError, match="overlaps"):
        sim.grasp([2, 3])
    with pytest.raises(ValueError, match="grasp vertices"):
        sim.grasp([tie.num_vertices])
    with pytest.raises(ValueError, match="2 goals"):
        sim.move([g], [Pose((0, 0, 0)), Pose((0, 0, 0))])
    sim.release(g)
    with pytest.raises(ValueError, match="released"):
        sim.move([g], [Pose((0, 0, 0.1))])
