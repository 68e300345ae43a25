"""The runner's model residual when re-planning within an interval, and twin runs in wind,
against closed forms of the wind force derived here."""

import numpy as np
import pytest

from controllers.model import double_integrator, zoh
from controllers.mpc import MPC
from controllers.trajectory import OpenLoop
from harness import scenarios
from harness.experiment import run_scenario
from harness.metrics import report
from harness.plants.analytic import AnalyticPlant
from harness.plants.mujoco import MujocoPlant
from harness.runner import run_episode
from harness.scenarios import MODELS_DIR
from harness.wind import GaussianWind

# RK4 reproduces the ZOH model to ~1e-13 per interval (README); 1e-10 over 51 intervals of
# states ~5 is rounding with three orders to spare, and far below any wrong term (>= 1e-4).
ROUNDING = 1e-10


@pytest.mark.parametrize("replan_every", [10, 50])
def test_residual_within_an_interval_is_the_wind_forces_partial_push(task, replan_every):
    """MuJoCo holds the force mass * w[v] / dt over the whole interval; the ideal model adds
    the whole kick w at the interval's end. With H = 100 / replan_every holds per interval,
    each of length tau = dt / H, a hold moves the body by (w[v] / dt) tau^2 / 2 = w[v] dt / (2 H^2)
    and changes its velocity by w[v] / H; the model adds 0 within the interval and w at its
    last hold. So the residual is [w dt / (2 H^2), w / H] for the first H - 1 holds and
    [w dt / (2 H^2), w / H - w] for the last. The prediction is written out here too, from
    zoh() over tau, and checked against the runner's on the ideal plant (zero residual)."""
    holds = 100 // replan_every
    w = GaussianWind(task.wind_covariance, 9).draws(8)
    small = task.__class__(K=7)  # 8 intervals
    plant = MujocoPlant(MODELS_DIR / "point_mass.xml", dt=task.dt, timestep=0.001)
    episode = run_episode(MPC(), plant, small, w, replan_every=replan_every)
    assert len(episode.times) == 8 * holds
    expected = np.empty((8 * holds, 4))
    for i in range(8 * holds):
        k, j = divmod(i, holds)
        kick = w[k, 2:]
        expected[i, :2] = kick * task.dt / (2 * holds**2)
        expected[i, 2:] = kick / holds - (kick if j == holds - 1 else 0)
    np.testing.assert_allclose(episode.model_residual, expected, rtol=0, atol=ROUNDING)
    # The prediction itself, as a plain loop: x' = A_tau x + B_tau u (+ w at interval ends).
    A, B = zoh(*double_integrator(), task.dt / holds)
    ideal = run_episode(MPC(), AnalyticPlant(dt=task.dt, timestep=0.001), small, w,
                        replan_every=replan_every)
    for i in range(8 * holds):
        k, j = divmod(i, holds)
        predicted = A @ ideal.states[i] + B @ ideal.controls[i] + (w[k] if j == holds - 1
                                                                    else 0)
        np.testing.assert_allclose(ideal.states[i + 1], predicted, rtol=0, atol=1e-13)
    np.testing.assert_allclose(ideal.model_residual, 0, rtol=0, atol=1e-13)


def test_open_loop_twin_difference_in_wind_is_the_accumulated_push():
    """lqr-wind with --twin: both plants execute the same plan, so the difference at control
    step k is what the wind force has moved MuJoCo ahead: (dt / 2) sum_{j<k} w_j[v] in
    position, 0 in velocity (test_mujoco_plant derives it). Not zero: it reaches ~0.3 m."""
    run = run_scenario(scenarios.get("lqr-wind"), seed=2, twin=True)
    w = GaussianWind(run.scenario.task.wind_covariance, 2).draws(51)
    expected = np.zeros((52, 4))
    for k in range(1, 52):
        expected[k, :2] = expected[k - 1, :2] + 0.05 * w[k - 1, 2:]
    np.testing.assert_allclose(run.twin_difference, expected, rtol=0, atol=ROUNDING)
    norms = np.hypot(expected[:, 0], expected[:, 1])
    data = report(run)["twin"]
    assert data["max_state_difference"] == pytest.approx(norms.max(), abs=ROUNDING)
    assert data["final_state_difference"] == pytest.approx(norms[-1], abs=ROUNDING)
    assert norms.max() > 0.1


