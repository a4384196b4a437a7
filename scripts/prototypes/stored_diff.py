"""PROTOTYPE (not used by the pipeline): do the stage outputs on disk reproduce Table 2? Prints,
per segment and method, the largest per-frame |error - reports/table2/frames.csv error| and
both means (m).

    python scripts/prototypes/stored_diff.py flip-0 ring_lift-0 knot-0

Measured 2026-12-22 (session 42, a fresh 2-core box, ``hand.free_margin`` null): flip-0,
ring_lift-0 and knot-0, all five methods, < 5e-7 m.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

from tiebot.cloth.template import load_template
from tiebot.config import load
from tiebot.eval.mesh_error import vertex_error
from tiebot.eval.truth import demo_template
from tiebot.io.recording import read_recording
from tiebot.stages.real2sim_table import load_sequence


def main(keys: list[str]) -> None:
    cfg = load("params.yaml")
    old = pd.read_csv("reports/table2/frames.csv")
    for key in keys:
        case = key.rsplit("-", 1)[0]  # segment keys are CASE-INDEX
        truth = read_recording(Path("data/demo") / f"{case}.mcap")
        ttpl = demo_template(cfg, truth)
        tpl = load_template(Path("data/mesh") / case / "align" / "template.ply")
        stored = old[old.case == case].set_index(["method", "frame"]).error_m
        for m in cfg.mesh_sequence.methods:
            seq = load_sequence(Path("data/mesh") / case, [key], m)
            err = {t: vertex_error(pos, tpl, truth.frames[t].mesh_gt[0], ttpl) for t, pos in sorted(seq.items())}
            diff = [abs(e - stored[(m, t)]) for t, e in err.items()]
            print(f"{key} {m}: {len(diff)} frames, max |error - stored| {max(diff):.2e} m; "
                  f"mean {sum(err.values()) / len(err):.4f} m (stored {sum(stored[(m, t)] for t in err) / len(err):.4f})")


if __name__ == "__main__":
    main(sys.argv[1:])
