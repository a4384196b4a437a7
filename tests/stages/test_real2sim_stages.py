"""Stages mesh_align, mesh_sequence and real2sim_table end to end at a tiny size.

The recording: a rendered tie 0.8 times the template's length sliding 1 cm per frame, with
phase starts at frames 0 and 2 (two segments). Real sizes and figures: docs/real2sim.md.
"""

import json

import numpy as np
import pandas as pd
import pytest
import yaml

from tests.conftest import ROOT
from tests.perception.conftest import render_tie_frames
from tiebot.config import resolve
from tiebot.io.recording import read_recording, write_recording
from tiebot.stages import keypoints, match, mesh_align, mesh_sequence, real2sim_table, segment, template


def tiny_config():
    raw = yaml.safe_load(open(ROOT / "params.yaml"))
    k = raw["keypoints"]
    k["data"].update(shapes=2, views=1, hold_steps=5, release_steps=5, workers=1)
    k["train"].update(steps=3, retrain_steps=2, batch=2)
    raw["demo"]["cases"] = ["knot"]
    ms = raw["mesh_sequence"]
    ms["workers"] = 1
    ms["align"].update(scale=True, settle_steps=20)  # the recorded tie is shorter than the template
    # A Chamfer threshold no fit meets: every keypoint method retrains once, as its budget allows.
    ms["hfm"].update(settle_steps=10, chamfer_threshold=1e-4, max_retrains=1)
    ms["segments"] = {"knot-0": {"case": "knot", "index": 0, "prev": "align"}, "knot-1": {"case": "knot", "index": 1, "prev": "knot-0"}}
    return resolve(raw)


@pytest.fixture(scope="module")
def run_all(tmp_path_factory):
    root = tmp_path_factory.mktemp("r2s")
    calib, frames = render_tie_frames([0.0, 0.01, 0.02, 0.03])
    (root / "demo").mkdir()
    meta = {"tiebot": {"case": "knot", "cloth": "tie", "phase_starts": json.dumps([0, 2])}}
    write_recording(root / "demo/knot.mcap", calib, frames, metadata=meta)
    cfg = tiny_config()
    template.run(cfg, out_dir=root / "templates", report_dir=root / "reports")
    segment.run(cfg, root / "demo", root / "segment", root / "reports")
    match.run(cfg, root / "segment", root / "demo", root / "match", root / "reports")
    keypoints.run(cfg, root / "templates", root / "demo", root / "segment", root / "models", root / "keypoints", root / "reports")
    info = mesh_align.run(cfg, "knot", root / "templates", root / "segment", root / "demo", root / "mesh")
    seg = [mesh_sequence.run(cfg, key, root / "segment", root / "match", root / "models", root / "mesh") for key in ("knot-0", "knot-1")]
    table = real2sim_table.run(cfg, root / "demo", root / "segment", root / "mesh", root / "reports", root / "models")
    return root, cfg, info, seg, table


def test_alignment_fits_the_shorter_tie(run_all):
    root, _, info, _, _ = run_all
    assert info["source"] == "automatic" and info["front_up"]
    assert info["length_scale"] == pytest.approx(0.8, abs=0.05)
    assert info["error_m"] < 0.02


def test_segments_run_every_method_and_chain(run_all):
    root, cfg, _, seg, _ = run_all
    assert seg[0]["frames"] == [1, 1] and seg[1]["frames"] == [2, 3]
    for key in ("knot-0", "knot-1"):
        for m in cfg.mesh_sequence.methods:
            rows = pd.read_csv(root / f"mesh/knot/{key}/{m}/frames.csv")
            assert (root / f"mesh/knot/{key}/{m}/last.ply").is_file() and rows["intersections"].ge(0).all()
            # The threshold is out of reach: every frame is flagged, none dropped.
            assert rows["flag"].str.contains("above the threshold").all()
    # Each keypoint method retrained once per segment and kept its detector as an output.
    for m in ("ours", "no_fm", "no_lf"):
        assert seg[0]["methods"][m]["retrains"] == 1 and (root / f"mesh/knot/knot-0/{m}/detector.pt").is_file()
    assert seg[0]["methods"]["no_kp"]["retrains"] == 0
    rec = read_recording(root / "mesh/knot/knot-1/ours.mcap")
    src = read_recording(root / "segment/knot.mcap")
    assert [f.t_ns for f in rec.frames] == [src.frames[2].t_ns, src.frames[3].t_ns] and rec.frames[0].mesh[0].shape == (cfg.template.tie.rows * cfg.template.tie.cols, 3)


def test_table2_has_every_method_and_its_figures(run_all):
    root, cfg, _, _, table = run_all
    assert set(table["knot"]) == set(cfg.mesh_sequence.methods)
    frames = pd.read_csv(root / "reports/table2/frames.csv")
    assert sorted(frames.frame.unique()) == [0, 1, 2, 3]
    assert np.isfinite(frames.error_m).all() and frames.error_m.lt(0.2).all()
    assert "| knot |" in (root / "reports/table2/table2.md").read_text()
    for png in ("curves.png", "contact.png", "knot_overlay.png"):
        assert (root / "reports/table2" / png).stat().st_size > 0


def test_bad_segment_names_the_problem(run_all, tmp_path):
    root, cfg, _, _, _ = run_all
    with pytest.raises(KeyError, match="knot-7"):
        mesh_sequence.run(cfg, "knot-7", root / "segment", root / "match", root / "models", root / "mesh")
    from tiebot.io.recording import RecordingError

    with pytest.raises(RecordingError, match="knot.mcap"):
        mesh_sequence.run(cfg, "knot-0", tmp_path, root / "match", root / "models", root / "mesh")
