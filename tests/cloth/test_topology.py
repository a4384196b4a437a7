import numpy as np
import pytest

from tiebot.cloth.template import make_tie, make_towel
from tiebot.cloth.topology import count_self_intersections, gauss_code, self_intersections
from tiebot.config import TieConfig, TowelConfig


@pytest.fixture(scope="module")
def tie():
    return make_tie(TieConfig())


def _square(n=6, size=0.2):
    return make_towel(TowelConfig(width=size, length=size, rows=n, cols=5, num_candidates=4))


def test_flat_and_folded_tie_do_not_intersect(tie):
    assert count_self_intersections(tie.vertices, tie.faces) == 0
    # Fold the narrow half back over the wide half, 6 mm above it, around a round crease.
    v = tie.vertices.copy()
    x0, r = 0.0, 0.003
    m = v[:, 0] > x0
    ang = np.clip((v[m, 0] - x0) / r, 0, np.pi)
    over = v[m, 0] - x0 - np.pi * r
    v[m, 0] = np.where(ang < np.pi, x0 + r * np.sin(ang), x0 - over)
    v[m, 2] = r - r * np.cos(ang)
    assert count_self_intersections(v, tie.faces) == 0


def test_strip_passing_through_itself_is_found(tie):
    v = tie.vertices.copy()
    # Stand the narrow third up and push it down through the wide part: a real intersection.
    m = v[:, 0] > 0.25
    v[m, 2] = (v[m, 0] - 0.25) - 0.2
    v[m, 0] = -0.4
    pairs = self_intersections(v, tie.faces)
    assert len(pairs) > 0
    assert np.all(pairs[:, 0] < pairs[:, 1])
    shared = [(set(tie.faces[a]) & set(tie.faces[b])) for a, b in pairs]
    assert not any(shared)


def test_two_sheets_crossing_count():
    sq = _square()
    a = sq.vertices
    b = sq.vertices[:, [0, 2, 1]] + [0.013, 0.007, 0.011]  # the square stood up across the first
    v = np.vstack([a, b])
    f = np.vstack([sq.faces, sq.faces + len(a)])
    assert count_self_intersections(v, f) > 0
    assert count_self_intersections(np.vstack([a, b + [0, 0, 0.2]]), f) == 0


def _poly(*pts):
    return np.array(pts, dtype=float)


def test_gauss_code_of_a_straight_and_a_curl():
    assert len(gauss_code(_poly((0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)))) == 0
    curl = _poly((0, 0, 0), (2, 0, 0), (2, 1, 0.01), (1, 1, 0.01), (1, -1, 0.01))
    code = gauss_code(curl)
    assert len(code) == 1 and code.word == "U1 O1"
    c = code.crossings[0]
    assert c.point == pytest.approx((1.0, 0.0)) and c.over == 1 and c.gap == pytest.approx(0.01)
    assert c.arcs == pytest.approx((1.0, 5.0), abs=1e-3)
    flipped = curl.copy()
    flipped[2:, 2] = -0.01
    assert gauss_code(flipped).word == "O1 U1"


def test_gauss_code_of_an_open_trefoil_alternates():
    t = np.linspace(0.05, 2 * np.pi - 0.05, 600)
    pts = np.stack([np.sin(t) + 2 * np.sin(2 * t), np.cos(t) - 2 * np.cos(2 * t), -np.sin(3 * t)], axis=1) * 0.1
    code = gauss_code(pts)
    assert len(code) == 3
    assert code.alternating and code.word in ("O1 U2 O3 U1 O2 U3", "U1 O2 U3 O1 U2 O3")
    assert len({c.sign for c in code.crossings}) == 1  # a trefoil's crossings share handedness
    mirror = pts * [1, 1, -1]
    assert gauss_code(mirror).word != code.word and gauss_code(mirror).alternating


def test_same_as_compares_word_and_handedness_not_place():
    curl = _poly((0, 0, 0), (2, 0, 0), (2, 1, 0.01), (1, 1, 0.01), (1, -1, 0.01))
    code = gauss_code(curl)
    assert code.same_as(gauss_code(curl * [2, 2, 1] + [0.5, -0.3, 0]))  # moved and stretched on the table
    flipped = curl.copy()
    flipped[2:, 2] = -0.01
    assert not code.same_as(gauss_code(flipped))  # other word
    mirror = gauss_code(curl * [-1, 1, 1])  # the same word, the other hand
    assert mirror.word == code.word and not code.same_as(mirror)
    assert not code.same_as(gauss_code(_poly((0, 0, 0), (3, 0, 0))))


def test_non_alternating_diagram():
    # A curl laid twice over the standing part: O/U do not alternate.
    p = _poly((0, 0, 0), (4, 0, 0), (4, 1, 0.01), (1, 1, 0.01), (1, -1, 0.01), (3, -1, 0.02), (3, 1, 0.02))
    code = gauss_code(p)
    assert len(code) >= 2 and not code.alternating


def test_merge_distance_collapses_doubled_strand():
    s = np.linspace(0, 1, 200)
    out = np.stack([s, 0.004 * np.sin(40 * s), np.zeros_like(s)], 1)
    back = np.stack([s[::-1], -0.004 * np.sin(40 * s[::-1] + 0.5), np.full_like(s, 0.005)], 1)
    pts = np.vstack([out, back])
    assert len(gauss_code(pts)) > 5
    assert len(gauss_code(pts, merge_distance=1.5)) == 1


def test_coplanar_neighbours_on_a_table_are_not_intersections():
    # Two coplanar triangles side by side, close but apart (Open3D alone flags such pairs).
    v = np.array([[-0.1243, 0.0, 0.002], [-0.1036, 0.0, 0.002], [-0.1243, 0.0167, 0.002],
                  [-0.1036, -0.0164, 0.002], [-0.0829, -0.0161, 0.002], [-0.0829, 0.0, 0.002]])
    f = np.array([[0, 1, 2], [3, 4, 5]])
    assert count_self_intersections(v, f) == 0
    # Overlapping coplanar triangles do intersect.
    v2 = v.copy()
    v2[3:, 0] -= 0.03
    v2[3:, 1] += 0.01
    assert count_self_intersections(v2, f) == 1
