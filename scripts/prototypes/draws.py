"""PROTOTYPE (not used by the pipeline): Table 2's spread over draws. Replays segments of
methods from their stored starts with 0.1 mm of Gaussian noise on the start mesh
(``replay_segment.py --variant perturb``), one process per draw, and prints each segment's
stored error, the draws, their mean and range (m).

    python scripts/prototypes/draws.py flip-0 fold-0 --methods ours no_kp --seeds 1 2 3 [--jobs 2]

A chained knot needs each draw to start from its own previous segment; this script does not
chain (the knot's band was measured chained in docs/real2sim.md). Measured 2026-12-16 on the
2-core box: see docs/real2sim.md, "Single draws do not rank the methods on the short cases".
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

RESULT = re.compile(r"RESULT (\S+) (\S+) variant=perturb: error mean ([0-9.]+) m \(stored ([0-9.]+);")


def replay(key: str, method: str, seed: int, noise: float) -> tuple[str, str, int, float, float]:
    """One perturbed replay: (segment, method, seed, error mean, stored error mean), m."""
    cmd = [sys.executable, str(Path(__file__).with_name("replay_segment.py")), key, "--method", method,
           "--variant", "perturb", "--noise", str(noise), "--noise-seed", str(seed)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    m = RESULT.search(out.stdout)
    if out.returncode or m is None:
        raise RuntimeError(f"{' '.join(cmd)} failed (exit {out.returncode}):\n{out.stderr[-2000:]}")
    return key, method, seed, float(m.group(3)), float(m.group(4))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("segments", nargs="+")
    ap.add_argument("--methods", nargs="+", default=["ours", "no_kp"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--noise", type=float, default=1e-4, help="m, Gaussian, on every start vertex")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    jobs = [(k, m, s) for k in a.segments for m in a.methods for s in a.seeds]
    with ThreadPoolExecutor(a.jobs) as pool:
        rows = list(pool.map(lambda j: replay(*j, a.noise), jobs))
    print("| segment | method | stored | draws | mean of all | range |")
    print("|---|---|---|---|---|---|")
    for k in a.segments:
        for m in a.methods:
            got = [r for r in rows if r[0] == k and r[1] == m]
            stored = got[0][4]
            errs = [stored] + [r[3] for r in got]
            print(f"| {k} | {m} | {stored:.4f} | {', '.join(f'{r[3]:.4f}' for r in got)} | "
                  f"{sum(errs) / len(errs):.4f} | {min(errs):.4f}–{max(errs):.4f} |")


if __name__ == "__main__":
    main()
