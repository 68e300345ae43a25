"""What the pool's fork server loads once, so that every pool worker forks with it.

multiprocessing's preload can only import modules, so this one is imported for its effect:
the harness a worker runs, and the compiled solves (controllers.mpc.solvers.load_compiled:
~0.3 s of numba's set-up a process, which each worker paid in its first episode before).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys

from harness.parallel.executors import STARTED_BY

# The server starts while the campaign still imports (harness.cli), so a Ctrl-C may come
# during this preload: the campaign says it was interrupted; the server ignores SIGINT, as it
# does once it serves, instead of printing a traceback, and exits with the campaign.
_interrupt = signal.signal(signal.SIGINT, signal.SIG_IGN)
# The campaign that started this server. A worker whose fork request was still queued when the
# campaign ended (a Ctrl-C while the first submit waited for this preload: the request holds the
# campaign's end of the server's "alive" pipe, so the server forks it once it serves) finds the
# campaign's semaphores unlinked and fails as it unpickles them; the campaign has said its one
# line already, and the worker's traceback would follow it. Such a worker exits silently. From
# the environment: by now the server may have been handed to another parent.
_CAMPAIGN = int(os.environ.get(STARTED_BY, os.getppid()))


def _quiet_once_the_campaign_is_gone(kind, value, traceback) -> None:
    if not _ended(_CAMPAIGN):
        sys.__excepthook__(kind, value, traceback)


def _ended(pid: int) -> bool:
    """Exited, a zombie included (its parent, a shell or a test, may not have reaped it yet)."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rpartition(")")[2].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True
    except OSError:  # no /proc (macOS): whether it can be signalled
        from harness.parallel.workers import alive

        return not alive(pid)


sys.excepthook = _quiet_once_the_campaign_is_gone
# No worker renders: MuJoCo without its GL contexts does not import glfw, which runs a Python
# subprocess at import to read its library's version. A MUJOCO_GL of the user's is kept.
os.environ.setdefault("MUJOCO_GL", "disable")

import harness.metrics  # noqa: E402, F401 (the run JSON a worker's rows are made of)
import harness.parallel.setups  # noqa: E402, F401 (the episode code a worker runs: experiment)
import harness.plants.mujoco  # noqa: E402, F401 (MuJoCo, which the analytic-only path never loads)
from controllers.mpc.solvers import load_compiled  # noqa: E402

# A warm-up only: the fork server survives a preload's ImportError and nothing else, and a
# worker that could not be given the solves loads them itself (its failure is then a row's).
with contextlib.suppress(Exception):
    load_compiled()
signal.signal(signal.SIGINT, _interrupt)
