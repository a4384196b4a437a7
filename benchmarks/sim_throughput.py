"""Simulator throughput: steps/s and vertex-steps/s of ClothSim, single and batched worlds.

    python benchmarks/sim_throughput.py [--device cpu|cuda] [--worlds 1 8 64] [--seconds 3]

Each configuration lifts and carries one grasped region per world (the demo's kind of
motion) and times steps after a warm-up; the figure is the median over timing blocks.
Prints a Markdown table and writes it to reports/benchmarks/sim_<device>.md; the batched /
single ratio is measured in the same run. reports/benchmarks.md gathers these tables and the
demo's phase times (python benchmarks/sim_throughput.py --collect).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from tiebot.cloth.sim import ClothSim, Pose
from tiebot.cloth.template import make_tie
from tiebot.config import Config, TieConfig
from tiebot.io.atomic import write_text

RESOLUTIONS = {"demo tie 71x5": TieConfig(rows=71, cols=5), "paper tie 157x9": TieConfig(rows=157, cols=9)}


def measure(tpl, cfg: Config, worlds: int, self_contact: bool, device: str, seconds: float) -> float:
    sim = ClothSim(tpl, cfg.tie_material, cfg.sim, num_worlds=worlds, device=device, self_contact=self_contact)
    region = tpl.grasp_rows(int(tpl.candidates[30]))
    grasps = [sim.grasp(region, world=w) for w in range(worlds)]
    sim.step(3)  # warm-up: kernel loading, first BVH
    rates = []
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end or len(rates) < 3:
        for g in grasps:
            g.centre = g.centre + [0.0, 0.002, 0.001]  # a slow lift-and-carry
        if device == "cuda":
            import warp as wp

            wp.synchronize()
        t0 = time.perf_counter()
        n = 5
        sim.step(n)
        if device == "cuda":
            import warp as wp

            wp.synchronize()
        rates.append(n / (time.perf_counter() - t0))
    return float(np.median(rates))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--worlds", type=int, nargs="*", default=[1, 8, 64])
    ap.add_argument("--seconds", type=float, default=3.0, help="timing per configuration (at least 3 blocks of 5 steps)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--collect", action="store_true", help="only gather reports/benchmarks/*.md and demo phase times")
    args = ap.parse_args()
    if args.collect:
        collect()
        return
    cfg = Config()
    rows = []
    for label, tc in RESOLUTIONS.items():
        tpl = make_tie(tc)
        for contact in (True, False):
            single = None
            for w in args.worlds:
                r = measure(tpl, cfg, w, contact, args.device, args.seconds)
                single = r if w == 1 else single
                rows.append((label, tpl.num_vertices, "on" if contact else "off", w, r, r * w, r * w * tpl.num_vertices, (r * w) / single if single else float("nan")))
                print(rows[-1], flush=True)
    lines = [
        f"# Simulator throughput on {args.device} ({platform.machine()}, {platform.python_version()})",
        "",
        f"SolverVBD, dt = {cfg.sim.dt:.5f} s, {cfg.sim.iterations} iterations, self-contact margin "
        f"{cfg.sim.self_contact_margin} m + gap {cfg.sim.self_contact_gap} m, filter {cfg.sim.contact_filter_rings} ring; "
        f"one grasped region moving per world; median over blocks of 5 steps.",
        "",
        "| cloth | vertices | self-contact | worlds | steps/s | world-steps/s | vertex-steps/s | batched / single world-steps |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, nv, c, w, r, ws, vs, ratio in rows:
        lines.append(f"| {label} | {nv} | {c} | {w} | {r:.1f} | {ws:.0f} | {vs:.3g} | {ratio:.2f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    write_text(args.out or Path(f"reports/benchmarks/sim_{args.device}.md"), text)
    collect()


def collect() -> None:
    """reports/benchmarks.md: every table in reports/benchmarks/ and the demo's phase times."""
    parts = ["# Benchmarks", "", "Tables written by `benchmarks/*.py`; see each file for how it measures.", ""]
    for p in sorted(Path("reports/benchmarks").glob("*.md")):
        parts += [p.read_text().replace("\n# ", "\n## ").replace("# ", "## ", 1), ""]
    demo = Path("reports/metrics/demo.json")
    if demo.exists():
        m = json.loads(demo.read_text())
        parts += ["## Demo phases (stage `demo`, wall time of simulation per phase)", "", "| case | phase | steps | wall s |", "|---|---|---|---|"]
        for case, v in m.items():
            if case.startswith("_"):
                continue
            for name, steps, secs in zip(v["phase_names"], v["phase_steps"], v["phase_wall_s"]):
                parts.append(f"| {case} | {name} | {steps} | {secs} |")
        parts += ["", f"Whole stage (parallel simulation, then rendering): {m.get('_total_wall_s')} s.", ""]
    write_text(Path("reports/benchmarks.md"), "\n".join(parts))


if __name__ == "__main__":
    main()
