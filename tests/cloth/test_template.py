import numpy as np
import pytest

from tiebot.cloth.template import FRONT, BACK, load_template, make_tie, make_towel, save_template, tie_width
from tiebot.config import TieConfig, TowelConfig
from tiebot.io.mesh import MeshFileError


@pytest.fixture(scope="module")
def tie():
    return make_tie(TieConfig())


@pytest.fixture(scope="module")
def towel():
    return make_towel(TowelConfig())


def _shoelace(poly):
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_tie_dimensions_and_area(tie):
    cfg = TieConfig()
    ext = np.ptp(tie.vertices, axis=0)
    assert ext[0] == pytest.approx(1.45, abs=1e-9)
    assert ext[1] == pytest.approx(cfg.wide_width, rel=0.02)
    assert ext[2] == 0.0
    # Triangles tile the outline exactly: their area equals the border polygon's.
    assert tie.area == pytest.approx(_shoelace(tie.vertices[tie.boundary_loop()]), rel=1e-9)
    # ...and the outline is the tapered strip less the four tip corners (two right triangles per end).
    s = np.linspace(0, 1.45, 20001)
    strip = np.trapezoid(tie_width(cfg, s), s)
    corners = 0.5 * cfg.wide_width * cfg.wide_width / 2 + 0.5 * cfg.narrow_width * cfg.narrow_width / 2
    assert tie.area == pytest.approx(strip - corners, rel=0.01)


def test_tie_width_tapers_from_wide_to_narrow(tie):
    cfg = TieConfig()
    rows = tie.vertices.reshape(tie.rows, tie.cols, 3)
    widths = rows[:, -1, 1] - rows[:, 0, 1]
    assert widths[0] == pytest.approx(cfg.wide_width)
    assert widths[-1] == pytest.approx(cfg.narrow_width)
    assert np.all(np.diff(widths) <= 1e-12)


def test_tips_are_pointed(tie):
    rows = tie.vertices.reshape(tie.rows, tie.cols, 3)
    mid = tie.cols // 2
    # The midline vertex leads each end row; the edge vertices sit half a width behind.
    assert rows[0, mid, 0] < rows[0, 0, 0] and rows[0, mid, 0] < rows[0, -1, 0]
    assert rows[-1, mid, 0] > rows[-1, 0, 0] and rows[-1, mid, 0] > rows[-1, -1, 0]
    assert rows[0, 0, 0] - rows[0, mid, 0] == pytest.approx(TieConfig().wide_width / 2)
    # No column folds back on itself (every triangle keeps its orientation).
    assert np.all(np.diff(rows[:, :, 0], axis=0) > 0)


def test_front_faces_point_up_and_sides(tie):
    v, f = tie.vertices, tie.faces
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert np.all(n[:, 2] > 0)
    rf, side = tie.render_faces()
    assert len(rf) == 2 * len(f) and (side == FRONT).sum() == (side == BACK).sum() == len(f)
    assert np.array_equal(rf[side == BACK], f[:, ::-1])


def test_uv_ranges(tie, towel):
    for tpl in (tie, towel):
        assert tpl.uv.min() == pytest.approx(0.0) and tpl.uv.max() == pytest.approx(1.0)
        u_mid = tpl.uv[tpl.midline, 0]
        assert u_mid[0] == 0.0 and u_mid[-1] == 1.0 and np.all(np.diff(u_mid) > 0)
        assert np.allclose(tpl.uv[tpl.midline, 1], 0.5)


def test_candidates_evenly_spaced_along_midline(tie):
    assert len(tie.candidates) == 40 and len(np.unique(tie.candidates)) == 40
    assert set(tie.candidates) <= set(tie.midline)
    s = tie.midline_arclength()
    pos = {int(v): k for k, v in enumerate(tie.midline)}
    cs = s[[pos[int(c)] for c in tie.candidates]]
    gaps = np.diff(cs)
    assert cs[0] == 0.0 and cs[-1] == pytest.approx(1.45)
    assert gaps.max() - gaps.min() < 1e-9  # rows - 1 = 78 = 2 * 39 in the default


def test_candidate_spacing_within_one_row_for_any_resolution():
    tpl = make_tie(TieConfig(rows=60))
    s = tpl.midline_arclength()
    pos = {int(v): k for k, v in enumerate(tpl.midline)}
    gaps = np.diff(s[[pos[int(c)] for c in tpl.candidates]])
    assert np.all(np.abs(gaps - 1.45 / 39) <= 1.45 / 59 + 1e-9)


def test_one_ring_grasp_regions(tie):
    for c, ring in zip(tie.candidates, tie.candidate_rings):
        assert c in ring
        # Every ring vertex shares an edge with the candidate, and all neighbours are present.
        d = np.linalg.norm(tie.vertices[ring] - tie.vertices[c], axis=1)
        assert d.max() < 0.05
    inner = tie.candidates[20]
    assert len(tie.one_ring(int(inner))) == 7  # centre + 6 on the mirrored triangulation
    patch = tie.grasp_region(int(inner), radius=0.015)
    assert set(tie.one_ring(int(inner))) <= set(patch)


def test_keypoints(tie):
    assert len(tie.keypoints) == 5 and set(tie.keypoints) <= set(tie.midline)
    u = tie.uv[tie.keypoints, 0]
    assert np.all(np.diff(u) > 0)
    assert np.allclose(u, [0.03, 0.25, 0.5, 0.75, 0.97], atol=0.5 / (tie.rows - 1) + 1e-9)


def test_towel(towel):
    ext = np.ptp(towel.vertices, axis=0)
    assert ext[0] == pytest.approx(0.75) and ext[1] == pytest.approx(0.45)
    assert towel.area == pytest.approx(0.75 * 0.45)
    loop = set(towel.boundary_loop())
    assert len(towel.candidates) == 40 and set(towel.candidates) <= loop
    assert towel.candidates[0] == 0
    corners = towel.vertices[towel.keypoints[:4], :2]
    assert np.allclose(np.abs(corners), [0.375, 0.225])


def test_template_file_round_trip(tie, tmp_path):
    save_template(tie, tmp_path / "tie.ply")
    back = load_template(tmp_path / "tie.ply")
    assert back.name == "tie" and (back.rows, back.cols) == (tie.rows, tie.cols)
    assert np.array_equal(back.faces, tie.faces)
    assert np.allclose(back.vertices, tie.vertices) and np.allclose(back.uv, tie.uv, atol=1e-7)
    for k in ("midline", "keypoints", "candidates"):
        assert np.array_equal(getattr(back, k), getattr(tie, k))


def test_template_file_errors(tmp_path):
    with pytest.raises(MeshFileError, match="not found"):
        load_template(tmp_path / "missing.ply")
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"hello")
    with pytest.raises(MeshFileError, match="junk.ply"):
        load_template(junk)


def test_keypoint_arclength_follows_the_fractions(tie):
    """The keypoints' arc lengths along the rest midline, which the ruler decoding measures
    against: the configured fractions of the midline's length, to within one row."""
    arc = tie.keypoint_arclength()
    length = tie.midline_arclength()[-1]
    row = length / (tie.rows - 1)
    np.testing.assert_allclose(arc, np.asarray(TieConfig().keypoint_fractions) * length, atol=row)
    assert (np.diff(arc) > 0).all()
