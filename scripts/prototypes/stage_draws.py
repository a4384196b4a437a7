"""PROTOTYPE (not used by the pipeline): paired draws of a params change, retrains included.

`draws.py` replays segments without the detector retrains; this runs the stage itself,
`tiebot mesh_sequence`, once per seed and arm, on copies of params.yaml that differ from the
committed one only in ``seed``, ``mesh_sequence.methods`` (one method) and the arm's own
``--set`` / ``--base-set`` items. Each draw chains the given segments (in order), starting
from the committed earlier segments and alignment (``data/mesh/<case>``, copied). The seed
moves the retrains' shapes, views and batches and the Chamfer samples.

    python scripts/prototypes/stage_draws.py knot-3 knot-4 knot-5 --seeds 1 2 \\
        --base-set mesh_sequence.hfm.static_matches=null --jobs 2 --work /tmp/sd
    python scripts/prototypes/stage_draws.py fold-0 --seeds 1 2 --set mesh_sequence.hfm.static_gain=0.3

Prints, per seed, both arms' mean error over the chain's frames and over the whole case
(frame 0 left out, the earlier committed segments included), the Gauss share and the
retrained frames, then the paired differences. Session 47 measured ``hfm.static_matches`` so,
by hand (docs/real2sim.md, "The settled fold"). Seed 0 with no ``--base-set`` is the committed
run itself, recomputed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).parent))
from stage_error import case_truth, score  # noqa: E402 (this folder on sys.path)


def _assign(tree: dict, dotted: str, value) -> None:
    *path, last = dotted.split(".")
    for key in path:
        if not isinstance(tree.get(key), dict):
            raise KeyError(f"params.yaml has no section {key!r} (in {dotted!r})")
        tree = tree[key]
    if last not in tree:
        raise KeyError(f"params.yaml has no key {dotted!r}")
    tree[last] = value


def arm_params(base: dict, seed: int, method: str, items: list[str]) -> dict:
    """A copy of params with ``seed``, one method and ``KEY=VALUE`` items (values parsed as YAML)."""
    p = yaml.safe_load(yaml.safe_dump(base))
    p["seed"] = seed
    p["mesh_sequence"]["methods"] = [method]
    for item in items:
        key, _, value = item.partition("=")
        _assign(p, key, yaml.safe_load(value))
    return p


def run_chain(keys: list[str], case: str, root: Path, params: dict) -> Path:
    """Run the segments in order into ``root/out``; the committed earlier segments are copied first."""
    out = root / "out" / case
    segs = params["mesh_sequence"]["segments"]
    first = segs[keys[0]]["index"]
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    shutil.copytree(Path("data/mesh") / case / "align", out / "align")
    for key, seg in segs.items():
        if seg["case"] == case and seg["index"] < first:
            shutil.copytree(Path("data/mesh") / case / key, out / key)
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    for key in keys:
        cmd = [str(Path(sys.executable).with_name("tiebot")), "mesh_sequence", "--params", str(root / "params.yaml"),
               "--segment", key, "--input", "data/segment", "--matches", "data/match",
               "--models", "models/keypoints", "--out", str(root / "out")]
        with open(root / f"{key}.log", "w") as log:
            rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env).returncode
        if rc:
            raise RuntimeError(f"{' '.join(cmd)} failed (exit {rc}); see {root / f'{key}.log'}")
        print(f"{root.name}: {key} done", flush=True)
    return root / "out"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("segments", nargs="+", help="one case's segment keys, in chain order")
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--method", default="ours")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="the variant arm's params (dotted keys)")
    ap.add_argument("--base-set", action="append", default=[], metavar="KEY=VALUE", help="the base arm's params")
    ap.add_argument("--no-base", action="store_true", help="run the variant arm only (the base arm's runs are known)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("/tmp/stage_draws"))
    args = ap.parse_args()

    base = yaml.safe_load(Path("params.yaml").read_text())
    segs = base["mesh_sequence"]["segments"]
    unknown = [k for k in args.segments if k not in segs]
    if unknown:
        raise SystemExit(f"params.yaml: no segment {unknown} under mesh_sequence.segments")
    case = segs[args.segments[0]]["case"]
    if any(segs[k]["case"] != case for k in args.segments):
        raise SystemExit("the segments must belong to one case")
    whole = sorted((k for k, s in segs.items() if s["case"] == case), key=lambda k: segs[k]["index"])
    upto = whole[: whole.index(args.segments[-1]) + 1]

    jobs = [(arm, s, arm_params(base, s, args.method, items))
            for s in args.seeds for arm, items in (("base", args.base_set), ("variant", args.set)) if arm == "variant" or not args.no_base]
    with ThreadPoolExecutor(args.jobs) as pool:
        roots = list(pool.map(lambda j: run_chain(args.segments, case, args.work / f"{j[0]}-s{j[1]}", j[2]), jobs))

    print(f"\n{args.method}, {case}, chain {' '.join(args.segments)}; base {args.base_set or 'params.yaml'}, variant {args.set}")
    print("| seed | arm | chain mean (m) | whole case to the chain's end (m) | Gauss % | retrained frames |")
    print("|---|---|---|---|---|---|")
    truth, truth_tpl = case_truth(case)
    means: dict[tuple[str, int], float] = {}
    for (arm, s, _), root in zip(jobs, roots):
        rows, retrained = score(root, case, upto, args.method, truth, truth_tpl)
        chain = rows[rows.segment.isin(args.segments)]
        means[arm, s] = float(rows.error_m.mean())
        print(f"| {s} | {arm} | {chain.error_m.mean():.4f} | {means[arm, s]:.4f} | {100 * rows.gauss_ok.astype(bool).mean():.0f} | "
              f"{[t for t in retrained if t in set(chain.frame)]} |")
    if args.no_base:
        return
    diffs = [1000 * (means["variant", s] - means["base", s]) for s in args.seeds]
    print("variant - base, whole case (mm): " + ", ".join(f"{d:+.1f}" for d in diffs) + f"; mean {np.mean(diffs):+.1f}")


if __name__ == "__main__":
    main()
