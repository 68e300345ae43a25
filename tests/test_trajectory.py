import dataclasses

import numpy as np
import pytest

from controllers.task import Task
from controllers.trajectory import OpenLoop, TrajectoryError, least_peak_control, plan_trajectory

# Clarabel stops at relative primal/dual residuals and gap of 1e-8 (its defaults); constraint
# residuals of the returned point are therefore ~1e-8 * scale, scale ~ |x_start| ~ 4.
CONSTRAINT_TOL = 1e-6


def test_plan_satisfies_every_constraint(task, plan):
    A_d, B_d = task.discrete_model()
    assert plan.states.shape == (task.K + 2, 4)
    assert plan.controls.shape == (task.K + 1, 2)
    np.testing.assert_allclose(plan.states[0], task.x_start, atol=CONSTRAINT_TOL)
    np.testing.assert_allclose(plan.states[-1], task.x_goal, atol=CONSTRAINT_TOL)
    dynamics = plan.states[1:] - plan.states[:-1] @ A_d.T - plan.controls @ B_d.T
    assert np.abs(dynamics).max() <= CONSTRAINT_TOL
    norms = np.linalg.norm(plan.controls, axis=1)
    assert norms.max() <= task.a_max * (1 + 1e-6)
    # The seed's Fig. 1: the robot accelerates at the limit for the first part of the flight.
    assert np.count_nonzero(norms > task.a_max * (1 - 1e-6)) >= 5


def kkt_residual(task, plan):
    """Stationarity residual of eq. (8)'s Lagrangian at the plan, with the best multipliers.

    Unknowns: lambda_1..lambda_{K+1} (dynamics) and mu_k >= 0 for the steps on the bound.
      x_k, 1 <= k <= K:  2 Q (x_k - g) + A' lambda_{k+1} - lambda_k = 0
      u_k, 0 <= k <= K:  2 R u_k + B' lambda_{k+1} + mu_k u_k / ||u_k|| = 0
    (x_0 and x_{K+1} are fixed by equality constraints with free multipliers.) Solved by least
    squares without CVXPY: a small residual with mu >= 0 proves optimality (the program is
    convex, so KKT is sufficient).
    """
    A, B = task.discrete_model()
    K = task.K
    x, u, g = plan.states, plan.controls, task.x_goal
    norms = np.linalg.norm(u, axis=1)
    # Steps within 1e-4 of the bound get a multiplier; the solver's accuracy puts active steps
    # within ~1e-8 of it, so this cannot miss one, and an inactive one just gets mu ~ 0.
    on_bound = np.flatnonzero(norms > task.a_max * (1 - 1e-4))
    n_lambda = 4 * (K + 1)
    rows = 4 * K + 2 * (K + 1)
    M = np.zeros((rows, n_lambda + len(on_bound)))
    rhs = np.zeros(rows)

    def lam(k):  # columns of lambda_k, k = 1..K+1
        return slice(4 * (k - 1), 4 * k)

    r = 0
    for k in range(1, K + 1):
        M[r:r + 4, lam(k + 1)] = A.T
        M[r:r + 4, lam(k)] = -np.eye(4)
        rhs[r:r + 4] = -2 * task.Q @ (x[k] - g)
        r += 4
    for k in range(K + 1):
        M[r:r + 2, lam(k + 1)] = B.T
        if k in on_bound:
            M[r:r + 2, n_lambda + list(on_bound).index(k)] = u[k] / norms[k]
        rhs[r:r + 2] = -2 * task.R @ u[k]
        r += 2
    solution, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    residual = np.abs(M @ solution - rhs).max() / np.abs(rhs).max()
    return residual, solution[n_lambda:], norms[on_bound]


def test_plan_is_optimal_by_kkt_conditions(task, plan):
    residual, mu, norms = kkt_residual(task, plan)
    assert residual <= 1e-5
    scale = np.abs(mu).max()
    assert mu.min() >= -1e-5 * scale  # dual feasibility
    # Complementary slackness: a multiplier is non-zero only where the bound is active.
    assert np.all(mu * (task.a_max - norms) <= 1e-5 * scale * task.a_max)


def test_infeasible_task_raises_with_status():
    with pytest.raises(TrajectoryError, match="infeasible") as info:
        plan_trajectory(Task(a_max=0.05))
    assert info.value.status == "infeasible"


def test_open_loop_replays_the_plan_and_rejects_another_task(task, plan):
    controller = OpenLoop(plan)
    controller.reset(task)
    for k in (0, 7, task.K):
        np.testing.assert_array_equal(controller.act(k * task.dt, task.x_start), plan.controls[k])
    np.testing.assert_array_equal(controller.act((task.K + 3) * task.dt, task.x_start), [0, 0])
    with pytest.raises(ValueError, match="does not fit"):
        controller.reset(dataclasses.replace(task, K=20))


def test_infeasible_is_said_only_when_it_is():
    # The least peak control is the threshold: just above it plans, just below it does not.
    need = least_peak_control(Task())
    plan_trajectory(Task(a_max=need * 1.001))
    with pytest.raises(TrajectoryError, match=f"needs a_max >= {need:.6g}"):
        plan_trajectory(Task(a_max=need * 0.99))
    # Feasible (a kilometre to go with a_max = 1e6) but too badly scaled for the solver.
    with pytest.raises(TrajectoryError, match="failed numerically .* though the problem is "
                       r"feasible .*\|x_start\| up to 1e\+06") as info:
        plan_trajectory(Task(x_start=[1e6, 0, 0, 0], a_max=1e6))
    assert "infeasible (" not in str(info.value)
