"""LTV MPC for the free-flyer: at every call the RK4 model is linearised about the predicted
trajectory (the previous plan shifted by one interval, so about the attitude the robot is
expected to have at each step), and one convex program over the horizon is solved, compiled
once in CVXPY with Parameters and solved by Clarabel.

From the measured state x_0 at time t, towards the reference r_k: the state a nominal plan
(controllers/freeflyer/scvx.py) has at t + k dt, or the goal throughout without one (heading
errors wrapped to (-pi, pi]):

    minimise  sum_{k<N} (|L_Q (x_k - r_k)|^2 + lambda 1' u_k dt + rho |u_k|^2 dt)
              + |L_P (x_N - r_N)|^2
    s.t.      x_{k+1} = A_k x_k + B_k u_k + c_k,   0 <= u_k <= f_max

with A_k, B_k the RK4 Jacobians at (x_bar_k, u_bar_k) and c_k = f_d(x_bar_k, u_bar_k) -
A_k x_bar_k - B_k u_bar_k (so the model is exact along the predicted trajectory). 1' u dt is
the fuel sum |u| dt (thrusts are >= 0). Only u_0 is applied.

Compiled once: A_k, B_k, c_k, x_0 and the reference are Parameters of a DPP problem, so a call
writes their values and CVXPY maps them to Clarabel's data without canonicalising again. The warm
start is the linearisation trajectory (the previous plan, shifted): Clarabel is an
interior-point solver and takes no primal starting point, so the previous solution enters
only there. (A certified active-set solve from the shifted plan, the point mass's warm start,
was tried on the condensed box QP: it certified 176 of the manoeuvre's 200 calls but needed
4-6 active-set steps from the shifted guess, so its median call was 0.83 ms against 0.98 ms
cold, its p95 worse, and it was not kept.)

The same program laid out once as Clarabel data and updated in place (backend="clarabel",
controllers/freeflyer/ltv_clarabel.py) skips CVXPY's per-call share;
the linearisation is one compiled kernel (controllers/freeflyer/linearise.py);
benchmarks/freeflyer_mpc.py measures where the time of a call goes, for both.
"""

from __future__ import annotations

import time

import numpy as np

from controllers.base import Prediction, SolveInfo, SolveStatus
from controllers.freeflyer import dynamics, linearise
from controllers.freeflyer.config import BACKENDS, FreeFlyerMPCConfig  # noqa: F401 (tests')
from controllers.freeflyer.robot import CONTROL_DIM, STATE_DIM
from controllers.freeflyer.scvx import ManoeuvrePlan
from controllers.freeflyer.task import FreeFlyerTask

# Clarabel to 1e-6 instead of its 1e-8, without iterative refinement: one to three
# interior-point iterations fewer, and 6.4 -> 3.9 ms a call at N = 15 (measured once on this
# shared machine). The objective is then within ~1e-6 of its optimum; the thrusts, in which it
# is flat (fuel is linear, the effort weight small), within ~1e-2 N: the two backends, each at
# this accuracy, differ by up to 0.026 N (median 0.003 N) along the manoeuvre and end 0.744 and
# 0.745 mm from the goal (benchmarks/freeflyer_mpc.py).
_CLARABEL = dict(tol_gap_abs=1e-6, tol_gap_rel=1e-6, tol_feas=1e-6,
                 iterative_refinement_enable=False)


