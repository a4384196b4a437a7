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

import numpy as np
import pandas as pd


def score(root: Path, case: str, segments: list[str], method: str = "ours", params: Path = Path("params.yaml")) -> dict:
    """Per-frame error (m) and Gauss-code matches of ``root/<case>/<segment>/<method>``, frame 0 left out."""
    from tiebot.cloth.template import load_template
    from tiebot.config import load
    from tiebot.eval.mesh_error import same_crossings, vertex_error
    from tiebot.eval.truth import demo_template
    from tiebot.io.recording import read_recording
    from tiebot.stages.real2sim_table import load_sequence

    cfg = load(params)
    truth = read_recording(Path("data/demo") / f"{case}.mcap")
    ttpl = demo_template(cfg, truth)
    tpl = load_template(root / case / "align" / "template.ply")
    seq = load_sequence(root / case, segments, method)
    frames = sorted(t for t in seq if t > 0)
    err = [vertex_error(seq[t], tpl, truth.frames[t].mesh_gt[0], ttpl) for t in frames]
    ok = [same_crossings(seq[t], tpl, truth.frames[t].mesh_gt[0], ttpl) for t in frames]
    retrained = []
    for key in segments:
        rows = pd.read_csv(root / case / key / method / "frames.csv")
        retrained += rows.loc[rows.retrained.astype(bool), "frame"].tolist()
    return {"frames": frames, "error": err, "gauss": ok, "retrained": retrained}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case")
    ap.add_argument("segments", help="comma-separated segment keys, e.g. knot-3 or knot-0,knot-1")
    ap.add_argument("roots", nargs="+", type=Path, help="mesh folders holding <case>/align and <case>/<segment>")
    ap.add_argument("--method", default="ours")
    ap.add_argument("--params", type=Path, default=Path("params.yaml"))
    args = ap.parse_args()
    for root in args.roots:
        r = score(root, args.case, args.segments.split(","), args.method, args.params)
        err = r["error"]
        print(f"{root}: mean {np.mean(err):.4f} last {err[-1]:.4f} gauss {np.mean(r['gauss']):.0%} "
              f"retrained {r['retrained']} | " + " ".join(f"{e:.3f}" for e in err))


if __name__ == "__main__":
    main()
