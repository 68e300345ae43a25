"""The warm-started MPC step: the same certified optimum as the cold path, and the plumbing
(shift, fallback, no stale start) that decides which path runs."""

import dataclasses

import numpy as np
import pytest

from controllers.base import SolveStatus
from controllers.mpc import MPC, ClarabelSolver, MPCConfig, Solution, make_solver
from harness import scenarios
from harness.experiment import run_scenario
from harness.plants.analytic import AnalyticPlant
from harness.runner import run_episode
from harness.wind import GaussianWind

# Both paths end at an exact KKT point (Newton to a residual <= 1e-10 |q|, then the active
# controls put on the sphere); the optimum of a strictly convex problem is unique, so they
# differ by rounding: cond(KKT) ~1e3 times eps ~2e-16 times |U| ~ a_max = 2, ~1e-12. An
# unconverged Newton step or a wrong active set shows at >= 1e-6 (the last step before the
# certified one is ~1e-5, and a wrong set moves a control by O(0.1)), so 1e-9 separates them.
SAME_OPTIMUM = 1e-9


def kkt_violation(problem, q, controls, multipliers):
    """Largest violation of the KKT conditions, written out here independently of the solver:
    relative stationarity of 1/2 U'HU + q'U + sum z_t (||u_t|| - a), z >= 0, feasibility and
    complementarity (both relative to a)."""
    a = problem.a_max
    norms = np.linalg.norm(controls, axis=1)
    normals = controls / np.maximum(norms, 1e-300)[:, None]
    gradient = problem.H @ controls.reshape(-1) + q + (multipliers[:, None] * normals).ravel()
    return max(np.abs(gradient).max() / max(np.abs(q).max(), 1.0),
               -multipliers.min(),
               (norms.max() - a) / a,
               np.abs(multipliers * (a - norms)).max() / a)


class Recorder(MPC):
    """The MPC, keeping every step's SolveInfo and Solution."""

    def reset(self, task):
        super().reset(task)
        self.infos = []

    def act(self, t, x):
        u = super().act(t, x)
        self.infos.append(self.last_solve)
        return u


class FailingAt:
    """The real solver, failing at chosen calls and recording the warm start it was given."""

    def __init__(self, task, config, failing=()):
        self.inner = make_solver(task, config)
        self.problem = self.inner.problem
        self.failing, self.calls, self.warm = set(failing), 0, []

    def solve(self, x0, goal, *, warm=None):
        self.calls += 1
        self.warm.append(warm)
        if self.calls - 1 in self.failing:
            N = self.problem.horizon
            return Solution(False, np.zeros((N, 2)), np.zeros(N), "injected failure")
        return self.inner.solve(x0, goal, warm=warm)


