"""Failure search against exact answers: the open-loop plan's final position is linear in z and
isotropic, so P(||p|| > R) = exp(-R^2 / (2 sigma^2)) and beta = R / sigma, on the ideal model
(a kick lands at its interval's end) and on MuJoCo (a kick pushes during its interval)."""

import math

import numpy as np
import pytest

from harness.parallel import open_executor
from harness.scenarios import configurations
from harness.search import importance
from harness.search.estimate import estimate
from harness.search.failure import FailureError, parse_fails
from harness.search.falsify import falsify
from harness.search.importance import MODEL_GRADIENTS
from harness.search.points import BudgetExhausted, Evaluator, space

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


def evaluator(executor, fails, *, budget, sim="analytic", name="lqr-wind", overrides=()):
    (config,) = configurations([name], sim=sim, overrides=list(overrides))
    return Evaluator(config, parse_fails(fails), executor, budget=budget)


def test_falsify_finds_the_open_loop_design_point(executor):
    """The issue's target: beta = R / sigma within 2 % in <= 300 episodes. The final position
    is linear in z, so two iterations find the direction of a design point and the bisection
    along its ray does the rest (measured: relative error 7.8e-5 in 217 episodes; the budget
    ends the iteration before it can declare itself converged)."""
    found = falsify(evaluator(executor, "final_position_error > 30", budget=300))
    assert found.found and found.episodes <= 300
    assert found.beta == pytest.approx(30 / SIGMA_IDEAL, rel=0.02)
    assert found.margin < 0
    assert found.first_order_probability == pytest.approx(2.3e-6, rel=0.1)


def test_falsify_on_mujoco_meets_the_pushed_kicks_formula(executor):
    """The physics variant: beta = R / sigma_mujoco, 1.5 % below the ideal model's beta; the
    2 % tolerance of the ideal case would not tell them apart, so 0.5 % here (the bisection
    lands within 1e-4, the iteration on a map linear to RK4's 1e-13). Ten physics steps an
    interval, not the scenario's 100: RK4 integrates the held push on the double integrator
    exactly at any step (beta measured alike to 1e-10 at both), for a tenth of the steps."""
    found = falsify(evaluator(executor, "final_position_error > 30", budget=300, sim="mujoco",
                              overrides=["sim.timestep=0.01"]))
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
    assert found.outcome == "nominal fails" and found.first_order_probability is None


def test_budgets_are_kept(executor):
    ev = evaluator(executor, "final_position_error > 30", budget=5)
    with pytest.raises(BudgetExhausted):
        ev.margins(np.zeros((6, ev.space.size)))
    assert ev.episodes == 0
    found = falsify(ev)
    assert not found.found and ev.episodes <= 5 and found.outcome == "none found"


class Linear:
    """The open loop's final position as a function of z, without the harness: p = L z with
    L the levers above; an evaluator that counts and budgets as the real one does, in the
    real scenario's coordinates (102 active normals: each interval's kick (vx, vy))."""

    levers = DT * np.arange(50, -1, -1) * math.sqrt(0.1)

    def __init__(self, fails: str, budget: int):
        self.failure = parse_fails(fails)
        self.budget, self.episodes = budget, 0
        (config,) = configurations(["lqr-wind"], sim="analytic")
        self.space = space(config.scenario)
        assert self.space.size == 102

    @property
    def left(self):
        return self.budget - self.episodes

    def margins(self, Y):
        Y = np.atleast_2d(Y)
        if self.episodes + len(Y) > self.budget:
            raise BudgetExhausted
        self.episodes += len(Y)
        return np.array([self.failure.margin(v) for v in self.metric(Y)])

    def metric(self, Y):
        """The failure's metric at each row of Y: here the final position error."""
        return np.hypot(Y[:, 0::2] @ self.levers, Y[:, 1::2] @ self.levers)


def test_the_subset_interval_covers_the_exact_probability():
    """Coverage of the 95 % interval over repeated seeds, on the exact case at R = 20
    (P = 9.4e-3, two or three levels of 500): an interval that covers 95 % of the time fails
    to cover 8 or more of 40 with probability 5e-3 (binomial), so the test asks >= 33 of 40;
    and the estimates centre on the truth (their mean within 3 standard errors)."""
    exact = math.exp(-20**2 / (2 * SIGMA_IDEAL**2))
    estimates, covered = [], 0
    for seed in range(40):
        found = estimate(Linear("final_position_error > 20", budget=1500), seed=seed,
                         level_size=500, method="subset")
        assert found.reached and found.episodes <= 1500
        estimates.append(found.probability)
        covered += found.ci[0] <= exact <= found.ci[1]
    assert covered >= 33
    spread = np.std(estimates) / math.sqrt(len(estimates))
    assert abs(np.mean(estimates) - exact) < 3 * spread


