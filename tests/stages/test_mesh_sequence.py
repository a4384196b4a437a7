"""Stage mesh_sequence: one method over a segment, killed mid-run and resumed.

The frames are made here: a flat tie sliding 1 cm per frame, its cloud and matches written
out, so the test needs no rendering; a hand over its narrow tip hides the tip from the cloud
and carries it (the hand term's grasp is the loop's state, which a resumed run must restore). The run is killed with SIGKILL (a real kill, in a child
process) after it has finished some frames; the rerun must keep those frames untouched, do
the rest, and end with the same meshes as a run that was never killed.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.conftest import ROOT

CHILD = r'''
import sys, numpy as np
from pathlib import Path
sys.path.insert(0, sys.argv[2])
from tests.stages.test_mesh_sequence import make_inputs
from tiebot.stages.mesh_sequence import run_method
cfg, tpl, frames, start = make_inputs()
run_method(cfg, "flip-0", sys.argv[3], tpl, frames, start, None, Path(sys.argv[1]), None, "test")
'''


def make_inputs(n=6):
    from tiebot.cloth.template import make_tie
    from tiebot.config import Config
    from tiebot.perception.hand import HandMotion
    from tiebot.real2sim.hfm import FrameInput, surface_samples

    base = Config()
    cfg = base.model_copy(update={"mesh_sequence": base.mesh_sequence.model_copy(
        update={"hfm": base.mesh_sequence.hfm.model_copy(update={"settle_steps": 15})})})
    tpl = make_tie(cfg.template.tie)
    start = tpl.vertices + [0.0, 0.0, cfg.sim.particle_radius]
    face, bary = surface_samples(tpl, 1500, seed=1)
    frames = []
    for t in range(1, n + 1):
        prev, cur = start + [0.0, 0.01 * (t - 1), 0.0], start + [0.0, 0.01 * t, 0.0]
        p0 = np.einsum("nk,nkd->nd", bary, prev[tpl.faces[face]])[:300]
        matches = np.c_[np.zeros((300, 4)), p0, p0 + [0.0, 0.01, 0.0]]
        hidden = (tpl.uv[tpl.faces[face], 0] > 0.93).any(axis=1)  # under the hand
        cloud, cloud0 = (np.einsum("nk,nkd->nd", bary, x[tpl.faces[face]])[~hidden] for x in (cur, prev))
        tip = prev[tpl.uv[:, 0] > 0.93] + [0.0, 0.0, 0.02]
        hand = HandMotion(tip, tip + [0.0, 0.01, 0.0], cloud0)
        frames.append(FrameInput(t, cloud, np.full((len(cloud), 3), 0.5), matches, hand))
    return cfg, tpl, frames, start


def _run(out: Path, method: str):
    from tiebot.stages.mesh_sequence import run_method

    cfg, tpl, frames, start = make_inputs()
    return run_method(cfg, "flip-0", method, tpl, frames, start, None, out, None, "test")


@pytest.mark.parametrize("method", ["no_kp", "cpd"])
def test_a_killed_run_resumes_from_its_last_frame(tmp_path, method):
    from tiebot.io.mesh import read_ply

    ref = _run(tmp_path / "ref", method)
    assert list(ref.frame) == [1, 2, 3, 4, 5, 6]
    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(out), str(ROOT), method], env=env, cwd=ROOT)
    progress = out / "progress.json"
    deadline = time.time() + 240
    while time.time() < deadline and child.poll() is None:
        try:
            if len(json.loads(progress.read_text())["rows"]) >= 2:
                break
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            pass
        time.sleep(0.05)
    assert child.poll() is None, "the child finished before it could be killed"
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    done = json.loads(progress.read_text())["rows"]
    assert 2 <= len(done) < 6 and not (out / "frames.csv").exists()
    stamp = {r["frame"]: (out / f"frame_{r['frame']:04d}.ply").stat().st_mtime_ns for r in done}
    resumed = _run(out, method)
    assert list(resumed.frame) == [1, 2, 3, 4, 5, 6]
    for t, ns in stamp.items():  # finished frames are not redone
        assert (out / f"frame_{t:04d}.ply").stat().st_mtime_ns == ns
    for t in range(1, 7):  # and the result is the never-killed run's
        np.testing.assert_array_equal(read_ply(out / f"frame_{t:04d}.ply").vertices, read_ply(tmp_path / "ref" / f"frame_{t:04d}.ply").vertices)
    pd.testing.assert_series_equal(resumed.chamfer_m, ref.chamfer_m)
    if method != "cpd":
        assert (ref.held > 0).all()  # the hand held the tip in every frame, so resuming restored the grasp
        pd.testing.assert_series_equal(resumed.held, ref.held)
    # No temporary files left behind by the kill.
    assert not [p for p in out.iterdir() if ".tmp" in p.name]


def test_changed_inputs_restart_the_segment(tmp_path):
    out = tmp_path / "seg"
    _run(out, "no_kp")
    (out / "marker").write_text("old")
    from tiebot.stages.mesh_sequence import run_method

    cfg, tpl, frames, start = make_inputs()
    run_method(cfg, "flip-0", "no_kp", tpl, frames, start + [0.0, 0.0, 0.001], None, out, None, "other inputs")
    assert not (out / "marker").exists()  # the old segment's files were cleared, not mixed in


def test_changed_code_restarts_the_segment(tmp_path, monkeypatch):
    """Outputs persist across DVC runs: frames made by older code must not be resumed."""
    from tiebot.stages import mesh_sequence

    out = tmp_path / "seg"
    _run(out, "no_kp")
    (out / "marker").write_text("old")
    _run(out, "no_kp")
    assert (out / "marker").exists()  # same code and inputs: the finished segment is kept
    monkeypatch.setattr(mesh_sequence, "code_digest", lambda: "other code")
    _run(out, "no_kp")
    assert not (out / "marker").exists()
