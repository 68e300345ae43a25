"""The MPC's cost conventions checked against computations that share nothing with
controllers.mpc: the discounted cost rolled out in a plain loop, the Riccati cost-to-go from a
long discounted finite horizon, a second solver (scipy's SLSQP) on the rolled-out cost, and a
goal anywhere. The CVXPY reference shares the convention with the fast path, so these are the
tests that catch a convention error made in both (mu^(t+1) for mu^t, the terminal without
mu^N, a cost about 0 instead of the goal)."""

import functools

import numpy as np
import pytest
import scipy.optimize

from controllers.base import SolveStatus
from controllers.mpc import MPC, MPCConfig, Solution, condense, make_solver, terminal_weight
from controllers.task import Task

GOAL = np.array([1.0, -2.0, 0.0, 0.0])
CONFIGS = [MPCConfig(discount=0.8, horizon=6), MPCConfig(discount=0.8, horizon=6,
                                                         terminal="dare")]


def riccati_cost_to_go(A, B, Q, R, mu, steps):
    """S with sum_{t>=0} mu^t (x_t'Q x_t + u_t'R u_t) = x_0'S x_0 under the optimal controls,
    by `steps` backward steps of the discounted recursion from S = 0 (a plain loop):
    S <- Q + mu A'SA - mu^2 A'SB (R + mu B'SB)^-1 B'SA."""
    S = np.zeros_like(Q)
    for _ in range(steps):
        gain = np.linalg.solve(R + mu * B.T @ S @ B, B.T @ S @ A)
        S = Q + mu * A.T @ S @ A - mu**2 * A.T @ S @ B @ gain
    return S


@functools.cache
def discounted_cost_to_go(mu):
    """The seed task's S for discount mu (weights and model do not depend on the goal)."""
    task = Task()
    A, B = task.discrete_model()
    return riccati_cost_to_go(A, B, task.Q, task.R, mu, 3000)


def rolled_out_cost(task, config, x0, goal, U):
    """Eq. (11) with discount and terminal, written out as documented in controllers.mpc:
    sum_{t<N} mu^t ((x_t - g)'Q(x_t - g) + u_t'R u_t) + (x_N - g)'P(x_N - g), with P the
    seed's Q_terminal or, for "dare", mu^N times the discounted Riccati cost-to-go (computed
    here by the long recursion, not by scipy's DARE)."""
    A, B = task.discrete_model()
    N, mu = config.horizon, config.discount
    if config.terminal == "seed":
        P = task.Q_terminal
    else:
        P = mu**N * discounted_cost_to_go(mu)
    x, cost = np.array(x0, dtype=float), 0.0
    for t in range(N):
        u = U[2 * t:2 * t + 2]
        e = x - goal
        cost += mu**t * (e @ task.Q @ e + u @ task.R @ u)
        x = A @ x + B @ u
    e = x - goal
    return cost + e @ P @ e


@pytest.mark.parametrize("mu", [1.0, 0.8, 0.5])
def test_dare_terminal_is_the_long_discounted_horizons_cost_to_go(task, mu):
    """terminal_weight("dare") = mu^N P_mu, P_mu the limit of the discounted recursion. The
    recursion contracts by the closed loop's spectral radius squared (< 0.8 here) per step, so
    3000 steps are converged to rounding; 1e-9 relative leaves the Riccati solver's ~1e-12."""
    A, B = task.discrete_model()
    config = MPCConfig(discount=mu, horizon=7, terminal="dare")
    expected = mu**7 * riccati_cost_to_go(A, B, task.Q, task.R, mu, 3000)
    np.testing.assert_allclose(terminal_weight(task, config), expected, rtol=1e-9)
    # The seed's terminal is Q_terminal, undiscounted, whatever mu.
    np.testing.assert_array_equal(terminal_weight(task, MPCConfig(discount=mu)), task.Q_terminal)


@pytest.mark.parametrize("config", CONFIGS, ids=["seed", "dare"])
def test_condensed_cost_is_the_rolled_out_discounted_cost(task, rng, config):
    """At any controls, 1/2 U'HU + q'U differs from the rolled-out cost by a constant (the
    cost of x_0 alone), with a non-zero goal: H and q are the convention, term by term. The
    sums are of size ~1e3 at most: 1e-9 absolute spread is rounding."""
    problem = condense(task, config)
    x0 = np.array([-3.0, 1.5, 0.5, -1.0])
    q = problem.linear_term(x0, GOAL)
    offsets = []
    for _ in range(6):
        U = rng.normal(size=2 * config.horizon) * 2
        offsets.append(rolled_out_cost(task, config, x0, GOAL, U) - (U @ problem.H @ U / 2
                                                                      + q @ U))
    assert np.ptp(offsets) <= 1e-9 * max(1.0, abs(offsets[0]))


