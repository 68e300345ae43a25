import dataclasses

import numpy as np
import pytest
import scipy.linalg

from controllers.base import SolveStatus
from controllers.model import double_integrator, zoh
from controllers.mpc import (
    MPC,
    ClarabelSolver,
    CvxpySolver,
    MPCConfig,
    Solution,
    condense,
    make_solver,
)
from harness.plants.mujoco import MujocoPlant
from harness.runner import run_episode
from harness.scenarios import MODELS_DIR
from harness.wind import GaussianWind


def random_states(rng, n):
    # Spread from rest near the goal to far and fast: most saturate u_0, some do not.
    return rng.normal(size=(n, 4)) * rng.choice([0.3, 1.0, 3.0], size=(n, 1))


@pytest.mark.parametrize("config", [MPCConfig(), MPCConfig(terminal="dare"),
                                    MPCConfig(discount=0.9, horizon=15)])
def test_fast_path_equals_the_cvxpy_reference(task, rng, config):
    """Both are certified optima of the same strictly convex problem, refined to rounding
    (cond(KKT) ~1e3 x eps x |U| ~ 1e-12, tests/test_mpc_warm.py), so they agree to the
    README's 1e-9; an error in the condensed matrices would show at 1e-2."""
    problem = condense(task, config)
    fast, reference = ClarabelSolver(problem), CvxpySolver(task, config, problem)
    saturated = 0
    for x in random_states(rng, 150):
        a, b = fast.solve(x, task.x_goal), reference.solve(x, task.x_goal)
        assert a.ok and b.ok
        np.testing.assert_allclose(a.controls, b.controls, rtol=0, atol=1e-9)
        saturated += np.linalg.norm(a.controls[0]) > task.a_max * (1 - 1e-9)
    assert 30 <= saturated <= 120  # both regimes were exercised


def test_both_formulations_agree_before_the_shared_refinement(task, rng, monkeypatch):
    """The raw interior-point controls of both paths, before polish(), compared with nothing
    shared. Strong convexity bounds each one's distance to the optimum U*:
    ||U - U*||^2 <= 2 (f(U) - f*) / lambda_min(H), and f(U) - f* is at most the duality gap
    each solver stops at, tol * max(1, |f|) of its own objective (Clarabel at 1e-6 on the fast
    path's condensed cost, at 1e-8 through CVXPY on a cost that includes x_0's). A formulation
    error would show as O(0.1)."""
    import controllers.mpc.solvers as solvers  # where _refined looks polish up

    config = MPCConfig()
    problem = condense(task, config)
    fast, reference = ClarabelSolver(problem), CvxpySolver(task, config, problem)
    exact = ClarabelSolver(problem)
    smallest_curvature = np.linalg.eigvalsh(problem.H).min()
    optima = []
    for x in random_states(rng, 100):
        solution = exact.solve(x, task.x_goal)
        q = problem.linear_term(x, task.x_goal)
        U = solution.controls.reshape(-1)
        optima.append((x, U @ problem.H @ U / 2 + q @ U))
    monkeypatch.setattr(solvers, "polish", lambda *args: None)  # keep interior-point points as is
    for x, objective in optima:
        a, b = fast.solve(x, task.x_goal), reference.solve(x, task.x_goal)
        assert "polished" not in a.detail + b.detail
        gaps = (1e-6 * max(1.0, abs(objective)),
                1e-8 * max(1.0, abs(reference.cvxpy_problem.value)))
        bound = sum(np.sqrt(2 * gap / smallest_curvature) for gap in gaps)
        assert np.linalg.norm(a.controls - b.controls) <= bound


def test_condensed_cost_is_the_cvxpy_objective(task, rng):
    """Solver-free: at any controls the condensed 1/2 U'HU + q'U differs from the CVXPY
    objective by a constant (the cost of x_0)."""
    config = MPCConfig(discount=0.8, terminal="dare")
    problem = condense(task, config)
    reference = CvxpySolver(task, config, problem)
    x0, goal = rng.normal(size=4), rng.normal(size=4)
    reference.x0.value, reference.goal.value = x0, goal
    q = problem.linear_term(x0, goal)
    offsets = []
    for _ in range(5):
        U = rng.normal(size=2 * config.horizon)
        reference.U.value = U.reshape(-1, 2)
        reference.X.value = problem.predict(x0, U)
        offsets.append(reference.cvxpy_problem.objective.value - (U @ problem.H @ U / 2 + q @ U))
    np.testing.assert_allclose(offsets, offsets[0], rtol=1e-10)


def test_reference_is_dpp(task):
    config = MPCConfig()
    assert CvxpySolver(task, config, condense(task, config)).cvxpy_problem.is_dpp()


