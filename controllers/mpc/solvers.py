"""The ways of solving one MPC step from a state: the fast path (Clarabel on the condensed
program, warm-started from the previous step when that can be certified) and the reference
(CVXPY over states and controls). Both end in the same certified KKT refinement."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Protocol

import clarabel
import numpy as np
import scipy.sparse as sp

from controllers.mpc.active_set import polish, polish_from, polish_from_offset
from controllers.mpc.condensed import CondensedProblem, condense, terminal_weight
from controllers.mpc.config import MPCConfig
from controllers.task import Task
from controllers.trajectory import weight_root


@dataclass(frozen=True, eq=False)
class Solution:
    """One MPC solve.

    Attributes:
      ok: an optimal point was found.
      controls: (N, 2) the planned controls (meaningless when not ok).
      multipliers: (N,) of the norm bounds (the dual of ||u_t|| <= a_max), >= 0.
      detail: the solver's status, and "+polished" when the KKT refinement was accepted.
      method: which path solved it: "warm" (certified from the warm start), "cold" (Clarabel,
        then the refinement), "cvxpy" (the reference); "" when not ok.
    """

    ok: bool
    controls: np.ndarray
    multipliers: np.ndarray
    detail: str
    method: str = ""


@dataclass(frozen=True, eq=False)
class WarmStart:
    """A guess of the optimum: a previous step's exact solution, shifted to this step.

    Attributes:
      controls: (N, 2); multipliers: (N,) >= 0, of the norm bounds.
    """

    controls: np.ndarray
    multipliers: np.ndarray

    def shifted(self, steps: int) -> WarmStart:
        """The plan `steps` control intervals later: what it expected to apply from then on,
        its last control (and multiplier) repeated for the steps it did not plan."""
        if steps == 0:
            return self
        tail = _shift_index(steps, len(self.multipliers))
        return WarmStart(self.controls[tail], self.multipliers[tail])


@functools.lru_cache(maxsize=64)
def _shift_index(steps: int, n: int) -> np.ndarray:
    """[steps, ..., n - 1, n - 1, ...] (n,): built once per (steps, n), since every control step
    shifts by the same one interval and np.clip's per-call set-up cost more than the copy."""
    index = np.minimum(np.arange(steps, steps + n), n - 1)
    index.flags.writeable = False
    return index


class Solver(Protocol):
    """One way of solving the MPC problem from a state; built once per task.

    Attributes:
      problem: the CondensedProblem it solves (the MPC predicts with it).
    """

    problem: CondensedProblem

    def solve(self, x0: np.ndarray, goal: np.ndarray, *, warm: WarmStart | None = None,
              offset: tuple[np.ndarray, np.ndarray] | None = None) -> Solution:
        """Solve from state x0 (4,) towards goal (4,); `warm` is a guess a solver may use;
        offset = (d (2,), u_s (2,)): predict with the push d and weigh the controls about u_s
        (the offset-free MPC), None for the seed's problem."""
        ...


class ClarabelSolver:
    """The fast path: the condensed conic program handed to Clarabel once; per step only the
    linear term q = F_x x_0 + F_g g changes (DefaultSolver.update), so nothing is
    canonicalised or factorised symbolically again.

    With a warm start, the certified active-set solve is tried from it first; Clarabel runs
    only when that cannot certify the optimum, so the result is the same optimum either way.
    offset=True also loads the offset-free MPC's variant of the compiled solve at set-up (its
    linear term adds F_d d + F_s u_s: the same solve, with 4 more inputs).
    """

    def __init__(self, problem: CondensedProblem, *, offset: bool = False):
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
        # The compiled solve loads (or compiles) on its first call, ~0.2-0.3 s: here, once per
        # task in the set-up, not inside the first control step's timing.
        polish_from(problem, np.zeros(4), np.zeros(4), np.zeros(2 * N), np.zeros(N))
        if offset:  # the offset-free MPC's variant of it, likewise
            polish_from_offset(problem, np.zeros(4), np.zeros(4), np.zeros(2), np.zeros(2),
                               np.zeros(2 * N), np.zeros(N))

    def solve(self, x0: np.ndarray, goal: np.ndarray, *, warm: WarmStart | None = None,
              offset: tuple[np.ndarray, np.ndarray] | None = None) -> Solution:
        if warm is None:
            q = self.problem.linear_term(x0, goal, offset)
        else:
            if offset is None:
                q, certified = polish_from(self.problem, _vector(x0), _vector(goal),
                                           _vector(warm.controls).reshape(-1),
                                           _vector(warm.multipliers))
            else:  # the same compiled solve, its linear term with the push and the target
                q, certified = polish_from_offset(self.problem, _vector(x0), _vector(goal),
                                                  _vector(offset[0]), _vector(offset[1]),
                                                  _vector(warm.controls).reshape(-1),
                                                  _vector(warm.multipliers))
            if certified is not None:
                U, multipliers = certified
                return Solution(True, U.reshape(-1, 2), multipliers, "certified from warm start",
                                "warm")
        self._solver.update(q=q)
        result = self._solver.solve()
        status = str(result.status)
        N = self.problem.horizon
        if result.status != clarabel.SolverStatus.Solved:
            return Solution(False, np.zeros((N, 2)), np.zeros(N), status)
        U = np.asarray(result.x)
        multipliers = np.asarray(result.z)[0::3]
        return _refined(self.problem, q, U, multipliers, status, "cold")