class LTVProblem:
    """The horizon's convex program, built once; `solve` sets the Parameters and solves."""

    def __init__(self, task: FreeFlyerTask, config: FreeFlyerMPCConfig):
        import cvxpy as cp  # local: the "clarabel" backend (ClarabelLTV) does without it

        N, n, m = config.horizon, STATE_DIM, CONTROL_DIM
        self.A = [cp.Parameter((n, n), name=f"A{k}") for k in range(N)]
        self.B = [cp.Parameter((n, m), name=f"B{k}") for k in range(N)]
        self.c = cp.Parameter((N, n), name="c")
        self.x0 = cp.Parameter(n, name="x0")
        self.reference = cp.Parameter((N + 1, n), name="reference")
        self.X = X = cp.Variable((N + 1, n), name="x")
        self.U = U = cp.Variable((N, m), name="u")
        q = np.sqrt([config.position_weight] * 2 + [config.heading_weight]
                    + [config.velocity_weight] * 2 + [config.rate_weight])
        error = X - self.reference
        dt = task.dt
        objective = (cp.sum_squares(cp.multiply(error[:N], q[None, :]))
                     + config.terminal_scale * cp.sum_squares(cp.multiply(error[N], q))
                     + config.fuel_weight * dt * cp.sum(U)
                     + config.effort_weight * dt * cp.sum_squares(U))
        constraints = [X[0] == self.x0, U >= 0, U <= task.robot.f_max]
        constraints += [X[k + 1] == self.A[k] @ X[k] + self.B[k] @ U[k] + self.c[k]
                        for k in range(N)]
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        assert self.problem.is_dpp(), "the LTV MPC must be DPP (compiled once)"
        # Compiled here (CVXPY caches the parametrised program of a DPP problem on its first
        # get_problem_data), not inside the first control step's timing.
        for parameter in self.problem.parameters():
            parameter.value = np.zeros(parameter.shape)
        self.problem.get_problem_data(cp.CLARABEL)

    def solve(self, x0, reference, A, B, c) -> tuple[bool, str]:
        import cvxpy as cp  # imported by __init__ already: a lookup

        for k, (A_k, B_k) in enumerate(zip(A, B, strict=True)):
            self.A[k].value, self.B[k].value = A_k, B_k
        self.c.value, self.x0.value, self.reference.value = c, x0, reference
        try:
            self.problem.solve(solver=cp.CLARABEL, **_CLARABEL)
        except cp.SolverError as error:
            return False, f"solver_error: {error}"
        return self.problem.status == cp.OPTIMAL, str(self.problem.status)

    def solution(self) -> tuple[np.ndarray, np.ndarray]:
        """(X (N + 1, 6), U (N, 8)) of the last successful solve."""
        return self.X.value, self.U.value

    @property
    def solver_time(self) -> float:
        """Clarabel's own time in the last solve [s] (the rest of problem.solve is CVXPY's)."""
        return float(self.problem.solver_stats.solve_time)


