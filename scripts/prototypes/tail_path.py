"""Feasibility check (session 35): does a geodesic path through a knot frame's cloud (the alignment's
`fit_midline`) follow the true midline? `python scripts/prototypes/tail_path.py 1,20,40,60,70,78`."""
import sys, numpy as np
sys.path.insert(0, '.')
from pathlib import Path
from scipy.spatial import cKDTree
from tiebot.cloth.template import load_template
from tiebot.io.recording import read_recording
from tiebot.config import load
from tiebot.eval.truth import demo_template
from tiebot.real2sim.align import fit_midline
from tiebot.stages.mesh_sequence import _load_mesh
cfg = load('params.yaml')
tpl = load_template(Path('data/mesh/knot/align/template.ply'))
truth = read_recording('data/demo/knot.mcap'); ttpl = demo_template(cfg, truth)
seg = read_recording('data/segment/knot.mcap')
def resample(line, n=50):
    s = np.r_[0, np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))]
    t = np.linspace(0, s[-1], n)
    return np.stack([np.interp(t, s, line[:, k]) for k in range(3)], 1), s[-1]
for fr in [int(x) for x in sys.argv[1].split(',')]:
    pts = seg.frames[fr].points.astype(float)
    try:
        m = fit_midline(pts)
    except Exception as e:
        print(fr, 'fit_midline failed:', e); continue
    line = np.c_[np.asarray(m.points), np.zeros(len(m.points))]
    tl = truth.frames[fr].mesh_gt[0][ttpl.midline] * [1, 1, 0]
    est = _load_mesh(next(Path('data/mesh/knot').glob(f'*/ours/frame_{fr:04d}.ply')), tpl)[tpl.midline] * [1, 1, 0]
    a, la = resample(line); b, lb = resample(tl); c, lc = resample(est)
    if np.linalg.norm(a[0]-b[0]) > np.linalg.norm(a[-1]-b[0]): a = a[::-1]
    d = np.linalg.norm(a-b, axis=1); dc = np.linalg.norm(c-b, axis=1)
    print(fr, f'cloud path length {la:.2f} m (true {lb:.2f}); path vs true midline by arc: mean {d.mean()*100:.1f} cm, last half {d[25:].mean()*100:.1f} cm; estimate: mean {dc.mean()*100:.1f}, last half {dc[25:].mean()*100:.1f}')
