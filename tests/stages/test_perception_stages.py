"""Stages segment and match on a small rendered recording with a fully hidden frame."""

import json
import shutil

import pandas as pd

from tests.perception.conftest import occluded_recording  # noqa: F401 - fixture
from tiebot.config import Config
from tiebot.io.recording import read_recording
from tiebot.stages import match, segment


def test_segment_then_match_flag_the_hidden_frame_and_go_on(occluded_recording, tmp_path):  # noqa: F811
    demo = tmp_path / "demo"
    demo.mkdir()
    shutil.copy(occluded_recording, demo / "occluded.mcap")
    cfg = Config()
    seg = segment.run(cfg, demo, tmp_path / "segment", tmp_path / "reports", cases=("occluded",))
    assert seg["occluded"]["flagged"] == 1 and seg["occluded"]["frames"] == 4
    rec = read_recording(tmp_path / "segment/occluded.mcap")
    flags = json.loads(rec.metadata["segment"]["flags"])
    assert list(flags) == ["1"] and "occluded" in flags["1"]
    assert rec.frames[0].points.shape[1] == 3 and len(rec.frames[0].points) > 1000
    assert rec.frames[0].point_colors.shape == rec.frames[0].points.shape
    assert not rec.frames[1].mask.any() and rec.frames[2].mask.any()
    table = pd.read_csv(tmp_path / "reports/segment/occluded.csv")
    assert list(table["flag"].fillna("").astype(bool)) == [False, True, False, False]
    assert table["iou"][[0, 2, 3]].min() > 0.95

    met = match.run(cfg, tmp_path / "segment", demo, tmp_path / "match", tmp_path / "reports", cases=("occluded",))
    assert met["occluded"]["pairs"] == 3 and met["occluded"]["flagged"] == 2
    out = read_recording(tmp_path / "match/occluded.mcap")
    mflags = json.loads(out.metadata["match"]["flags"])
    assert sorted(mflags) == ["1", "2"] and all("segment flagged frame" in v for v in mflags.values())
    pairs = pd.read_csv(tmp_path / "reports/match/occluded.csv")
    last = pairs.iloc[-1]  # frame 2 → 3: a 1 cm slide with a hand on the tie
    assert last["matches"] > 200 and last["precision_1cm"] > 0.95
    assert out.frames[3].matches.shape[1] == 10
    assert (tmp_path / "reports/match/occluded.png").stat().st_size > 0
    assert json.loads((tmp_path / "reports/metrics/match.json").read_text())["occluded"]["pairs"] == 3
