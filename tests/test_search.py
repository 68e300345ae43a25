"""Failure search against exact answers: the open-loop plan's final position is linear in z and
isotropic, so P(||p|| > R) = exp(-R^2 / (2 sigma^2)) and beta = R / sigma, on the ideal model
(a kick lands at its interval's end) and on MuJoCo (a kick pushes during its interval)."""

import math

import numpy as np
import pytest

from harness.campaign import configurations, open_executor
from harness.search.estimate import estimate
from harness.search.failure import FailureError, parse_fails
from harness.search.falsify import falsify
from harness.search.points import BudgetExhausted, Evaluator

DT = 0.1
# Kick m (m = 0..50) lands at the end of its interval and drifts 50 - m more: the final
# position is sum_m (50 - m) dt w_m, w_m ~ N(0, 0.1 I): sigma^2 = 0.1 dt^2 sum_{m=0..50} m^2.
SIGMA_IDEAL = math.sqrt(0.1 * DT**2 * sum(m * m for m in range(51)))
# On MuJoCo the kick is the constant force w / dt over its interval: it moves the body by
# w dt / 2 within the interval too, so the lever of kick m is (50.5 - m) dt:
# sigma^2 = 0.1 dt^2 sum_{m=0..50} (m + 1/2)^2.
SIGMA_MUJOCO = math.sqrt(0.1 * DT**2 * sum((m + 0.5) ** 2 for m in range(51)))


def test_the_exact_figures_of_the_issue():
    assert SIGMA_IDEAL == pytest.approx(6.5517, abs=1e-4)
    assert math.exp(-30**2 / (2 * SIGMA_IDEAL**2)) == pytest.approx(2.80e-5, rel=1e-3)


@pytest.fixture(scope="module")
def executor():
    with open_executor(workers=2) as pool:
        yield pool


def evaluator(executor, fails, *, budget, sim="analytic", name="lqr-wind"):
    (config,) = configurations([name], sim=sim)
    return Evaluator(config, parse_fails(fails), executor, budget=budget)


def test_falsify_finds_the_open_loop_design_point(executor):
    """beta = R / sigma within 2 % in <= 300 episodes (the iteration is exact on a linear map:
    the residual error is the boundary bisection's 1e-4)."""
    found = falsify(evaluator(executor, "final_position_error > 30", budget=300))
    assert found.found and found.episodes <= 300
    assert found.beta == pytest.approx(30 / SIGMA_IDEAL, rel=0.02)
    assert found.margin < 0
    assert found.first_order_probability == pytest.approx(2.3e-6, rel=0.1)


def test_falsify_on_mujoco_meets_the_pushed_kicks_formula(executor):
    """The physics variant: beta = R / sigma_mujoco, 1.5 % below the ideal model's beta; the
    2 % tolerance of the ideal case would not tell them apart, so 0.5 % here (the bisection
    lands within 1e-4, the iteration on a map linear to RK4's 1e-13)."""
    found = falsify(evaluator(executor, "final_position_error > 30", budget=300, sim="mujoco"))
    assert found.found
    assert found.beta == pytest.approx(30 / SIGMA_MUJOCO, rel=0.005)
    assert abs(found.beta - 30 / SIGMA_IDEAL) > 0.01 * found.beta


def test_a_failure_that_cannot_happen_is_not_found(executor):
    """The plan's controls do not depend on the wind: its norm never passes 3."""
    found = falsify(evaluator(executor, "max_control_norm > 3", budget=120))
    assert not found.found and found.beta is None
    assert "does not move" in found.searched


def test_a_nominal_failure_is_beta_zero(executor):
    found = falsify(evaluator(executor, "final_position_error >= 0", budget=10))
    assert found.found and found.beta == 0.0 and found.episodes == 1


def test_budgets_are_kept(executor):
    ev = evaluator(executor, "final_position_error > 30", budget=5)
    with pytest.raises(BudgetExhausted):
        ev.margins(np.zeros((6, ev.space.size)))
    assert ev.episodes == 0
    found = falsify(ev)
    assert not found.found and ev.episodes <= 5


class Linear:
    """The open loop's final position as a function of z, without the harness: p = L z with
    L the levers above; an evaluator that counts and budgets as the real one does."""

    levers = DT * np.arange(50, -1, -1) * math.sqrt(0.1)

    def __init__(self, fails: str, budget: int):
        self.failure = parse_fails(fails)
        self.budget, self.episodes = budget, 0
        self.space = type("Space", (), {"size": 102})()

    @property
    def left(self):
        return self.budget - self.episodes

    def margins(self, Y):
        Y = np.atleast_2d(Y)
        if self.episodes + len(Y) > self.budget:
            raise BudgetExhausted
        self.episodes += len(Y)
        error = np.hypot(Y[:, 0::2] @ self.levers, Y[:, 1::2] @ self.levers)
        return np.array([self.failure.margin(e) for e in error])


