"""What the campaign's fork server loads once, so that every pool worker forks with it.

multiprocessing's preload can only import modules, so this one is imported for its effect:
the harness a worker runs, and the compiled solves (controllers.mpc.solvers.load_compiled:
~0.3 s of numba's set-up a process, which each worker paid in its first episode before).
"""

from __future__ import annotations

import contextlib

import harness.campaign.rows  # noqa: F401 (the episode code a worker runs)
import harness.plants.mujoco  # noqa: F401 (MuJoCo, which the analytic-only path never loads)
from controllers.mpc.solvers import load_compiled

# A warm-up only: the fork server survives a preload's ImportError and nothing else, and a
# worker that could not be given the solves loads them itself (its failure is then a row's).
with contextlib.suppress(Exception):
    load_compiled()
