"""TVLQR after the plan: the infinite-horizon regulator to the goal (not to the origin), its
output projected radially onto the norm ball (not clipped per axis). The gain's oracle is the
Riccati value iteration written out here (no scipy), on a task with a non-zero goal."""

import numpy as np
import pytest

from controllers.task import Task
from controllers.trajectory import plan_trajectory
from controllers.tvlqr import TVLQR


@pytest.fixture(scope="module")
def goal_task():
    return Task(x_goal=[1.0, -2.0, 0.0, 0.0])


def riccati_gain(task):
    """G_inf by iterating P <- Q + A'PA - A'PB (R + B'PB)^-1 B'PA from P = Q: the closed loop
    contracts by ~0.88^2 per step (test_physics), so 2 000 steps are converged to rounding."""
    A, B = task.discrete_model()
    P = np.array(task.Q, dtype=float)
    for _ in range(2000):
        G = np.linalg.solve(task.R + B.T @ P @ B, B.T @ P @ A)
        P = task.Q + A.T @ P @ (A - B @ G)
    return np.linalg.solve(task.R + B.T @ P @ B, B.T @ P @ A)


def test_after_the_plan_tvlqr_regulates_to_the_goal_and_projects_radially(goal_task):
    """Near the goal the control is -G_inf (x - goal) itself (1e-9: the value iteration's
    rounding); far from it, the same direction scaled back onto ||u|| = a_max."""
    controller = TVLQR(plan_trajectory(goal_task))
    controller.reset(goal_task)
    G = riccati_gain(goal_task)
    after = (goal_task.K + 1) * goal_task.dt + 0.05
    near = np.asarray(goal_task.x_goal) + np.array([0.05, -0.04, 0.02, 0.03])
    raw = -G @ (near - goal_task.x_goal)
    assert np.linalg.norm(raw) < goal_task.a_max
    np.testing.assert_allclose(controller.act(after, near), raw, rtol=0, atol=1e-9)
    far = np.asarray(goal_task.x_goal) + np.array([3.0, 0.5, -1.0, 0.2])
    raw = -G @ (far - goal_task.x_goal)
    assert abs(raw[0]) > goal_task.a_max and abs(raw[1]) < goal_task.a_max  # clipping differs
    np.testing.assert_allclose(controller.act(after, far),
                               goal_task.a_max * raw / np.linalg.norm(raw), rtol=0, atol=1e-9)


def test_tracking_feedback_is_projected_radially_onto_the_ball(goal_task):
    """At plan step 3 with a large deviation the output has norm a_max and points along
    u_plan - G_3 e. G_3 is taken from the controller (the recursion has its own test); what is
    checked here is the projection."""
    controller = TVLQR(plan_trajectory(goal_task))
    controller.reset(goal_task)
    k = 3
    x = controller.plan.states[k] + np.array([2.0, -0.3, 0.5, 0.0])
    raw = controller.plan.controls[k] - controller.gains[k] @ (x - controller.plan.states[k])
    assert np.linalg.norm(raw) > goal_task.a_max
    u = controller.act(k * goal_task.dt, x)
    assert np.linalg.norm(u) == pytest.approx(goal_task.a_max, rel=1e-12)
    np.testing.assert_allclose(u / np.linalg.norm(u), raw / np.linalg.norm(raw), atol=1e-12)
