"""Process pools whose workers end with the process that started them.

A stage killed with SIGTERM (``kill``, a CI or Prefect timeout) ends at once, but the spawn
workers of a plain :class:`~concurrent.futures.ProcessPoolExecutor` run their job to its end and
write its outputs: a stage restarted meanwhile shares its output folder with them, and one
restarted with other params gets their stale frames. Atomic writes (:mod:`tiebot.io.atomic`)
keep each file whole; this keeps the files of a killed run from arriving after it.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor


def process_pool(workers: int, poll_s: float = 0.5) -> ProcessPoolExecutor:
    """A ``spawn`` process pool whose workers exit within ``poll_s`` of their parent's end.

    Args:
        workers: worker processes.
        poll_s: s between a worker's checks that its parent is alive.

    ``spawn``, not ``fork``: Warp and torch keep threads and device state that a fork copies
    half-made.
    """
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_exit_with_parent, initargs=(os.getpid(), poll_s))


def _exit_with_parent(parent: int, poll_s: float) -> None:
    # A thread polling the parent's pid, not Linux's PR_SET_PDEATHSIG: the same on macOS, and it
    # also catches a SIGKILLed parent. os._exit: the job is abandoned, its outputs are atomic.
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
