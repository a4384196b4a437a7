"""Renderer throughput: frames per second of PyBullet's CPU renderer on tiebot scenes.

    python benchmarks/render_throughput.py [--repeats 15]

Prints a table (medians over repeats; these machines are noisy) and writes it to
reports/benchmarks/render.md. Not a test: numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np

from tiebot.cloth.template import make_tie, make_towel
from tiebot.config import Config
from tiebot.io.atomic import write_text
from tiebot.render.camera import PinholeCamera
from tiebot.render.rgbd import ClothMesh, Occluder, Renderer


def _median_seconds(fn, repeats: int) -> float:
    fn()  # warm-up (texture upload, first allocation)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--out", type=Path, default=Path("reports/benchmarks/render.md"))
    args = ap.parse_args()
    cfg = Config()
    cam = PinholeCamera.from_config(cfg.camera)
    paper = Config.model_validate({"template": {"tie": {"rows": 157, "cols": 9}}})
    cases = []
    with Renderer(cfg.render) as r:
        for label, tpl in (
            ("tie 79x5", make_tie(cfg.template.tie)),
            ("tie 157x9 (paper)", make_tie(paper.template.tie)),
            ("towel 25x15", make_towel(cfg.template.towel)),
        ):
            mesh = ClothMesh(tpl.vertices + [0, 0, 1e-3], tpl.faces, tpl.uv)
            hands = [Occluder(tuple(tpl.vertices[tpl.candidates[5]]), "hand"), Occluder(tuple(tpl.vertices[tpl.candidates[30]]), "gripper")]
            for occ_label, occ in (("none", []), ("hand + gripper", hands)):
                s = _median_seconds(lambda: r.render(cam, [mesh], occ), args.repeats)
                cases.append((label, tpl.num_vertices, occ_label, s))
        s_table = _median_seconds(lambda: r.render(cam, []), args.repeats)
    lines = [
        f"# Renderer throughput ({cam.width}x{cam.height}, PyBullet TinyRenderer, 1 thread)",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {platform.python_implementation()} {platform.python_version()}; "
        f"median of {args.repeats} renders.",
        "",
        "| scene | vertices | occluders | ms / frame | frames / s | cost vs empty table |",
        "|---|---|---|---|---|---|",
        f"| table only | 0 | none | {s_table * 1e3:.1f} | {1 / s_table:.1f} | 1.00 |",
    ]
    for label, nv, occ, s in cases:
        lines.append(f"| {label} | {nv} | {occ} | {s * 1e3:.1f} | {1 / s:.1f} | {s / s_table:.2f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    write_text(args.out, text)


if __name__ == "__main__":
    main()
