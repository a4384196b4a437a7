"""Workers of tiebot.io.workers.process_pool end with their parent."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tiebot.io.workers import process_pool

PARENT = textwrap.dedent(
    """
    import os, sys, time
    from tiebot.io.workers import process_pool

    def job(path):
        with open(path + ".tmp", "w") as f:
            f.write(str(os.getpid()))
        os.replace(path + ".tmp", path)
        time.sleep(120)  # a long job: it must not outlive the parent

    if __name__ == "__main__":
        with process_pool(1, poll_s=0.1) as pool:
            pool.submit(job, sys.argv[1]).result()
    """
)


def _alive(pid: int) -> bool:
    stat = Path(f"/proc/{pid}/stat")
    if Path("/proc/self").exists():
        # An exited worker whose new parent (a container's init) does not reap it stays a zombie.
        try:
            return stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"
        except FileNotFoundError:
            return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _wait(predicate, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.1)
    return predicate()


def _square(x: int) -> int:
    return x * x


def test_pool_runs_jobs():
    with process_pool(2) as pool:
        assert list(pool.map(_square, range(5))) == [0, 1, 4, 9, 16]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_worker_exits_when_its_parent_is_killed(tmp_path: Path, sig: signal.Signals):
    script, pid_file = tmp_path / "parent.py", tmp_path / "worker.pid"
    script.write_text(PARENT)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parents[2]), os.environ.get("PYTHONPATH", "")]))
    parent = subprocess.Popen([sys.executable, str(script), str(pid_file)], env=env)
    try:
        assert _wait(pid_file.exists, 120), "the worker never started its job"
        worker = int(pid_file.read_text())
        assert _alive(worker)
        parent.send_signal(sig)
        parent.wait(30)
        assert _wait(lambda: not _alive(worker), 10), f"worker {worker} outlived its parent ({sig.name})"
    finally:
        if parent.poll() is None:
            parent.kill()
        if pid_file.exists() and _alive(worker := int(pid_file.read_text())):
            os.kill(worker, signal.SIGKILL)  # a failed run leaves no sleeper behind