class CvxpySolver:
    """The reference: eq. (11) written in CVXPY over states and controls, built once with the
    measured state and the goal as Parameters (DPP, so CVXPY re-uses its canonicalisation),
    solved by Clarabel. It shares nothing with the fast path but the final refinement, and so
    ignores warm starts."""

    def __init__(self, task: Task, config: MPCConfig, problem: CondensedProblem):
        import cvxpy as cp  # local: ~0.5 s to import, and only this non-default backend needs it

        self.problem = problem
        A, B = task.discrete_model()
        N, mu = config.horizon, config.discount
        self.x0 = cp.Parameter(4, name="x0")
        self.goal = cp.Parameter(4, name="goal")
        # The offset-free MPC's push and steady control (zero for the seed's problem).
        self.disturbance = cp.Parameter(2, name="d", value=np.zeros(2))
        self.steady_control = cp.Parameter(2, name="u_s", value=np.zeros(2))
        self.X = X = cp.Variable((N + 1, 4), name="x")
        self.U = cp.Variable((N, 2), name="u")
        stage = np.sqrt(mu ** np.arange(N))[:, None]  # mu^t on squared terms
        error = X[:N] - cp.reshape(self.goal, (1, 4), order="C")
        effort = self.U - cp.reshape(self.steady_control, (1, 2), order="C")
        pushed = self.U + cp.reshape(self.disturbance, (1, 2), order="C")
        objective = (cp.sum_squares(cp.multiply(stage, error @ weight_root(task.Q)))
                     + cp.sum_squares(cp.multiply(stage, effort @ weight_root(task.R)))
                     + cp.sum_squares((X[N] - self.goal) @ weight_root(terminal_weight(task,
                                                                                      config))))
        self.bound = cp.norm(self.U, 2, axis=1) <= task.a_max
        constraints = [X[0] == self.x0, X[1:] == X[:-1] @ A.T + pushed @ B.T, self.bound]
        self.cvxpy_problem = cp.Problem(cp.Minimize(objective), constraints)
        assert self.cvxpy_problem.is_dpp(), "the reference MPC must be DPP"

    def solve(self, x0: np.ndarray, goal: np.ndarray, *, warm: WarmStart | None = None,
              offset: tuple[np.ndarray, np.ndarray] | None = None) -> Solution:
        import cvxpy as cp  # imported by __init__ already: a lookup

        self.x0.value, self.goal.value = x0, goal
        self.disturbance.value, self.steady_control.value = (
            (np.zeros(2), np.zeros(2)) if offset is None else offset)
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
        return _refined(self.problem, self.problem.linear_term(x0, goal, offset), U,
                        multipliers, status, "cvxpy")


def _refined(problem, q, U, multipliers, status, method) -> Solution:
    polished = polish(problem, q, U, np.clip(multipliers, 0.0, None))
    N = problem.horizon
    if polished is None:
        return Solution(True, U.reshape(N, 2), multipliers, status, method)
    U, multipliers = polished
    return Solution(True, U.reshape(N, 2), multipliers, f"{status}+polished", method)


def _vector(x) -> np.ndarray:
    """x as a contiguous float64 array, without a copy when it is one already (the compiled
    warm path takes one array type)."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(x, dtype=np.float64)


def make_solver(task: Task, config: MPCConfig) -> Solver:
    problem = condense(task, config)
    if config.backend == "clarabel":
        return ClarabelSolver(problem, offset=config.offset_free)
    return CvxpySolver(task, config, problem)


def load_compiled() -> None:
    """Load the compiled solves (numba, from their on-disk cache) into this process.

    Their first call in a process costs ~0.3 s, nearly all numba's own set-up; a process that
    forks workers (the campaign's fork server) calls this once, so that every worker starts
    with them loaded instead of paying it in its first episode. Solves nothing that matters:
    the default task's problem, each kernel once (the warm path, its offset-free variant, and
    the refinement the cold path ends in).
    """
    problem = condense(Task(), MPCConfig())
    ClarabelSolver(problem, offset=True)  # loads the warm path and its offset-free variant
    N = problem.horizon
    polish(problem, np.zeros(2 * N), np.zeros(2 * N), np.zeros(N))
