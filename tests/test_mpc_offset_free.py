"""Offset-free MPC (controllers/mpc/estimator.py): the augmented model, its steady-state Kalman
filter, the target, and the closed loop against a constant push, each against a computation
that shares nothing with the code under test."""

import dataclasses

import numpy as np
import pytest

from controllers.mpc import MPC, ClarabelSolver, CvxpySolver, MPCConfig, WarmStart, condense
from controllers.mpc.estimator import (
    DisturbanceEstimator,
    augmented_continuous,
    check_detectable,
    discretise,
    noise_density,
    target,
)
from harness import scenarios
from harness.experiment import controller_factory, mpc_config, run_scenario
from harness.metrics import report

DT = 0.1


def push_scenario(*assignments, controller="mpc", mean="[1, 1]"):
    """A constant push on the analytic plant: force gusts of std 0 (the OU process is then its
    mean exactly), no kicks."""
    base = scenarios.with_overrides(scenarios.get("mpc-wind"), [
        "sim.plant=analytic", "wind.gusts=force", f"wind.mean={mean}", "wind.std=0",
        "task.wind_covariance=0", f"controller={controller}", *assignments])
    return base


# --- the model ------------------------------------------------------------------------------

def test_an_output_disturbance_on_position_is_refused_and_the_input_one_passes(task):
    """rank [[A - I, B_d], [C, C_d]] with C = I is 4 + rank(B_d - (A - I) C_d): B (rank 2) for
    the input disturbance; for a position output disturbance (A - I) [I; 0] = 0 and B_d = 0,
    rank 4 < 6."""
    A, B = task.discrete_model()
    check_detectable(A, B, np.eye(4), np.zeros((4, 2)))
    position = np.vstack([np.eye(2), np.zeros((2, 2))])
    with pytest.raises(ValueError, match=r"not detectable: rank .* = 4 < n_x \+ n_d = 6"):
        check_detectable(A, np.zeros((4, 2)), np.eye(4), position)
    with pytest.raises(ValueError, match="not detectable"):  # as the controller builds it
        DisturbanceEstimator(task, MPCConfig(offset_free=True), B_d=np.zeros((4, 2)),
                             C_d=position)
    DisturbanceEstimator(task, MPCConfig(offset_free=True))


def closed_form(tau, q_w, q_d):
    """Per axis, the chain (p, v, d) with p' = v, v' = u + d + w, d' = w_d: the ZOH and the
    noise covariance of white w, w_d of densities q_w, q_d (integrals of polynomials)."""
    A = np.array([[1, tau, tau**2 / 2], [0, 1, tau], [0, 0, 1]])
    B = np.array([tau**2 / 2, tau, 0])
    Q = q_w * np.array([[tau**3 / 3, tau**2 / 2, 0], [tau**2 / 2, tau, 0], [0, 0, 0]]) \
        + q_d * np.array([[tau**5 / 20, tau**4 / 8, tau**3 / 6],
                          [tau**4 / 8, tau**3 / 3, tau**2 / 2],
                          [tau**3 / 6, tau**2 / 2, tau]])
    return A, B, Q