def test_dare_terminal_makes_unsaturated_mpc_the_lqr(task):
    """With mu = 1 and the Riccati terminal cost, the MPC is the infinite-horizon LQR wherever
    the bound is inactive: u_0 = -K x with K from the DARE."""
    config = MPCConfig(terminal="dare")
    A, B = task.discrete_model()
    P = scipy.linalg.solve_discrete_are(A, B, task.Q, task.R)
    K = np.linalg.solve(task.R + B.T @ P @ B, B.T @ P @ A)
    solver = make_solver(task, config)
    x = np.array([0.05, -0.03, 0.02, 0.01])
    solution = solver.solve(x, task.x_goal)
    assert np.linalg.norm(solution.controls, axis=1).max() < task.a_max
    np.testing.assert_allclose(solution.controls[0], -K @ x, atol=1e-9)


def mujoco_plant(task):
    return MujocoPlant(MODELS_DIR / "point_mass.xml", dt=task.dt, timestep=0.001)


def test_without_wind_mpc_converges_to_the_goal(task):
    steps = 200
    episode = run_episode(MPC(), mujoco_plant(task), task, np.zeros((steps, 4)))
    distance = np.linalg.norm(episode.interval_states[:, :2] - task.x_goal[:2], axis=1)
    # The README's figures at its precision: 9e-6 m after 200 steps, still 0.5 m short after
    # the report's 51 (its Fig. 3). Certified solves and RK4 make both exact to ~1e-12.
    assert f"{distance[-1]:.0e}" == "9e-06"
    assert f"{distance[51]:.1f}" == "0.5"
    # After the first second (the start velocity points away from the goal) the distance,
    # sampled each second, keeps shrinking.
    per_second = distance[10::10]
    assert np.all(np.diff(per_second) < 0)
    assert np.linalg.norm(episode.physics_controls, axis=1).max() <= task.a_max * (1 + 1e-12)


