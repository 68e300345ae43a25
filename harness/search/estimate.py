"""The probability of a rare failure, with its 95 % interval: subset sampling (OpenTURNS'
SubsetSampling, Au and Beck 2001) or plain Monte Carlo on the same path, the episodes run in
batches by the campaign executors.

Subset sampling writes P(g < 0) as a product of conditional probabilities of nested levels
g < c_1 < ... (each ~p0 = 0.1, the levels chosen as quantiles of g), the samples of each level
grown by component-wise Metropolis chains from the previous level's failures: ~5 levels of N
episodes for P ~ 1e-5, where plain Monte Carlo needs ~4 / P for a 10 % interval. It makes no
assumption about the failure region's shape: the open loop's ring of most likely failures (a
disk's outside) is estimated as well as a half-space, which a single shifted importance
density or FORM is not. Measured on that exact case (P = 2.80e-5, 102 active normals, 20
repetitions of 10 000 evaluations): relative error sd 0.16, within +-30 % in 90 % of runs, the
95 % interval covering in 100 % (its coefficient of variation, 0.21, is conservative); p0 =
0.25 or 0.3 and proposal ranges 1 or 3 did worse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import binomtest

from harness.search.points import BudgetExhausted, Evaluator

METHODS = ("subset", "mc")
CONDITIONAL_PROBABILITY = 0.1  # p0 of each subset level (see the module doc)
PROPOSAL_RANGE = 2.0  # of the Metropolis proposal, standard deviations
LEVELS = 5  # levels the default budget is split into: P down to p0^5 = 1e-5
MC_BATCH = 1000  # Monte Carlo episodes per batch handed to the executor
BLOCK = 200  # subset sampling's episodes per batch (see _subset)
Z95 = 1.959963984540054


@dataclass(frozen=True)
class Estimate:
    """A probability of failure.

    Attributes:
      probability: the estimate (0 when no failure was seen by Monte Carlo).
      ci: its 95 % interval (low, high).
      cov: coefficient of variation of the estimate (None when no failure was seen).
      episodes, failures_seen: episodes run and how many failed.
      method: what estimated it; reached: False when the budget ran out before the failure
        domain was reached (then probability is an upper bound, ci (0, it)).
      levels: subset levels' thresholds of g (subset sampling), else ().
    """

    probability: float
    ci: tuple[float, float]
    cov: float | None
    episodes: int
    failures_seen: int
    method: str
    reached: bool = True
    levels: tuple[float, ...] = ()


def estimate(evaluator: Evaluator, *, method: str = "subset", seed: int = 0,
             level_size: int | None = None) -> Estimate:
    """P(failure) within the evaluator's budget.

    Args:
      method: "subset" or "mc".
      seed: seeds OpenTURNS' generator (subset) or numpy's (mc): the same seed, the same
        estimate, on any number of workers.
      level_size: episodes per subset level (default budget / LEVELS).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "mc":
        return _monte_carlo(evaluator, seed)
    return _subset(evaluator, seed, level_size or max(100, evaluator.budget // LEVELS))


def _counting(evaluator: Evaluator):
    seen = [0]

    def margins(Y: np.ndarray) -> np.ndarray:
        g = evaluator.margins(Y)
        seen[0] += int(sum(evaluator.failure.fails(v) for v in g))
        return g

    return margins, seen


def _monte_carlo(evaluator: Evaluator, seed: int) -> Estimate:
    rng = np.random.default_rng(seed)
    margins, seen = _counting(evaluator)
    n = 0
    while evaluator.left > 0:
        batch = min(MC_BATCH, evaluator.left)
        margins(rng.standard_normal((batch, evaluator.space.size)))
        n += batch
    k = seen[0]
    interval = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    p = k / n
    cov = math.sqrt((1 - p) / (n * p)) if k else None
    return Estimate(probability=p, ci=(float(interval.low), float(interval.high)), cov=cov,
                    episodes=evaluator.episodes, failures_seen=k,
                    method=f"plain Monte Carlo, {n} episodes")


def _subset(evaluator: Evaluator, seed: int, level_size: int) -> Estimate:
    import openturns as ot

    margins, seen = _counting(evaluator)
    dimension = evaluator.space.size

    raised: list[BaseException] = []

    def batch(X):
        try:
            return np.asarray(margins(np.asarray(X)))[:, None]
        except Exception as error:  # OpenTURNS turns it into a RuntimeError with its trace
            raised.append(error)
            raise

    function = ot.PythonFunction(dimension, 1, func_sample=batch)
    output = ot.CompositeRandomVector(function, ot.RandomVector(ot.Normal(dimension)))
    strict = evaluator.failure.strict
    event = ot.ThresholdEvent(output, ot.Less() if strict else ot.LessOrEqual(), 0.0)
    # Levels the budget allows: OpenTURNS runs level_size episodes at each (the first draws
    # them, the later ones move every chain one Metropolis step).
    p0 = CONDITIONAL_PROBABILITY
    levels = evaluator.budget // level_size
    if levels < 2:
        raise ValueError(f"budget {evaluator.budget} holds less than two subset levels of "
                         f"{level_size} episodes; raise the budget or lower the level size")
    ot.RandomGenerator.SetSeed(seed)
    algorithm = ot.SubsetSampling(event, PROPOSAL_RANGE, p0)
    # Batches of BLOCK episodes for the executors. Not the whole level in one block: with a
    # block of N, OpenTURNS' chains mix far worse (measured on the exact case: relative error
    # sd 1.06 against 0.26 for any block of 1 to 200, which all give the same estimate).
    block = math.gcd(level_size, BLOCK)
    algorithm.setBlockSize(block)
    algorithm.setMaximumOuterSampling(level_size // block)
    algorithm.setMinimumProbability(p0 ** levels)
    method = (f"subset sampling (OpenTURNS), {level_size} episodes a level, p0 = {p0:g}")
    try:
        algorithm.run()
    except BudgetExhausted:
        return _unreached(evaluator, seen[0], method, p0, levels)
    except RuntimeError as error:
        if raised:  # ours (a metric an episode does not report, a controller's error): as is
            if isinstance(raised[0], BudgetExhausted):
                return _unreached(evaluator, seen[0], method, p0, levels)
            raise raised[0] from None
        # OpenTURNS stops below the minimum probability (all the levels the budget holds) by
        # raising; anything else it raises is not ours to hide.
        if "too small" not in str(error):
            raise
        return _unreached(evaluator, seen[0], method, p0, levels)
    result = algorithm.getResult()
    thresholds = tuple(float(t) for t in algorithm.getThresholdPerStep())
    p = float(result.getProbabilityEstimate())
    # The last level is the event itself (threshold 0) when the failure domain was reached;
    # otherwise the run stopped at the minimum probability the budget allows.
    if not thresholds or thresholds[-1] > 0 or p == 0:
        return _unreached(evaluator, seen[0], method, p0, len(thresholds), thresholds)
    if len(thresholds) == 1:
        # Reached at the first level: that level is plain Monte Carlo (OpenTURNS then reports
        # a coefficient of variation of -1 when every sample failed): Wilson's interval.
        n, k = evaluator.episodes, seen[0]
        interval = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        return Estimate(probability=k / n, ci=(float(interval.low), float(interval.high)),
                        cov=math.sqrt((1 - k / n) / k) if k else None, episodes=n,
                        failures_seen=k,
                        method=f"{method} (reached at the first level: plain Monte Carlo)",
                        levels=thresholds)
    cov = float(result.getCoefficientOfVariation())
    # The estimator is a product of level fractions: its error is closer to log-normal than
    # normal, and a log-normal interval stays positive.
    spread = math.exp(Z95 * math.sqrt(math.log1p(cov**2)))
    return Estimate(probability=p, ci=(p / spread, p * spread), cov=cov,
                    episodes=evaluator.episodes, failures_seen=seen[0], method=method,
                    levels=thresholds)


def _unreached(evaluator, failures, method, p0, levels, thresholds=()) -> Estimate:
    bound = p0 ** levels
    return Estimate(probability=bound, ci=(0.0, bound), cov=None, episodes=evaluator.episodes,
                    failures_seen=failures, method=method, reached=False, levels=thresholds)
