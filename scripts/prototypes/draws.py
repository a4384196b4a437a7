"""PROTOTYPE (not used by the pipeline): Table 2's spread over draws. Replays segments of
methods with 0.1 mm of Gaussian noise on the start mesh (``replay_segment.py --perturb``), one
process per draw, and prints each segment's stored error, the draws, their mean and range (m).

    python scripts/prototypes/draws.py flip-0 fold-0 --methods ours no_kp --seeds 1 2 3 [--jobs 2]

``--chain``: the segments are one chain, each started from the draw's own previous segment
(``--save`` / ``--start``), the first from the stored start, perturbed unless the seed is 0. The
table then gives, per method, each draw's mean over the chain's frames and over the whole case
(the stored run's frames before the chain included), their median and range, and the Gauss-code
share; ``--replay`` passes more arguments to every replay (a variant, say):

    python scripts/prototypes/draws.py knot-2 knot-3 knot-4 knot-5 --chain --methods ours no_kp \\
        --seeds 0 1 2 --work /tmp/draws [--replay "--variant hand_rows"]

Measured 2026-12-16 (not chained) on the 2-core box: see docs/real2sim.md, "Single draws do not
rank the methods on the short cases"; chained, 2026-12-20: docs/real2sim.md, "One knot run is one
draw".
"""

from __future__ import annotations

import argparse
import re
import shlex
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

RESULT = re.compile(r"RESULT (\S+) (\S+) variant=\S+(?: --set \S+)*: error mean ([0-9.]+) m \(stored ([0-9.]+);")
REPLAY = Path(__file__).with_name("replay_segment.py")


def _run(cmd: list[str]) -> tuple[float, float]:
    """Run one replay; its (error mean, stored error mean), m."""
    out = subprocess.run(cmd, capture_output=True, text=True)
    m = RESULT.search(out.stdout)
    if out.returncode or m is None:
        raise RuntimeError(f"{' '.join(cmd)} failed (exit {out.returncode}):\n{out.stderr[-2000:]}")
    return float(m.group(3)), float(m.group(4))


def replay(key: str, method: str, seed: int, noise: float, extra: list[str]) -> tuple[str, str, int, float, float]:
    """One perturbed replay from the stored start: (segment, method, seed, error mean, stored error mean), m."""
    cmd = [sys.executable, str(REPLAY), key, "--method", method, "--perturb", "--noise", str(noise),
           "--noise-seed", str(seed), *extra]
    return (key, method, seed, *_run(cmd))


def chain(keys: list[str], method: str, seed: int, noise: float, work: Path, extra: list[str]) -> tuple[str, int, Path]:
    """One draw of a chain of segments; each segment's frames.csv lands in ``work/METHOD-sSEED/KEY``."""
    base = work / f"{method}-s{seed}"
    for i, key in enumerate(keys):
        cmd = [sys.executable, str(REPLAY), key, "--method", method, "--save", str(base / key), "--log", str(base / "log.txt"), *extra]
        if i:
            cmd += ["--start", str(base / keys[i - 1])]
        elif seed:
            cmd += ["--perturb", "--noise", str(noise), "--noise-seed", str(seed)]
        _run(cmd)
        print(f"{method} seed {seed}: {key} done", flush=True)
    return method, seed, base


def chain_table(keys: list[str], methods: list[str], seeds: list[int], done: list[tuple[str, int, Path]]) -> list[str]:
    """Markdown rows: per method, each draw's chain mean, whole-case mean and Gauss share."""
    import pandas as pd

    stored = pd.read_csv("reports/table2/frames.csv")
    stored = stored[stored.case == keys[0].rsplit("-", 1)[0]]  # segment keys are CASE-INDEX
    first = None
    lines = ["| method | draws: chain mean (seeds " + ", ".join(map(str, seeds)) + ") | median | range | whole case, median (range) "
             "| Gauss %, median (range) | stored chain mean |", "|---|---|---|---|---|---|---|"]
    for m in methods:
        chain_m, whole, gauss = [], [], []
        for _, s, base in sorted((d for d in done if d[0] == m), key=lambda d: d[1]):
            f = pd.concat([pd.read_csv(base / k / "frames.csv") for k in keys])
            first = int(f.frame.min())
            case = stored[(stored.method == m) & (stored.frame < first)]
            chain_m.append(f.error_m.mean())
            whole.append(pd.concat([case.error_m, f.error_m]).mean())
            gauss.append(100 * pd.concat([case.gauss_ok.astype(bool), f.gauss_ok.astype(bool)]).mean())
        ref = stored[(stored.method == m) & (stored.frame >= first)].error_m.mean()
        lines.append(f"| {m} | {', '.join(f'{x:.4f}' for x in chain_m)} | {statistics.median(chain_m):.4f} | "
                     f"{min(chain_m):.4f}–{max(chain_m):.4f} | {statistics.median(whole):.4f} ({min(whole):.4f}–{max(whole):.4f}) | "
                     f"{statistics.median(gauss):.0f} ({min(gauss):.0f}–{max(gauss):.0f}) | {ref:.4f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("segments", nargs="+")
    ap.add_argument("--methods", nargs="+", default=["ours", "no_kp"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--noise", type=float, default=1e-4, help="m, Gaussian, on every start vertex")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--chain", action="store_true", help="the segments are one chain (in the order given)")
    ap.add_argument("--work", type=Path, default=None, help="--chain: where each draw's segments are saved (default: a temporary folder)")
    ap.add_argument("--replay", default="", help="more arguments for every replay_segment.py call, e.g. '--variant hand_rows'")
    a = ap.parse_args()
    extra = shlex.split(a.replay)
    if a.chain:
        work = a.work or Path(tempfile.mkdtemp(prefix="draws-"))
        jobs = [(m, s) for m in a.methods for s in a.seeds]
        with ThreadPoolExecutor(a.jobs) as pool:
            done = list(pool.map(lambda j: chain(a.segments, j[0], j[1], a.noise, work, extra), jobs))
        print(f"chain {' -> '.join(a.segments)}, saved under {work}; seed 0 is the stored start, unperturbed")
        print("\n".join(chain_table(a.segments, a.methods, a.seeds, done)))
        return
    jobs = [(k, m, s) for k in a.segments for m in a.methods for s in a.seeds]
    with ThreadPoolExecutor(a.jobs) as pool:
        rows = list(pool.map(lambda j: replay(*j, a.noise, extra), jobs))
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
