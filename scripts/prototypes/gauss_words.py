"""PROTOTYPE (a diagnostic, not used by the pipeline): which crossings does an estimate miss?

Table 2's Gauss share only says whether a frame's midline Gauss code equals the truth's. This
prints, per frame, the truth's word with its crossing signs and heights (the over pass above
the under pass, m), beside each method's word, for a finished ``mesh_sequence`` run of a case.

    python scripts/prototypes/gauss_words.py knot --methods ours no_kp --first 30 --every 2
"""

from __future__ import annotations

import argparse
from pathlib import Path


def _word(code) -> str:
    return f"{code.word} {''.join('+' if c.sign > 0 else '-' for c in code.crossings)}".strip() or "(none)"


def main() -> None:
    from tiebot.cloth.template import load_template
    from tiebot.cloth.topology import gauss_code
    from tiebot.config import load
    from tiebot.eval.mesh_error import same_crossings
    from tiebot.eval.truth import demo_template
    from tiebot.io.recording import read_recording
    from tiebot.stages.real2sim_table import case_segments, load_sequence

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case")
    ap.add_argument("--methods", nargs="+", default=["ours", "no_kp"])
    ap.add_argument("--meshes", type=Path, default=Path("data/mesh"))
    ap.add_argument("--params", type=Path, default=Path("params.yaml"))
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--merge", type=float, default=0.03, help="m, as Table 2's same_crossings")
    args = ap.parse_args()

    cfg = load(args.params)
    truth = read_recording(Path("data/demo") / f"{args.case}.mcap")
    ttpl = demo_template(cfg, truth)
    tpl = load_template(args.meshes / args.case / "align" / "template.ply")
    segments = case_segments(cfg, args.case)
    seqs = {m: load_sequence(args.meshes / args.case, segments, m) for m in args.methods}
    for t in range(args.first, len(truth), args.every):
        gt = truth.frames[t].mesh_gt[0]
        code = gauss_code(gt[ttpl.midline], args.merge)
        print(f"{t:3d} truth {_word(code)}  heights {[round(c.gap, 3) for c in code.crossings]}")
        for m, seq in seqs.items():
            if t in seq:
                ok = same_crossings(seq[t], tpl, gt, ttpl, args.merge)  # Table 2's test, not a copy of it
                print(f"    {m:6s} {_word(gauss_code(seq[t][tpl.midline], args.merge))}{'  ok' if ok else ''}")


if __name__ == "__main__":
    main()
