"""Stages keypoints and keypoint_table end to end at a tiny size (the real sizes: docs/keypoints.md)."""

import json
import numpy as np
import pandas as pd
import pytest
import yaml

from tests.conftest import ROOT
from tests.perception.conftest import render_tie_frames
from tiebot.config import resolve
from tiebot.io.recording import read_recording, write_recording
from tiebot.nets.keypoint_train import load_checkpoint
from tiebot.stages import keypoint_table, keypoints, segment


TIE1 = ROOT.parent / "shared/data/tiebot-web/tie1"


def tiny_config(real):
    raw = yaml.safe_load(open(ROOT / "params.yaml"))
    k = raw["keypoints"]
    k["data"].update(shapes=2, views=1, rs_shapes=2, rs_rounds=1, hold_steps=5, release_steps=5, workers=1)
    k["train"].update(steps=3, retrain_steps=2, batch=2)
    k["eval"].update(frames=2, real=real)
    raw["demo"]["cases"] = ["knot"]
    return resolve(raw)


@pytest.fixture(scope="module")
def stage_dirs(tmp_path_factory):
    root = tmp_path_factory.mktemp("kp")
    calib, frames = render_tie_frames([0.0, 0.01, 0.02])
    (root / "demo").mkdir()
    write_recording(root / "demo/knot.mcap", calib, frames, metadata={"tiebot": {"case": "knot", "cloth": "tie"}})
    cfg = tiny_config(str(TIE1) if (TIE1 / "185_pc.glb").exists() else None)
    from tiebot.stages import template

    template.run(cfg, out_dir=root / "templates", report_dir=root / "reports")
    segment.run(cfg, root / "demo", root / "segment", root / "reports")
    return root, cfg


def test_keypoints_stage_writes_a_checkpoint_and_keypoints_per_frame(stage_dirs):
    root, cfg = stage_dirs
    met = keypoints.run(cfg, root / "templates", root / "demo", root / "segment", root / "models", root / "keypoints", root / "reports")
    net, params, meta = load_checkpoint(root / "models/initial.pt")
    assert params == cfg.keypoints.net and meta["trained_near"] == "knot frame 0" and meta["steps"] == 3
    # No seconds in the checkpoint (they are in the metrics): the same training, the same bytes.
    assert not [k for k in meta if k.endswith("_s")]
    rec = read_recording(root / "keypoints/knot.mcap")
    assert len(rec) == 3 and all(f.keypoints.shape == (5, 4, 4) for f in rec.frames)
    R = rec.frames[0].keypoints[:, :3, :3]
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.tile(np.eye(3), (5, 1, 1)), atol=1e-5)
    table = pd.read_csv(root / "reports/keypoints/knot.csv")
    assert list(table.frame) == [0, 1, 2] and table["position_err"].notna().all()
    assert met["knot"]["frames"] == 3 and (root / "reports/keypoints/knot.png").stat().st_size > 0
    assert json.loads((root / "reports/metrics/keypoints.json").read_text())["initial_training"]["shapes"] == 2


def test_keypoint_table_compares_iterative_rs_and_initial(stage_dirs):
    root, cfg = stage_dirs
    if not (root / "models/initial.pt").exists():
        keypoints.run(cfg, root / "templates", root / "demo", root / "segment", root / "models", root / "keypoints", root / "reports")
    met = keypoint_table.run(cfg, root / "templates", root / "demo", root / "segment", root / "models", root / "reports")
    assert met["frames"] == [1, 2] and len(met["retrains"]) == 2
    assert met["rs_training"]["steps"] == 2 * 2  # as many steps as the iterative retrains
    summary = pd.read_csv(root / "reports/table3/table3.csv", index_col=0)
    assert list(summary.index) == ["Iterative", "RS", "Initial", "Iterative + track", "RS + track", "Initial + track"]
    assert "| Iterative |" in (root / "reports/table3/table3.md").read_text()
    per_kp = pd.read_csv(root / "reports/table3/frames.csv")
    assert len(per_kp) == 6 * 2 * 5 and per_kp.visible.all()  # a flat tie in full view: every keypoint seen
    # In full view tracking replaces nothing: each tracked row is its detector's.
    assert (per_kp.source == "detected").all()
    np.testing.assert_array_equal(summary.loc["Iterative + track"].values, summary.loc["Iterative"].values)
    assert met["visible_only"]["Iterative"]["count"] == 10
    # The retrained detectors are outputs too.
    assert load_checkpoint(root / "models/table3/iterative_0002.pt")[2]["trained_near_frame"] == 1
    assert (root / "models/table3/rs.pt").is_file()
    if cfg.keypoints.eval.real is None:
        pytest.skip("../shared/data/tiebot-web not beside the repo")
    real = pd.read_csv(root / "reports/table3/real_tie1.csv")
    assert sorted(real.frame.unique()) == [185, 241, 297, 425, 473, 721, 769, 1049, 1201, 1297, 1505, 1561, 1657]
    assert set(met["real_tie1"]) >= {"Initial", "RS", "figure_method"}


def test_bad_inputs_name_the_file(stage_dirs, tmp_path):
    root, cfg = stage_dirs
    from tiebot.io.recording import RecordingError

    with pytest.raises(RecordingError, match="knot.mcap"):
        keypoints.run(cfg, root / "templates", tmp_path, root / "segment", tmp_path / "m", tmp_path / "k", tmp_path / "r")
    with pytest.raises(FileNotFoundError, match="initial.pt"):
        keypoint_table.run(cfg, root / "templates", root / "demo", root / "segment", tmp_path / "none", tmp_path / "r")
