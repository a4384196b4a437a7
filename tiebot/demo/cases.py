"""The scripted demonstrations the ``demo`` stage records.

* ``knot`` — the overhand knot (:mod:`tiebot.demo.knot`), the pipeline's main input;
* ``flip``, ``ring_lift``, ``fold`` — the paper's three short HFM test cases (Table 2,
  Fig. 8): flip one part of the tie and move it forward; lift one side of a ring into the
  air; fold the tie onto itself;
* ``towel`` — folding a towel twice (the paper's appendix): in half lengthwise, then the
  crease onto the open edges (quarters).

A case may start with unrecorded ``setup`` phases (``ring_lift`` first lays a ring).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tiebot.cloth.template import ClothTemplate
from tiebot.demo.knot import DROP, LIFT, _loop, _rows, knot_phases
from tiebot.demo.script import By, Hand, Phase, PhaseSpec, Retry, To, Turn


@dataclass(frozen=True)
class Case:
    """A named demonstration on the ``tie`` or ``towel`` template."""

    name: str
    cloth: str
    phases: tuple[PhaseSpec, ...]
    setup: int = 0  # leading phases that are played but not recorded


def _flip(tpl: ClothTemplate) -> list[PhaseSpec]:
    end = _rows(tpl, 0.9)
    return [
        Phase(
            "flip_forward",
            (Hand(end, (By(dz=LIFT), Turn((1.0, 0.0, 0.0), np.pi, dz=0.02), Turn((1.0, 0.0, 0.0), np.pi, dy=0.15), By(dz=DROP - LIFT - 0.02))),),
        )
    ]


def _ring_lift(tpl: ClothTemplate) -> list[PhaseSpec]:
    setup = [p for p in knot_phases(tpl) if getattr(p, "name", None) in ("s_shape", "loop")]  # a ring

    def lift(q: np.ndarray) -> Phase:
        # The ring's far side: the midline point farthest from the loop's centre.
        ua, ub, c = _loop(tpl, q)
        us = np.linspace(ua, ub, 30)
        pts = q[tpl.midline[np.round(us * (tpl.rows - 1)).astype(int)]]
        far = us[int(np.argmax(np.linalg.norm(pts[:, :2] - c[:2], axis=1)))]
        return Phase("lift_ring_side", (Hand(_rows(tpl, far), (By(dz=0.08), By(dz=0.07), By())),), release=False)

    return [*setup, lift]


def _fold(tpl: ClothTemplate) -> list[PhaseSpec]:
    end = _rows(tpl, 0.97)
    x_wide = float(tpl.vertices[tpl.midline[int(0.08 * (tpl.rows - 1))], 0])
    return [Phase("fold_onto_itself", (Hand(end, (By(dz=0.10), To(0.0, 0.0, 0.12), To(x_wide, 0.0, 0.05), To(x_wide, 0.0, DROP))),))]


def _towel(tpl: ClothTemplate) -> list[PhaseSpec]:
    idx = np.arange(tpl.num_vertices).reshape(tpl.rows, tpl.cols)
    corner = {k: tuple(int(i) for i in tpl.grasp_region(int(v), radius=0.03)) for k, v in
              {"00": idx[0, 0], "r0": idx[-1, 0]}.items()}
    half_w = 0.5 * float(np.ptp(tpl.vertices[:, 1]))
    half_l = 0.5 * float(np.ptp(tpl.vertices[:, 0]))

    def fold_long(q: np.ndarray) -> Phase:
        # Corners of the y = -w/2 side over onto the y = +w/2 side: a 45 x 37.5 cm strip.
        hands = []
        for a in ("00", "r0"):
            p = q[list(corner[a])].mean(axis=0)
            hands.append(Hand(corner[a], (By(dz=0.12), To(p[0], 0.0, 0.15), To(p[0], half_w - 0.01, 0.05), To(p[0], half_w - 0.01, DROP))))
        return Phase("fold_in_half", tuple(hands))

    def fold_again(rows_at: tuple[int, ...], lift: float):
        def make(q: np.ndarray) -> Phase:
            # The crease of the first fold (y = 0) over onto the open edges (y = +w/2):
            # quarters. Hands hold the crease at ``rows_at`` so that it does not sag between them.
            hands = []
            for r in rows_at:
                region = tuple(int(i) for i in tpl.grasp_region(int(idx[r, tpl.cols // 2]), radius=0.03))
                p = q[list(region)].mean(axis=0)
                path = (By(dz=lift), To(p[0], 0.5 * half_w, lift + 0.02), To(p[0], half_w - 0.02, 0.05), To(p[0], half_w - 0.02, DROP))
                hands.append(Hand(region, path))
            return Phase("fold_again", tuple(hands))

        return make

    ends, mid = (0, tpl.rows - 1), (0, tpl.rows // 2, tpl.rows - 1)
    again = Retry("fold_again", (fold_again(ends, 0.10), fold_again(mid, 0.10), fold_again(mid, 0.06), fold_again(ends, 0.06)), lambda q: True)
    return [fold_long, again]


def build_cases(tie: ClothTemplate, towel: ClothTemplate) -> dict[str, tuple[Case, ClothTemplate]]:
    """Every demonstration case, with the template it runs on."""
    knot = knot_phases(tie)
    ring = _ring_lift(tie)
    return {
        "knot": (Case("knot", "tie", tuple(knot)), tie),
        "flip": (Case("flip", "tie", tuple(_flip(tie))), tie),
        "ring_lift": (Case("ring_lift", "tie", tuple(ring), setup=len(ring) - 1), tie),
        "fold": (Case("fold", "tie", tuple(_fold(tie))), tie),
        "towel": (Case("towel", "towel", tuple(_towel(towel))), towel),
    }

