"""The seed's "LQR" (section 2): one convex program over the whole horizon, and its
open-loop execution as a controller."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.task import Task


class TrajectoryError(RuntimeError):
    """The trajectory program has no optimal solution; `status` is CVXPY's status string."""

    def __init__(self, status: str, message: str):
        super().__init__(message)
        self.status = status


def weight_root(W: np.ndarray) -> np.ndarray:
    """L with L @ L.T == W for a symmetric PSD W (eigen-decomposition, so singular W is fine).

    Costs are written sum_squares(x @ L) rather than quad_form(x, W): it is DPP with Parameters
    and never asks CVXPY to check W for definiteness at solve time.
    """
    eigenvalues, eigenvectors = np.linalg.eigh(W)
    return eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None))


@dataclass(frozen=True, eq=False)
class Plan:
    """An optimal trajectory of eq. (8).

    Attributes:
      states: (K + 2, 4), x_0 = x_start .. x_{K+1} = x_goal.
      controls: (K + 1, 2), u_0 .. u_K.
      objective: value of eq. (8) at the optimum.
      status: CVXPY's status, always "optimal" (anything else raises TrajectoryError).
      solve_time: wall time of problem.solve, canonicalisation included, in seconds.
      dt: the control interval the plan was made for.
    """

    states: np.ndarray
    controls: np.ndarray
    objective: float
    status: str
    solve_time: float
    dt: float


def plan_trajectory(task: Task) -> Plan:
    """Solve the seed's trajectory program for `task` with Clarabel.

    minimise  sum_{k=0}^{K} (x_k - g)' Q (x_k - g) + u_k' R u_k + (x_{K+1} - g)' Q_T (x_{K+1} - g)
    s.t.      x_0 = x_start, x_{K+1} = g, x_{k+1} = A_d x_k + B_d u_k, ||u_k||_2 <= a_max

    The stage cost is taken about the goal g so that a non-zero goal means what it says; for
    the seed's g = 0 it is eq. (8) exactly.

    Raises:
      TrajectoryError: infeasible (a_max too small to reach the goal in K + 1 steps: the
        message gives the a_max that would), or the solver failed numerically on a feasible
        problem (the message says so and names the inputs' scales); `status` is CVXPY's.
    """
    import cvxpy as cp  # local: CVXPY takes ~0.35 s to import, and only planning solves with it

    A_d, B_d = task.discrete_model()
    K = task.K
    X = cp.Variable((K + 2, 4), name="x")
    U = cp.Variable((K + 1, 2), name="u")
    goal = task.x_goal
    objective = (
        cp.sum_squares((X[: K + 1] - goal) @ weight_root(task.Q))
        + cp.sum_squares(U @ weight_root(task.R))
        + cp.sum_squares((X[K + 1] - goal) @ weight_root(task.Q_terminal))
    )
    constraints = [
        X[0] == task.x_start,
        X[K + 1] == goal,
        X[1:] == X[:-1] @ A_d.T + U @ B_d.T,
        cp.norm(U, 2, axis=1) <= task.a_max,
    ]
    problem = cp.Problem(cp.Minimize(objective), constraints)
    started = time.perf_counter()
    try:
        # The SCIPY backend is what CVXPY falls back to for sliced matrix variables anyway;
        # naming it keeps the fallback warning out of every run.
        problem.solve(solver=cp.CLARABEL, canon_backend=cp.SCIPY_CANON_BACKEND)
    except cp.SolverError as error:
        raise _diagnosed(task, "solver_error", " ".join(str(error).split())) from None
    solve_time = time.perf_counter() - started
    if problem.status != cp.OPTIMAL:
        raise _diagnosed(task, problem.status, f"status {problem.status!r}")
    return Plan(states=_frozen(X.value), controls=_frozen(U.value),
                objective=float(problem.value), status=problem.status,
                solve_time=solve_time, dt=task.dt)


# Plans (or why there is none) already solved in this process, by what they are a function
# of: a campaign's process checks every configuration's plan before it runs and hands these to
# its pool's workers (harness.parallel), which then neither solve them again nor import CVXPY.
_KNOWN: dict[str, object] = {}
_KNOWN_SIZE = 64  # a sweep's worth; the oldest go first


def planned(task: Task) -> Plan:
    """plan_trajectory(task), solved once per task in a process. Raises as it does."""
    fields = task.to_dict()
    del fields["wind_covariance"]  # all of the task but its wind
    return remembered(("point-mass", fields), lambda: plan_trajectory(task))


def remembered(key: object, solve: Callable[[], object]) -> Any:
    """solve(), once per `key` (JSON-ready: the value the plan is a pure function of) in a
    process, or as remember_plans handed it over; a plan is never changed by its users. A
    TrajectoryError is remembered too, and raised again."""
    text = json.dumps(key, sort_keys=True)
    if text not in _KNOWN:
        try:
            found = solve()
        except TrajectoryError as error:
            found = _Failed(error.status, str(error))
        while len(_KNOWN) >= _KNOWN_SIZE:
            _KNOWN.pop(next(iter(_KNOWN)))
        _KNOWN[text] = found
    known = _KNOWN[text]
    if isinstance(known, _Failed):
        raise TrajectoryError(known.status, known.message)
    return known


