"""The seed's receding-horizon MPC (section 3): a reference CVXPY form and a fast path that is
compiled once and only updated per step.

At each control step, from the measured state x_0:

    minimise  sum_{t=0}^{N-1} mu^t ((x_t - g)' Q (x_t - g) + u_t' R u_t) + (x_N - g)' P (x_N - g)
    s.t.      x_{t+1} = A_d x_t + B_d u_t,  ||u_t||_2 <= a_max

(eq. 11 with the stage cost about the goal g, so a non-zero goal works; for g = 0 it is eq. 11).
No goal constraint: the terminal weight P is the seed's Q_terminal = 5 I, or the solution of the
discrete algebraic Riccati equation (terminal="dare"). Only u_0 is applied.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import clarabel
import cvxpy as cp
import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.linalg.lapack import dgesv as _lapack_gesv  # np.linalg.solve's checks cost 3x more

from controllers.base import Prediction, SolveInfo, SolveStatus
from controllers.task import Task
from controllers.trajectory import weight_root

TERMINALS = ("seed", "dare")
BACKENDS = ("clarabel", "cvxpy")


@dataclass(frozen=True)
class MPCConfig:
    """Options of the MPC.

    Attributes:
      horizon: N, prediction steps of dt (the seed's 10).
      discount: mu in (0, 1]. Default 1: the seed gives no value, over a 1 s horizon there is
        nothing worth discounting, and with mu = 1 the stage cost is the trajectory program's,
        so terminal="dare" makes the MPC the constrained infinite-horizon LQR.
      terminal: "seed" (task.Q_terminal, the seed's 5 I) or "dare" (Riccati cost-to-go).
      backend: "clarabel" (the fast path: the conic program built once, only its data updated
        per step) or "cvxpy" (the reference: CVXPY with Parameters, DPP).
    """

    horizon: int = 10
    discount: float = 1.0
    terminal: str = "seed"
    backend: str = "clarabel"

    def __post_init__(self):
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) \
                or self.horizon < 1:
            raise ValueError(f"mpc.horizon must be an integer >= 1, got {self.horizon!r}")
        if not (isinstance(self.discount, (int, float)) and 0 < self.discount <= 1):
            raise ValueError(f"mpc.discount must be a number in (0, 1], got {self.discount!r}")
        if self.terminal not in TERMINALS:
            raise ValueError(f"mpc.terminal must be one of {', '.join(TERMINALS)}, "
                             f"got {self.terminal!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"mpc.backend must be one of {', '.join(BACKENDS)}, "
                             f"got {self.backend!r}")


def terminal_weight(task: Task, config: MPCConfig) -> np.ndarray:
    """(4, 4) P of the terminal cost."""
    if config.terminal == "seed":
        return task.Q_terminal
    # Discounted tail sum_{t>=N} mu^t (...) = mu^N x_N' P_mu x_N, P_mu the Riccati solution of
    # (sqrt(mu) A, sqrt(mu) B, Q, R); mu = 1 is the plain DARE.
    A, B = task.discrete_model()
    root = np.sqrt(config.discount)
    P = scipy.linalg.solve_discrete_are(root * A, root * B, task.Q, task.R)
    return config.discount ** config.horizon * (P + P.T) / 2


@dataclass(frozen=True, eq=False)
class CondensedProblem:
    """The MPC as a problem in the controls alone, U = [u_0; ..; u_{N-1}] (2N,).

    Predicted states X = [x_1; ..; x_N] = Phi x_0 + Gamma U, and the cost is
    1/2 U' H U + (F_x x_0 + F_g g)' U + const, subject to ||u_t|| <= a_max.

    Attributes:
      H: (2N, 2N) Hessian, positive definite (R is); H_inverse its inverse.
      F_x: (2N, 4), F_g: (2N, 4) the linear term's dependence on x_0 and on the goal.
      Phi: (4N, 4), Gamma: (4N, 2N) the prediction.
      a_max: the norm bound.
    """

    H: np.ndarray
    H_inverse: np.ndarray
    F_x: np.ndarray
    F_g: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    a_max: float

    @property
    def horizon(self) -> int:
        return self.H.shape[0] // 2

    def linear_term(self, x0: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return self.F_x @ x0 + self.F_g @ goal

    def predict(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """(N + 1, 4) states x_0 .. x_N under the controls U (2N,)."""
        return np.vstack([x0, (self.Phi @ x0 + self.Gamma @ U).reshape(-1, 4)])


def condense(task: Task, config: MPCConfig) -> CondensedProblem:
    A, B = task.discrete_model()
    N, mu = config.horizon, config.discount
    Phi = np.zeros((4 * N, 4))
    Gamma = np.zeros((4 * N, 2 * N))
    powers = [np.eye(4)]
    for _ in range(N):
        powers.append(A @ powers[-1])
    for t in range(N):  # row block t is x_{t+1} = A^{t+1} x_0 + sum_{j<=t} A^{t-j} B u_j
        Phi[4 * t:4 * t + 4] = powers[t + 1]
        for j in range(t + 1):
            Gamma[4 * t:4 * t + 4, 2 * j:2 * j + 2] = powers[t - j] @ B
    state_weights = [mu**t * task.Q for t in range(1, N)] + [terminal_weight(task, config)]
    W = scipy.linalg.block_diag(*state_weights)
    R_bar = scipy.linalg.block_diag(*[mu**t * task.R for t in range(N)])
    H = 2 * (Gamma.T @ W @ Gamma + R_bar)
    goals = np.tile(np.eye(4), (N, 1))  # (4N, 4): stacks g N times
    H = (H + H.T) / 2
    return CondensedProblem(H=H, H_inverse=np.linalg.inv(H), F_x=2 * Gamma.T @ W @ Phi,
                            F_g=-2 * Gamma.T @ W @ goals, Phi=Phi, Gamma=Gamma,
                            a_max=task.a_max)


@dataclass(frozen=True, eq=False)
class Solution:
    """One MPC solve.

    Attributes:
      ok: an optimal point was found.
      controls: (N, 2) the planned controls (meaningless when not ok).
      multipliers: (N,) of the norm bounds (the dual of ||u_t|| <= a_max), >= 0.
      detail: the solver's status, and "+polished" when the KKT refinement was accepted.
    """

    ok: bool
    controls: np.ndarray
    multipliers: np.ndarray
    detail: str


# Relative stationarity residual at which a refined point is accepted as the exact optimum:
# double-precision Newton on a system with condition ~1e3 (H's) lands at ~1e-13.
_KKT_RTOL = 1e-10


def polish(problem: CondensedProblem, q: np.ndarray, U: np.ndarray,
           multipliers: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The exact optimum from an interior-point one, or None if it cannot be certified.

    An interior-point method stops at a tolerance; its controls are then off by up to ~1e-4
    where a bound is nearly degenerate. A bound is taken as active where its multiplier exceeds
    its slack a - ||u_t|| (near the central path one is orders of magnitude above the other,
    but for a nearly degenerate bound). On that active set the optimum solves the KKT equations
        H U + q + sum_i lambda_i E_i' u_i = 0,   (||u_i||^2 - a^2) / 2 = 0   (i active)
    which Newton's method solves to rounding in one or two steps from the interior-point
    point (with no active bound it is U = -H^-1 q). The result is certified optimal by the KKT
    conditions, sufficient for this convex problem: stationarity to _KKT_RTOL, lambda >= 0 and
    every inactive control strictly inside the bound. Where a guess fails, a bound with
    lambda < 0 leaves the set and a violated one joins it (primal-dual active-set step).
    """
    N, a = problem.horizon, problem.a_max
    pairs = U.reshape(N, 2)
    squared = np.einsum("ij,ij->i", pairs, pairs)
    active = multipliers > a - np.sqrt(squared)
    for _ in range(3):
        indices = np.flatnonzero(active)
        solved = _newton_on_active_set(problem, q, U, multipliers[indices] / a, indices)
        if solved is None:
            return None
        candidate, lam = solved
        pairs = candidate.reshape(N, 2)
        squared = np.einsum("ij,ij->i", pairs, pairs)
        violated = ~active & (squared >= a * a)
        negative = np.zeros(N, dtype=bool)
        negative[indices] = lam < 0
        if not violated.any() and not negative.any():
            # Newton leaves active controls within ~1e-9 of the sphere, on either side: put
            # them on it, so the bound holds to rounding (far below the accuracy asked of U).
            pairs[indices] *= (a / np.sqrt(squared[indices]))[:, None]
            full = np.zeros(N)
            full[indices] = lam * a
            return candidate, full
        active = (active & ~negative) | violated
    return None


def _newton_on_active_set(problem: CondensedProblem, q: np.ndarray, U: np.ndarray,
                          lam: np.ndarray, active: np.ndarray):
    """(U, lambda) solving the KKT equations with `active` bounds as equalities, or None."""
    a, H = problem.a_max, problem.H
    n, m = H.shape[0], active.size
    if m == 0:
        return -(problem.H_inverse @ q), lam
    U = U.copy()
    lam = lam.copy()
    entries = (2 * active[:, None] + np.arange(2)).ravel()  # U's entries on active bounds
    rows = np.repeat(np.arange(n, n + m), 2)
    tolerance = _KKT_RTOL * max(np.abs(q).max(), 1.0)
    kkt = np.zeros((n + m, n + m))
    residual = np.empty(n + m)
    # Each pass costs ~20 small numpy calls: written for few calls, not for brevity.
    for _ in range(6):
        on_bound = U[entries]
        weights = np.repeat(lam, 2)
        np.dot(H, U, out=residual[:n])
        residual[:n] += q
        residual[entries] += weights * on_bound
        residual[n:] = (on_bound[0::2] ** 2 + on_bound[1::2] ** 2 - a * a) / 2
        if np.abs(residual).max() <= tolerance:
            return U, lam
        kkt[:n, :n] = H
        kkt[entries, entries] += weights
        kkt[rows, entries] = on_bound
        kkt[entries, rows] = on_bound
        _, _, step, info = _lapack_gesv(kkt, residual)
        if info:
            return None
        U -= step[:n]
        lam -= step[n:]
    return None


class Solver(Protocol):
    """One way of solving the MPC problem from a state; built once per task.

    Attributes:
      problem: the CondensedProblem it solves (the MPC predicts with it).
    """

    problem: CondensedProblem

    def solve(self, x0: np.ndarray, goal: np.ndarray) -> Solution: ...


class ClarabelSolver:
    """The fast path: the condensed conic program handed to Clarabel once; per step only the
    linear term q = F_x x_0 + F_g g changes (DefaultSolver.update), so nothing is
    canonicalised or factorised symbolically again."""

    def __init__(self, problem: CondensedProblem):
        self.problem = problem
        N = problem.horizon
        # ||u_t|| <= a_max as s = b - A U in the cone {(s0, s1, s2): ||(s1, s2)|| <= s0}:
        # rows (3t, 3t+1, 3t+2) = (a_max, u_t), i.e. A = -selection, b = (a_max, 0, 0).
        rows = np.concatenate([3 * t + np.array([1, 2]) for t in range(N)])
        A = sp.csc_matrix((-np.ones(2 * N), (rows, np.arange(2 * N))), shape=(3 * N, 2 * N))
        b = np.tile([problem.a_max, 0.0, 0.0], N)
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False  # keeps the data layout fixed, so update() is allowed
        # Iterative refinement of each KKT solve costs 40 % of the solve time and buys accuracy
        # that polish() provides exactly; the interior-point result only has to identify the
        # active bounds (tests/test_mpc.py checks the result against the reference).
        settings.iterative_refinement_enable = False
        # For the same reason the interior-point tolerance can be 1e-6 instead of 1e-8: one
        # iteration fewer, and Newton's quadratic convergence makes up the difference.
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-6
        settings.tol_ktratio = 1e-4
        self._solver = clarabel.DefaultSolver(sp.csc_matrix(np.triu(problem.H)),
                                              np.zeros(2 * N), A, b,
                                              [clarabel.SecondOrderConeT(3)] * N, settings)

    def solve(self, x0: np.ndarray, goal: np.ndarray) -> Solution:
        q = self.problem.linear_term(x0, goal)
        self._solver.update(q=q)
        result = self._solver.solve()
        status = str(result.status)
        N = self.problem.horizon
        if result.status != clarabel.SolverStatus.Solved:
            return Solution(False, np.zeros((N, 2)), np.zeros(N), status)
        U = np.asarray(result.x)
        multipliers = np.asarray(result.z)[0::3]
        return _refined(self.problem, q, U, multipliers, status)


class CvxpySolver:
    """The reference: eq. (11) written in CVXPY over states and controls, built once with the
    measured state and the goal as Parameters (DPP, so CVXPY re-uses its canonicalisation),
    solved by Clarabel. It shares nothing with the fast path but the final refinement."""

    def __init__(self, task: Task, config: MPCConfig, problem: CondensedProblem):
        self.problem = problem
        A, B = task.discrete_model()
        N, mu = config.horizon, config.discount
        self.x0 = cp.Parameter(4, name="x0")
        self.goal = cp.Parameter(4, name="goal")
        self.X = X = cp.Variable((N + 1, 4), name="x")
        self.U = cp.Variable((N, 2), name="u")
        stage = np.sqrt(mu ** np.arange(N))[:, None]  # mu^t on squared terms
        error = X[:N] - cp.reshape(self.goal, (1, 4), order="C")
        objective = (cp.sum_squares(cp.multiply(stage, error @ weight_root(task.Q)))
                     + cp.sum_squares(cp.multiply(stage, self.U @ weight_root(task.R)))
                     + cp.sum_squares((X[N] - self.goal) @ weight_root(terminal_weight(task,
                                                                                      config))))
        self.bound = cp.norm(self.U, 2, axis=1) <= task.a_max
        constraints = [X[0] == self.x0, X[1:] == X[:-1] @ A.T + self.U @ B.T, self.bound]
        self.cvxpy_problem = cp.Problem(cp.Minimize(objective), constraints)
        assert self.cvxpy_problem.is_dpp(), "the reference MPC must be DPP"

    def solve(self, x0: np.ndarray, goal: np.ndarray) -> Solution:
        self.x0.value, self.goal.value = x0, goal
        N = self.problem.horizon
        try:
            self.cvxpy_problem.solve(solver=cp.CLARABEL, canon_backend=cp.SCIPY_CANON_BACKEND)
        except cp.SolverError as error:
            return Solution(False, np.zeros((N, 2)), np.zeros(N), f"solver_error: {error}")
        status = self.cvxpy_problem.status
        if status != cp.OPTIMAL:
            return Solution(False, np.zeros((N, 2)), np.zeros(N), status)
        U = self.U.value.reshape(-1)
        multipliers = np.asarray(self.bound.dual_value).reshape(-1)
        return _refined(self.problem, self.problem.linear_term(x0, goal), U, multipliers, status)


def _refined(problem, q, U, multipliers, status) -> Solution:
    polished = polish(problem, q, U, np.clip(multipliers, 0.0, None))
    N = problem.horizon
    if polished is None:
        return Solution(True, U.reshape(N, 2), multipliers, status)
    U, multipliers = polished
    return Solution(True, U.reshape(N, 2), multipliers, f"{status}+polished")


def make_solver(task: Task, config: MPCConfig) -> Solver:
    problem = condense(task, config)
    if config.backend == "clarabel":
        return ClarabelSolver(problem)
    return CvxpySolver(task, config, problem)


class MPC:
    """Receding-horizon control: solve from the measured state, apply u_0.

    When a solve fails the step is not lost: the fallback is the previous plan shifted by one
    step (its u_1, which that plan expected to apply now) projected onto the norm ball, or zero
    when there is no previous plan; last_solve reports FAILED and the harness counts it.

    Args:
      config: MPCConfig.
      solver_factory: builds the Solver at reset; for tests that inject failures.
    """

    def __init__(self, config: MPCConfig | None = None, *, solver_factory=make_solver):
        self.config = config or MPCConfig()
        self._solver_factory = solver_factory
        self.prediction: Prediction | None = None
        self.last_solve: SolveInfo | None = None

    def reset(self, task: Task) -> None:
        # Building the problem costs ~3 ms; a controller reused over seeds keeps it.
        if getattr(self, "task", None) is not task:
            self.task = task
            self.solver = self._solver_factory(task, self.config)
            self.problem = self.solver.problem
        self.prediction = None
        self.last_solve = None
        self._previous: np.ndarray | None = None

    def act(self, t: float, x: np.ndarray) -> np.ndarray:
        started = time.perf_counter()
        solution = self.solver.solve(x, self.task.x_goal)
        elapsed = time.perf_counter() - started
        if solution.ok:
            controls = solution.controls
            status = SolveStatus.SOLVED
        else:
            controls = self._fallback_plan()
            status = SolveStatus.FAILED
        self._previous = controls
        self.prediction = Prediction(states=self.problem.predict(x, controls.reshape(-1)),
                                     controls=controls)
        self.last_solve = SolveInfo(status=status, solve_time=elapsed, detail=solution.detail)
        return controls[0]

    def _fallback_plan(self) -> np.ndarray:
        N = self.config.horizon
        if self._previous is None:
            return np.zeros((N, 2))
        shifted = np.vstack([self._previous[1:], np.zeros((1, 2))])
        norms = np.linalg.norm(shifted, axis=1, keepdims=True)
        return shifted * np.minimum(1.0, self.task.a_max / np.maximum(norms, 1e-300))

