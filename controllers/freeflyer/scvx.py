"""The nominal manoeuvre by successive convexification (SCvx: Mao, Szmuk and Acikmese, "Successive
convexification of non-convex optimal control problems and its convergence properties", CDC
2016): linearise the RK4 model about the previous iterate, solve the convex subproblem in CVXPY
with Clarabel inside a trust region, with a virtual control (penalised) that keeps every
subproblem feasible, and accept or reject the step by the ratio of the actual to the predicted
decrease of the penalised cost.

Subproblem about (X_bar, U_bar), with A_k, B_k the RK4 Jacobians and
c_k = f_d(x_bar_k, u_bar_k) - A_k x_bar_k - B_k u_bar_k:

    minimise   sum_k (1' u_k + eps |u_k|^2) dt + w_v sum_k |v_k|_1
    s.t.       x_{k+1} = A_k x_k + B_k u_k + c_k + v_k,  x_0 = start,  x_K = goal,
               0 <= u_k <= f_max,  |theta_k - theta_bar_k| <= r

The fuel 1' u dt is sum |u| dt since thrusts are >= 0. Least fuel alone over a fixed time is
a degenerate linear program (many thrust histories spend nearly the same impulse): its optimum
can move far for a small change of A_k, B_k, and the iterates then creep along a flat valley,
their trust region held small by the ratio test. The effort term eps |u|^2 (eps = 1 per
newton) makes every subproblem strongly convex. Measured on four manoeuvres (the issue's and
three others; benchmarks/freeflyer_mpc.py prints them): eps = 1 converges in 20-29 iterations,
where eps = 1e-3 took 26-40 and stalled on one or two of them within 40 (w_v = 300 or 30), for
5-13 % more fuel. The plan is therefore "least fuel plus effort", not least fuel. A proximal
term w_p (|theta - theta_bar|^2 + |u - u_bar|^2 dt) (PTR's soft trust region) is available,
off by default: with eps = 1 it sped up two of the four and stalled on one.

Converged: a step was accepted, the defect max |x_{k+1} - f_d(x_k, u_k)| of the new plan is
below `tolerance`, and the step either moved the plan by less than `tolerance` or lowered the
penalised cost by at most `cost_tolerance` of it (the flat valley: what a further step could
gain is then below that fraction).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from controllers.freeflyer import dynamics
from controllers.freeflyer.robot import CONTROL_DIM, STATE_DIM
from controllers.freeflyer.task import FreeFlyerTask


class PlanningError(RuntimeError):
    """A subproblem had no optimal solution; `status` is CVXPY's status string."""

    def __init__(self, status: str, message: str):
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class SCvxConfig:
    """Options of the planner.

    Attributes:
      intervals: K, the plan's control intervals over the task's duration.
        Each plan interval is task.steps / intervals control intervals long and its model is
        that many RK4 steps of the control interval: the controllers' model with each plan
        control held for that many control intervals.
      virtual_weight: w_v, the price of a unit of virtual control (N s per unit of state); an
        exact penalty when above the dynamics' multipliers (~ m = 15 N s per m/s here), so
        that the converged plan uses none.
      regularisation: eps, the effort weight per newton (module docstring).
      proximal: w_p, the proximal weight (0: off).
      radius: the first trust region on the heading [rad] (the only state the dynamics are
        non-linear in; they are linear in u given theta).
      tolerance: on the defect and the step (state units: m, rad, m/s, rad/s).
      cost_tolerance: on the relative decrease of the penalised cost.
      max_iterations: iterations before giving up (the plan is then marked not converged).
    """

    intervals: int = 40
    virtual_weight: float = 300.0
    regularisation: float = 1.0
    proximal: float = 0.0
    radius: float = 0.25
    tolerance: float = 1e-6
    cost_tolerance: float = 1e-5
    max_iterations: int = 50


@dataclass(frozen=True, eq=False)
class ManoeuvrePlan:
    """A planned manoeuvre.

    Attributes:
      states: (K + 1, 6) the plan's states at its interval boundaries.
      controls: (K, 8) thrusts, each held for dt.
      dt: the plan's interval [s]; substeps: RK4 steps per interval of its model.
      iterations: subproblems solved; converged: the tolerance was met.
      defect: max |x_{k+1} - f_d(x_k, u_k)| over the plan, f_d the nonlinear model.
      fuel: sum |u| dt [N s].
      history: per iteration (defect, penalised cost, trust radius, accepted).
      solve_time: wall time of the whole planning [s].
    """

    states: np.ndarray
    controls: np.ndarray
    dt: float
    substeps: int
    iterations: int
    converged: bool
    defect: float
    fuel: float
    history: tuple
    solve_time: float


def _defects(task, X, U, dt, substeps):
    return X[1:] - dynamics.step(X[:-1], U, dt, task.robot, substeps=substeps)


def _penalised(config, task, X, U, dt, substeps):
    """The nonlinear cost the subproblems model: fuel, regulariser, and the defects at w_v."""
    fuel = (U.sum() + config.regularisation * (U ** 2).sum()) * dt
    # (the proximal term is a property of the step, not of the plan: not in the merit)
    return fuel + config.virtual_weight * np.abs(_defects(task, X, U, dt, substeps)).sum()