@dataclass(frozen=True)
class _Failed:
    status: str
    message: str


def known_plans() -> dict[str, object]:
    """What remembered() holds in this process (for remember_plans in another)."""
    return dict(_KNOWN)


def remember_plans(plans: dict[str, object]) -> None:
    """Take another process's known_plans() as solved here."""
    for key, plan in plans.items():
        _KNOWN.setdefault(key, plan)


# Relative margin within which a_max counts as at the least peak control (Clarabel's accuracy).
_BOUND_RTOL = 1e-6


def least_peak_control(task: Task) -> float | None:
    """The smallest a_max with which x_goal is reachable from x_start in K + 1 steps, or None
    when that cannot be computed either.

    The dynamics are linear, so states and controls are divided by the endpoints' size: this
    program is well scaled whatever the units, and independent of the weights, so it tells an
    infeasible task from a badly scaled one.
    """
    scale = max(np.abs(task.x_start).max(), np.abs(task.x_goal).max())
    if scale == 0:
        return 0.0
    import cvxpy as cp  # local, as in plan_trajectory

    A_d, B_d = task.discrete_model()
    K = task.K
    X = cp.Variable((K + 2, 4))
    U = cp.Variable((K + 1, 2))
    peak = cp.Variable()
    problem = cp.Problem(cp.Minimize(peak), [
        X[0] == task.x_start / scale, X[K + 1] == task.x_goal / scale,
        X[1:] == X[:-1] @ A_d.T + U @ B_d.T, cp.norm(U, 2, axis=1) <= peak])
    try:
        problem.solve(solver=cp.CLARABEL, canon_backend=cp.SCIPY_CANON_BACKEND)
    except cp.SolverError:
        return None
    if problem.status != cp.OPTIMAL:
        return None
    return float(peak.value) * scale


def _diagnosed(task: Task, status: str, detail: str) -> TrajectoryError:
    """Say infeasible only when it is; otherwise name the numerical trouble and the inputs."""
    need = least_peak_control(task)
    steps = f"K + 1 = {task.K + 1} steps of dt = {task.dt:g} s"
    if need is not None and need > task.a_max * (1 + _BOUND_RTOL):
        return TrajectoryError(status, f"trajectory program infeasible ({detail}): reaching "
                               f"x_goal from x_start in {steps} needs a_max >= {need:.6g}, got "
                               f"task.a_max={task.a_max:g} (raise it, or task.K)")
    if need is None:
        verdict = "and its feasibility could not be decided either"
    elif need >= task.a_max * (1 - _BOUND_RTOL):
        verdict = (f"on the edge of feasibility: task.a_max={task.a_max:g} is the least that "
                   f"reaches x_goal in {steps} ({need:.9g}); raise it slightly")
    else:
        verdict = (f"though the problem is feasible (a_max >= {need:.3g} reaches x_goal in "
                   f"{steps})")
    return TrajectoryError(status, f"trajectory solver failed numerically ({detail}) {verdict}; "
                           f"the inputs' scales: {_scales(task)}: rescale the units or weights")


def _scales(task: Task) -> str:
    def largest(array) -> str:
        return f"{np.abs(np.asarray(array)).max():.3g}"

    return (f"|x_start| up to {largest(task.x_start)}, |x_goal| up to {largest(task.x_goal)}, "
            f"a_max {task.a_max:.3g}, Q up to {largest(task.Q)}, Q_terminal up to "
            f"{largest(task.Q_terminal)}, R up to {largest(task.R)}, dt {task.dt:.3g}")


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.flags.writeable = False
    return array


def check_fits(plan: Plan, task: Task) -> None:
    """Raise unless `plan` was made for this task's dt and K (a controller that follows a plan
    checks this at reset)."""
    if plan.dt != task.dt or len(plan.controls) != task.K + 1:
        raise ValueError(f"plan made for dt={plan.dt}, K={len(plan.controls) - 1}"
                         f" does not fit task dt={task.dt}, K={task.K}")


def plan_step(plan: Plan, t: float) -> int:
    """The index of the control interval time t falls in (past the plan's end when k > K)."""
    # The guard keeps float time from landing just below a step boundary.
    return int(np.floor(t / plan.dt + 1e-6))


class OpenLoop:
    """Executes a Plan blind: u(t) = controls[k] for t in [k dt, (k+1) dt), zero after u_K.

    Zero after the plan ends because the plan ends at the goal at rest; in wind it drifts, which
    is the point of the seed's Fig. 2.
    """

    prediction = None
    last_solve = None

    def __init__(self, plan: Plan):
        self.plan = plan

    def reset(self, task: Task) -> None:
        check_fits(self.plan, task)

    def act(self, t: float, x: np.ndarray) -> np.ndarray:
        k = plan_step(self.plan, t)
        if k < len(self.plan.controls):
            return self.plan.controls[k]
        return np.zeros(2)

    def sensitivity(self) -> np.ndarray:
        """du/dx (2, 4): zero, the control is the plan's whatever the state."""
        return np.zeros((2, 4))
