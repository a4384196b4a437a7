import hashlib
import json

import numpy as np
import pytest

from tiebot.cloth.template import load_template
from tiebot.io.recording import read_recording
from tiebot.stages import template


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    from tiebot.config import Config

    root = tmp_path_factory.mktemp("stage")
    metrics = template.run(Config(), out_dir=root / "data", report_dir=root / "reports")
    return root, metrics


def test_outputs_exist(outputs):
    root, metrics = outputs
    for p in ("data/tie.ply", "data/towel.ply", "data/views.mcap", "reports/templates/tie.png", "reports/templates/towel.png"):
        assert (root / p).stat().st_size > 0, p
    assert json.loads((root / "reports/metrics/template.json").read_text()) == metrics
    assert metrics["tie"]["num_candidates"] == 40 and metrics["tie"]["candidate_spacing_spread_m"] == 0.0
    assert not list(root.rglob(".tmp-*"))


def test_views_recording_follows_the_contract(outputs):
    root, _ = outputs
    rec = read_recording(root / "data/views.mcap")
    assert json.loads(rec.metadata["tiebot"]["views"]) == ["tie/front", "tie/back", "towel/front", "towel/back"]
    tie = load_template(root / "data/tie.ply")
    for k, f in enumerate(rec.frames):
        tpl = tie if k < 2 else load_template(root / "data/towel.ply")
        verts, faces = f.mesh_gt
        assert np.array_equal(faces, tpl.faces)
        assert f.mask.sum() > 1000 and len(f.points) == f.mask.sum()
        # The segmented cloud lies on the ground-truth cloth (1 mm above the table).
        assert np.abs(f.points[:, 2] - 1e-3).max() < 1.5e-3
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        assert np.all(f.points[:, :2] >= lo[:2] - 5e-3) and np.all(f.points[:, :2] <= hi[:2] + 5e-3)
    front, back = rec.frames[0], rec.frames[1]
    assert front.point_colors[:, 0].mean() > front.point_colors[:, 2].mean()
    assert back.point_colors[:, 2].mean() > back.point_colors[:, 0].mean()


def test_stage_is_deterministic(outputs, tmp_path):
    from tiebot.config import Config

    root, _ = outputs
    template.run(Config(), out_dir=tmp_path / "data", report_dir=tmp_path / "reports")
    for rel in ("data/tie.ply", "data/towel.ply", "data/views.mcap", "reports/templates/tie.png"):
        a = hashlib.sha256((root / rel).read_bytes()).hexdigest()
        b = hashlib.sha256((tmp_path / rel).read_bytes()).hexdigest()
        assert a == b, rel