def project(U, a_max):
    u = U.reshape(-1, 2)
    norms = np.linalg.norm(u, axis=1, keepdims=True)
    return (u * np.minimum(1.0, a_max / np.maximum(norms, 1e-300))).ravel()


@pytest.mark.parametrize("config", CONFIGS, ids=["seed", "dare"])
@pytest.mark.parametrize("x0", [np.array([-4.0, 0.0, -1.0, 2.0]),  # the seed start: saturated
                                np.array([1.2, -1.9, 0.1, 0.05])],  # near the goal: unsaturated
                         ids=["far", "near"])
def test_mpc_is_the_minimum_of_the_rolled_out_cost_found_by_a_second_solver(task, config, x0):
    """SLSQP on the rolled-out cost (nothing shared but the model). The cost f is strongly
    convex with curvature lambda = lambda_min of its Hessian, computed here from f alone by
    polarisation; at the optimum U* every feasible V has f(V) - f(U*) >= lambda/2 |V - U*|^2.
    So the MPC's controls must cost no more than SLSQP's point (projected onto the ball to be
    feasible), up to f's rounding (1e-12 relative), and lie within sqrt(2 gap / lambda) of it."""
    N = config.horizon

    def f(U):
        return rolled_out_cost(task, config, x0, GOAL, U)

    zero = f(np.zeros(2 * N))
    basis = np.eye(2 * N)
    single = [f(e) for e in basis]
    hessian = np.array([[f(a + b) - single[i] - single[j] + zero
                         for j, b in enumerate(basis)] for i, a in enumerate(basis)])
    curvature = np.linalg.eigvalsh((hessian + hessian.T) / 2).min()
    assert curvature > 0
    constraints = [{"type": "ineq", "fun": lambda U, t=t: task.a_max**2 - U[2 * t:2 * t + 2] @
                    U[2 * t:2 * t + 2]} for t in range(N)]
    other = scipy.optimize.minimize(f, np.zeros(2 * N), method="SLSQP", constraints=constraints,
                                    options={"ftol": 1e-14, "maxiter": 500})
    V = project(other.x, task.a_max)
    controller = MPC(config)
    controller.reset(Task(x_goal=GOAL))
    controller.act(0.0, x0)
    U = controller.prediction.controls.ravel()
    gap = f(V) - f(U)
    assert gap >= -1e-12 * abs(f(U))
    assert np.linalg.norm(U - V) <= np.sqrt(2 * max(gap, 0) / curvature) + 1e-9
    # Both regimes: the far state puts a control on the bound, the near one none.
    saturated = np.linalg.norm(U.reshape(-1, 2), axis=1).max() > task.a_max * (1 - 1e-9)
    assert saturated == (x0[0] < 0)


def test_unsaturated_discounted_dare_mpc_is_the_discounted_lqr(task):
    """Where the bound is inactive, mu < 1 with the Riccati terminal makes the MPC the
    discounted infinite-horizon LQR: u_0 = -mu (R + mu B'SB)^-1 B'SA (x - g), S from the long
    recursion. Polished to rounding: 1e-9."""
    mu = 0.8
    A, B = task.discrete_model()
    S = riccati_cost_to_go(A, B, task.Q, task.R, mu, 3000)
    gain = mu * np.linalg.solve(task.R + mu * B.T @ S @ B, B.T @ S @ A)
    goal_task = Task(x_goal=GOAL)
    solver = make_solver(goal_task, MPCConfig(discount=mu, terminal="dare"))
    x = GOAL + np.array([0.05, -0.03, 0.02, 0.01])
    solution = solver.solve(x, GOAL)
    assert np.linalg.norm(solution.controls, axis=1).max() < task.a_max
    np.testing.assert_allclose(solution.controls[0], -gain @ (x - GOAL), rtol=0, atol=1e-9)