def test_the_subset_interval_covers_the_exact_probability():
    """Coverage of the 95 % interval over repeated seeds, on the exact case at R = 20
    (P = 9.4e-3, two or three levels of 500): an interval that covers 95 % of the time fails
    to cover 8 or more of 40 with probability 5e-3 (binomial), so the test asks >= 33 of 40;
    and the estimates centre on the truth (their mean within 3 standard errors)."""
    exact = math.exp(-20**2 / (2 * SIGMA_IDEAL**2))
    estimates, covered = [], 0
    for seed in range(40):
        found = estimate(Linear("final_position_error > 20", budget=1500), seed=seed,
                         level_size=500)
        assert found.reached and found.episodes <= 1500
        estimates.append(found.probability)
        covered += found.ci[0] <= exact <= found.ci[1]
    assert covered >= 33
    spread = np.std(estimates) / math.sqrt(len(estimates))
    assert abs(np.mean(estimates) - exact) < 3 * spread


def test_certain_and_impossible_failures():
    certain = estimate(Linear("final_position_error > -1", budget=1000), level_size=500)
    assert certain.probability == 1.0 and certain.reached
    # Reached at the first level, that level is plain Monte Carlo: an interval inside [0, 1]
    # (OpenTURNS alone reports a coefficient of variation of -1 and an upper end past 1).
    assert certain.ci[1] == 1.0 and 0 < certain.ci[0] < 1 and certain.cov == 0.0
    never = estimate(Linear("final_position_error > 1e6", budget=1000), level_size=500)
    assert not never.reached and never.failures_seen == 0 and never.ci[0] == 0.0
    assert never.probability == pytest.approx(0.1**2)  # the bound two levels allow
    mc = estimate(Linear("final_position_error > 1e6", budget=2000), method="mc")
    # Wilson's upper bound with no success in n is z^2 / (n + z^2).
    z2 = 1.959963984540054**2
    assert mc.probability == 0.0 and mc.ci[0] == 0.0
    assert mc.ci[1] == pytest.approx(z2 / (2000 + z2), rel=1e-9)
    assert mc.cov is None


def test_monte_carlo_agrees_with_the_exact_probability():
    """At R = 10 (P = 0.312): 4 000 episodes give a Wilson interval ~+-0.014 wide."""
    exact = math.exp(-10**2 / (2 * SIGMA_IDEAL**2))
    found = estimate(Linear("final_position_error > 10", budget=4000), method="mc", seed=3)
    assert found.ci[0] <= exact <= found.ci[1]
    assert found.cov == pytest.approx(math.sqrt((1 - exact) / (4000 * exact)), rel=0.05)


def test_the_same_seed_gives_the_same_estimate():
    a = estimate(Linear("final_position_error > 20", budget=1500), seed=5, level_size=500)
    b = estimate(Linear("final_position_error > 20", budget=1500), seed=5, level_size=500)
    c = estimate(Linear("final_position_error > 20", budget=1500), seed=6, level_size=500)
    assert a == b and a.probability != c.probability


@pytest.mark.parametrize("text, words", [
    ("final_position_error >> 3", "expected"), ("speed > 3", "unknown metric 'speed'"),
    ("final_position_error > x", "not a finite number"),
    ("final_position_error > inf", "not a finite number"),
    ("requirement:wall", "no requirement 'wall'"), ("", "expected"),
])
def test_bad_fails_expressions(text, words):
    with pytest.raises(FailureError, match=words) as error:
        parse_fails(text)
    assert "\n" not in str(error.value)


def test_failure_margins_and_their_edges():
    above = parse_fails("final_position_error > 3")
    assert above.margin(3.5) == -0.5 and above.fails(-0.5) and not above.fails(0.0)
    at_least = parse_fails("final_position_error >= 3")
    assert at_least.fails(at_least.margin(3.0))
    below = parse_fails("realised_cost < 100")
    assert below.margin(90.0) == -10.0
    assert above.fails(above.margin(None, diverged=True))
    with pytest.raises(FailureError, match="reports no finite"):
        above.margin(None)
    requirement = parse_fails("requirement:wall", ("wall",))
    assert requirement.column == "req_wall" and requirement.margin(-0.1) == -0.1


def test_every_failure_metric_is_a_column_of_a_real_run():
    """SCALARS against the flattened run JSON of the offset-free MPC (which reports every
    one of them, its push estimate included), so a renamed key cannot leave a dead name."""
    from harness import scenarios
    from harness.campaign import flatten_metrics
    from harness.experiment import run_scenario
    from harness.metrics import report
    from harness.search.failure import SCALARS

    scenario = scenarios.with_overrides(scenarios.get("mpc-wind"), [
        "sim.plant=analytic", "controller=mpc-offset-free", "steps=3"])
    columns = flatten_metrics(report(run_scenario(scenario, seed=0)))
    assert set(SCALARS) <= set(columns), set(SCALARS) - set(columns)
    assert all(columns[name] is not None for name in SCALARS)
