"""Rows: what a worker computes, one per (configuration, seed), and the columns they have.

A row is a pure function of (configuration, seed): identity columns, sweep columns, `error`,
`wall_s`, the flattened numeric metrics of the run JSON and the control-rate arrays.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from harness import robots
from harness.campaign.version import current, version_text
from harness.errors import one_line
from harness.metrics import flatten_metrics, report
from harness.scenarios import Configuration

if TYPE_CHECKING:
    from harness.experiment import Setup

# The episode's code (harness.experiment and harness.parallel.setups: the controllers, with
# Clarabel and SciPy's linear algebra) is imported where a row is computed, in the worker,
# whose fork server has loaded it: the names here (the columns, error_row) cost the processes
# that only read or check rows (`validate` refusing a suite) none of it.

SUCCESS_RADIUS = robots.POINT_MASS.arrives_radius  # m (0.5): the report's "close to the goal"
# Columns that name a row rather than measure it; metrics that share a name get a "run_" prefix.
IDENTITY = ("config", "config_hash", "scenario", "controller", "sim", "seed")
# Control-rate arrays kept per episode: the path for the recording, the solve times for the
# campaign's solve-time percentiles. read_rows leaves the path out unless asked.
ARRAYS = ("path_x", "path_y", "step_solve_ms")
PATH = ("path_x", "path_y")


REPLAYED = "replayed"  # 1: the row reproduced on a fresh controller, 0: it did not, null: unasked


def is_timing(column: str) -> bool:
    """Columns that differ between runs of the same episode: the wall clock, and which rows the
    schedule happened to sample for the replay check (REPLAYED); nothing else does."""
    words = column.split("_")
    return column in ("wall_s", REPLAYED) or "ms" in words


def run_chunk(configuration: Configuration, seeds: Sequence[int],
              replay: bool = False) -> list[dict]:
    """The rows of `seeds` of one configuration: what a worker runs.

    An episode that raises is a row with `error` set; the chunk goes on. With `replay`, the
    last seed is run again on a fresh controller (replay_check; the scheduler picks the chunks,
    schedule.replay_chunks).

    Returns:
      one row per seed, in order: identity columns, sweep columns, `error`, `wall_s`, the
      flattened numeric metrics of the run JSON, and the control-rate arrays `path_x`, `path_y`
      ((n + 1,) positions at each controller call and the end) and `step_solve_ms` ((m,)).
    """
    from harness.parallel.setups import count_episodes, episodes_on, limit_blas, setup_for

    limit_blas()
    try:
        setup = setup_for(configuration)
    except Exception as error:  # e.g. a user's module missing on a remote worker
        return [error_row(configuration, seed, one_line(error)) for seed in seeds]
    rows = [episode_row(configuration, setup, seed) for seed in seeds]
    # The last row must have run on a controller that had run an episode before: the chunk's
    # own earlier seeds, or this process's earlier chunks of the configuration.
    if replay and (len(rows) > 1 or episodes_on(configuration)):
        replay_check(configuration, setup, rows[-1])
    count_episodes(configuration, len(rows))
    stamp = version_text(current())
    for row in rows:
        row["code_version"] = stamp
    return rows


def replay_check(configuration: Configuration, setup: Setup, row: dict) -> None:
    """Run `row`'s seed again on a fresh controller and say in row[REPLAYED] whether it gave
    the same row: a controller that keeps state across reset, or draws unseeded random
    numbers, gives rows its replay command does not reproduce. The last seed of a chunk (after
    the most episodes on the reused controller), on a Setup that had run before."""
    if row["error"] is not None or configuration.scenario.timing.latency == "measured":
        return  # measured latency follows the wall clock: its rows are not meant to replay
    fresh = dataclasses.replace(setup, controller=setup.make_controller())
    again = episode_row(configuration, fresh, row["seed"])
    same = again["error"] is None and all(
        _same(row[k], again.get(k)) for k in row if not is_timing(k) and k != "step_solve_ms")
    row[REPLAYED] = 1.0 if same else 0.0


def _same(a, b) -> bool:
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True  # NaN
    return a == b


def episode_row(configuration: Configuration, setup: Setup, seed: int) -> dict:
    """One episode as a row (see run_chunk)."""
    from harness.experiment import run_seed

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



