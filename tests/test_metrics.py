"""What an episode scored, checked by value against plain loops written here.

Every oracle below is an explicit Python loop over the Episode's arrays (or a closed form of the
physics), never harness.metrics itself: a terminal term with the wrong weight, a cost taken
about 0 instead of the goal, a statistic of the wrong array or a tolerance off by a factor all
change a number these tests compare.
"""

import math

import numpy as np
import pytest

from controllers.mpc import MPC
from controllers.task import Task
from controllers.trajectory import OpenLoop, plan_trajectory
from harness.metrics import BOUND_RTOL, realised_cost, summary
from harness.plants.analytic import AnalyticPlant
from harness.plants.mujoco import MujocoPlant
from harness.runner import run_episode
from harness.scenarios import MODELS_DIR
from harness.wind import GaussianWind

GOAL = [1.0, -2.0, 0.0, 0.0]


@pytest.fixture(scope="module")
def goal_task():
    """A non-zero goal and weights with no symmetry to hide a swapped or transposed term:
    Q and Q_terminal differ, Q_terminal and R are full matrices."""
    return Task(x_goal=GOAL, Q=[3.0, 1.0, 0.5, 2.0],
                Q_terminal=[[5.0, 1.0, 0.0, 0.5], [1.0, 4.0, 0.2, 0.0], [0.0, 0.2, 2.0, 0.1],
                            [0.5, 0.0, 0.1, 3.0]],
                R=[[1.0, 0.3], [0.3, 2.0]])


@pytest.fixture(scope="module")
def goal_plan(goal_task):
    return plan_trajectory(goal_task)


def quadratic(x, W):
    """x' W x as a double loop."""
    return sum(x[i] * W[i][j] * x[j] for i in range(len(x)) for j in range(len(x)))


def eq8_loop(physics_states, physics_controls, per_interval, task):
    """Eq. (8) about the goal on the dt grid, written out: the state at k dt and the control at
    the actuator at k dt for each interval, then the terminal term at the last state."""
    n = len(physics_controls) // per_interval
    g = list(task.x_goal)
    cost = 0.0
    for k in range(n):
        x = [physics_states[k * per_interval][i] - g[i] for i in range(4)]
        u = list(physics_controls[k * per_interval])
        cost += quadratic(x, task.Q) + quadratic(u, task.R)
    x = [physics_states[n * per_interval][i] - g[i] for i in range(4)]
    return cost + quadratic(x, task.Q_terminal)


def test_realised_cost_is_eq8_about_the_goal_on_a_windy_episode(goal_task, goal_plan):
    """Open loop in wind towards [1, -2, 0, 0]: the executed path leaves the plan, so the
    stage, control and terminal terms all differ from the plan's and each shows. Both sides
    sum the same ~300 products of size <= 1e3 in another order: rounding ~1e-13 relative."""
    w = GaussianWind(goal_task.wind_covariance, 3).draws(goal_task.K + 1)
    plant = AnalyticPlant(dt=goal_task.dt, timestep=0.01)
    episode = run_episode(OpenLoop(goal_plan), plant, goal_task, w)
    expected = eq8_loop(episode.physics_states, episode.physics_controls, 10, goal_task)
    assert realised_cost(episode, goal_task) == pytest.approx(expected, rel=1e-12)
    # The terminal state is far from the goal in this wind: the terminal term carries weight.
    assert np.linalg.norm(episode.physics_states[-1] - goal_task.x_goal) > 1.0
    assert summary(episode, goal_task)["realised_cost"] == pytest.approx(expected, rel=1e-12)


def test_realised_cost_samples_the_interval_starts_when_replanning_faster(goal_task):
    """With re-planning every 10 of 100 physics steps the controller's calls are not the
    intervals: eq. (8) takes the state and the held control at k dt only (a cost summed over
    every call would be ~10 times larger)."""
    w = GaussianWind(goal_task.wind_covariance, 5).draws(goal_task.K + 1)
    plant = AnalyticPlant(dt=goal_task.dt, timestep=0.001)
    episode = run_episode(MPC(), plant, goal_task, w, replan_every=10)
    expected = eq8_loop(episode.physics_states, episode.physics_controls, 100, goal_task)
    assert realised_cost(episode, goal_task) == pytest.approx(expected, rel=1e-12)


