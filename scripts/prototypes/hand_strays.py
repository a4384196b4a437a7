"""PROTOTYPE (not used by the pipeline): how often the hand's points hold a lone cluster (fewer
than ``hand.min_points`` points at ``hand_gap``, single linkage) and how many held vertices it
owns, frame by frame over stored runs of Ours (the held set rebuilt from the stored meshes, with
the rule before 2026-12-20: every cluster a hand).

    python scripts/prototypes/hand_strays.py data/mesh knot-2 knot-3 flip-0

Measured 2026-12-20 over 2c9493d's runs ((frame, lone clusters, held vertices they own, held)):
knot-2 (23, 1, 4, 23) (24, 1, 4, 22) (25, 1, 22, 25) (26, 1, 20, 24) (30, 1, 9, 31) (31, 1, 10, 32);
knot-3 12 frames (36-48, up to 38 of 62 held); knot-4 (55, 1, 1, 28) (59, 1, 20, 43) (67, 3, 88, 88)
(68, 1, 3, 121) (69, 1, 6, 125); knot-5 2 frames; flip-0 6; ring_lift-0 3; fold-0 4; knot-0 and
knot-1 none (docs/real2sim.md, "A lone hand point is no hand").
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).parent))
from replay_segment import segment_start  # noqa: E402

from tiebot.real2sim.hand_hold import hand_grasp  # noqa: E402
from tiebot.stages.mesh_sequence import _load_mesh  # noqa: E402


def main() -> None:
    root = Path(sys.argv[1])
    for key in sys.argv[2:]:
        st = segment_start(key, "ours")
        tpl, p = st["tpl"], st["params"]
        every = p.hand.model_copy(update={"min_points": 1})  # the rule before: every cluster a hand
        held = np.asarray(st["held"], np.int64)
        d = root / st["spec"].case / key / "ours"
        prev = st["start"] if st["spec"].index == 0 else _load_mesh(root / st["spec"].case / st["spec"].prev / "ours" / "last.ply", tpl)
        out = []
        for f in st["frames"]:
            if f.hand is None:
                held = np.zeros(0, np.int64)
            else:
                held, _ = hand_grasp(prev, f.hand, held, every)
                if len(held):
                    label = f.hand.hands(p.hand.hand_gap)
                    ids, n = np.unique(label, return_counts=True)
                    lone = ids[n < p.hand.min_points]
                    owner = label[cKDTree(f.hand.start).query(prev[held])[1]]
                    if len(lone):
                        out.append((f.index, len(lone), int(np.isin(owner, lone).sum()), len(held)))
            prev = _load_mesh(d / f"frame_{f.index:04d}.ply", tpl)
        print(key, "(frame, lone clusters, held vertices they own, held):", out, flush=True)


if __name__ == "__main__":
    main()
