"""The closed loop: a controller at control rate, a plant at physics rate."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from controllers.base import Controller, Prediction, SolveStatus
from controllers.task import Task
from harness.plants import Plant
from harness.plants.analytic import ZOHPropagator


class ControllerError(RuntimeError):
    """A controller returned something that is not a finite control of shape (2,)."""


@dataclass(frozen=True, eq=False)
class Episode:
    """One closed-loop run. n = number of controller calls, p = number of physics steps.

    Attributes:
      times: (n,) time of each controller call, seconds.
      states: (n + 1, 4) measured state at each call, then the final state.
      controls: (n, 2) the control returned at each call, held until the next one.
      physics_times: (p + 1,) time of each physics state.
      physics_states: (p + 1, 4) state after every physics step, physics_states[0] = x_start.
      physics_controls: (p, 2) control held during each physics step.
      disturbances: (n_intervals, 4) the wind kicks w_k, one per control interval dt.
      model_residual: (n, 4) plant state after each hold minus the ideal ZOH model's prediction
        from the same state, control and wind: zero for the ideal model, and whatever physics
        the planning model lacks for MuJoCo.
      solve_times: (n,) seconds reported by the controller's last_solve, NaN when none.
      act_times: (n,) wall time of each controller call, seconds.
      solver_failed: (n,) True where the controller reported a failed solve (fallback acted).
      predictions: (n,) the controller's Prediction at each call, or None.
      steps_per_interval: physics steps per control interval dt.
      replan_every: physics steps between controller calls.
    """

    times: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    physics_times: np.ndarray
    physics_states: np.ndarray
    physics_controls: np.ndarray
    disturbances: np.ndarray
    model_residual: np.ndarray
    solve_times: np.ndarray
    act_times: np.ndarray
    solver_failed: np.ndarray
    predictions: tuple[Prediction | None, ...]
    steps_per_interval: int
    replan_every: int

    @property
    def interval_states(self) -> np.ndarray:
        """(n_intervals + 1, 4) states at the control-interval boundaries k dt."""
        return self.physics_states[:: self.steps_per_interval]

    @property
    def interval_controls(self) -> np.ndarray:
        """(n_intervals, 2) control applied at the start of each interval k dt."""
        return self.physics_controls[:: self.steps_per_interval]


def run_episode(controller: Controller, plant: Plant, task: Task, disturbances: np.ndarray,
                *, replan_every: int | None = None) -> Episode:
    """Run one episode of len(disturbances) control intervals from task.x_start.

    Args:
      controller: reset with `task`, then called every `replan_every` physics steps.
      plant: reset to task.x_start; must step at a timestep dividing task.dt.
      task: the problem; its dt is the control interval the wind and the model use.
      disturbances: (n_intervals, 4) the kicks w_k from the harness's wind.
      replan_every: physics steps between controller calls (default: one call per dt); must
        divide the interval so that every hold lies inside one wind interval.
    """
    disturbances = np.asarray(disturbances, dtype=float)
    n_intervals = len(disturbances)
    per_interval = plant.steps_per_interval
    replan_every = per_interval if replan_every is None else int(replan_every)
    if replan_every < 1 or per_interval % replan_every:
        raise ValueError(f"replan_every={replan_every} must divide the {per_interval} physics "
                         f"steps of one control interval")
    holds = per_interval // replan_every
    n_calls = n_intervals * holds
    n_physics = n_intervals * per_interval
    h = plant.timestep
    ideal = ZOHPropagator(h, task.dt)

    states = np.empty((n_calls + 1, 4))
    controls = np.empty((n_calls, 2))
    physics_states = np.empty((n_physics + 1, 4))
    residual = np.empty((n_calls, 4))
    solve_times = np.full(n_calls, np.nan)
    act_times = np.empty(n_calls)
    failed = np.zeros(n_calls, dtype=bool)
    predictions: list[Prediction | None] = []

    controller.reset(task)
    plant.reset(task.x_start)
    physics_states[0] = plant.state()
    for k in range(n_intervals):
        w = disturbances[k]
        for j in range(holds):
            i = k * holds + j
            x = plant.state()
            t = i * replan_every * h
            started = time.perf_counter()
            u = controller.act(t, x.copy())
            act_times[i] = time.perf_counter() - started
            u = _checked_control(u, t)
            solve = getattr(controller, "last_solve", None)
            if solve is not None:
                solve_times[i] = solve.solve_time
                failed[i] = solve.status is not SolveStatus.SOLVED
            predictions.append(getattr(controller, "prediction", None))
            held = plant.advance(u, w, replan_every)
            physics_states[1 + i * replan_every: 1 + (i + 1) * replan_every] = held
            residual[i] = held[-1] - ideal.final(x, u, w, replan_every, j == holds - 1)
            states[i], controls[i] = x, u
    states[-1] = plant.state()
    return Episode(
        times=np.arange(n_calls) * replan_every * h,
        states=states,
        controls=controls,
        physics_times=np.arange(n_physics + 1) * h,
        physics_states=physics_states,
        physics_controls=np.repeat(controls, replan_every, axis=0),
        disturbances=disturbances,
        model_residual=residual,
        solve_times=solve_times,
        act_times=act_times,
        solver_failed=failed,
        predictions=tuple(predictions),
        steps_per_interval=per_interval,
        replan_every=replan_every,
    )


def _checked_control(u, t: float) -> np.ndarray:
    try:
        u = np.asarray(u, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ControllerError(f"controller returned {u!r} at t={t:.3f} s, "
                              f"expected a control of shape (2,)") from None
    if u.shape != (2,) or not np.all(np.isfinite(u)):
        raise ControllerError(f"controller returned {u.tolist()} at t={t:.3f} s, "
                              f"expected 2 finite numbers")
    return u