def test_closed_loop_twin_is_the_mpc_on_the_ideal_plant_with_the_same_kicks():
    """mpc-wind with --twin: the twin is a fresh MPC on the analytic plant with the very same
    kicks, rebuilt here by hand; the gap starts as the first interval's push (dt / 2) w_0[v]
    (same state, same u_0) and then grows as each loop reacts to its own state."""
    run = run_scenario(scenarios.get("mpc-wind"), seed=5, twin=True)
    task = run.scenario.task
    w = GaussianWind(task.wind_covariance, 5).draws(51)
    ideal = run_episode(MPC(), AnalyticPlant(dt=task.dt, timestep=0.001), task, w)
    np.testing.assert_allclose(run.twin.states, ideal.states, rtol=0, atol=1e-12)
    gap = run.twin_difference
    np.testing.assert_allclose(gap[0], 0, atol=0)
    np.testing.assert_allclose(gap[1], np.r_[0.05 * w[0, 2:], 0, 0], rtol=0, atol=ROUNDING)
    # The loops part: each reacts to its own state, so the velocities differ afterwards.
    assert np.abs(gap[2:, 2:]).max() > 1e-2
    assert report(run)["twin"]["final_state_difference"] == pytest.approx(
        np.linalg.norm(gap[-1]), rel=1e-15)


def test_open_loop_on_mujoco_in_wind_moves_on_the_ideal_plant_with_the_push_as_a_kick(task,
                                                                                       plan):
    """At control steps MuJoCo RK4 in the seed's wind is the ZOH model whose kick is
    [(dt / 2) w[v], w[v]] (the force's push in position at the interval's end). The fast
    statistical tests below fly the MPC on that control-rate model; this holds it to MuJoCo
    in closed loop, where each step's control depends on the state (1e-9: rounding over 51
    certified solves)."""
    A, B = task.discrete_model()
    for seed in (0, 1):
        w = GaussianWind(task.wind_covariance, seed).draws(task.K + 1)
        physics = run_episode(MPC(), MujocoPlant(MODELS_DIR / "point_mass.xml", dt=task.dt,
                                                 timestep=0.001), task, w)
        controller, x = MPC(), task.x_start.copy()
        controller.reset(task)
        for k in range(task.K + 1):
            np.testing.assert_allclose(physics.states[k], x, rtol=0, atol=1e-9)
            u = controller.act(k * task.dt, x)
            x = A @ x + B @ u + np.r_[task.dt / 2 * w[k, 2:], w[k, 2:]]
        np.testing.assert_allclose(physics.states[-1], x, rtol=0, atol=1e-9)
    # And open loop, where the closed form is the lever (n - 1/2 - j) dt.
    physics = run_episode(OpenLoop(plan), MujocoPlant(MODELS_DIR / "point_mass.xml",
                                                      dt=task.dt, timestep=0.001), task, w)
    lever = (task.K + 0.5 - np.arange(task.K + 1)) * task.dt
    np.testing.assert_allclose(physics.states[-1, :2], lever @ w[:, 2:], rtol=0, atol=1e-9)


def test_twin_difference_stops_where_either_run_diverged():
    """A diverged episode ends early (its states stop at the last valid one): the difference
    is defined on the calls both runs made, whichever stopped first."""
    from types import SimpleNamespace

    from harness.experiment import Run

    long, short = np.arange(24.0).reshape(6, 4), np.ones((3, 4))
    for physics, ideal in ((long, short), (short, long)):
        run = Run(scenario=None, seed=0, plan=None, episode=SimpleNamespace(states=physics),
                  twin=SimpleNamespace(states=ideal))
        np.testing.assert_array_equal(run.twin_difference, physics[:3] - ideal[:3])


def test_the_twin_gets_a_fresh_controller_of_its_own():
    """README: a twin run uses a fresh controller from the same factory. A controller with
    state across episodes then acts the same on both plants (without wind the ideal plant is
    MuJoCo to rounding); the episode's own instance, reused, would continue its count."""
    scenario = scenarios.with_overrides(scenarios.get("lqr-nominal"),
                                        ["controller=user_controllers:make_aging", "steps=5"])
    run = run_scenario(scenario, seed=0, twin=True)
    np.testing.assert_array_equal(run.twin.controls, run.episode.controls)
    np.testing.assert_allclose(run.episode.controls[:, 0], 0.01 * np.arange(1, 6))


def test_call_times_when_replanning_within_the_interval(task):
    """Calls every replan_every physics steps: at i * replan_every * timestep, not once per dt
    (the recording's and the warm start's clock)."""
    plant = AnalyticPlant(dt=task.dt, timestep=0.001)
    episode = run_episode(MPC(), plant, task, np.zeros((3, 4)), replan_every=25)
    np.testing.assert_allclose(episode.times, 0.025 * np.arange(12), rtol=0, atol=1e-15)
