"""The first-frame detection on the paper's real tie1 clouds, splatted over our table."""

from pathlib import Path

import numpy as np
import pytest

from tests.conftest import ROOT
from tiebot.config import Config
from tiebot.eval.perception import mask_iou
from tiebot.eval.real_tie1 import metres_per_unit, real_views
from tiebot.perception.segment import ClassicalSegmenter

TIE1 = ROOT.parent / "shared/data/tiebot-web/tie1"
pytestmark = pytest.mark.skipif(not (TIE1 / "185_pc.glb").exists(), reason="../shared/data/tiebot-web not beside the repo")


def test_scale_makes_the_laid_out_tie_about_a_tie_long():
    s = metres_per_unit(TIE1)
    assert 0.2 < s < 0.3  # README: ≈ 5.9 units long ↔ 1.45 m


def test_default_detection_finds_the_real_tie_in_every_frame():
    cfg = Config()
    ious = []
    for n, frame, truth, calib in real_views(cfg, TIE1):
        res = ClassicalSegmenter(cfg.segment, calib, cfg.seed, f"tie1/{n}").segment(frame)
        ious.append(mask_iou(res.mask, truth))
    print("tie1 IoU per frame:", np.round(ious, 3))
    # Measured (2-core CPU): median 0.956, worst 0.75 where the knotted tie stands > 3 cm high.
    assert np.median(ious) > 0.9 and min(ious) > 0.7
