"""The scripted knot: an overhand knot tied in a tie lying on a table, in six phases.

The tie starts straight along +x, wide tip at the left. The narrow end is the working end:

1. ``lay_out``  — shift the wide blade a little (the demonstrator straightens the tie);
2. ``turn_blade`` — and turn it a little;
3. ``s_shape``  — carry the narrow end out and back, laying the tail in a U;
4. ``loop``     — hold the U's apex and lay the end across the standing part: the first
   crossing, tail over;
5. ``tuck``     — lift the loop's lower edge, pass the end under it into the loop, then
   out over the loop's upper arc (the end goes through the loop);
6. ``dress``    — straighten the wide tip, far from the knot.

The loop and the tuck are two-handed. Nothing pulls on the knot after the tuck: it is loose,
and pulling rearranges its crossings.

Phases 4–6 find their grasp points on the cloth as earlier phases left it (the loop's
crossing and centre), so the script does not depend on exact earlier outcomes. The result
is the alternating diagram of an overhand knot: along the tie, crossings alternate over and
under (``U1 O2 U3 O1 U2 O3`` from the wide end).
"""

from __future__ import annotations

import numpy as np

from tiebot.cloth.template import ClothTemplate
from tiebot.cloth.topology import gauss_code
from tiebot.demo.script import By, Hand, Phase, PhaseSpec, Retry, To, Turn

LIFT = 0.06  # m, carrying height
DROP = 0.03  # m, release height: kinematic regions must not be pressed into the table


class NoLoop(RuntimeError):
    """The loop phase left no crossing, so the tuck has no loop to pass through."""


def _rows(tpl: ClothTemplate, u: float, half_rows: int = 1) -> tuple[int, ...]:
    """The grasp region across the tie at midline fraction ``u`` (0 = wide tip)."""
    v = int(tpl.midline[int(round(u * (tpl.rows - 1)))])
    return tuple(int(i) for i in tpl.grasp_rows(v, half_rows))


def _hold(region, n: int) -> Hand:
    return Hand(region, tuple(By() for _ in range(n)))


def _loop(tpl: ClothTemplate, q: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Midline fractions where the first crossing's two passes lie, and the loop's centre."""
    mid = q[tpl.midline]
    code = gauss_code(mid, merge_distance=0.05)
    if not len(code):
        raise NoLoop("knot script: no loop crossing found after the 'loop' phase")
    s = tpl.midline_arclength(q)
    sa, sb = code.crossings[0].arcs
    ua, ub = sa / s[-1], sb / s[-1]
    rows = slice(int(ua * (tpl.rows - 1)), int(ub * (tpl.rows - 1)) + 1)
    return ua, ub, mid[rows].mean(axis=0)


def _outward(p: np.ndarray, centre: np.ndarray, dist: float) -> np.ndarray:
    d = (p - centre)[:2]
    return p[:2] + d / np.linalg.norm(d) * dist


# Tuck variants (fraction of the loop from the crossing to the lifted lower-edge point, to the
# upper-arc point, distance outside the loop where the end starts, distance beyond the arc where
# it lands, whether the lifted edge is put down before the end rises). The tuck is sensitive
# to small differences in the loop, so the demonstrator retries with the next variant.
TUCK_VARIANTS = (
    (0.25, 0.60, 0.12, 0.15, False),
    (0.25, 0.60, 0.12, 0.15, True),
    (0.30, 0.60, 0.12, 0.15, False),
    (0.20, 0.65, 0.12, 0.18, False),
    (0.30, 0.55, 0.10, 0.12, True),
    (0.35, 0.60, 0.14, 0.20, False),
)


def is_overhand(tpl: ClothTemplate, q: np.ndarray) -> bool:
    """The midline diagram has at least 3 crossings, alternating over and under."""
    code = gauss_code(q[tpl.midline], merge_distance=0.03)
    return len(code) >= 3 and code.alternating


def knot_phases(tpl: ClothTemplate, end_u: float = 0.97) -> list[PhaseSpec]:
    """The six phases of the scripted overhand knot for tie template ``tpl``."""
    end = _rows(tpl, end_u)

    def at(q: np.ndarray, u: float) -> np.ndarray:
        return q[tpl.midline[int(round(u * (tpl.rows - 1)))]]

    def tuck(lo: float, up: float, out: float, far: float, put_down_first: bool):
        def make(q: np.ndarray) -> Phase:
            ua, ub, c = _loop(tpl, q)
            u_low, u_up = ua + lo * (ub - ua), ua + up * (ub - ua)
            outside, beyond = _outward(at(q, u_low), c, out), _outward(at(q, u_up), c, far)
            # One hand lifts the loop's lower edge; the other passes the end under it into
            # the loop, then rises and lays it out over the upper arc.
            down = By(dz=-0.12 + DROP)
            lift = (By(dz=0.12), By(), By(), down, By(), By(), By()) if put_down_first else (By(dz=0.12), By(), By(), By(), By(), By(), down)
            path = (By(dz=DROP), To(*outside, DROP), To(c[0], c[1], DROP), By(), To(c[0], c[1], 0.10), To(*beyond, 0.10), To(*beyond, DROP))
            return Phase("tuck", (Hand(_rows(tpl, u_low), lift), Hand(end, path)))

        return make

    def one_loop(q: np.ndarray) -> bool:
        return len(gauss_code(q[tpl.midline], merge_distance=0.05)) == 1

    def keep_knot(q: np.ndarray) -> bool:
        return is_overhand(tpl, q)

    wide = _rows(tpl, 0.06)
    tip = _rows(tpl, 0.02)
    apex = _hold(_rows(tpl, 0.72), 3)
    loops = tuple(
        Phase("loop", (apex, Hand(end, (By(dz=LIFT), To(x, y, LIFT), To(x, y, DROP))))) for x, y in ((-0.15, -0.22), (-0.12, -0.25), (-0.18, -0.20))
    )
    return [
        Phase("lay_out", (Hand(wide, (By(dz=DROP), By(dx=-0.03, dy=-0.03), By())),)),
        Phase("turn_blade", (Hand(wide, (By(dz=DROP), Turn((0.0, 0.0, 1.0), 0.15, dy=0.04), By())),)),
        Phase("s_shape", (Hand(end, (By(dz=LIFT), To(0.45, 0.40, LIFT), To(-0.05, 0.45, LIFT), To(-0.05, 0.45, DROP))),)),
        Retry("loop", loops, one_loop),
        Retry("tuck", tuple(tuck(*v) for v in TUCK_VARIANTS), keep_knot),
        # Far from the knot: straightening the blade's tip leaves the loose knot as it is.
        Retry("dress", tuple(Phase("dress", (Hand(tip, (By(dz=DROP), By(dx=dx), By())),)) for dx in (-0.02, -0.01, -0.005)), keep_knot),
    ]
