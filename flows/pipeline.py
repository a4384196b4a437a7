"""The whole pipeline as a Prefect 3 flow, read from dvc.yaml (the single source of truth).

Each dvc stage becomes a Prefect task that calls the same stage function through the
``tiebot`` CLI entry point, in-process. Tasks are cached on a key made of the stage's
command, the values of its params and the contents of its deps, exactly what DVC hashes;
a stage whose outputs were deleted runs again. Independent stages run concurrently on the
flow's task runner: the default thread pool, or Dask / Ray when ``--runner`` asks for it
(``pip install prefect-dask`` / ``prefect-ray``), which is how runs scale past one machine.

Runs with no server and no UI::

    python flows/pipeline.py                 # all stages
    python flows/pipeline.py --stages template
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Prefect reads these at import: keep its state inside the project, and give the temporary
# server time to start on a slow CI machine.
os.environ.setdefault("PREFECT_HOME", str(ROOT / ".prefect"))
os.environ.setdefault("PREFECT_RESULTS_LOCAL_STORAGE_PATH", str(ROOT / ".prefect" / "results"))
os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "90")
os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")

import yaml  # noqa: E402
from prefect import flow, task  # noqa: E402
from prefect.cache_policies import INPUTS  # noqa: E402


_VAR = re.compile(r"\$\{([^}]+)\}")


def _lookup(ctx: dict, path: str):
    """``a.b.c`` in nested dicts (DVC's templating paths)."""
    value = ctx
    for part in path.strip().split("."):
        if not isinstance(value, dict) or part not in value:
            raise KeyError(f"dvc.yaml: ${{{path}}} is not defined (params.yaml or the foreach item)")
        value = value[part]
    return value


def _interp(obj, ctx: dict):
    """DVC's ``${...}`` substitution in strings, lists and dicts (keys included)."""
    if isinstance(obj, str):
        whole = _VAR.fullmatch(obj)
        if whole:
            return _lookup(ctx, whole.group(1))
        return _VAR.sub(lambda m: str(_lookup(ctx, m.group(1))), obj)
    if isinstance(obj, list):
        return [_interp(o, ctx) for o in obj]
    if isinstance(obj, dict):
        return {_interp(k, ctx): _interp(v, ctx) for k, v in obj.items()}
    return obj


def _expand(spec: dict, params: dict) -> dict[str, dict]:
    """Stages with ``foreach``/``do`` expanded as DVC names them: ``name@key`` (dict items) or
    ``name@item`` (list items)."""
    out = {}
    for name, st in spec.items():
        if "foreach" not in st:
            out[name] = _interp(st, params)
            continue
        items = _interp(st["foreach"], params)
        pairs = items.items() if isinstance(items, dict) else ((str(i), i) for i in items)
        for key, item in pairs:
            out[f"{name}@{key}"] = _interp(st["do"], {**params, "item": item, "key": key})
    return out


def load_stages(root: Path = ROOT) -> dict[str, dict]:
    """Stages of dvc.yaml (``foreach`` expanded), in file order, with deps/outs/params as lists of str."""
    params = yaml.safe_load((root / "params.yaml").read_text()) or {}
    spec = _expand(yaml.safe_load((root / "dvc.yaml").read_text())["stages"], params)
    out = {}
    for name, st in spec.items():
        outs = []
        for key in ("outs", "metrics", "plots"):
            for o in st.get(key, []) or []:
                outs.append(next(iter(o)) if isinstance(o, dict) else o)
        params_used = []
        for p in st.get("params", []) or []:
            params_used += list(p) if isinstance(p, dict) else [p]
        out[name] = {"cmd": st["cmd"], "deps": list(st.get("deps", [])), "outs": outs, "params": params_used}
    return out


def upstream(stages: dict[str, dict]) -> dict[str, set[str]]:
    """For each stage, the stages producing one of its deps (a dep at or under an out)."""
    producers = [(o.rstrip("/"), n) for n, st in stages.items() for o in st["outs"]]
    graph = {}
    for name, st in stages.items():
        graph[name] = {
            n
            for d in st["deps"]
            for o, n in producers
            if n != name and (d.rstrip("/") == o or d.startswith(o + "/") or o.startswith(d.rstrip("/") + "/"))
        }
    return graph


def _hash_path(h: hashlib._Hash, path: Path) -> None:
    if path.is_dir():
        for p in sorted(path.rglob("*")):
            if p.is_file() and "__pycache__" not in p.parts:
                h.update(str(p.relative_to(path)).encode())
                h.update(p.read_bytes())
    elif path.is_file():
        h.update(path.read_bytes())
    else:
        h.update(b"<missing>")


def _param(params: dict, key: str):
    """A params value by DVC's dotted key (``demo.tie``); None if absent."""
    try:
        return _lookup(params, key)
    except KeyError:
        return None


def stage_key(root: Path, name: str, st: dict) -> str:
    """What DVC hashes for a stage: command, params values, dep contents."""
    params = yaml.safe_load((root / "params.yaml").read_text()) or {}
    h = hashlib.sha256()
    h.update(name.encode())
    h.update(st["cmd"].encode())
    h.update(json.dumps({k: _param(params, k) for k in st["params"]}, sort_keys=True, default=str).encode())
    for d in st["deps"]:
        h.update(d.encode())
        _hash_path(h, root / d)
    return h.hexdigest()


@task(cache_policy=INPUTS, persist_result=True, retries=1, retry_delay_seconds=2)
def run_stage(name: str, cmd: str, key: str, root: str) -> list[str]:
    """Run one dvc stage's command in-process; ``key`` (with ``name``) is the cache key."""
    from tiebot.cli import main

    argv = shlex.split(cmd)
    if argv[0] != "tiebot":
        raise ValueError(f"dvc.yaml stage {name!r}: cmd must start with 'tiebot', got {cmd!r}")
    if Path(os.getcwd()).resolve() != Path(root).resolve():
        raise RuntimeError(f"stage {name!r} must run in {root} (the flow changes into it)")
    rc = main(argv[1:])
    if rc != 0:
        raise RuntimeError(f"stage {name!r} failed with exit code {rc}")
    return argv


@flow(name="tiebot-pipeline", log_prints=True)
def pipeline(root: str = str(ROOT), only: list[str] | None = None) -> dict[str, str]:
    """Run the dvc.yaml DAG wave by wave; returns each stage's cache key.

    Commands in dvc.yaml use paths relative to the project, so the flow runs in ``root``
    (changed into once here: threads share the working directory).
    """
    rootp = Path(root).resolve()
    cwd = os.getcwd()
    os.chdir(rootp)
    try:
        return _run_dag(rootp, only)
    finally:
        os.chdir(cwd)


def _run_dag(rootp: Path, only: list[str] | None) -> dict[str, str]:
    root = str(rootp)
    stages = load_stages(rootp)
    if only:
        unknown = set(only) - set(stages)
        if unknown:
            raise ValueError(f"unknown stage(s) {sorted(unknown)}; dvc.yaml has {list(stages)}")
        stages = {k: v for k, v in stages.items() if k in only}
    graph = upstream(stages)
    done: dict[str, str] = {}
    while len(done) < len(stages):
        wave = [n for n in stages if n not in done and graph[n] <= set(done)]
        if not wave:
            raise ValueError(f"dvc.yaml has a cycle among {sorted(set(stages) - set(done))}")
        futures = {}
        for n in wave:
            st = stages[n]
            key = stage_key(rootp, n, st)
            stale = _outs_manifest(rootp, n) != _outs_hash(rootp, st)
            futures[n] = run_stage.with_options(refresh_cache=stale).submit(n, st["cmd"], key, root)
            done[n] = key
        for n, f in futures.items():
            f.result()
            _outs_manifest(rootp, n, _outs_hash(rootp, stages[n]))
    return done


def _outs_hash(root: Path, st: dict) -> str:
    h = hashlib.sha256()
    for o in st["outs"]:
        h.update(o.encode())
        _hash_path(h, root / o)
    return h.hexdigest()


def _outs_manifest(root: Path, name: str, value: str | None = None) -> str | None:
    """Read (or write) the hash of a stage's outputs after its last run: a cached result is
    reused only while the outputs on disk are still the ones it made."""
    path = Path(os.environ["PREFECT_HOME"]) / "outs" / f"{hashlib.sha1(str(root).encode()).hexdigest()[:12]}-{name}"
    if value is None:
        return path.read_text() if path.exists() else None
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(value)
    return value


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default=str(ROOT), help="project folder holding dvc.yaml and params.yaml")
    ap.add_argument("--stages", nargs="*", help="run only these stages (default: all)")
    ap.add_argument("--runner", choices=["threads", "dask", "ray"], default="threads", help="Prefect task runner")
    args = ap.parse_args(argv)
    fl = pipeline
    if args.runner == "dask":
        from prefect_dask import DaskTaskRunner

        fl = pipeline.with_options(task_runner=DaskTaskRunner())
    elif args.runner == "ray":
        from prefect_ray import RayTaskRunner

        fl = pipeline.with_options(task_runner=RayTaskRunner())
    keys = fl(root=args.root, only=args.stages)
    print(json.dumps(keys, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
