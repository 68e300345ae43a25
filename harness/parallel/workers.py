"""What every pool worker does first: leave Ctrl-C to the campaign, die with it, and take the
plans the campaign has solved.

Pool workers are children of the fork server, not of the campaign, so the kernel's
parent-death signal alone (PR_SET_PDEATHSIG, set here too: it covers the fork server's death)
would not see the campaign die. Each worker watches the campaign's process itself: a pidfd
(Linux >= 5.3) that becomes readable when it exits, else a poll of its pid every
WATCH_SECONDS; then the worker kills itself. With the workers gone, the fork server (its
parent's pipe closed) and the resource tracker (every writer gone) exit on their own.
"""

from __future__ import annotations

import ctypes
import os
import select
import signal
import sys
import threading
import time

PR_SET_PDEATHSIG = 1
WATCH_SECONDS = 0.5


def worker_started(campaign_pid: int, plans: dict | None = None) -> None:
    """The pool's initializer (runs in the worker before any chunk). `plans`: the trajectory
    plans the campaign's process has solved (controllers.trajectory.known_plans), so that the
    worker neither solves them again nor imports CVXPY to (~0.5 s before its first episode)."""
    # A Ctrl-C in a terminal reaches the whole process group: the campaign decides what it
    # stops (it flushes the finished rows, then kills the workers).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _parent_death_signal()
    watch(campaign_pid)
    if plans:
        from controllers.trajectory import remember_plans

        remember_plans(plans)


def _parent_death_signal() -> None:
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def watch(pid: int) -> threading.Thread:
    """Kill this process when `pid` exits (a daemon thread; returns it)."""
    try:
        handle = os.pidfd_open(pid)
    except ProcessLookupError:
        os.kill(os.getpid(), signal.SIGKILL)  # already gone before we looked
        raise
    except (AttributeError, OSError):
        handle = None

    def wait() -> None:
        if handle is not None:
            select.select([handle], [], [])
        else:
            while alive(pid):
                time.sleep(WATCH_SECONDS)
        os.kill(os.getpid(), signal.SIGKILL)

    thread = threading.Thread(target=wait, name="campaign-watch", daemon=True)
    thread.start()
    return thread


def alive(pid: int) -> bool:
    """Whether process `pid` exists (one we may not signal counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
