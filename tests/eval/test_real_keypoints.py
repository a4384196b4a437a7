"""Reference keypoints on a mesh without keypoint indices (the authors' tie1 meshes)."""

import numpy as np
import pytest

from tests.conftest import ROOT
from tiebot.cloth.keypoint_frames import keypoint_poses
from tiebot.cloth.material import transfer
from tiebot.cloth.template import make_tie
from tiebot.config import TieConfig
from tiebot.eval.keypoints import pose_errors, true_keypoint_poses
from tiebot.eval.real_keypoints import authors_mesh, reference_keypoints, reference_poses

TIE1 = ROOT.parent / "shared/data/tiebot-web/tie1"


def test_reference_keypoints_of_our_own_template_are_its_keypoints():
    tpl = make_tie(TieConfig())
    kp, u = reference_keypoints(tpl.vertices, tpl.faces, TieConfig().keypoint_fractions)
    s = tpl.midline_arclength()
    found = [s[int(np.flatnonzero(tpl.midline == k)[0])] if k in tpl.midline else np.nan for k in kp]
    expected = [s[int(np.flatnonzero(tpl.midline == k)[0])] for k in tpl.keypoints]
    # On the midline, and within one row (1.9 cm) of ours.
    assert all(k in tpl.midline for k in kp)
    np.testing.assert_allclose(found, expected, atol=0.02)
    assert u.min() == pytest.approx(0.0) and u.max() == pytest.approx(1.0, abs=0.02)
    # The reference axes of the flat template agree with the template's own.
    poses = reference_poses(tpl.vertices, tpl.faces, kp, u)
    err = pose_errors(poses, keypoint_poses(tpl.vertices, tpl.faces, tpl.uv, kp))
    assert err["z"].max() < 1e-6 and err["x"].max() < 5.0


def test_truth_through_uv_on_another_triangulation():
    coarse, fine = make_tie(TieConfig(rows=71)), make_tie(TieConfig())
    lifted = coarse.vertices + [0.0, 0.0, 0.05]
    carried = transfer(coarse.uv, coarse.faces, lifted, fine.uv)
    assert np.abs(carried[:, 2] - 0.05).max() < 1e-9 and np.abs(carried[:, :2] - fine.vertices[:, :2]).max() < 0.01
    true = true_keypoint_poses(coarse, lifted, fine.uv[fine.keypoints])
    own = keypoint_poses(fine.vertices + [0, 0, 0.05], fine.faces, fine.uv, fine.keypoints)
    err = pose_errors(true, own)
    assert err["position"].max() < 0.01 and err["z"].max() < 1e-6 and err["x"].max() < 1.0


@pytest.mark.skipif(not (TIE1 / "185.glb").exists(), reason="../shared/data/tiebot-web not beside the repo")
def test_authors_meshes_give_evenly_spaced_reference_keypoints():
    from tiebot.cloth.keypoint_frames import geodesic_distances

    for frame in (185, 1657):
        v, f = authors_mesh(TIE1, frame)
        assert v.shape == (365, 3) and f.shape == (484, 3) and f.max() == 364
        kp, u = reference_keypoints(v, f, TieConfig().keypoint_fractions)
        np.testing.assert_allclose(u[kp], TieConfig().keypoint_fractions, atol=0.03)
        d = geodesic_distances(v, f, kp[:1])[0][kp]  # along the tie from the first keypoint
        assert np.all(np.diff(d) > 0)
