"""The two pipeline drivers (dvc.yaml and the Prefect flow) and the CLI, on a temporary copy."""

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from tests.conftest import ROOT
from tiebot.cli import STAGES, build_parser

BIN = Path(sys.executable).parent


def _env():
    env = dict(os.environ)
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    env.update(GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@t", GIT_COMMITTER_NAME="t", GIT_COMMITTER_EMAIL="t@t")
    return env


@pytest.fixture
def project(tmp_path):
    """The project's committed-or-unignored files copied into a fresh git repo, without outputs."""
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    dst = tmp_path / "proj"
    for rel in files:
        src = ROOT / rel
        if src.is_file() and not rel.startswith(("reports/", "data/")):
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)
    (dst / "data").mkdir(exist_ok=True)
    shutil.copy2(ROOT / "data/.gitignore", dst / "data/.gitignore")
    env = _env()
    subprocess.run(["git", "init", "-q"], cwd=dst, check=True, env=env)
    subprocess.run(["git", "add", "-A"], cwd=dst, check=True, env=env)
    subprocess.run(["git", "commit", "-qm", "copy"], cwd=dst, check=True, env=env)
    return dst


def test_cli_has_a_subcommand_with_help_for_every_dvc_stage(capsys):
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for name, st in stages.items():
        assert (st["do"] if "foreach" in st else st)["cmd"].split()[:2] == ["tiebot", name]
        assert name in STAGES
        with pytest.raises(SystemExit) as exc:
            build_parser().parse_args([name, "--help"])
        assert exc.value.code == 0
        assert "--params" in capsys.readouterr().out


def test_cli_reports_bad_params(tmp_path, capsys):
    from tiebot.cli import main

    bad = tmp_path / "p.yaml"
    bad.write_text("template:\n  tie:\n    colz: 3\n")
    assert main(["template", "--params", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "template.tie.colz" in capsys.readouterr().err


# The drivers are tested on the quick `template` stage; the demo stage has its own test, and
# `make pipeline` runs the whole DAG.


def test_dvc_repro_runs_then_is_a_noop(project):
    env = _env()
    run = subprocess.run([str(BIN / "dvc"), "repro", "template"], cwd=project, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    assert (project / "data/templates/views.mcap").exists()
    t0 = time.perf_counter()
    again = subprocess.run([str(BIN / "dvc"), "repro", "template"], cwd=project, env=env, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    assert again.returncode == 0, again.stdout + again.stderr
    assert "didn't change, skipping" in again.stdout and "Running stage" not in again.stdout
    print(f"no-op dvc repro: {elapsed:.2f} s")


def test_prefect_flow_runs_and_caches(project):
    env = _env()
    env["PREFECT_HOME"] = str(project / ".prefect")
    env.pop("PREFECT_API_URL", None)
    cmd = [sys.executable, "flows/pipeline.py", "--stages", "template"]
    first = subprocess.run(cmd, cwd=project, env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stdout + first.stderr
    out = project / "data/templates/tie.ply"
    stamp = out.stat().st_mtime_ns
    second = subprocess.run(cmd, cwd=project, env=env, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stdout + second.stderr
    assert out.stat().st_mtime_ns == stamp  # cached: the stage did not run again
    out.unlink()
    third = subprocess.run(cmd, cwd=project, env=env, capture_output=True, text=True, timeout=300)
    assert third.returncode == 0, third.stdout + third.stderr
    assert out.exists()  # outputs gone: the cache is refreshed and the stage runs


def test_flow_mirrors_dvc_yaml():
    sys.path.insert(0, str(ROOT / "flows"))
    try:
        import pipeline
    finally:
        sys.path.pop(0)
    stages = pipeline.load_stages(ROOT)
    # DVC's own expansion of foreach stages, names and commands.
    listed = subprocess.run([str(BIN / "dvc"), "stage", "list", "--name-only"], cwd=ROOT, env=_env(), capture_output=True, text=True, check=True)
    assert list(stages) == listed.stdout.split()
    assert stages["mesh_sequence@knot-1"]["cmd"].endswith("--segment knot-1 --input data/segment --matches data/match --models models/keypoints --out data/mesh")
    assert "data/mesh/knot/knot-0" in stages["mesh_sequence@knot-1"]["deps"]
    graph = pipeline.upstream(stages)
    assert all(dep in stages for deps in graph.values() for dep in deps)
    assert graph["mesh_sequence@knot-1"] >= {"mesh_sequence@knot-0", "keypoints", "match"}
    assert {f"mesh_sequence@{k}" for k in ("knot-5", "flip-0")} <= graph["real2sim_table"]