def crossing_states(rng, n):
    """A random walk that starts far (saturated), closes in on the goal (unsaturated), jumps
    out again, and comes back: each step is what one interval and a kick could do."""
    directions = rng.normal(size=(2, 2))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    far = np.concatenate([8 * directions[0], 2 * directions[1]])  # 8 m out, 2 m/s
    legs = [np.linspace(far, far * 0.02, n // 3), np.linspace(-far, -far * 0.02, n // 3),
            np.linspace(far * 0.02, far * 1.5, n - 2 * (n // 3))]
    return np.vstack(legs) + rng.normal(size=(n, 4)) * 0.05


@pytest.mark.parametrize("config", [MPCConfig(), MPCConfig(terminal="dare", discount=0.9)])
def test_warm_path_returns_the_cold_paths_optimum_along_state_sequences(task, rng, config):
    """Guards the certificate on the warm path: a point accepted from the warm start that is
    not the optimum (lambda < 0 kept, a violated bound ignored, Newton stopped early) differs
    from the cold path's interior-point-identified optimum and fails the KKT check written
    here. The sequences cross from saturated to unsaturated and back; one solve fails on the
    way, after which the step must start cold (no stale warm start) and still agree."""
    failing = {25}
    controller = Recorder(config, solver_factory=lambda t, c: FailingAt(t, c, failing))
    controller.reset(task)
    cold = ClarabelSolver(controller.problem)
    states = crossing_states(rng, 60)
    saturated = set()
    for k, x in enumerate(states):
        controller.act(k * task.dt, x)
        info = controller.last_solve
        if k in failing:
            assert info.status is SolveStatus.FAILED and info.method == "fallback"
            continue
        reference = cold.solve(x, task.x_goal)
        assert reference.method == "cold" and "polished" in reference.detail
        np.testing.assert_allclose(controller.prediction.controls, reference.controls,
                                   rtol=0, atol=SAME_OPTIMUM)
        q = controller.problem.linear_term(x, task.x_goal)
        warm = controller.solver.warm[k]
        if warm is not None:
            direct = controller.solver.inner.solve(x, task.x_goal, warm=warm)
            assert kkt_violation(controller.problem, q, direct.controls,
                                 direct.multipliers) <= 1e-9
        assert kkt_violation(controller.problem, q, reference.controls,
                             reference.multipliers) <= 1e-9
        saturated.add(int(np.linalg.norm(reference.controls[0]) > task.a_max * (1 - 1e-9)))
    methods = [info.method for info in controller.infos]
    assert saturated == {0, 1}  # both regimes were crossed
    assert methods[0] == "cold" and methods[failing.pop() + 1] == "cold"
    assert controller.solver.warm[26] is None  # no stale warm start after the failure
    assert methods.count("warm") >= 0.8 * len(methods)  # the fast path did the work


def test_warm_start_is_shifted_by_whole_intervals_only(task):
    """Guards the shift: a whole interval later the guess is the previous plan from its u_1
    on (the last control repeated); re-planning within an interval it is the plan unshifted;
    after reset, a failure, time going back or a horizon's worth of intervals, none."""
    controller = MPC(solver_factory=lambda t, c: FailingAt(t, c, failing={4}))
    controller.reset(task)
    x, dt = np.array([-4.0, 2.0, 1.0, -0.5]), task.dt
    assert dt == 0.1
    # 0.4 - 3 * 0.1 is 0.09999999999999998: a whole interval up to rounding.
    times = [0.0, 0.1, 0.11, 3 * 0.1, 0.4]
    plans = []
    for t in times:
        controller.act(t, x)
        plans.append(controller.prediction.controls)

    def shifted(plan):
        return np.vstack([plan[1:], plan[-1:]])

    warm = controller.solver.warm
    assert warm[0] is None
    np.testing.assert_array_equal(warm[1].controls, shifted(plans[0]))
    np.testing.assert_array_equal(warm[2].controls, plans[1])  # 0.01 s later: unshifted
    np.testing.assert_array_equal(warm[3].controls, shifted(plans[2]))  # 1.9 intervals: one
    np.testing.assert_array_equal(warm[4].controls, shifted(plans[3]))
    assert warm[1].multipliers.shape == (controller.config.horizon,)
    controller.act(0.5, x)  # after the failure at call 4
    controller.act(0.5, x)  # again at the same time: unshifted
    controller.act(0.2, x)  # time going back
    controller.act(0.2 + dt * controller.config.horizon, x)  # the plan wholly in the past
    assert warm[5] is None
    np.testing.assert_array_equal(warm[6].controls, controller.solver.inner.solve(
        x, task.x_goal).controls)
    assert warm[7] is None and warm[8] is None
    later = 0.2 + dt * (controller.config.horizon + 1)  # one interval after the last solve
    controller.reset(task)
    controller.act(later, x)
    assert warm[9] is None


def test_an_uncertifiable_warm_start_falls_back_to_clarabel_and_says_so(task):
    """Guards the fallback: from the plan for the mirrored state (a jump in the sequence) the
    active-set solve cannot certify within its step budget (found by trying: at this state
    it ends with lambda < 0 on a bound), so Clarabel runs and the step says "cold"; the result
    is the cold path's optimum. A fast path that kept its uncertified point would differ by
    O(0.1) or report "warm"."""
    x = np.array([5.0, 5.0, 2.0, 2.0])
    controller = Recorder()
    controller.reset(task)
    controller.act(0.0, -x)
    controller.act(task.dt, x)
    assert [info.method for info in controller.infos] == ["cold", "cold"]
    assert "polished" in controller.infos[1].detail
    reference = ClarabelSolver(controller.problem).solve(x, task.x_goal)
    np.testing.assert_allclose(controller.prediction.controls, reference.controls, rtol=0,
                               atol=SAME_OPTIMUM)


@pytest.mark.parametrize("replan_every", [None, 10, 1])
def test_episodes_with_warm_start_on_and_off_give_the_same_trajectory(task, replan_every):
    """Guards the closed loop: the warm start is only a starting point, so the trajectory is
    the cold one to the solutions' rounding. Over 51 steps of a stable closed loop (or 5 100
    at replan_every=1, where the warm start is the unshifted previous plan and the compiled
    step solves nearly every call), 1e-12 differences in u stay at that order; 1e-9 leaves
    three orders of margin, and planning from the shifted plan instead of from the measured
    state would show at O(1e-2)."""
    plant = AnalyticPlant(dt=task.dt, timestep=0.001)
    w = GaussianWind(task.wind_covariance, 7).draws(task.K + 1)
    on, off = Recorder(), Recorder(MPCConfig(warm_start=False))
    a = run_episode(on, plant, task, w, replan_every=replan_every)
    b = run_episode(off, plant, task, w, replan_every=replan_every)
    np.testing.assert_allclose(a.physics_states, b.physics_states, rtol=0, atol=1e-9)
    assert {info.method for info in off.infos} == {"cold"}
    assert sum(info.method == "warm" for info in on.infos) >= 0.9 * len(on.infos)
    assert not a.solver_failed.any()


def test_mpc_nominal_final_state_is_unchanged(task):
    """Guards the whole MPC against the version before the warm start (commit 3b9c165, cold
    Clarabel + polish at every step): the same optimum at every step, so the same final state
    to the solutions' rounding (1e-12 per step, see above)."""
    run = run_scenario(scenarios.get("mpc-nominal"), seed=0)
    before = [-0.4387673262728585, 0.235825708936714, 0.308444963040968, -0.16284016527883333]
    np.testing.assert_allclose(run.episode.states[-1], before, rtol=0, atol=1e-9)


def test_warm_start_option_names_the_key():
    with pytest.raises(ValueError, match="mpc.warm_start"):
        dataclasses.replace(MPCConfig(), warm_start="yes")


def test_a_shifted_warm_start_repeats_the_last_step_and_its_cached_index_is_read_only():
    """WarmStart.shifted's index is built once per (steps, N) and shared: nobody may write it."""
    from controllers.mpc.solvers import WarmStart, _shift_index

    controls, multipliers = np.arange(20.0).reshape(10, 2), np.arange(10.0)
    for steps in (1, 3, 9, 12):
        shifted = WarmStart(controls, multipliers).shifted(steps)
        tail = [min(steps + i, 9) for i in range(10)]
        assert shifted.controls.tolist() == controls[tail].tolist()
        assert shifted.multipliers.tolist() == multipliers[tail].tolist()
    assert not _shift_index(1, 10).flags.writeable