def test_final_errors_are_distances_to_the_goal(goal_task, goal_plan):
    """Final position error is ||p_end - g_p||, final state error ||x_end - g||, both about the
    non-zero goal (about 0 they would be ~2.2 m off), from the last physics state."""
    w = GaussianWind(goal_task.wind_covariance, 8).draws(goal_task.K + 1)
    plant = AnalyticPlant(dt=goal_task.dt, timestep=0.01)
    episode = run_episode(OpenLoop(goal_plan), plant, goal_task, w)
    data = summary(episode, goal_task)
    end = episode.physics_states[-1]
    position = math.sqrt((end[0] - GOAL[0]) ** 2 + (end[1] - GOAL[1]) ** 2)
    state = math.sqrt(sum((end[i] - GOAL[i]) ** 2 for i in range(4)))
    assert data["final_position_error"] == pytest.approx(position, rel=1e-14)
    assert data["final_state_error"] == pytest.approx(state, rel=1e-14)
    assert data["final_state"] == end.tolist()
    # Without wind the plan reaches the goal: both errors are the plan's accuracy (Clarabel's
    # 1e-8 relative on |x| ~ 4), not the 2.2 m to the origin.
    calm = run_episode(OpenLoop(goal_plan), plant, goal_task, np.zeros_like(w))
    assert summary(calm, goal_task)["final_state_error"] <= 1e-6


class Overshooting:
    """Returns a fixed control of norm a_max * factor at the chosen calls, a_max / 2 else."""

    def __init__(self, factor, calls):
        self.factor, self.calls = factor, set(calls)

    def reset(self, task):
        self.a_max, self.i = task.a_max, 0

    def act(self, t, x):
        direction = np.array([0.6, -0.8])  # a unit vector
        scale = self.factor if self.i in self.calls else 0.5
        self.i += 1
        return self.a_max * scale * direction


@pytest.mark.parametrize("factor, counted", [
    (1.005, True),  # the 0.5 % overshoot: an actuator would notice
    (1 + 2 * BOUND_RTOL, True),  # twice the tolerance
    (1 + 1e-6, True),
    (1 + BOUND_RTOL / 2, False),  # half the tolerance: a solver's point on the cone
    (1 + 1e-9, False),  # the solvers' accuracy, which BOUND_RTOL must not count
])
def test_bound_violation_steps_count_every_physics_step_over_the_tolerance(task, factor,
                                                                          counted):
    """Three calls over the bound, each held for the 10 physics steps of its interval: 30 steps
    counted, or none within the tolerance; the violation is ||u|| - a_max by value."""
    calls = (2, 5, 6)
    plant = AnalyticPlant(dt=task.dt, timestep=0.01)
    episode = run_episode(Overshooting(factor, calls), plant, task, np.zeros((10, 4)))
    data = summary(episode, task)
    over = sum(1 for u in episode.physics_controls
               if math.hypot(u[0], u[1]) > task.a_max * (1 + 1e-7))
    assert data["bound_violation_steps"] == over == (30 if counted else 0)
    peak = task.a_max * factor
    assert data["max_control_norm"] == pytest.approx(peak, rel=1e-15)
    assert data["control_bound_violation"] == pytest.approx(peak - task.a_max, rel=1e-6,
                                                            abs=1e-15)


def test_bound_rtol_is_the_documented_tolerance():
    """README and metrics.py: points on the cone boundary to ~1e-9 relative are no violation,
    and the tolerance is 1e-7 relative; the parametrised test above brackets it in (0.5, 2) x."""
    assert BOUND_RTOL == 1e-7


def test_model_residual_max_and_rms_are_the_wind_forces_push(task, plan):
    """On MuJoCo the one-step residual of a kick w is the in-interval push (dt / 2) w[v] in
    position and 0 in velocity (the wind force's closed form, tests/test_mujoco_plant.py), so
    max and rms are those of (dt / 2) |w_k[v]| over the calls, computed here from the kicks.
    RK4 reproduces ZOH to ~1e-13 per interval (README): 1e-10 relative is far above that and
    far below an rms of the wrong array (the max, or over 4 components, differ by > 10 %)."""
    w = GaussianWind(task.wind_covariance, 2).draws(task.K + 1)
    plant = MujocoPlant(MODELS_DIR / "point_mass.xml", dt=task.dt, timestep=0.001)
    episode = run_episode(OpenLoop(plan), plant, task, w)
    pushes = [task.dt / 2 * math.hypot(kick[2], kick[3]) for kick in w]
    rms = math.sqrt(sum(p * p for p in pushes) / len(pushes))
    data = summary(episode, task)["model_residual"]
    assert data["max"] == pytest.approx(max(pushes), rel=1e-10)
    assert data["rms"] == pytest.approx(rms, rel=1e-10)
    assert abs(data["rms"] - data["max"]) > 0.1 * data["max"]


def test_summary_counts_steps_physics_steps_and_solver_failures(task):
    """The counts by value on a 7-interval MPC run re-planning every 5 of 10 physics steps."""
    episode = run_episode(MPC(), AnalyticPlant(dt=task.dt, timestep=0.01), task,
                          np.zeros((7, 4)), replan_every=5)
    data = summary(episode, task)
    assert (data["steps"], data["physics_steps"], data["solver_failures"]) == (14, 70, 0)
    assert data["solve_ms"]["median"] == pytest.approx(
        float(np.median(episode.solve_times)) * 1e3, rel=1e-12)
    assert data["solve_ms"]["max"] == pytest.approx(max(episode.solve_times) * 1e3, rel=1e-12)