def _subproblem(config, task, X_bar, U_bar, radius, dt, substeps):
    """Solve the convex subproblem; returns (X, U, predicted penalised cost)."""
    import cvxpy as cp  # local: a worker handed the plan (ManoeuvrePlan) never imports CVXPY

    K, n, m = config.intervals, STATE_DIM, CONTROL_DIM
    _, A, B = dynamics.step_jacobians(X_bar[:-1], U_bar, dt, task.robot, substeps=substeps)
    c = (dynamics.step(X_bar[:-1], U_bar, dt, task.robot, substeps=substeps)
         - np.einsum("kij,kj->ki", A, X_bar[:-1]) - np.einsum("kij,kj->ki", B, U_bar))
    x = cp.Variable((K + 1) * n)  # row-major: x[k n:(k + 1) n] is x_k
    u = cp.Variable(K * m)
    v = cp.Variable(K * n)
    dynamics_rows = (x[n:] == sp.block_diag(list(A), format="csr") @ x[:-n]
                     + sp.block_diag(list(B), format="csr") @ u + c.reshape(-1) + v)
    constraints = [dynamics_rows, x[:n] == task.x_start, x[-n:] == task.x_goal,
                   u >= 0, u <= task.robot.f_max,
                   cp.abs(x[2::n] - X_bar[:, 2]) <= radius]
    objective = ((cp.sum(u) + config.regularisation * cp.sum_squares(u)) * dt
                 + config.virtual_weight * cp.norm1(v)
                 + config.proximal * (cp.sum_squares(x[2::n] - X_bar[:, 2])
                                      + cp.sum_squares(u - U_bar.reshape(-1)) * dt))
    problem = cp.Problem(cp.Minimize(objective), constraints)
    problem.solve(solver=cp.CLARABEL)
    if problem.status != cp.OPTIMAL:
        raise PlanningError(problem.status, f"SCvx subproblem: {problem.status}")
    return x.value.reshape(K + 1, n), np.clip(u.value.reshape(K, m), 0, None), problem.value


def _initial_guess(task, K):
    """The straight line in pose at the constant rate that covers it, no thrust."""
    s = np.linspace(0.0, 1.0, K + 1)[:, None]
    X = np.array(task.x_start) + s * (np.array(task.x_goal) - np.array(task.x_start))
    X[1:-1, 3:] = (task.x_goal[:3] - task.x_start[:3]) / task.duration
    return X, np.zeros((K, CONTROL_DIM))


def plan_manoeuvre(task: FreeFlyerTask, config: SCvxConfig | None = None) -> ManoeuvrePlan:
    """Plan the task's manoeuvre by SCvx (module docstring).

    Raises:
      ValueError: the task's duration is not a whole number of plan intervals made of whole
        control intervals.
      PlanningError: a subproblem was infeasible or the solver failed.
    """
    config = config or SCvxConfig()
    started = time.perf_counter()
    K = config.intervals
    substeps = task.steps // K
    if substeps * K != task.steps:
        raise ValueError(f"{K} intervals must divide the task's {task.steps} control "
                         f"intervals: the duration must be a multiple of {K} x dt = "
                         f"{K * task.dt:g} s (e.g. {K * task.dt * max(1, round(task.steps / K)):g}"
                         f" s)")
    dt = task.dt * substeps
    X, U = _initial_guess(task, K)
    cost = _penalised(config, task, X, U, dt, substeps)
    radius, history, converged = config.radius, [], False
    for _ in range(config.max_iterations):
        X_new, U_new, predicted = _subproblem(config, task, X, U, radius, dt, substeps)
        new_cost = _penalised(config, task, X_new, U_new, dt, substeps)
        predicted_decrease = cost - predicted
        # The ratio test: how much of the decrease the linear model promised really came.
        ratio = (cost - new_cost) / predicted_decrease if predicted_decrease > 1e-12 else 1.0
        accepted = ratio > 0.0
        change = max(np.abs(X_new - X).max(), np.abs(U_new - U).max() / task.robot.f_max)
        decrease = cost - new_cost
        if accepted:
            X, U, cost = X_new, U_new, new_cost
        defect = float(np.abs(_defects(task, X, U, dt, substeps)).max())
        history.append((defect, float(cost), radius, accepted))
        if accepted and defect < config.tolerance and (
                change < config.tolerance or decrease <= config.cost_tolerance * cost):
            converged = True
            break
        if ratio < 0.25:
            radius *= 0.5
        elif ratio > 0.7:
            radius = min(2 * radius, 10 * config.radius)
    return ManoeuvrePlan(states=X, controls=U, dt=dt, substeps=substeps,
                         iterations=len(history), converged=converged, defect=defect,
                         fuel=dynamics.fuel(U, dt), history=tuple(history),
                         solve_time=time.perf_counter() - started)


class OpenLoopPlan:
    """The plan's thrusts in time, whatever the state: the open-loop baseline of a campaign.

    reset(task) plans (or takes the plan given), act(t, x) returns the thrusts of the plan
    interval that contains t (zeros after the plan's end).
    """

    prediction = None
    last_solve = None

    def __init__(self, plan: ManoeuvrePlan | None = None, config: SCvxConfig | None = None):
        self.plan, self.config = plan, config

    def reset(self, task: FreeFlyerTask) -> None:
        if self.plan is None:
            self.plan = plan_manoeuvre(task, self.config)

    def act(self, t: float, x: np.ndarray) -> np.ndarray:
        # Call times are sums of physics steps: a whole interval is recognised to 1e-9 of one.
        k = int(np.floor(t / self.plan.dt + 1e-9))
        if k >= len(self.plan.controls):
            return np.zeros(CONTROL_DIM)
        return self.plan.controls[k]
