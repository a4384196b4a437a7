"""Simulator steps per second: ``ClothSim.step`` (Warp launches from Python every step) against
the same steps replayed from a captured Warp graph (``wp.ScopedCapture``, as Newton's cloth
examples do), on one device.

    python benchmarks/sim_graph.py --device cuda [--steps 300] [--worlds 1]

Why: a profile of HFM on an H200 (docs/real2sim.md, "Seconds per frame") spent 64 % of its
time in Warp's Python-side launch code (≈ 23 kernels per VBD iteration, 10 iterations per
step, for a tie of 395 vertices), so CUDA was only 2x the host CPU. A graph launches a whole
chunk of steps at once: one step (two graphs, one per parity of the two states' roles: what
``ClothSim.step`` could use without changing a result, since ``settle`` checks the speed every
step) and ``sim.bvh_rebuild_interval`` steps; the BVH is rebuilt every that many steps, as
``ClothSim.step`` does. The tie is dropped from 5 cm with its narrow tip pinned, so contact and
the pin kernel are both exercised. Prints a table and writes
reports/benchmarks/sim_graph_<device>.md. Not a test: numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
import warp as wp

from tiebot.cloth.sim import ClothSim
from tiebot.cloth.template import make_tie
from tiebot.config import Config, load
from tiebot.io.atomic import write_text


def _drop(sim: ClothSim, tpl, lift: float = 0.05) -> None:
    """Put the tie ``lift`` m above the table at rest, the step counter at zero."""
    sim.set_positions(tpl.vertices + [0.0, 0.0, sim.cfg.particle_radius + lift])
    sim.steps = 0


def _graph_rate(sim: ClothSim, tpl, tip: np.ndarray, chunk: int, n: int, plain: np.ndarray, plain_s: float):
    """World-steps/s replaying ``n`` steps from graphs of ``chunk`` steps (two graphs, one per
    parity of the states' roles, when ``chunk`` is odd), and a note; ``(None, why)`` if the
    capture fails. The pin targets sit in a preallocated array (a graph keeps its arguments)."""
    for g in list(sim.grasps):
        sim.release(g)
    _drop(sim, tpl)
    idx = wp.array(tip.astype(np.int32), dtype=wp.int32, device=sim.device)
    tgt = wp.array(sim.positions[0][tip].astype(np.float32), dtype=wp.vec3, device=sim.device)
    sim.grasp(tip)  # flags the tip kinematic, as in the plain run

    def steps():
        for _ in range(chunk):
            wp.launch(sim._pin, dim=len(tip), inputs=[idx, tgt, 1.0 / sim.cfg.dt],
                      outputs=[sim.state_0.particle_q, sim.state_1.particle_q, sim.state_0.particle_qd, sim.state_1.particle_qd],
                      device=sim.device)
            sim.state_0.clear_forces()
            sim.solver.step(sim.state_0, sim.state_1, sim.control, None, sim.cfg.dt)
            sim.state_0, sim.state_1 = sim.state_1, sim.state_0

    graphs = []
    try:
        for _ in range(1 if chunk % 2 == 0 else 2):
            with wp.ScopedCapture(device=sim.device) as cap:
                steps()
            graphs.append(cap.graph)
    except Exception as e:  # noqa: BLE001 - a device whose capture fails is a result to report
        return None, f"graph of {chunk}: capture failed: {type(e).__name__}: {e}"
    _drop(sim, tpl)  # start the replay from the plain run's state
    rebuild = sim.cfg.bvh_rebuild_interval
    wp.synchronize()
    t0 = time.perf_counter()
    for k in range(n // chunk):
        wp.capture_launch(graphs[k % len(graphs)])
        if ((k + 1) * chunk) % rebuild == 0:
            sim.solver.rebuild_bvh(sim.state_0)
    wp.synchronize()
    graph_s = time.perf_counter() - t0
    diff = float(np.abs(sim.positions - plain).max())
    return n / graph_s, f"{plain_s / graph_s:.2f}x the plain run; max |Δ position| against it {diff:.2e} m"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--worlds", type=int, default=1)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    cfg = load("params.yaml") if Path("params.yaml").is_file() else Config()
    tpl = make_tie(cfg.template.tie)
    sim = ClothSim(tpl, cfg.tie_material, cfg.sim, num_worlds=args.worlds, device=args.device)
    chunk = cfg.sim.bvh_rebuild_interval  # whole chunks between BVH rebuilds, as ClothSim.step
    n = args.steps - args.steps % chunk
    tip = np.nonzero(tpl.uv[:, 0] > 0.97)[0]

    # Plain stepping (what the pipeline runs), after a warm-up that compiles the kernels.
    _drop(sim, tpl)
    sim.step(chunk)
    _drop(sim, tpl)
    g = sim.grasp(tip)
    wp.synchronize()
    t0 = time.perf_counter()
    sim.step(n)
    wp.synchronize()
    plain_s = time.perf_counter() - t0
    plain = sim.positions.copy()
    sim.release(g)

    rows = [("ClothSim.step", args.device, n / plain_s, "")]
    notes = []
    for chunk_n in (1, chunk):
        rate, note = _graph_rate(sim, tpl, tip, chunk_n, n, plain, plain_s)
        if rate is None:
            notes.append(note)
        else:
            rows.append((f"graph of {chunk_n} step{'s' if chunk_n > 1 else ''}", args.device, rate, note))
    lines = [f"# Simulator steps per second, plain against a captured graph: tie of {tpl.num_vertices} vertices, "
             f"{args.worlds} world(s), {n} steps, device {args.device}", "",
             f"{platform.node()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores, simulator on "
             f"{wp.get_device(args.device).name}. Generated by benchmarks/sim_graph.py.", "",
             "| stepping | device | world-steps/s | note |", "|---|---|---|---|"]
    lines += [f"| {name} | {dev} | {args.worlds * rate:.0f} | {nt} |" for name, dev, rate, nt in rows]
    lines += [""] + notes if notes else []
    text = "\n".join(lines) + "\n"
    print(text)
    write_text(args.out or Path(f"reports/benchmarks/sim_graph_{args.device}.md"), text)


if __name__ == "__main__":
    main()