def test_a_subset_bound_is_above_the_truth_where_the_levels_end_short():
    """R = 30 m (P = 2.80e-5) on 1 500 episodes: five levels of 300 reach P ~1e-5 only just,
    so about a fifth of the seeds end short of the failure domain. Each states a bound, which
    must hold: the upper end of the interval of P(g <= its last threshold). p0 to the levels
    run (1e-5, the estimate of that probability, not a bound) was below the truth on every
    such seed (18 of 18 of 100 measured)."""
    exact = math.exp(-30**2 / (2 * SIGMA_IDEAL**2))
    short = 0
    for seed in range(30):
        found = estimate(Linear("final_position_error > 30", budget=1500), seed=seed,
                         method="subset")
        if not found.reached:
            short += 1
            assert found.probability >= exact and found.ci == (0.0, found.probability)
    assert short >= 1  # the case is met (7 of these 30 seeds)


def test_cross_entropy_at_its_least_budget_spends_it_and_reaches():
    """At 1 360 episodes (R = 20 m, P = 9.47e-3) cross entropy stopped adapting at 70 % of the
    budget (0.7 x 1360 is 951.99... in floating point: one level short), said "not reached"
    with 206 failures seen and half the budget unspent. It adapts while a level fits, then
    spends the rest on its final density."""
    exact = math.exp(-20**2 / (2 * SIGMA_IDEAL**2))
    for seed in (0, 3):
        found = estimate(Linear("final_position_error > 20", budget=1360), seed=seed)
        assert found.reached and found.episodes == 1360
        assert found.ci[0] <= exact <= found.ci[1]


def test_a_budget_too_small_for_an_interval_is_refused():
    """Cross entropy needs 4 gradients of 102 episodes within 30 % of the budget (1 360), subset
    sampling two levels of 200 (see least_budget); the measured coverage below them is in
    benchmarks/estimate_coverage.py."""
    for method, least in (("ce", 1360), ("subset", 400)):
        with pytest.raises(ValueError, match=f"{least} at least"):
            estimate(Linear("final_position_error > 20", budget=least - 1), method=method)
        assert estimate(Linear("final_position_error > 20", budget=least),
                        method=method).episodes <= least


def test_certain_and_impossible_failures():
    certain = estimate(Linear("final_position_error > -1", budget=1000), level_size=500,
                       method="subset")
    assert certain.probability == 1.0 and certain.reached
    # Reached at the first level, that level is plain Monte Carlo: an interval inside [0, 1]
    # (OpenTURNS alone reports a coefficient of variation of -1 and an upper end past 1).
    assert certain.ci[1] == 1.0 and 0 < certain.ci[0] < 1 and certain.cov == 0.0
    never = estimate(Linear("final_position_error > 1e6", budget=1000), level_size=500,
                     method="subset")
    assert not never.reached and never.failures_seen == 0 and never.ci[0] == 0.0
    # The bound: the upper end of the interval of P(g <= the second level's threshold), whose
    # estimate is p0^2 = 1e-2 (the levels are its quantiles); with levels of 500 its
    # coefficient of variation is ~0.13 + 0.2 (the two levels', added), a factor of ~1.8.
    assert 0.1**2 < never.probability < 3 * 0.1**2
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


@pytest.mark.parametrize("method", ["ce", "subset"])
def test_the_same_seed_gives_the_same_estimate(method):
    a = estimate(Linear("final_position_error > 20", budget=1500), seed=5, method=method)
    b = estimate(Linear("final_position_error > 20", budget=1500), seed=5, method=method)
    c = estimate(Linear("final_position_error > 20", budget=1500), seed=6, method=method)
    assert a.reached and a == b and a.probability != c.probability


def test_cross_entropy_meets_the_issue_target_on_the_exact_case():
    """R = 30 (P = 2.80e-5), the issue's target: within +-30 % in <= 10 000 episodes, the
    interval covering it. Measured over 200 seeds the estimator's coefficient of variation is
    ~0.05, so +-30 % is ~6 of its standard deviations: all 20 seeds must be within it (subset
    sampling, sd 0.24, passes this with probability ~2 %). An interval that covers 95 % of the
    time covers 15 or fewer of 20 with probability 2.6e-3 (binomial): >= 16 of 20."""
    exact = math.exp(-30**2 / (2 * SIGMA_IDEAL**2))
    covered = 0
    for seed in range(20):
        found = estimate(Linear("final_position_error > 30", budget=10_000), seed=seed)
        assert found.reached and found.episodes <= 10_000
        assert "2-dimensional subspace" in found.method  # the plane of the final position
        assert abs(found.probability / exact - 1) < 0.3, (seed, found.probability)
        assert found.cov == pytest.approx(0.05, abs=0.02)
        covered += found.ci[0] <= exact <= found.ci[1]
    assert covered >= 16


