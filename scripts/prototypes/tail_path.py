"""Feasibility check (session 35): does a geodesic path through a knot frame's cloud (the alignment's
`fit_midline`) follow the true midline? Both, and Ours' estimate, in the table plane, resampled by
arc length. `python scripts/prototypes/tail_path.py 1,20,40,60,70,78`."""
import sys
from pathlib import Path

import numpy as np
from scipy.interpolate import interp1d

sys.path.insert(0, ".")
from tiebot.cloth.template import load_template  # noqa: E402
from tiebot.config import load  # noqa: E402
from tiebot.eval.truth import demo_template  # noqa: E402
from tiebot.io.recording import read_recording  # noqa: E402
from tiebot.real2sim.align import AlignmentError, fit_midline  # noqa: E402
from tiebot.stages.mesh_sequence import _load_mesh  # noqa: E402

FLAT = np.array([1.0, 1.0, 0.0])  # onto the table plane
cfg = load("params.yaml")
tpl = load_template(Path("data/mesh/knot/align/template.ply"))
truth = read_recording("data/demo/knot.mcap")
ttpl = demo_template(cfg, truth)
seg = read_recording("data/segment/knot.mcap")


def by_arc(line: np.ndarray, arc: np.ndarray, n: int = 50) -> np.ndarray:
    return interp1d(arc, line, axis=0)(np.linspace(0.0, arc[-1], n))


for fr in (int(x) for x in sys.argv[1].split(",")):
    try:
        m = fit_midline(seg.frames[fr].points.astype(float))
    except AlignmentError as e:
        print(fr, "fit_midline failed:", e)
        continue
    true = truth.frames[fr].mesh_gt[0] * FLAT
    est = _load_mesh(next(Path("data/mesh/knot").glob(f"*/ours/frame_{fr:04d}.ply")), tpl) * FLAT
    b = by_arc(true[ttpl.midline], ttpl.midline_arclength(true))
    a = by_arc(np.c_[m.points, np.zeros(len(m.points))], m.arclength)
    if np.linalg.norm(a[0] - b[0]) > np.linalg.norm(a[-1] - b[0]):
        a = a[::-1]
    c = by_arc(est[tpl.midline], tpl.midline_arclength(est))
    d, dc = np.linalg.norm(a - b, axis=1), np.linalg.norm(c - b, axis=1)
    print(fr, f"cloud path length {m.length:.2f} m (true {ttpl.midline_arclength(true)[-1]:.2f}); path vs true midline "
          f"by arc: mean {d.mean() * 100:.1f} cm, last half {d[25:].mean() * 100:.1f} cm; estimate: mean "
          f"{dc.mean() * 100:.1f}, last half {dc[25:].mean() * 100:.1f}")
