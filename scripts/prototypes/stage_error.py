"""PROTOTYPE (a diagnostic, not used by the pipeline): per-frame error of `mesh_sequence` outputs.

For paired draws *with* the retrains (which `replay_segment.py` lacks), run the stage itself on a
copy of params.yaml into a folder of its own, with the case's ``align/`` and the previous
segments copied there first, then score each folder against the demo's truth:

    mkdir -p /tmp/d/out/knot && cp -r data/mesh/knot/{align,knot-0,knot-1,knot-2} /tmp/d/out/knot/
    sed -e 's/^seed: 0/seed: 1/' params.yaml > /tmp/d/params.yaml      # and any switch to pair
    tiebot mesh_sequence --params /tmp/d/params.yaml --segment knot-3 --input data/segment \\
        --matches data/match --models models/keypoints --out /tmp/d/out
    python scripts/prototypes/stage_error.py knot knot-3 data/mesh /tmp/d/out

Prints, per folder: the mean error over the segments' frames (frame 0 left out), the last
frame's, the Gauss-code share, the retrained frames and the per-frame errors (m).
Used for session 47's paired draws of ``hfm.static_matches`` (docs/real2sim.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd


def case_truth(case: str, params: Path = Path("params.yaml")):
    """The demo's truth recording of ``case`` and its template (read once, shared by every folder scored)."""
    from tiebot.config import load
    from tiebot.eval.truth import demo_template
    from tiebot.io.recording import read_recording

    truth = read_recording(Path("data/demo") / f"{case}.mcap")
    return truth, demo_template(load(params), truth)


def score(root: Path, case: str, segments: list[str], method: str, truth, truth_tpl) -> tuple[pd.DataFrame, list[int]]:
    """Table 2's per-frame rows (``real2sim_table.frame_errors``) of ``root/<case>/<segment>/<method>``,
    frame 0 left out, with the segment of each frame; and the retrained frames."""
    from tiebot.cloth.template import load_template
    from tiebot.stages.real2sim_table import frame_errors, load_sequence

    tpl = load_template(root / case / "align" / "template.ply")
    rows = pd.DataFrame(frame_errors(case, method, tpl, load_sequence(root / case, segments, method), truth, truth_tpl))
    rows = rows[rows.frame > 0].reset_index(drop=True)
    logs = {key: pd.read_csv(root / case / key / method / "frames.csv") for key in segments}
    rows["segment"] = rows.frame.map({int(t): key for key, log in logs.items() for t in log.frame})
    retrained = [int(t) for log in logs.values() for t in log.loc[log.retrained.astype(bool), "frame"]]
    return rows, retrained


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case")
    ap.add_argument("segments", help="comma-separated segment keys, e.g. knot-3 or knot-0,knot-1")
    ap.add_argument("roots", nargs="+", type=Path, help="mesh folders holding <case>/align and <case>/<segment>")
    ap.add_argument("--method", default="ours")
    ap.add_argument("--params", type=Path, default=Path("params.yaml"))
    args = ap.parse_args()
    truth, truth_tpl = case_truth(args.case, args.params)
    for root in args.roots:
        rows, retrained = score(root, args.case, args.segments.split(","), args.method, truth, truth_tpl)
        err = rows.error_m
        print(f"{root}: mean {err.mean():.4f} last {err.iloc[-1]:.4f} gauss {rows.gauss_ok.astype(bool).mean():.0%} "
              f"retrained {retrained} | " + " ".join(f"{e:.3f}" for e in err))


if __name__ == "__main__":
    main()