class Sphere(Linear):
    """||z|| > r over all 102 normals: the failure needs every direction, so no gradient
    subspace holds it. P = chi2(102).sf(r^2)."""

    def metric(self, Y):
        return np.linalg.norm(Y, axis=1)


def test_without_a_failure_subspace_cross_entropy_falls_back_to_subset_sampling():
    """Five gradients of ||z|| at five points span five directions: subset sampling takes the
    rest of the budget, and its estimate is within 3 of its own standard deviations."""
    from scipy.stats import chi2

    radius = math.sqrt(chi2(102).isf(1e-2))
    found = estimate(Sphere(f"final_position_error > {radius}", budget=3000), seed=1)
    assert found.reached and found.episodes <= 3000
    assert "subset sampling" in found.method and "span 5 directions" in found.method
    assert abs(math.log(found.probability / 1e-2)) < 3 * found.cov


def test_cross_entropy_on_certain_impossible_and_boundary_failures():
    certain = estimate(Linear("final_position_error > -1", budget=1400))
    assert certain.probability == 1.0 and certain.reached and certain.episodes == 1400
    assert "plain Monte Carlo" in certain.method and certain.ci[1] == 1.0
    never = estimate(Linear("final_position_error > 1e6", budget=1400))
    assert not never.reached and never.failures_seen == 0 and never.ci[0] == 0.0
    assert 0 < never.probability <= 1  # a bound: P(g <= the last level's threshold)
    flat = estimate(Constant("max_control_norm > 3", value=2.0, budget=1400))
    assert not flat.reached and flat.failures_seen == 0
    assert "no gradient of g moved it" in flat.method
    # A norm held on its bound (g = 0, never < 0) is not a failure, however often it is met.
    held = estimate(Constant("max_control_norm > 2", value=2.0, budget=1400))
    assert not held.reached and held.failures_seen == 0


class Constant(Linear):
    """A metric that does not depend on z."""

    def __init__(self, fails: str, value: float, budget: int):
        super().__init__(fails, budget)
        self.value = value

    def metric(self, Y):
        return np.full(len(Y), self.value)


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
    from harness.experiment import run_scenario
    from harness.metrics import flatten_metrics, report
    from harness.search.failure import SCALARS

    scenario = scenarios.with_overrides(scenarios.get("mpc-wind"), [
        "sim.plant=analytic", "controller=mpc-offset-free", "steps=3"])
    columns = flatten_metrics(report(run_scenario(scenario, seed=0)))
    assert set(SCALARS) <= set(columns), set(SCALARS) - set(columns)
    assert all(columns[name] is not None for name in SCALARS)


class HalfSpace(Linear):
    """a . z > beta for a unit a spread over every normal: P = Phi(-beta), one direction."""

    def metric(self, Y):
        return Y @ (np.ones(Y.shape[1]) / math.sqrt(Y.shape[1]))


def test_cross_entropy_on_a_half_space():
    """P = Phi(-4) = 3.2e-5 in a 1-dimensional subspace, where the elite points below each
    threshold are narrower than the nominal law: without the covariance held >= 1 the
    density shrinks, under-covers the tail, and the levels stall (measured: 2 in 3 runs not
    reached, intervals covering 45 %). Cov ~0.03: +-30 % is ~10 standard deviations."""
    from scipy.stats import norm

    exact = norm.sf(4.0)
    covered = 0
    for seed in range(10):
        found = estimate(HalfSpace("final_position_error > 4", budget=5000), seed=seed)
        assert found.reached and "1-dimensional subspace" in found.method
        assert abs(found.probability / exact - 1) < 0.3
        covered += found.ci[0] <= exact <= found.ci[1]
    assert covered >= 7  # P(<= 6 of 10 | 95 %) = 1e-3


