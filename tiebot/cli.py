"""Command line: ``tiebot <stage>``, one subcommand per pipeline stage (used by dvc.yaml).

Each subcommand loads and validates params.yaml, then calls ``tiebot.stages.<stage>.run``.
No logic lives here.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable
from pathlib import Path

from tiebot import __version__
from tiebot.config import ConfigError, load


def _template(args: argparse.Namespace) -> dict:
    from tiebot.stages import template

    return template.run(load(args.params), out_dir=args.out, report_dir=args.reports)


def _add_template(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("data/templates"), help="folder for tie.ply, towel.ply, views.mcap")
    p.add_argument("--reports", type=Path, default=Path("reports"), help="folder for figures and metrics")


def _demo(args: argparse.Namespace) -> dict:
    from tiebot.stages import demo

    cfg = load(args.params)
    if args.cases:
        cfg = cfg.model_copy(update={"demo": cfg.demo.model_copy(update={"cases": tuple(args.cases)})})
    return demo.run(cfg, out_dir=args.out, report_dir=args.reports)


def _add_demo(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("data/demo"), help="folder for <case>.mcap")
    p.add_argument("--reports", type=Path, default=Path("reports"), help="folder for contact sheets and metrics")
    p.add_argument("--cases", nargs="*", help="only these cases (default: demo.cases in params)")


def _cases(args: argparse.Namespace) -> tuple[str, ...] | None:
    return tuple(args.cases) if args.cases else None


def _segment(args: argparse.Namespace) -> dict:
    from tiebot.stages import segment

    cfg = load(args.params)
    return segment.run(cfg, in_dir=args.input, out_dir=args.out, report_dir=args.reports, cases=_cases(args))


def _add_segment(p: argparse.ArgumentParser) -> None:
    p.add_argument("--input", type=Path, default=Path("data/demo"), help="folder of <case>.mcap recordings")
    p.add_argument("--out", type=Path, default=Path("data/segment"), help="folder for <case>.mcap with masks and points")
    p.add_argument("--reports", type=Path, default=Path("reports"), help="folder for CSVs, figures and metrics")
    p.add_argument("--cases", nargs="*", help="only these recordings (default: demo.cases in params)")


def _match(args: argparse.Namespace) -> dict:
    from tiebot.stages import match

    cfg = load(args.params)
    return match.run(
        cfg, in_dir=args.input, demo_dir=args.truth, out_dir=args.out, report_dir=args.reports, cases=_cases(args)
    )


def _add_match(p: argparse.ArgumentParser) -> None:
    p.add_argument("--input", type=Path, default=Path("data/segment"), help="folder of segmented <case>.mcap")
    p.add_argument("--truth", type=Path, default=Path("data/demo"), help="folder of recordings with ground truth, if any")
    p.add_argument("--out", type=Path, default=Path("data/match"), help="folder for <case>.mcap with matches")
    p.add_argument("--reports", type=Path, default=Path("reports"), help="folder for CSVs, figures and metrics")
    p.add_argument("--cases", nargs="*", help="only these recordings (default: demo.cases in params)")


def _keypoints(args: argparse.Namespace) -> dict:
    from tiebot.stages import keypoints

    return keypoints.run(load(args.params), template_dir=args.templates, demo_dir=args.truth, segment_dir=args.input,
                         model_dir=args.models, out_dir=args.out, report_dir=args.reports, cases=_cases(args))


def _add_keypoint_inputs(p: argparse.ArgumentParser) -> None:
    p.add_argument("--templates", type=Path, default=Path("data/templates"), help="folder with tie.ply")
    p.add_argument("--input", type=Path, default=Path("data/segment"), help="folder of segmented <case>.mcap")
    p.add_argument("--truth", type=Path, default=Path("data/demo"), help="folder of demo recordings (first shape, truth)")
    p.add_argument("--models", type=Path, default=Path("models/keypoints"), help="folder of detector checkpoints")
    p.add_argument("--reports", type=Path, default=Path("reports"), help="folder for CSVs, figures and metrics")


def _add_keypoints(p: argparse.ArgumentParser) -> None:
    _add_keypoint_inputs(p)
    p.add_argument("--out", type=Path, default=Path("data/keypoints"), help="folder for <case>.mcap with keypoints")
    p.add_argument("--cases", nargs="*", help="only these tie recordings (default: the tie cases of demo.cases)")


def _keypoint_table(args: argparse.Namespace) -> dict:
    from tiebot.stages import keypoint_table

    return keypoint_table.run(load(args.params), template_dir=args.templates, demo_dir=args.truth, segment_dir=args.input,
                              model_dir=args.models, report_dir=args.reports)


def _mesh_align(args: argparse.Namespace) -> dict:
    from tiebot.stages import mesh_align

    return mesh_align.run(load(args.params), args.case, template_dir=args.templates, segment_dir=args.input,
                          demo_dir=args.truth, out_dir=args.out)


def _add_mesh_align(p: argparse.ArgumentParser) -> None:
    p.add_argument("--case", required=True, help="the demonstration (a recording <input>/<case>.mcap)")
    p.add_argument("--templates", type=Path, default=Path("data/templates"), help="folder with tie.ply")
    p.add_argument("--input", type=Path, default=Path("data/segment"), help="folder of segmented <case>.mcap")
    p.add_argument("--truth", type=Path, default=Path("data/demo"), help="folder of demo recordings (to report the error)")
    p.add_argument("--out", type=Path, default=Path("data/mesh"), help="folder for <case>/align/")


def _mesh_sequence(args: argparse.Namespace) -> dict:
    from tiebot.stages import mesh_sequence

    return mesh_sequence.run(load(args.params), args.segment, segment_dir=args.input, match_dir=args.matches,
                             model_dir=args.models, mesh_dir=args.out)


def _add_mesh_sequence(p: argparse.ArgumentParser) -> None:
    p.add_argument("--segment", required=True, help="<case>-<k>, a key of mesh_sequence.segments in params")
    p.add_argument("--input", type=Path, default=Path("data/segment"), help="folder of segmented <case>.mcap")
    p.add_argument("--matches", type=Path, default=Path("data/match"), help="folder of <case>.mcap with matches")
    p.add_argument("--models", type=Path, default=Path("models/keypoints"), help="folder with initial.pt")
    p.add_argument("--out", type=Path, default=Path("data/mesh"), help="folder of <case>/ (align/ and segments)")


def _real2sim_table(args: argparse.Namespace) -> dict:
    from tiebot.stages import real2sim_table

    return real2sim_table.run(load(args.params), demo_dir=args.truth, segment_dir=args.input, mesh_dir=args.meshes,
                              report_dir=args.reports, model_dir=args.models)


def _add_real2sim_table(p: argparse.ArgumentParser) -> None:
    p.add_argument("--truth", type=Path, default=Path("data/demo"), help="folder of demo recordings (true meshes)")
    p.add_argument("--input", type=Path, default=Path("data/segment"), help="folder of segmented <case>.mcap (RGB frames)")
    p.add_argument("--meshes", type=Path, default=Path("data/mesh"), help="folder of <case>/ mesh sequences")
    p.add_argument("--models", type=Path, default=Path("models/keypoints"), help="folder with initial.pt (real tie1 fit)")
    p.add_argument("--reports", type=Path, default=Path("reports"), help="folder for table2/ and metrics")


# name -> (help, argument adder, runner)
STAGES: dict[str, tuple[str, Callable, Callable]] = {
    "template": ("tie and towel template meshes (PLY with UV) and their rendered RGB-D views", _add_template, _template),
    "demo": ("synthetic demonstrations (knot, HFM test cases, towel) with ground truth", _add_demo, _demo),
    "segment": ("tie masks and segmented point clouds in every frame of a recording", _add_segment, _segment),
    "match": ("frame-to-frame 2-D matches on the tie, lifted to 3-D point pairs", _add_match, _match),
    "keypoints": ("train the initial oriented-keypoint detector; keypoints in every frame", _add_keypoints, _keypoints),
    "keypoint_table": ("Table 3: iterative vs random-sample keypoint training; real tie1", _add_keypoint_inputs, _keypoint_table),
    "mesh_align": ("the first mesh of a demonstration, fitted to its first cloud automatically", _add_mesh_align, _mesh_align),
    "mesh_sequence": ("HFM, its ablations and CPD over one segment of a demonstration", _add_mesh_sequence, _mesh_sequence),
    "real2sim_table": ("Table 2: per-vertex error and Gauss codes of every method; figures", _add_real2sim_table, _real2sim_table),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tiebot", description="tiebot pipeline stages (see dvc.yaml)")
    parser.add_argument("--version", action="version", version=f"tiebot {__version__}")
    sub = parser.add_subparsers(dest="stage", required=True, metavar="STAGE")
    for name, (help_text, add, _) in STAGES.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--params", type=Path, default=Path("params.yaml"), help="parameter file (default: params.yaml)")
        p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
        add(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``tiebot`` console script."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    try:
        STAGES[args.stage][2](args)
    except ConfigError as exc:
        print(f"tiebot {args.stage}: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # RecordingError, MeshFileError: bad input, clearly named
        print(f"tiebot {args.stage}: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
