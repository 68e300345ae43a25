"""The probability of a rare failure, with its 95 % interval: cross-entropy importance sampling
in the failure's subspace (the default, harness/search/importance.py), subset sampling
(OpenTURNS' SubsetSampling, Au and Beck 2001) or plain Monte Carlo, on the same path, the
episodes run in batches by the campaign executors.

Subset sampling writes P(g < 0) as a product of conditional probabilities of nested levels
g < c_1 < ... (each ~p0 = 0.1, the levels chosen as quantiles of g), the samples of each level
grown by component-wise Metropolis chains from the previous level's failures: ~5 levels of N
episodes for P ~ 1e-5, where plain Monte Carlo needs ~4 / P for a 10 % interval. It makes no
assumption about the failure region's shape, which is why it is the fallback when the
gradients of g share no low-dimensional subspace; its price is the chains' correlation:
its relative error's sd is ~5 times importance sampling's on the exact open-loop ring, and
its interval is the conservative one of _subset_cov. The coverage of both methods' intervals,
per budget and radius, is measured by benchmarks/estimate_coverage.py; a budget below
least_budget is refused, since below it the intervals were measured not to hold.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
from dataclasses import dataclass, replace

import numpy as np

from harness import stats
from harness.errors import EstimateError
from harness.search.importance import NoSubspace, subspace_estimate
from harness.search.points import BudgetExhausted, Evaluator

METHODS = ("ce", "subset", "mc")
# `estimate`'s defaults (--budget, --method), and a suite's probability check's.
DEFAULT_METHOD = "ce"
DEFAULT_BUDGET = 10_000
CONDITIONAL_PROBABILITY = 0.1  # p0 of each subset level (see the module doc)
PROPOSAL_RANGE = 2.0  # of the Metropolis proposal, standard deviations
LEVELS = 5  # levels the default budget is split into: P down to p0^5 = 1e-5
CE_LEVELS = 10  # cross entropy's first level and each adaptation: budget / CE_LEVELS
# Episodes a level holds at least (`estimate --level-size`, subset sampling's and cross
# entropy's): below it a level's statistics are too few for its interval. Measured on the
# exact ring at R = 25 m (benchmarks/estimate_coverage.py, 100 repetitions): subset levels of
# 100 covered 87 % and were biased by -51 % (median), levels of 200 covered 98 %; a level of
# 10 gave an interval of zero width that missed the truth.
MIN_LEVEL = 200
# Cross entropy's subspace is told from none by more gradients than its dimension (see
# harness.search.importance): it needs this many within its share of the budget, so that a
# subspace of up to 3 directions is seen. Below it (1 000 episodes on the exact ring: two
# gradients) it fell back to subset sampling on short levels: biased by -52 %, covering 92 %.
CE_GRADIENTS = 4
# With model gradients no episode goes to the subspace, yet small budgets' intervals were too
# narrow in the deep tail (benchmarks/estimate_coverage.py ce-model, the exact ring, 100
# repetitions a cell: 85 % covered at 1 000 episodes beyond 40 m, 89 % at 800; 90-97 % from
# 1 360 at 20 to 40 m): the same least budget as finite differences', measured, not derived.
CE_MODEL_LEAST = 1360
MC_BATCH = 1000  # Monte Carlo episodes per batch handed to the executor
BLOCK = 200  # subset sampling's episodes per batch (see _subset)
Z95 = 1.959963984540054


@dataclass(frozen=True)
class FailureProbability:
    """A probability of failure.

    Attributes:
      probability: the estimate (0 when no failure was seen by Monte Carlo).
      ci: its 95 % interval (low, high).
      cov: coefficient of variation of the estimate (None when no failure was seen).
      episodes, failures_seen: episodes run and how many failed.
      method: what estimated it; reached: False when the budget ran out before the failure
        domain was reached (then probability is an upper bound, ci (0, it)).
      levels: each level's threshold of g (subset sampling, cross entropy), else ().
    """

    probability: float
    ci: tuple[float, float]
    cov: float | None
    episodes: int
    failures_seen: int
    method: str
    reached: bool = True
    levels: tuple[float, ...] = ()


def least_budget(method: str, directions: int, gradient: str = "fd") -> tuple[int, str]:
    """(the budget below which `method` gives no trustworthy interval, why): two subset
    levels; cross entropy's CE_GRADIENTS gradients of `directions` episodes within its share of
    the budget, or with model gradients (no episode) two levels; plain Monte Carlo none
    (Wilson's interval holds at any n)."""
    from harness.search.importance import GRADIENT_SHARE

    if method == "ce" and gradient == "model":
        return CE_MODEL_LEAST, ("with model gradients, the least budget whose intervals were "
                                "measured to cover")
    if method == "ce":
        least = max(2 * MIN_LEVEL, math.ceil(CE_GRADIENTS * directions / GRADIENT_SHARE))
        return least, (f"{CE_GRADIENTS} gradients of g, {directions} episodes each, within "
                       f"{GRADIENT_SHARE:.0%} of the budget")
    if method == "subset":
        return 2 * MIN_LEVEL, f"two levels of {MIN_LEVEL} episodes"
    return 1, "one episode"


def estimate(evaluator: Evaluator, *, method: str = DEFAULT_METHOD, seed: int = 0,
             level_size: int | None = None, gradient: str = "fd") -> FailureProbability:
    """P(failure) within the evaluator's budget.

    Args:
      method: "ce", "subset" or "mc".
      gradient: how cross entropy finds its subspace: "model" (model passes, no episode;
        the caller has checked that they apply) or "fd" (finite differences).
      seed: seeds numpy's generator (ce, mc) or OpenTURNS' (subset): the same seed, the same
        estimate, on any number of workers.
      level_size: episodes per subset level (default budget / LEVELS) or per cross-entropy
        level (default budget / CE_LEVELS).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    from harness.search.falsify import search_basis

    least, why = least_budget(method, search_basis(evaluator).shape[1], gradient)
    if evaluator.budget < least:
        raise ValueError(f"budget {evaluator.budget} is too small for a trustworthy interval "
                         f"by {method}: {least} at least ({why})")
    if method == "mc":
        return _monte_carlo(evaluator, seed)
    if method == "ce":
        # Budget / CE_LEVELS, but at least 300 where the budget holds 5 levels of it (and
        # MIN_LEVEL always): a level
        # of 150 leaves 15 points to fit a density to, and its intervals cover less (measured
        # on the exact case at R = 20, 1 500 episodes, 100 seeds: 86 % against 93 % at 300).
        default = max(MIN_LEVEL, min(300, evaluator.budget // 5),
                      evaluator.budget // CE_LEVELS)
        return _cross_entropy(evaluator, seed, level_size or default, gradient)
    return _subset(evaluator, seed, level_size or max(MIN_LEVEL, evaluator.budget // LEVELS))


def _cross_entropy(evaluator: Evaluator, seed: int, level_size: int,
                   gradient: str = "fd") -> FailureProbability:
    margins, seen = _counting(evaluator)
    try:
        sampled = subspace_estimate(evaluator, margins, seed, level_size, gradient=gradient)
    except NoSubspace as why:
        left, reason = evaluator.left, str(why)
        if left < 2 * MIN_LEVEL:
            raise ValueError(f"budget {evaluator.budget} is too small for cross-entropy "
                             f"sampling ({reason}), and the {left} episodes left for subset "
                             f"sampling are fewer than two levels of {MIN_LEVEL}; raise "
                             f"it") from None
        found = _subset(evaluator, seed, max(MIN_LEVEL, left // LEVELS))
        return replace(found, failures_seen=found.failures_seen + seen[0],
                       method=f"{found.method}, after cross entropy found {reason}")
    p, cov, thresholds = sampled.probability, sampled.cov, sampled.thresholds
    method = (f"cross-entropy importance sampling in the failure's {sampled.dimension}-"
              f"dimensional subspace, {level_size} episodes a level, {len(thresholds)} levels")
    if sampled.first_level:
        found = _wilson(evaluator.episodes, seen[0])
        return replace(found, method=f"plain Monte Carlo, {found.episodes} episodes (a tenth "
                                     f"of cross entropy's first level already failed: not a "
                                     f"rare event)", levels=thresholds)
    if not sampled.reached:
        high = p * _spread(cov) if cov is not None else 1.0
        return FailureProbability(probability=min(1.0, high), ci=(0.0, min(1.0, high)), cov=None,
                                  episodes=evaluator.episodes, failures_seen=seen[0], method=method,
                                  reached=False, levels=thresholds)
    return FailureProbability(probability=p, ci=(p / _spread(cov), p * _spread(cov)), cov=cov,
                              episodes=evaluator.episodes, failures_seen=seen[0], method=method,
                              levels=thresholds)


def _spread(cov: float) -> float:
    """The factor of a log-normal 95 % interval with this coefficient of variation: the
    estimators here are products or weighted means of positive terms, closer to log-normal
    than normal, and a log-normal interval stays positive."""
    return math.exp(Z95 * math.sqrt(math.log1p(cov**2)))


def _wilson(n: int, k: int) -> FailureProbability:
    """k failures in n plain Monte Carlo episodes: k / n with Wilson's 95 % interval."""
    found = stats.rate(k, n)
    return FailureProbability(probability=found.value, ci=found.ci,
                              cov=math.sqrt((1 - k / n) / k) if k else None, episodes=n,
                              failures_seen=k, method="plain Monte Carlo")


def _counting(evaluator: Evaluator):
    seen = [0]

    def margins(Y: np.ndarray) -> np.ndarray:
        g = evaluator.margins(Y)
        seen[0] += int(sum(evaluator.failure.fails(v) for v in g))
        return g

    return margins, seen


def _monte_carlo(evaluator: Evaluator, seed: int) -> FailureProbability:
    rng = np.random.default_rng(seed)
    margins, seen = _counting(evaluator)
    n = 0
    while evaluator.left > 0:
        batch = min(MC_BATCH, evaluator.left)
        margins(rng.standard_normal((batch, evaluator.space.size)))
        n += batch
    return replace(_wilson(n, seen[0]), episodes=evaluator.episodes,
                   method=f"plain Monte Carlo, {n} episodes")


def _subset(evaluator: Evaluator, seed: int, level_size: int) -> FailureProbability:
    """Subset sampling on the budget left (failures_seen counts its own episodes' failures)."""
    import openturns as ot

    margins, seen = _counting(evaluator)
    start = evaluator.episodes
    dimension = evaluator.space.size

    raised: list[BaseException] = []

    inside = [False]  # in our batch (Python frames), where an interrupt may be raised

    def batch(X):
        inside[0] = True
        try:
            _interrupt.reclaim()
            _interrupt.check()
            return np.asarray(margins(np.asarray(X)))[:, None]
        except BaseException as error:
            # OpenTURNS turns an Exception into a RuntimeError with its trace; ours is kept
            # and raised again once OpenTURNS has returned (an interrupt too: see _Interrupt).
            raised.append(error)
            raise RuntimeError("stopped by the harness") from None
        finally:
            inside[0] = False

    function = ot.PythonFunction(dimension, 1, func_sample=batch)
    output = ot.CompositeRandomVector(function, ot.RandomVector(ot.Normal(dimension)))
    strict = evaluator.failure.strict
    event = ot.ThresholdEvent(output, ot.Less() if strict else ot.LessOrEqual(), 0.0)
    # Levels the budget allows: OpenTURNS runs level_size episodes at each (the first draws
    # them, the later ones move every chain one Metropolis step).
    p0 = CONDITIONAL_PROBABILITY
    # At most 300 levels: p0^levels stays a positive double (OpenTURNS refuses 0).
    levels = min(evaluator.left // level_size, 300)
    if levels < 2:
        raise ValueError(f"budget {evaluator.left} holds less than two subset levels of "
                         f"{level_size} episodes; raise the budget or lower the level size")
    ot.RandomGenerator.SetSeed(seed)
    algorithm = ot.SubsetSampling(event, PROPOSAL_RANGE, p0)
    # Batches of BLOCK episodes for the executors. Not the whole level in one block: with a
    # block of N, OpenTURNS' chains mix far worse (measured on the exact case: relative error
    # sd 1.06 against 0.26 for any block of 1 to 200, which all give the same estimate).
    block = max(d for d in range(1, min(BLOCK, level_size) + 1) if level_size % d == 0)
    algorithm.setBlockSize(block)
    algorithm.setMaximumOuterSampling(level_size // block)
    algorithm.setMinimumProbability(p0 ** levels)
    method = (f"subset sampling (OpenTURNS), {level_size} episodes a level, p0 = {p0:g}")
    # Stopped by the budget or the minimum probability, or finished: the levels completed
    # are the algorithm's per-step figures either way.
    _completed(algorithm, inside, raised, evaluator)
    thresholds = tuple(float(t) for t in algorithm.getThresholdPerStep())
    if not thresholds:  # not even the first level finished: nothing is known of P
        return _unreached(evaluator, seen[0], method, 1.0)
    if len(thresholds) == 1 and thresholds[0] <= 0:
        # Reached at the first level: that level is plain Monte Carlo (OpenTURNS then reports
        # a coefficient of variation of -1 when every sample failed): Wilson's interval.
        found = _wilson(evaluator.episodes - start, seen[0])
        if not seen[0]:  # g held at 0 by a strict failure: no failure, Wilson's bound on P
            return _unreached(evaluator, 0, method, found.ci[1], thresholds)
        return replace(found, episodes=evaluator.episodes, failures_seen=seen[0],
                       method=f"{method} (reached at the first level: plain Monte Carlo)",
                       levels=thresholds)
    p = float(algorithm.getProbabilityEstimatePerStep()[-1])  # P(g <= the last threshold)
    cov = _subset_cov(algorithm, level_size)
    spread = _spread(cov)
    # The last level is the event itself (threshold 0) when the failure domain was reached;
    # otherwise P(failure) <= P(g <= the last threshold), and the upper end of that
    # estimate's interval is the bound stated. (Not p0 to the levels run: that is the
    # estimate, and the truth lies above it about half the time.)
    if thresholds[-1] > 0 or p == 0:
        return _unreached(evaluator, seen[0], method, min(1.0, p * spread) if p else 1.0,
                          thresholds)
    return FailureProbability(probability=p, ci=(p / spread, p * spread), cov=cov,
                              episodes=evaluator.episodes, failures_seen=seen[0], method=method,
                              levels=thresholds)


def _subset_cov(algorithm, level_size: int) -> float:
    """The coefficient of variation of subset sampling's estimate, from its levels' own.

    OpenTURNS' getCoefficientOfVariationPerStep is cumulative, sqrt(sum delta_i^2) over the
    levels after the first, each delta_i with its chains' correlation factor gamma_i (Au and
    Beck 2001): the first level (plain Monte Carlo, delta_1^2 = (1 - p0) / (N p0))
    is left out, and the levels are taken as independent. They are not: each level's seeds
    are the previous one's failures, and the correlation is positive. So each delta_i is
    recovered from the cumulative figures and they are added, the bound for fully
    correlated levels, delta^2 <= sum_ij delta_i delta_j (Au and Beck 2001). Measured on
    the exact open-loop ring (100 repetitions each, benchmarks/estimate_coverage.py):
    OpenTURNS' figure covered 81-90 % at budgets 2 000-3 000; this one 98-100 % from 1 000 to
    10 000."""
    cumulative = [float(c) for c in algorithm.getCoefficientOfVariationPerStep()]
    p0 = CONDITIONAL_PROBABILITY
    first = math.sqrt((1 - p0) / (level_size * p0))
    later = [math.sqrt(max(b * b - a * a, 0.0)) for a, b in zip(cumulative[:-1], cumulative[1:],
                                                            strict=True)]
    return first + sum(later)


def _completed(algorithm, inside: list[bool], raised: list, evaluator: Evaluator) -> bool:
    """Run OpenTURNS' algorithm: True when it finished, False when it stopped at the budget
    or at the minimum probability (all the levels the budget holds).

    Raises:
      what our batches raised (a metric an episode does not report, a controller's error, an
        interrupt), as is; EstimateError: OpenTURNS refused anything else.
    """
    try:
        with _interrupt.deferred(inside):
            algorithm.run()
    except BudgetExhausted:
        return False
    except (RuntimeError, TypeError) as error:
        if raised:
            if isinstance(raised[0], BudgetExhausted):
                return False
            raise raised[0] from None
        # OpenTURNS stops below the minimum probability by raising.
        if "too small" in str(error):
            return False
        # Anything else is OpenTURNS refusing what the margins made of its levels (ties: a
        # margin held at one value in most episodes leaves a level's variance negative): no
        # estimate, said in one line; the rows run so far stay in the dataset.
        raise EstimateError(f"subset sampling failed after {evaluator.episodes} episodes: "
                            f"OpenTURNS: {_first_line(error)} (a margin with many equal "
                            f"values, such as a requirement's minimum held at t = 0, defeats "
                            f"its levels; try --method mc)") from None
    return True


class _Interrupt:
    """Ctrl-C while OpenTURNS runs: raised at once inside our batch callback (Python frames,
    caught there and passed on as above), else held until the next batch starts or OpenTURNS
    returns."""

    def __init__(self):
        self.pending = False
        self.inside: list[bool] = [False]

    def check(self) -> None:
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt

    def _handler(self, signum, frame) -> None:
        if self.inside[0]:
            raise KeyboardInterrupt
        self.pending = True

    def reclaim(self) -> None:
        """Ours again: OpenTURNS' PythonFunction installs its own SIGINT handler around each
        call, which throws a C++ InterruptionException that nothing catches (the process
        aborts). Python's handler, set here, makes it an exception of our frames."""
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, self._handler)

    @contextlib.contextmanager
    def deferred(self, inside: list[bool]):
        if threading.current_thread() is not threading.main_thread():
            yield  # signals reach the main thread only
            return
        self.inside, self.pending = inside, False
        previous = signal.signal(signal.SIGINT, self._handler)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)
        if self.pending:  # arrived after the last batch
            raise KeyboardInterrupt


_interrupt = _Interrupt()


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


def _unreached(evaluator, failures, method, bound, thresholds=()) -> FailureProbability:
    return FailureProbability(probability=bound, ci=(0.0, bound), cov=None,
                              episodes=evaluator.episodes, failures_seen=failures, method=method,
                              reached=False, levels=thresholds)
