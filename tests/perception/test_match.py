"""Matching: flow proposals, 3-D filters, and the LoFTR plug-in seam."""

import numpy as np
import pytest

from tiebot.config import Config
from tiebot.perception.match import MatcherError, filter_and_lift, make_matcher, motion_outliers
from tiebot.render.camera import frame_camera

from .conftest import render_tie_frames


def test_flow_matches_a_slid_tie_within_a_centimetre():
    calib, (f0, f1) = render_tie_frames([0.0, 0.01])
    cfg = Config().match
    p0, p1 = make_matcher(cfg).propose(f0.color, f1.color, f0.mask_gt)
    res = filter_and_lift(cfg, p0, p1, frame_camera(calib, f0), frame_camera(calib, f1), f0.depth, f1.depth, f0.mask_gt, f1.mask_gt)
    assert res.flag is None and len(res.matches) > 300
    motion = res.matches[:, 7:10] - res.matches[:, 4:7]
    assert np.median(np.abs(motion[:, 1] - 0.01)) < 0.002
    assert list(res.counts) == ["proposed", "on_masks", "off_depth_edges", "motion_consistent"]


def test_no_surviving_match_is_flagged_with_the_counts():
    calib, (f0, f1) = render_tie_frames([0.0, 5.0])
    cfg = Config().match
    p0, p1 = make_matcher(cfg).propose(f0.color, f1.color, f0.mask_gt)
    res = filter_and_lift(cfg, p0, p1, frame_camera(calib, f0), frame_camera(calib, f1), f0.depth, f1.depth, f0.mask_gt, f1.mask_gt)
    assert len(res.matches) == 0 and res.flag.startswith("no match survived: proposed")


def test_motion_outlier_against_its_neighbours():
    rng = np.random.default_rng(0)
    x0 = rng.uniform(0, 0.1, (50, 3))
    x1 = x0 + [0.01, 0.0, 0.0]
    x1[7] += [0.0, 0.02, 0.0]
    bad = motion_outliers(x0, x1, k=8, tol=0.004)
    assert bad[7] and bad.sum() == 1


def test_loftr_plugin_without_weights_fails_clearly(tmp_path):
    cfg = Config().match
    with pytest.raises(MatcherError, match="match.weights is not set"):
        make_matcher(cfg.model_copy(update={"method": "loftr"}))
    missing = tmp_path / "loftr_outdoor.ckpt"
    with pytest.raises(MatcherError, match=f"LoFTR checkpoint {missing} not found"):
        make_matcher(cfg.model_copy(update={"method": "loftr", "weights": str(missing)}))