def test_the_importance_density_against_scipy():
    """h = 0.1 phi + 0.3 N(0, s I) + 0.6 N(mean, cov) on the subspace, its weight phi / h
    (<= 10), the draw (the subspace part from h, the rest of z nominal: moments over 200 000
    draws, to ~5 / sqrt(n) = 0.011), and the refit's radial scale (the elite's weighted mean
    of ||v||^2 / k)."""
    from scipy.stats import multivariate_normal

    from harness.search.importance import DEFENSIVE, RADIAL, Density

    rng = np.random.default_rng(0)
    mean, cov, scale = np.array([2.0, -1.0]), np.array([[3.0, 0.5], [0.5, 1.5]]), 4.0
    density = Density(mean, cov, scale)
    fitted = 1 - DEFENSIVE - RADIAL
    v = rng.normal(0, 3, (500, 2))
    phi = multivariate_normal(np.zeros(2), np.eye(2)).pdf(v)
    h = (DEFENSIVE * phi + RADIAL * multivariate_normal(np.zeros(2), scale * np.eye(2)).pdf(v)
         + fitted * multivariate_normal(mean, cov).pdf(v))
    assert np.allclose(density.weights(v), phi / h, rtol=1e-10)
    assert density.weights(v).max() <= 1 / DEFENSIVE
    V = np.linalg.qr(rng.standard_normal((6, 2)))[0]
    drawn, y = density.draw(rng, 200_000, V)
    assert np.allclose(y @ V, drawn)
    def close(samples, expected):  # a sample mean within 4 of its standard errors
        error = samples.std(axis=0) / math.sqrt(len(samples))
        return np.all(np.abs(samples.mean(axis=0) - expected) <= 4 * error + 1e-12)

    assert close(drawn, fitted * mean)
    second = ((DEFENSIVE + RADIAL * scale) * np.eye(2)
              + fitted * (cov + np.outer(mean, mean)))
    assert close(drawn[:, :, None] * drawn[:, None, :], second)
    rest = y - (y @ V) @ V.T  # the complement: nominal, i.e. the projector I - V V^T
    assert close(rest[:, :, None] * rest[:, None, :], np.eye(6) - V @ V.T)
    points, weights = np.array([[3.0, 0.0], [0.0, -4.0], [1.0, 1.0]]), np.array([1.0, 3.0, 5.0])
    elite = np.array([True, True, False])
    assert density.refit(points, weights, elite).scale == pytest.approx((9 + 3 * 16) / 4 / 2)


def test_cross_entropy_on_the_real_plant(executor):
    """The same exact case through the campaign executors and the ideal plant (R = 20, P =
    9.4e-3, 1 500 episodes): within 3 of its own standard deviations (log scale)."""
    exact = math.exp(-20**2 / (2 * SIGMA_IDEAL**2))
    found = estimate(evaluator(executor, "final_position_error > 20", budget=1500), seed=2)
    assert found.reached and found.episodes == 1500
    assert "2-dimensional subspace" in found.method
    assert abs(math.log(found.probability / exact)) < 3 * found.cov


def test_cross_entropy_finds_its_subspace_from_model_gradients_alone(executor, monkeypatch):
    """Deeper in fewer episodes: the open loop beyond 35 m (P = 6.3e-7 exactly) in 1 500
    episodes, the subspace from model passes (none of the budget: every episode is a level's),
    within 3 of its own standard deviations (log scale) and its interval covering the truth;
    the same seed's estimate is the same on any number of workers, so this is no coin flip."""
    exact = math.exp(-35**2 / (2 * SIGMA_IDEAL**2))
    search = evaluator(executor, "final_position_error > 35", budget=1500)
    monkeypatch.setattr(importance, "_subspace", lambda *a: pytest.fail("differences ran"))
    found = estimate(search, seed=0, gradient="model")
    assert found.reached and found.episodes == 1500
    assert search.model_passes == MODEL_GRADIENTS  # no finite difference ran
    assert "2-dimensional subspace" in found.method
    assert abs(math.log(found.probability / exact)) < 3 * found.cov
    assert found.ci[0] <= exact <= found.ci[1]


INTERRUPTED_SUBSET = """
import math, signal, sys
sys.path.insert(0, "tests")
from test_search import Linear
from harness.search.estimate import estimate

class Interrupted(Linear):
    def margins(self, Y):
        if self.episodes >= 600:  # within OpenTURNS' run, as a Ctrl-C would land
            signal.raise_signal(signal.SIGINT)
        return super().margins(Y)

try:
    estimate(Interrupted("final_position_error > 30", budget=3000), method="subset")
except KeyboardInterrupt:
    print("interrupted")
"""


def test_ctrl_c_during_subset_sampling_is_a_keyboard_interrupt_not_an_abort():
    """OpenTURNS' PythonFunction installs its own SIGINT handler around each call, whose C++
    exception nothing catches: the process aborted (SIGABRT) instead of stopping. In a child
    process, since the failure mode is the process dying."""
    import subprocess
    import sys
    from pathlib import Path

    done = subprocess.run([sys.executable, "-c", INTERRUPTED_SUBSET], capture_output=True,
                          text=True, timeout=120, cwd=Path(__file__).resolve().parent.parent)
    assert done.returncode == 0 and done.stdout.strip() == "interrupted", done.stderr[-2000:]
