"""A goal other than the origin: the plan, open loop and the MPC fly to [1, -2, 0, 0].

For a goal at rest the double integrator is translation invariant (A_d g = g, and the cost is
taken about g), so the problem from x towards g is the problem from x - g towards 0: the
oracle is the seed's own zero-goal problem, shifted. A cost or constraint written about 0
instead of g breaks that identity by O(1)."""

import dataclasses

import numpy as np
import pytest

from controllers.mpc import MPC
from controllers.task import Task
from controllers.trajectory import OpenLoop, plan_trajectory
from harness.plants.analytic import AnalyticPlant
from harness.runner import run_episode
from harness.wind import GaussianWind

GOAL = np.array([1.0, -2.0, 0.0, 0.0])
# Clarabel stops at 1e-8 relative (gap and residuals) on a program whose states are ~5 and
# whose objective is ~1.6e3; two independent solves of translated programs can then differ by
# ~1e-8 * 5 per state and, along a nearly degenerate bound, ~1e-5 in a control (README: MPC
# controls off by up to 1e-4 before polish; the plan is not polished). 1e-4 on states and
# 1e-3 on controls are that, with room; a cost about 0 moves them by O(1).
STATE_TOL, CONTROL_TOL = 1e-4, 1e-3


@pytest.fixture(scope="module")
def goal_task():
    return Task(x_goal=GOAL)


@pytest.fixture(scope="module")
def goal_plan(goal_task):
    return plan_trajectory(goal_task)


def test_plan_to_a_goal_is_the_zero_goal_plan_translated(task, goal_task, goal_plan):
    shifted = plan_trajectory(dataclasses.replace(task, x_start=task.x_start - GOAL))
    np.testing.assert_allclose(goal_plan.states - GOAL, shifted.states, rtol=0, atol=STATE_TOL)
    np.testing.assert_allclose(goal_plan.controls, shifted.controls, rtol=0, atol=CONTROL_TOL)
    np.testing.assert_allclose(goal_plan.states[-1], GOAL, rtol=0, atol=1e-6)
    assert goal_plan.objective == pytest.approx(shifted.objective, rel=1e-6)
    # Its objective is eq. (8) about the goal at its own states and controls, written out.
    x, u = goal_plan.states - GOAL, goal_plan.controls
    cost = sum(3 * x[k] @ x[k] + u[k] @ u[k] for k in range(goal_task.K + 1))
    assert goal_plan.objective == pytest.approx(cost + 5 * x[-1] @ x[-1], rel=1e-7)


def test_open_loop_flies_the_plan_to_the_goal_and_drifts_about_it_in_wind(goal_task,
                                                                         goal_plan):
    """Without wind the ideal plant ends at the goal (to the plan's accuracy); in wind, open
    loop and linear, it ends at g + sum_j (n - 1 - j) dt w_j[v] (test_analytic_runner's lever,
    here about g: exact to rounding, 1e-9)."""
    plant = AnalyticPlant(dt=goal_task.dt, timestep=0.01)
    n = goal_task.K + 1
    calm = run_episode(OpenLoop(goal_plan), plant, goal_task, np.zeros((n, 4)))
    np.testing.assert_allclose(calm.physics_states[-1], GOAL, rtol=0, atol=1e-6)
    w = GaussianWind(goal_task.wind_covariance, 4).draws(n)
    windy = run_episode(OpenLoop(goal_plan), plant, goal_task, w)
    lever = (n - 1 - np.arange(n)) * goal_task.dt
    np.testing.assert_allclose(windy.physics_states[-1, :2], calm.physics_states[-1, :2]
                               + lever @ w[:, 2:], rtol=0, atol=1e-9)


def test_mpc_closed_loop_to_a_goal_is_the_zero_goal_loop_translated(task, goal_task):
    """In the same wind, the MPC's closed loop towards g is the zero-goal loop shifted by g at
    every control step (each step's optimum is certified to ~1e-12; over 51 steps of a stable
    loop that stays ~1e-11: 1e-9). Without wind it converges to g itself."""
    n = task.K + 1
    w = GaussianWind(task.wind_covariance, 6).draws(n)
    plant = AnalyticPlant(dt=task.dt, timestep=0.01)
    towards_goal = run_episode(MPC(), plant, goal_task, w)
    towards_zero = run_episode(MPC(), plant, dataclasses.replace(
        task, x_start=task.x_start - GOAL), w)
    np.testing.assert_allclose(towards_goal.states - GOAL, towards_zero.states, rtol=0,
                               atol=1e-9)
    calm = run_episode(MPC(), plant, goal_task, np.zeros((200, 4)))
    # Converging geometrically: 1.5e-5 m after 200 steps from this start (measured; 9e-6 m for
    # the seed's, README), where an MPC pulled towards 0 would end 2.2 m away.
    assert np.linalg.norm(calm.physics_states[-1, :2] - GOAL[:2]) <= 1e-4