def fly_at_control_rate(controller, task, w, holds=1):
    """The MPC's closed loop on MuJoCo RK4 in the seed's wind, at the controller's calls, as a
    plain loop: the wind force w[v] / dt is a constant acceleration over the interval, so each
    hold of tau = dt / holds is exactly x' = A_tau x + B_tau (u + w[v] / dt), which RK4
    reproduces to ~1e-13 (tests/test_twin_and_residual.py holds this loop to the MuJoCo plant,
    in closed loop and hold by hold). Physics is not what these tests test; the MPC is.

    Returns:
      (final position, largest ||u|| applied, whether any solve failed).
    """
    A, B = zoh(*double_integrator(), task.dt / holds)
    controller.reset(task)
    x, peak, failed = task.x_start.copy(), 0.0, False
    for i in range(len(w) * holds):
        u = controller.act(i * task.dt / holds, x)
        peak = max(peak, float(np.hypot(*u)))
        failed |= controller.last_solve.status is not SolveStatus.SOLVED
        x = A @ x + B @ (u + w[i // holds, 2:] / task.dt)
    return x[:2], peak, failed


def open_loop_final(task, w):
    """Open loop on MuJoCo, closed form: the plan ends at the goal, and each kick moves the
    robot (n - 1/2 - j) dt (test_analytic_runner checks it on MuJoCo to 1e-9)."""
    n = len(w)
    return task.x_goal[:2] + ((n - 0.5 - np.arange(n)) * task.dt) @ w[:, 2:]


@pytest.mark.slow
def test_in_the_seeds_wind_mpc_ends_far_closer_than_open_loop(task):
    """200 paired seeds, the same wind for both. The README's figures at the precision it
    states: median final distance 0.98 m (MPC) against 8.4 m (open loop), ratio 8.5, MPC closer
    on every seed. And a threshold that any 200 seeds would meet, derived from the
    distributions: open loop ends Rayleigh(sigma) with sigma = sqrt(0.1 dt^2 sum (n - 1/2 -
    j)^2) = 6.55 m, median 7.71 m, whose sample median over n = 200 has sd
    1 / (2 f(m) sqrt(n)) = 0.39 m (f the Rayleigh density at the median); the MPC's final
    offset is ~Gaussian too (median 0.98 m: sigma ~0.83 m), sample-median sd 0.05 m. Four sd
    each way: ratio >= (7.71 - 1.57) / (0.98 + 0.2) = 5.2."""
    controller = MPC()
    open_loop, closed_loop, max_norm = [], [], 0.0
    for seed in range(200):
        w = GaussianWind(task.wind_covariance, seed).draws(task.K + 1)
        open_loop.append(np.linalg.norm(open_loop_final(task, w)))
        final, peak, failed = fly_at_control_rate(controller, task, w)
        closed_loop.append(np.linalg.norm(final))
        max_norm = max(max_norm, peak)
        assert not failed
    open_loop, closed_loop = np.array(open_loop), np.array(closed_loop)
    ratio = np.median(open_loop) / np.median(closed_loop)
    assert f"{np.median(closed_loop):.2f} {np.median(open_loop):.1f} {ratio:.1f}" == \
        "0.98 8.4 8.5"
    assert np.all(closed_loop < open_loop)
    assert ratio >= 5.2
    assert max_norm <= task.a_max * (1 + 1e-12)


@pytest.mark.slow
def test_replanning_faster_keeps_the_bound_and_does_not_worsen_the_final_distance(task):
    """30 paired seeds, re-planning every 10 physics steps (100 Hz) against every dt (10 Hz),
    still planning on the dt model. The README's figures: median 1.28 m against 1.38 m. And
    the paired claim with a margin derived from the data: the mean paired difference
    (faster - every dt) is -0.026 m with standard error 0.0097 m over these seeds; "does not
    worsen" is asserted as mean <= +3 standard errors of the pairs (a true mean <= 0 passes
    any seed set with probability >= 99.8 %, where comparing two medians with no margin
    failed on one seed set in six)."""
    controller = MPC()
    every_dt, faster = [], []
    for seed in range(30):
        w = GaussianWind(task.wind_covariance, seed).draws(task.K + 1)
        final, peak, failed = fly_at_control_rate(controller, task, w)
        every_dt.append(np.linalg.norm(final))
        final, peak, failed = fly_at_control_rate(controller, task, w, holds=10)
        assert peak <= task.a_max * (1 + 1e-12) and not failed
        faster.append(np.linalg.norm(final))
    assert f"{np.median(faster):.2f} {np.median(every_dt):.2f}" == "1.28 1.38"
    difference = np.array(faster) - np.array(every_dt)
    assert difference.mean() <= 3 * difference.std(ddof=1) / np.sqrt(len(difference))


class FailingAt:
    """A solver that fails at chosen calls, wrapping the real one."""

    def __init__(self, task, config, failing):
        self.inner = make_solver(task, config)
        self.problem = self.inner.problem
        self.failing, self.calls = failing, 0

    def solve(self, x0, goal, *, warm=None):
        self.calls += 1
        if self.calls - 1 in self.failing:
            return Solution(False, np.zeros((10, 2)), np.zeros(10), "injected failure")
        return self.inner.solve(x0, goal, warm=warm)


def test_a_failed_solve_takes_the_fallback_and_is_counted(task):
    failing = {0, 5, 6, 30}
    controller = MPC(solver_factory=lambda t, c: FailingAt(t, c, failing))
    w = GaussianWind(task.wind_covariance, 3).draws(task.K + 1)
    episode = run_episode(controller, mujoco_plant(task), task, w)
    assert set(np.flatnonzero(episode.solver_failed)) == failing
    np.testing.assert_array_equal(episode.controls[0], 0)  # no previous plan yet: coast
    # At step 5 the fallback is step 4's plan shifted: its u_1, projected onto the ball.
    step4 = episode.predictions[4].controls
    np.testing.assert_allclose(episode.controls[5], step4[1])
    np.testing.assert_allclose(episode.controls[6], step4[2])
    assert len(episode.times) == task.K + 1  # the episode completed
    assert np.linalg.norm(episode.physics_controls, axis=1).max() <= task.a_max * (1 + 1e-12)


def test_prediction_starts_at_the_measured_state_and_follows_the_model(task):
    controller = MPC()
    controller.reset(task)
    x = np.array([-4.0, 0.0, -1.0, 2.0])
    u = controller.act(0.0, x)
    prediction = controller.prediction
    assert prediction.states.shape == (11, 4) and prediction.controls.shape == (10, 2)
    np.testing.assert_array_equal(prediction.states[0], x)
    np.testing.assert_array_equal(prediction.controls[0], u)
    A, B = task.discrete_model()
    np.testing.assert_allclose(prediction.states[1:],
                               prediction.states[:-1] @ A.T + prediction.controls @ B.T,
                               atol=1e-12)
    assert controller.last_solve.status is SolveStatus.SOLVED


@pytest.mark.parametrize("field, value", [("horizon", 0), ("discount", 1.5), ("discount", 0),
                                          ("terminal", "lqr"), ("backend", "osqp")])
def test_bad_mpc_config_names_the_key(field, value):
    with pytest.raises(ValueError, match=f"mpc.{field}"):
        dataclasses.replace(MPCConfig(), **{field: value})