def test_mpc_towards_a_goal_is_the_mpc_towards_zero_shifted(task):
    """For a goal at rest, A_d g = g: the problem from x towards g is the problem from x - g
    towards 0, so the controls are equal. A cost taken about 0 would pull towards the origin
    (controls differ by O(1)). Both optima are certified to rounding: 1e-9."""
    A, _ = task.discrete_model()
    np.testing.assert_allclose(A @ GOAL, GOAL, rtol=0, atol=1e-15)
    towards_goal, towards_zero = MPC(), MPC()
    towards_goal.reset(Task(x_goal=GOAL))
    towards_zero.reset(task)
    for x in (np.array([-4.0, 0.0, -1.0, 2.0]), np.array([1.1, -2.1, 0.0, 0.2]),
              np.array([3.0, 3.0, 1.0, 1.0])):
        u = towards_goal.act(0.0, x)
        np.testing.assert_allclose(u, towards_zero.act(0.0, x - GOAL), rtol=0, atol=1e-9)
        np.testing.assert_allclose(towards_goal.prediction.states - GOAL,
                                   towards_zero.prediction.states, rtol=0, atol=1e-9)


class OverBound:
    """Reports as optimal a plan whose controls exceed the bound (a solver returning a point
    outside the ball), then fails: the fallback must project that plan's u_1."""

    def __init__(self, task, config):
        self.problem = make_solver(task, config).problem
        self.calls = 0
        N = config.horizon
        angles = np.linspace(0.3, 2.0, N)
        scales = np.where(np.arange(N) % 2, 3.0, 0.5)  # alternately 1.5 a_max and a_max / 4
        self.plan = task.a_max * scales[:, None] * np.column_stack([np.cos(angles),
                                                                    np.sin(angles)])

    def solve(self, x0, goal, *, warm=None):
        self.calls += 1
        N = self.problem.horizon
        if self.calls == 1:
            return Solution(True, self.plan.copy(), np.zeros(N), "over the bound", "cold")
        return Solution(False, np.zeros((N, 2)), np.zeros(N), "injected failure")


def test_the_fallback_projects_an_over_bound_plan_onto_the_norm_ball(task):
    """The fallback is the previous plan shifted by one step, each control scaled onto the
    ball when outside it (same direction, norm a_max) and unchanged inside; repeated failures
    shift again. Written out here per control."""
    controller = MPC(solver_factory=OverBound)
    controller.reset(task)
    first = controller.act(0.0, task.x_start)
    plan = controller.solver.plan
    np.testing.assert_array_equal(first, plan[0])
    u = controller.act(task.dt, task.x_start)
    assert controller.last_solve.status is SolveStatus.FAILED
    expected = []
    for control in list(plan[1:]) + [np.zeros(2)]:
        norm = np.hypot(*control)
        expected.append(control * task.a_max / norm if norm > task.a_max else control)
    np.testing.assert_allclose(controller.prediction.controls, expected, rtol=1e-15, atol=0)
    np.testing.assert_allclose(np.linalg.norm(u), task.a_max, rtol=1e-15)
    np.testing.assert_allclose(u / np.linalg.norm(u), plan[1] / np.linalg.norm(plan[1]),
                               rtol=1e-15)
    # A second failure shifts the projected plan again: its u_1 was a_max / 4, kept as is.
    v = controller.act(2 * task.dt, task.x_start)
    np.testing.assert_array_equal(v, plan[2])
    np.testing.assert_array_equal(controller.prediction.controls[-2:], 0)


def test_reset_with_another_task_plans_for_that_task(task):
    """One MPC reused over tasks (as a campaign reuses it over configurations): after
    reset(other) it must act as a fresh MPC on the other task (goal, bound and weights), and
    after reset(task) again as a fresh one on the first. Same solver, same state: bit for bit
    is the expectation, 1e-12 allows for a different warm-start history."""
    other = Task(x_goal=GOAL, a_max=1.0, Q=[1.0, 5.0, 0.2, 0.2], R=2.0)
    x = np.array([-2.0, 1.0, 0.5, -0.5])
    reused = MPC()
    reused.reset(task)
    reused.act(0.0, x)
    reused.act(task.dt, x + 0.1)
    for target in (other, task):
        reused.reset(target)
        fresh = MPC()
        fresh.reset(target)
        for k in range(3):
            state = x + 0.2 * k
            np.testing.assert_allclose(reused.act(k * target.dt, state),
                                       fresh.act(k * target.dt, state), rtol=0, atol=1e-12)
            np.testing.assert_allclose(reused.prediction.states, fresh.prediction.states,
                                       rtol=0, atol=1e-12)
        assert np.linalg.norm(reused.prediction.controls, axis=1).max() <= \
            target.a_max * (1 + 1e-9)
    # The tasks really differ: on `other` the first control is bounded by 1, not 2.
    reused.reset(other)
    assert np.linalg.norm(reused.act(0.0, task.x_start)) <= 1.0 + 1e-9
