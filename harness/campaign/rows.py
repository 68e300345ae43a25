"""Rows: what a worker computes, one per (configuration, seed), and the columns they have.

A row is a pure function of (configuration, seed): identity columns, sweep columns, `error`,
`wall_s`, the flattened numeric metrics of the run JSON and the control-rate arrays.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from harness.campaign.configs import Configuration
from harness.errors import one_line
from harness.experiment import Setup, prepare, run_seed
from harness.metrics import report

SUCCESS_RADIUS = 0.5  # m: the report's "close to the goal"
# Columns that name a row rather than measure it; metrics that share a name get a "run_" prefix.
IDENTITY = ("config", "config_hash", "scenario", "controller", "sim", "seed")
# Control-rate arrays kept per episode: the path for the recording, the solve times for the
# campaign's solve-time percentiles. read_rows leaves the path out unless asked.
ARRAYS = ("path_x", "path_y", "step_solve_ms")
PATH = ("path_x", "path_y")


def is_timing(column: str) -> bool:
    """Wall-clock columns: they differ between runs of the same episode, nothing else does."""
    words = column.split("_")
    return column == "wall_s" or "ms" in words


_SETUPS: collections.OrderedDict[str, Setup] = collections.OrderedDict()
_SETUP_CACHE_SIZE = 8  # a sweep's worth of plants and compiled MPC problems per process
_BLAS_LIMITED = False


def setup_for(configuration: Configuration) -> Setup:
    """This process's Setup of the configuration, built on first use.

    Reusing it over seeds gives bit-identical episodes: run_episode resets the plant and the
    controller at the start of every episode, the MPC keeps only its compiled problem across
    resets, and the wind is drawn from the seed alone (tests/test_campaign.py checks it against
    fresh runs and across worker counts).
    """
    key = configuration.config_hash
    if key in _SETUPS:
        _SETUPS.move_to_end(key)
        return _SETUPS[key]
    setup = prepare(configuration.scenario)
    _SETUPS[key] = setup
    while len(_SETUPS) > _SETUP_CACHE_SIZE:
        _SETUPS.popitem(last=False)
    return setup


def limit_blas() -> None:
    """One BLAS thread per worker, as the CLI runs: threads spin on the MPC's 20 x 20 matrices
    (measured 300 against 174 us a solve) and workers already fill the cores."""
    global _BLAS_LIMITED
    if not _BLAS_LIMITED:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1, user_api="blas")
        _BLAS_LIMITED = True


def run_chunk(configuration: Configuration, seeds: Sequence[int]) -> list[dict]:
    """The rows of `seeds` of one configuration: what a worker runs.

    An episode that raises is a row with `error` set; the chunk goes on.

    Returns:
      one row per seed, in order: identity columns, sweep columns, `error`, `wall_s`, the
      flattened numeric metrics of the run JSON, and the control-rate arrays `path_x`, `path_y`
      ((n + 1,) positions at each controller call and the end) and `step_solve_ms` ((m,)).
    """
    limit_blas()
    try:
        setup = setup_for(configuration)
    except Exception as error:  # e.g. a user's module missing on a remote worker
        return [error_row(configuration, seed, one_line(error)) for seed in seeds]
    return [episode_row(configuration, setup, seed) for seed in seeds]


def episode_row(configuration: Configuration, setup: Setup, seed: int) -> dict:
    """One episode as a row (see run_chunk)."""
    started = time.perf_counter()
    try:
        run = run_seed(setup, seed)
        metrics = flatten_metrics(report(run, config=False))
    except Exception as error:
        return error_row(configuration, seed, one_line(error))
    episode = run.episode
    solve = episode.solve_times[np.isfinite(episode.solve_times)] * 1e3
    row = _identity(configuration, seed)
    row |= {"error": None, "wall_s": time.perf_counter() - started}
    for name, value in metrics.items():
        row[f"run_{name}" if name in row else name] = value
    row |= {"path_x": episode.states[:, 0].tolist(), "path_y": episode.states[:, 1].tolist(),
            "step_solve_ms": solve.tolist()}
    return row


def error_row(configuration: Configuration, seed: int, message: str) -> dict:
    row = _identity(configuration, seed)
    row |= {"error": message, "wall_s": None}
    return row


def _identity(configuration: Configuration, seed: int) -> dict:
    scenario = configuration.scenario
    row = {"config": configuration.label, "config_hash": configuration.config_hash,
           "scenario": scenario.name, "controller": scenario.controller,
           "sim": scenario.sim.plant, "seed": int(seed)}
    row.update(configuration.sweep)
    return row



def flatten_metrics(data: dict) -> dict[str, float | None]:
    """The numeric scalars of a run JSON, nested keys joined by "_" (`solve_ms_median`), as
    floats. Strings and lists are labels and arrays, not metrics; `config` and `seed` are the
    row's identity. Keys added to the run JSON later become columns without a change here."""
    out: dict[str, float | None] = {}

    def visit(name: str, value: Any) -> None:
        if isinstance(value, dict):
            for key, inner in value.items():
                visit(f"{name}_{key}", inner)
        elif value is None or isinstance(value, (bool, int, float)):
            out[name] = None if value is None else float(value)

    for key, value in data.items():
        if key not in ("config", "seed", "requirements"):
            visit(key, value)
    # A requirement is one column, its robustness (satisfied is robustness >= 0; null for a
    # diverged episode, which satisfies none).
    for name, found in data.get("requirements", {}).items():
        out[f"{REQUIREMENT_PREFIX}{name}"] = found["robustness"]
    # `diverged` is null in a healthy run and a dict in a diverged one: left alone it would give
    # columns only to the diverged rows, and the metric columns are fixed by the first row that
    # reaches disk, so they would be dropped. Its columns are named in every row.
    if out.pop("diverged", None) is None:
        for name in DIVERGED_COLUMNS:
            out.setdefault(name, None)
    return out


DIVERGED_COLUMNS = ("diverged_time", "diverged_physics_step", "diverged_control_step")
REQUIREMENT_PREFIX = "req_"  # req_NAME: the robustness of requirement NAME
