"""Episodes at proposed points z: a search's batches, run by the campaign executors.

A search never simulates: it hands batches of z (in the coordinates that move something) to
`Evaluator`, which splits them into chunks for the executor's workers (process pool or Dask,
the campaign's own), counts the episodes against the budget, keeps the rows, and returns the
margins g in order. A worker keeps one Setup per configuration, as campaign workers do.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from harness.campaign.chunks import MAX_CHUNK  # points per chunk, as a campaign's seeds
from harness.disturbance import Layout, layout
from harness.search.failure import Failure


class BudgetExhausted(Exception):
    """The next batch would run more episodes than the budget allows."""

    def __init__(self, asked: int | None = None, left: int | None = None):
        super().__init__(asked, left)
        self.asked, self.left = asked, left

    def said(self) -> str:
        """Why a search stopped, in words: the next batch's size against what was left."""
        if self.asked is None:
            return "the budget ran out"
        return (f"the budget ran out: the next step needed {self.asked} episodes and "
                f"{self.left} were left")


@dataclass(frozen=True)
class Space:
    """The search's coordinates: y (n_active,) in the coordinates of z that move something
    (the others stay 0), z = embed(y); ||y|| is the reliability index's norm."""

    layout: Layout

    @property
    def size(self) -> int:
        return self.layout.n_active

    def embed(self, Y: np.ndarray) -> np.ndarray:
        """(k, layout.size) z of each row of Y (k, size)."""
        Y = np.atleast_2d(Y)
        Z = np.zeros((len(Y), self.layout.size))
        Z[:, self.layout.active] = Y
        return Z


def space(scenario) -> Space:
    return Space(layout(scenario))


def still_problem(scenario, name: str) -> str | None:
    """Why there is nothing to search, or None: no random number moves the scenario."""
    if layout(scenario).n_active == 0:
        return (f"{name}: no random number moves this scenario (no wind kicks, gusts or sensor "
                f"noise), so there is no failing weather to search for: every episode is the "
                f"same one (run it)")
    return None


def evaluate_chunk(configuration, failure: Failure, Z: np.ndarray, first: int) -> list[dict]:
    """The rows of episodes at the points Z (k, size) of one configuration: what a worker runs.

    Each row: `point` (its index in the search), `margin` (g), `failed`, `norm` (||z||), the
    wall time, and the scalar metrics of the run JSON (campaign columns, req_NAME for
    requirements).

    Raises:
      FailureError: the episode does not report the failure's metric.
      ControllerError: the controller raised.
    """
    from harness.experiment import run_normals
    from harness.metrics import flatten_metrics, report
    from harness.parallel.setups import limit_blas, setup_for

    limit_blas()
    setup = setup_for(configuration)
    shape = layout(configuration.scenario)
    rows = []
    for offset, z in enumerate(Z):
        started = time.perf_counter()
        run = run_normals(setup, shape.unflatten(z))
        values = flatten_metrics(report(run, config=False))
        diverged = run.episode.divergence is not None
        g = failure.margin(values.get(failure.column), diverged=diverged)
        rows.append({"point": first + offset, "margin": g, "failed": failure.fails(g),
                     "norm": shape.norm(z), "wall_s": time.perf_counter() - started,
                     **values})
    return rows


def gradient_chunk(configuration, failure: Failure, Z: np.ndarray) -> list:
    """Model passes (harness.search.gradient.model_gradient) at the points Z (k, size) of one
    configuration, on its ideal twin with this worker's cached controller: what a worker runs
    for a search's gradients. Each a ModelGradient, its gradient over the active coordinates."""
    from harness.parallel.setups import limit_blas, setup_for
    from harness.search.gradient import ModelGradient, model_gradient

    limit_blas()
    setup = setup_for(configuration)
    active = layout(configuration.scenario).active
    out = []
    for z in Z:
        found = model_gradient(configuration.scenario, failure, setup.controller, z)
        if found.gradient is not None:
            found = ModelGradient(found.margin, found.gradient[active], found.reason)
        out.append(found)
    return out


class Evaluator:
    """Margins of batches of points, run in parallel on an executor, within a budget.

    Args:
      configuration: a harness.scenarios.Configuration (its scenario is what runs).
      failure: what fails.
      executor: a harness.parallel.CampaignExecutor.
      budget: episodes at most.
      on_rows: called with each batch's rows (in point order), e.g. to write them.
    """

    def __init__(self, configuration, failure: Failure, executor, *, budget: int,
                 on_rows: Callable[[list[dict]], None] | None = None):
        self.configuration = configuration
        self.failure = failure
        self.executor = executor
        self.budget = int(budget)
        self.space = space(configuration.scenario)
        self.on_rows = on_rows
        self.episodes = 0
        self.model_passes = 0  # gradients on the planning model, counted beside the episodes
        self.first_failure_episode: int | None = None  # 1-based: the first episode that failed

    @property
    def left(self) -> int:
        return self.budget - self.episodes

    def margins(self, Y: np.ndarray) -> np.ndarray:
        """g at each row of Y (k, space.size), in order.

        Raises:
          BudgetExhausted: running them would exceed the budget (nothing runs).
        """
        Y = np.atleast_2d(np.asarray(Y, dtype=float))
        if self.episodes + len(Y) > self.budget:
            raise BudgetExhausted(len(Y), self.budget - self.episodes)
        Z = self.space.embed(Y)
        size = max(1, min(MAX_CHUNK, math.ceil(len(Z) / (2 * self.executor.workers))))
        futures = [self.executor.submit(evaluate_chunk, self.configuration, self.failure,
                                        Z[i:i + size], self.episodes + i)
                   for i in range(0, len(Z), size)]
        rows = [row for chunk in self.executor.results(futures) for row in chunk]
        if self.first_failure_episode is None:
            failed = [row["point"] for row in rows if row["failed"]]
            if failed:
                self.first_failure_episode = min(failed) + 1
        self.episodes += len(rows)
        if self.on_rows is not None:
            self.on_rows(rows)
        return np.array([row["margin"] for row in rows])

    def margin(self, y: np.ndarray) -> float:
        return float(self.margins(np.asarray(y)[None])[0])

    def gradient(self, y: np.ndarray):
        """One model pass at y (space.size,), on a worker: a ModelGradient (its gradient over
        the space's coordinates, or None and why). Counted in model_passes, not episodes."""
        return self.gradients(np.asarray(y, dtype=float)[None])[0]

    def gradients(self, Y: np.ndarray) -> list:
        """Model passes at the rows of Y (k, space.size), spread over the workers: a
        ModelGradient each, in order. Counted in model_passes, not episodes."""
        Z = self.space.embed(np.atleast_2d(np.asarray(Y, dtype=float)))
        futures = [self.executor.submit(gradient_chunk, self.configuration, self.failure,
                                        Z[i:i + 1]) for i in range(len(Z))]
        found = [g for chunk in self.executor.results(futures) for g in chunk]
        self.model_passes += len(found)
        return found