class FreeFlyerMPC:
    """Receding-horizon control of the free-flyer (module docstring).

    reset(task) builds (and compiles) the problem once per task; act(t, x) -> thrusts (8,).
    With a reference plan the MPC tracks it (and holds the goal after its end); without, it
    regulates to the goal from the start, which is fast and spends ~10x the fuel (23.6 N s
    against 2.25 N s on the issue's manoeuvre, horizon 20).
    When a solve fails, the fallback is the previous plan shifted by one interval (its u_1,
    which that plan expected to apply now), or no thrust without a previous plan; last_solve
    reports FAILED and the next call linearises about the free drift again.

    Attributes read by the harness: prediction (Prediction: states (N + 1, 6), controls
    (N, 8)), last_solve (SolveInfo; solve_time covers linearisation and solve).
    """

    def __init__(self, config: FreeFlyerMPCConfig | None = None, *,
                 reference: ManoeuvrePlan | None = None):
        self.config = config or FreeFlyerMPCConfig()
        self.reference_plan = reference
        self.prediction: Prediction | None = None
        self.last_solve: SolveInfo | None = None

    def reset(self, task: FreeFlyerTask) -> None:
        if getattr(self, "task", None) is not task:
            if self.config.backend == "clarabel":
                from controllers.freeflyer.ltv_clarabel import ClarabelLTV

                problem = ClarabelLTV(task, self.config)
            else:
                problem = LTVProblem(task, self.config)
            self.problem, self.task = problem, task
            # The compiled linearisation loads (or compiles) on its first call: here, in the
            # set-up, not inside the first control step's timing.
            linearise.rk4_jacobians(np.zeros((1, STATE_DIM)), np.zeros((1, CONTROL_DIM)),
                                    task.dt, task.robot)
            self._references = self._reference_states(task)
        self.prediction = None
        self.last_solve = None
        self._plan: tuple[np.ndarray, np.ndarray] | None = None  # (states, controls)

    def _reference_states(self, task: FreeFlyerTask) -> np.ndarray:
        """(steps + N + 1, 6) the state to be at each control instant: the plan's, flown on the
        planning model at the control rate (each plan control held for its substeps), then
        the goal; the goal throughout without a plan."""
        N = self.config.horizon
        goal = np.array(task.x_goal)
        if self.reference_plan is None:
            return np.repeat(goal[None, :], task.steps + N + 1, axis=0)
        plan = self.reference_plan
        if abs(plan.dt - plan.substeps * task.dt) > 1e-9 * plan.dt:
            raise ValueError(f"the reference plan's interval {plan.dt} is not a whole number "
                             f"of the task's control intervals {task.dt}")
        controls = np.repeat(plan.controls, plan.substeps, axis=0)
        flown = dynamics.rollout(plan.states[0], controls, task.dt, task.robot)
        return np.vstack([flown, np.repeat(goal[None, :], task.steps + N + 1 - len(flown),
                                           axis=0)])

    def _reference(self, t: float, x: np.ndarray) -> np.ndarray:
        """The horizon's reference (N + 1, 6) from time t, its headings moved by whole turns to
        the turn nearest the measured heading (the program sees wrapped heading errors)."""
        N = self.config.horizon
        # Call times are sums of physics steps: a whole interval is recognised to 1e-9 of one.
        k = min(int(np.floor(t / self.task.dt + 1e-9)), self.task.steps)
        reference = np.array(self._references[k:k + N + 1])
        turns = reference[0, 2] - x[2] - dynamics.wrap_angle(reference[0, 2] - x[2])
        reference[:, 2] -= turns
        return reference

    def _linearisation_trajectory(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x_bar (N, 6), u_bar (N, 8)): the previous plan shifted one interval, its first state
        replaced by the measurement; the free drift from x before any plan."""
        N, dt = self.config.horizon, self.task.dt
        if self._plan is None:
            u_bar = np.zeros((N, CONTROL_DIM))
            t = dt * np.arange(N)[:, None]
            x_bar = np.repeat(x[None, :], N, axis=0)
            x_bar[:, 0:3] += t * x[3:6]  # no thrust: constant rates
            return x_bar, u_bar
        states, controls = self._plan
        x_bar = np.vstack([x[None, :], states[2:N + 1]])
        u_bar = np.vstack([controls[1:], controls[-1:]])
        return x_bar, u_bar

    def act(self, t: float, x: np.ndarray) -> np.ndarray:
        started = time.perf_counter()
        x = np.asarray(x, dtype=float)
        reference = self._reference(t, x)
        x_bar, u_bar = self._linearisation_trajectory(x)
        next_bar, A, B = linearise.rk4_jacobians(x_bar, u_bar, self.task.dt, self.task.robot)
        c = next_bar - np.einsum("kij,kj->ki", A, x_bar) - np.einsum("kij,kj->ki", B, u_bar)
        ok, detail = self.problem.solve(x, reference, A, B, c)
        if ok:
            states, controls = self.problem.solution()
            controls = np.clip(controls, 0.0, self.task.robot.f_max)
            self._plan = (states, controls)
            status, method = SolveStatus.SOLVED, self.config.backend
        else:
            controls = self._fallback()
            states = dynamics.rollout(x, controls, self.task.dt, self.task.robot)
            self._plan = None
            status, method = SolveStatus.FAILED, "fallback"
        self.prediction = Prediction(states=states, controls=controls)
        self.last_solve = SolveInfo(status=status, solve_time=time.perf_counter() - started,
                                    detail=detail, method=method)
        return controls[0]

    def _fallback(self) -> np.ndarray:
        N = self.config.horizon
        if self._plan is None:
            return np.zeros((N, CONTROL_DIM))
        controls = self._plan[1]
        return np.vstack([controls[1:], np.zeros((1, CONTROL_DIM))])
