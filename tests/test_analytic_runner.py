import dataclasses

import numpy as np
import pytest

from controllers.trajectory import OpenLoop
from harness.plants.analytic import AnalyticPlant, steps_per_interval
from harness.plants.mujoco import MujocoPlant
from harness.runner import ControllerError, run_episode
from harness.scenarios import MODELS_DIR
from harness.wind import GaussianWind


def run_open_loop(task, plan, w, timestep=0.001, plant="analytic"):
    if plant == "analytic":
        plant = AnalyticPlant(dt=task.dt, timestep=timestep)
    else:
        plant = MujocoPlant(MODELS_DIR / "point_mass.xml", dt=task.dt, timestep=timestep)
    return run_episode(OpenLoop(plan), plant, task, w)


def test_without_wind_the_plan_ends_at_the_goal(task, plan):
    episode = run_open_loop(task, plan, np.zeros((task.K + 1, 4)))
    assert np.abs(episode.physics_states[-1] - task.x_goal).max() <= 1e-6
    # The physics-rate samples of the ideal model pass through the plan at every interval.
    np.testing.assert_allclose(episode.interval_states, plan.states, atol=1e-9)
    # The runner predicts all holds in one matmul, the plant one at a time: the same sums in
    # another order, so zero to rounding, 4 terms of |x| <= 5 at 1.1e-16 each: < 3e-15.
    np.testing.assert_allclose(episode.model_residual, 0, rtol=0, atol=3e-15)


def test_episode_shapes(task, plan):
    episode = run_open_loop(task, plan, np.zeros((task.K + 1, 4)))
    n, p = task.K + 1, (task.K + 1) * 100
    assert episode.states.shape == (n + 1, 4) and episode.controls.shape == (n, 2)
    assert episode.physics_states.shape == (p + 1, 4)
    assert episode.physics_controls.shape == (p, 2)
    assert episode.physics_times[-1] == pytest.approx(5.1)


@pytest.mark.parametrize("plant, seeds", [("analytic", 100), ("mujoco", 10)])
def test_in_the_seeds_wind_the_plan_drifts_by_the_closed_form(task, plan, plant, seeds):
    """Open loop and linear, the drift is exactly p_end = sum_j (n - 1 - j) dt w_j[v]: a kick
    at the end of interval j moves the robot for the n - 1 - j intervals left; MuJoCo's
    constant wind force moves it dt / 2 further per kick: lever n - 1/2 - j. Both plants are
    affine in the kicks (linear dynamics, a force linear in w), so a wrong lever, sign or
    offset shows on every seed: 10 MuJoCo episodes check what 100 did, at the same 1e-9."""
    shift = 0.5 if plant == "mujoco" else 0.0
    n = task.K + 1
    for seed in range(seeds):
        w = GaussianWind(task.wind_covariance, seed).draws(n)
        final = run_open_loop(task, plan, w, plant=plant).physics_states[-1]
        lever = (n - 1 + shift - np.arange(n)) * task.dt
        np.testing.assert_allclose(final[:2], lever @ w[:, 2:], atol=1e-9)


def test_in_the_seeds_wind_the_plan_drifts_far_away(task):
    """Seed Fig. 2 over 1000 seeds, from the closed form above (MuJoCo's lever). Per axis the
    drift's sd is sigma = sqrt(0.1 dt^2 sum (n - 1/2 - j)^2) = 6.65 m, so the final distance is
    Rayleigh(sigma): P(< 1 m) = 1 - exp(-1 / (2 sigma^2)) = 1.12 %, median sigma sqrt(2 ln 2)
    = 7.83 m. Binomial(1000, 0.0112): 28 or more seeds under 1 m has probability 1.6e-5; the
    sample median's sd is 1 / (2 f(m) sqrt(1000)) = 0.18 m (f the Rayleigh density at m), so
    it lies in 7.83 +- 0.72 (4 sd). A lever off by 10 % fails the median."""
    n = task.K + 1
    lever = (n - 0.5 - np.arange(n)) * task.dt
    sigma = np.sqrt(0.1 * lever @ lever)
    assert sigma == pytest.approx(6.65, abs=0.005)
    errors = np.array([np.linalg.norm(lever @ GaussianWind(task.wind_covariance, seed)
                                      .draws(n)[:, 2:]) for seed in range(1000)])
    assert np.count_nonzero(errors < 1.0) < 28
    median = sigma * np.sqrt(2 * np.log(2))
    assert abs(np.median(errors) - median) <= 0.72


def test_timestep_must_divide_dt():
    assert steps_per_interval(0.1, 0.001) == 100
    with pytest.raises(ValueError, match="integer multiple"):
        steps_per_interval(0.1, 0.003)


class _Bad:
    def __init__(self, output):
        self.output = output

    def reset(self, task):
        pass

    def act(self, t, x):
        return self.output


@pytest.mark.parametrize("output", [[1.0], [np.nan, 0.0], "ab", None])
def test_a_controller_returning_garbage_is_named(task, output):
    plant = AnalyticPlant(dt=task.dt, timestep=0.01)
    with pytest.raises(ControllerError, match="expected"):
        run_episode(_Bad(output), plant, task, np.zeros((3, 4)))


def test_replan_every_must_divide_the_interval(task, plan):
    plant = AnalyticPlant(dt=task.dt, timestep=0.001)
    with pytest.raises(ValueError, match="replan_every"):
        run_episode(OpenLoop(plan), plant, dataclasses.replace(task), np.zeros((2, 4)),
                    replan_every=30)