@pytest.mark.parametrize("tau", [0.001, 0.01, 0.1, 0.25])
def test_the_model_over_any_elapsed_time_is_the_closed_form(tau):
    """Van Loan's exponentials against the polynomials: to rounding (1e-12 of the entries'
    scale), at a physics step, a tenth of dt, dt and longer."""
    config = MPCConfig(offset_free=True)
    A_c, B_c = augmented_continuous()
    A, B, Q = discretise(A_c, B_c, noise_density(config, DT), tau)
    A1, B1, Q1 = closed_form(tau, config.kick_std**2 / DT, config.disturbance_std**2 / DT)
    for axis in (0, 1):
        rows = [axis, 2 + axis, 4 + axis]  # z = [px, py, vx, vy, dx, dy]
        np.testing.assert_allclose(A[np.ix_(rows, rows)], A1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(B[rows, axis], B1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(Q[np.ix_(rows, rows)], Q1, rtol=1e-10,
                                   atol=1e-12 * np.abs(Q1).max())
    other = [1, 3, 5]  # no coupling between the axes
    assert np.all(A[np.ix_([0, 2, 4], other)] == 0) and np.all(Q[np.ix_([0, 2, 4], other)] == 0)


def riccati_by_iteration(A, C, Q, R):
    """The filter's Riccati recursion from P = Q, iterated until it stops moving."""
    P = Q.copy()
    for _ in range(200_000):
        S = C @ P @ C.T + R
        after = A @ (P - P @ C.T @ np.linalg.solve(S, C @ P)) @ A.T + Q
        if np.abs(after - P).max() <= 1e-15 * np.abs(P).max():
            return after
        P = after
    raise AssertionError("the recursion did not converge")


@pytest.mark.parametrize("tau, noise", [(0.1, 0.0), (0.1, (0.02, 0.02, 0.05, 0.05)),
                                        (0.01, (0.02, 0.02, 0.05, 0.05))])
def test_the_gain_solves_the_riccati_recursion_it_is_the_limit_of(task, tau, noise):
    """scipy's DARE against the recursion iterated to its fixed point (to 1e-15 relative per
    step, so the limit to ~1e-12 with a contraction of ~0.9 per step); and the error dynamics
    (I - L C) A are stable, as the steady-state filter's must be."""
    config = MPCConfig(offset_free=True, measurement_std=noise)
    estimator = DisturbanceEstimator(task, config)
    f = estimator.period_filter(tau)
    P = riccati_by_iteration(f.A, estimator.C, f.Q, estimator.R)
    np.testing.assert_allclose(f.P, P, rtol=1e-7, atol=1e-9 * np.abs(P).max())
    L = P @ estimator.C.T @ np.linalg.inv(estimator.C @ P @ estimator.C.T + estimator.R)
    np.testing.assert_allclose(f.L, L, rtol=1e-7, atol=1e-9)
    assert np.abs(np.linalg.eigvals(f.M)).max() < 1


def test_on_data_of_its_own_model_the_filter_innovations_are_white_with_its_covariance(task):
    """Simulate the augmented model with the noise it assumes (sensor 2 cm, 5 cm/s, the
    default kicks and push), run the estimator, and compare the innovations y - C z- with the
    filter's own C P C' + R: their sample covariance over n = 20 000 steps, each entry within
    5 standard errors sqrt((S_ii S_jj + S_ij^2) / n); the lag-one covariance, zero for the
    optimal filter, within 5 sqrt(S_ii S_jj / n). A wrong gain or update colours them."""
    noise = (0.02, 0.02, 0.05, 0.05)
    estimator = DisturbanceEstimator(task, MPCConfig(offset_free=True, measurement_std=noise))
    f = estimator.period_filter(DT)
    rng = np.random.default_rng(7)
    n = 20_000
    process = rng.multivariate_normal(np.zeros(6), f.Q, size=n)
    measurement = rng.standard_normal((n, 4)) * noise
    z = np.zeros(6)
    innovations = np.empty((n, 4))
    estimator.update(0.0, z[:4] + measurement[0], None)
    estimator.z = z.copy()  # start the filter at the truth: the steady state from step one
    u = np.zeros(2)
    for k in range(1, n):
        u = rng.uniform(-1, 1, 2)
        z = f.A @ z + f.B @ u + process[k]
        y = estimator.C @ z + measurement[k]
        prior = f.A @ estimator.z + f.B @ u
        innovations[k] = y - estimator.C @ prior
        estimator.update(k * DT, y, u)
    e = innovations[1000:]  # past the transient from the steady-state start
    m = len(e)
    S = estimator.C @ f.P @ estimator.C.T + estimator.R
    sample = e.T @ e / m
    standard_error = np.sqrt((np.outer(np.diag(S), np.diag(S)) + S**2) / m)
    assert np.all(np.abs(sample - S) <= 5 * standard_error), (sample, S)
    lag = e[1:].T @ e[:-1] / (m - 1)
    assert np.all(np.abs(lag) <= 5 * np.sqrt(np.outer(np.diag(S), np.diag(S)) / m))


@pytest.mark.parametrize("replan_every", [None, 10, 1])
def test_between_calls_the_filter_predicts_over_the_elapsed_time(replan_every):
    """On the analytic plant a constant push is exactly the augmented model, so the estimation
    error z - z_hat evolves without noise as e+ = (I - L C) A(tau) e, tau the time between
    calls: from e_0 = [0; d] (the first call takes the measurement and d = 0) the estimate is
    z - M^i e_0 at call i, to rounding, whatever the MPC does. Planning with dt instead of tau
    between calls would give another sequence."""
    d = np.array([1.0, -0.5])
    assignments = ["steps=20"] + ([] if replan_every is None
                                  else [f"replan_every={replan_every}"])
    scenario = push_scenario(*assignments, mean="[1, -0.5]", controller="mpc-offset-free")
    run = run_scenario(scenario, seed=0)
    episode = run.episode
    tau = (replan_every or 100) * scenario.sim.timestep
    f = DisturbanceEstimator(scenario.task, mpc_config(scenario)).period_filter(tau)
    error = np.concatenate([np.zeros(4), d])
    for i, prediction in enumerate(episode.predictions):
        truth = np.concatenate([episode.states[i], d])
        estimate = np.concatenate([prediction.states[0], prediction.disturbance])
        np.testing.assert_allclose(estimate, truth - error, rtol=0, atol=1e-9)
        error = f.M @ error
    # Over the 2 s it converged as its time constant kick_std / disturbance_std ~ 1 s says.
    assert np.abs(error[4:]).max() < np.exp(-1.5) * np.abs(d).max()


# --- the MPC with the estimate ------------------------------------------------------------------

def test_with_a_push_the_fast_path_equals_the_cvxpy_reference(task, rng):
    """The disturbance only moves the linear term of the condensed problem; the reference puts
    it in the dynamics (x+ = A x + B (u + d)) and the control cost about u_s, over states and
    controls. Cold, warm-started and reference agree to the README's 1e-9."""
    config = MPCConfig(offset_free=True)
    problem = condense(task, config)
    fast, reference = ClarabelSolver(problem), CvxpySolver(task, config, problem)
    warm = None
    for _ in range(40):
        x = rng.normal(size=4) * rng.choice([0.3, 1.0, 3.0])
        d = rng.normal(size=2)
        goal, steady, _ = target(task.x_goal, d, task.a_max)
        a = fast.solve(x, goal, offset=(d, steady))
        b = reference.solve(x, goal, offset=(d, steady))
        assert a.ok and b.ok
        np.testing.assert_allclose(a.controls, b.controls, rtol=0, atol=1e-9)
        if warm is not None:
            c = fast.solve(x, goal, warm=warm, offset=(d, steady))
            np.testing.assert_allclose(c.controls, b.controls, rtol=0, atol=1e-9)
        warm = WarmStart(a.controls, a.multipliers)
    # The push matters: without it the plan differs by O(dt * d) and more.
    plain = fast.solve(x, goal)
    assert np.abs(plain.controls - a.controls).max() > 1e-2


def test_the_target_cancels_the_push_and_saturates_beyond_the_bound():
    """(A - I) x_s + B (u_s + d) = 0 solved by least squares on the discrete model (an
    independent statement of the steady state) gives u_s = -d and v_s = 0."""
    from controllers.task import Task

    A, B = Task().discrete_model()
    d = np.array([0.7, -1.1])
    steady = np.linalg.lstsq(np.hstack([A - np.eye(4), B]), -B @ d, rcond=None)[0]
    goal, u_s, saturated = target(np.zeros(4), d, 2.0)
    np.testing.assert_allclose(u_s, steady[4:], atol=1e-12)
    np.testing.assert_allclose(steady[2:4], 0, atol=1e-12)
    assert not saturated and np.all(goal == 0)
    _, u_s, saturated = target(np.zeros(4), np.array([3.0, 4.0]), 2.0)
    assert saturated
    np.testing.assert_allclose(u_s, [-1.2, -1.6])


def finite_horizon_gain(task, horizon=10):
    """u_0 = -K (x - g) of the unconstrained MPC, by dynamic programming: the backward Riccati
    recursion from the terminal weight (the condensed QP is not used)."""
    A, B = task.discrete_model()
    P = task.Q_terminal
    for _ in range(horizon - 1):
        P = task.Q + A.T @ P @ A - A.T @ P @ B @ np.linalg.solve(task.R + B.T @ P @ B,
                                                                 B.T @ P @ A)
    return np.linalg.solve(task.R + B.T @ P @ B, B.T @ P @ A)


def test_plain_mpc_settles_at_force_over_gain_and_offset_free_at_the_goal(task):
    """A constant push d = (1, 1) m/s^2 on the analytic plant, 200 steps. At rest the plain MPC
    applies u = -K (x - g) = -d, so x - g = K_p^-1 d, K_p the position block of the
    finite-horizon gain: k_p = 0.8558 s^-2 per axis, offset 1.1685 m per axis (README). Its
    approach decays as the closed loop's spectral radius rho per step once off the bound, so
    after the ~50 saturated steps what is left of the transient is within
    10 rho^150 |x_start - x_s|. The offset-free MPC ends below 1 cm (the issue's claim)."""
    d = np.array([1.0, 1.0])
    K = finite_horizon_gain(task)
    K_p = K[:, :2]
    assert K_p[0, 0] == pytest.approx(0.8558, abs=1e-4) and abs(K_p[0, 1]) < 1e-12
    offset = np.linalg.solve(K_p, d)
    A, B = task.discrete_model()
    rho = np.abs(np.linalg.eigvals(A - B @ K)).max()
    steady = np.concatenate([task.x_goal[:2] + offset, [0, 0]])
    tolerance = 10 * rho**150 * np.linalg.norm(task.x_start - steady)
    assert tolerance < 1e-3  # small enough to tell the formula from a 10 % error
    plain = run_scenario(push_scenario("steps=200"), seed=0).episode
    np.testing.assert_allclose(plain.physics_states[-1], steady, rtol=0, atol=tolerance)
    np.testing.assert_allclose(plain.controls[-1], -d, atol=tolerance)
    free = run_scenario(push_scenario("steps=200", controller="mpc-offset-free"), seed=0)
    assert np.linalg.norm(free.episode.physics_states[-1, :2] - task.x_goal[:2]) < 0.01
    np.testing.assert_allclose(free.episode.predictions[-1].disturbance, d, atol=1e-6)


def test_a_push_beyond_the_bound_is_planned_for_and_counted_never_a_crash():
    """||d|| = 2.5 > a_max = 2: no control holds the robot. It pushes at the bound against d,
    each such call says so in last_solve.detail, and the run's JSON counts them."""
    scenario = push_scenario("steps=80", mean="[2.5, 0]", controller="mpc-offset-free")
    run = run_scenario(scenario, seed=0)
    data = report(run)["disturbance_estimate"]
    estimates = np.array([p.disturbance for p in run.episode.predictions])
    assert data["saturated_steps"] == np.count_nonzero(np.linalg.norm(estimates, axis=1) > 2)
    assert data["saturated_steps"] >= 40
    # 8 s of a ~1 s time constant (kick_std / disturbance_std): converged to exp(-8) ~ 3e-4.
    assert data["final_x"] == pytest.approx(2.5, abs=0.01)
    final = run.episode.controls[-1]  # on the bound, against d (what is left corrects y)
    assert np.linalg.norm(final) == pytest.approx(2.0, abs=1e-9) and final[0] < -1.99
    assert run.episode.solver_failed.sum() == 0
    controller = MPC(mpc_config(scenario))
    controller.reset(scenario.task)
    for i, x in enumerate(run.episode.states[:-1]):
        controller.act(i * DT, x)
    assert "target saturated" in controller.last_solve.detail


# --- in the harness ---------------------------------------------------------------------------

def test_the_named_controller_is_the_mpc_with_offset_free_set():
    named = push_scenario("steps=15", "sensor.noise_std=[0.02,0.02,0.05,0.05]",
                          controller="mpc-offset-free")
    keyed = push_scenario("steps=15", "sensor.noise_std=[0.02,0.02,0.05,0.05]",
                          "mpc.offset_free=true")
    a, b = run_scenario(named, seed=3).episode, run_scenario(keyed, seed=3).episode
    np.testing.assert_array_equal(a.physics_states, b.physics_states)
    config = controller_factory(named, None)().config
    assert config.offset_free and config.measurement_std == (0.02, 0.02, 0.05, 0.05)
    plain = controller_factory(scenarios.get("mpc-wind"), None)()
    assert plain.config == MPCConfig() and plain.estimator is None
    assert "mpc-offset-free" in scenarios.BUILTIN_CONTROLLERS
    # The recorded config says what ran (a campaign's or a run's JSON once said false here).
    assert named.to_dict()["mpc"]["offset_free"] is True
    assert scenarios.get("mpc-wind").to_dict()["mpc"]["offset_free"] is False


def test_off_by_default_nothing_estimated_and_the_json_says_null():
    run = run_scenario(push_scenario("steps=5"), seed=0)
    assert all(p.disturbance is None for p in run.episode.predictions)
    assert report(run)["disturbance_estimate"] == {
        "final_x": None, "final_y": None, "final_norm": None, "max_norm": None,
        "saturated_steps": None}


@pytest.mark.parametrize("assignment, message", [
    ("mpc.offset_free=2", "mpc.offset_free: expected true or false"),
    ("mpc.disturbance_std=0", "mpc.disturbance_std must be a finite number > 0"),
    ("mpc.kick_std=-1", "mpc.kick_std must be a finite number > 0"),
    ("mpc.measurement_std=[1,2]", r"mpc.measurement_std must be null, a number or 4 numbers"),
    ("mpc.measurement_std=-0.1", r"mpc.measurement_std must be null, a number or 4 numbers"),
])
def test_bad_estimator_keys_are_one_line_naming_the_key(assignment, message):
    with pytest.raises(ValueError, match=message) as error:
        scenarios.with_overrides(scenarios.get("mpc-wind"), [assignment])
    assert "\n" not in str(error.value)


def test_measurement_std_takes_a_number_for_all_four():
    config = dataclasses.replace(MPCConfig(), measurement_std=0.02)
    assert config.measurement_std == (0.02,) * 4



def test_an_explicit_off_with_the_offset_free_controller_is_refused():
    """`--controller mpc-offset-free --set mpc.offset_free=false` ran offset-free, silently."""
    with pytest.raises(ValueError, match="contradicts controller=mpc-offset-free"):
        scenarios.with_overrides(scenarios.get("mpc-wind"),
                                 ["mpc.offset_free=false", "controller=mpc-offset-free"])
    on = scenarios.with_overrides(scenarios.get("mpc-wind"),
                                  ["mpc.offset_free=true", "controller=mpc-offset-free"])
    assert on.to_dict()["mpc"]["offset_free"] is True
