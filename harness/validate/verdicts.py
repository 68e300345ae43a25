"""Judging: rows + check -> Verdict, a pure function (no episode runs here).

A check's statistic comes with its 95 % confidence interval from harness.stats, and the verdict
is a function of that interval and the threshold: PASS when the whole interval is on the good
side, FAIL when it is wholly on the bad side, INCONCLUSIVE otherwise. A hard check FAILs on a
single episode beyond the threshold, and every check FAILs on a broken episode (harness.stats.
broken): such an episode has no value to average away.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from harness import stats
from harness.requirements import column as requirement_column
from harness.scenarios import Configuration
from harness.sequential import FAIL, INCONCLUSIVE, PASS, Status, holds
from harness.stats import WORST
from harness.validate.check import Check


@dataclass(frozen=True)
class Verdict:
    """A check judged.

    Attributes:
      check: what was claimed.
      controller: the controller the check ran (after the one under test is named).
      status: PASS, FAIL or INCONCLUSIVE (harness.sequential.Status).
      value: the statistic (None when there is nothing to compute it from).
      ci: its 95 % interval, or None (hard checks judge every episode instead).
      n: episodes judged.
      reason: one line saying why, with the numbers.
      worst: the seeds that broke it or came closest: {seed, value, why, command}.
      seeds_hint: for INCONCLUSIVE, about how many seeds would likely decide it (None when
        more seeds would not: the statistic sits on the threshold).
      stopped: why it stopped: "decided" or "ceiling" (sequential), "seeds" (hard checks, a
        mean without bounds, and every check under --fixed).
      decided_at: sequential: the episode count at which the verdict was first reached.
      max_seeds: sequential: the ceiling.
      interval: "CI" (fixed-n, harness.stats) or "CS" (an anytime-valid confidence sequence).
      estimate: a probability check's estimate (harness.validate.probability): method,
        episodes, failures_seen, reached, probability, upper_bound, cov, seed, budget_hint;
        else None.
    """

    check: Check
    controller: str
    status: Status
    value: float | None
    ci: tuple[float, float] | None
    n: int
    reason: str
    worst: tuple[dict, ...] = ()
    seeds_hint: int | None = None
    stopped: str = "seeds"
    decided_at: int | None = None
    max_seeds: int | None = None
    interval: str = "CI"
    estimate: dict | None = None

    @property
    def margin(self) -> float | None:
        """How far the evidence lies on the good side of the threshold, in the metric's units:
        of an interval its far end (for `<= t`: t - high, for `>= t`: low - t), of a hard
        check its worst episode. So an interval check PASSes exactly when its margin is >= 0
        (> 0 for `<` and `>`), and the margin is < 0 by how much more it would need. None
        where there is nothing to measure (episodes that raised or diverged, no value, no
        interval): nothing shows the claim holds."""
        if self.check.is_probability:  # P < t: t minus the interval's upper end
            return None if self.ci is None else float(self.check.threshold - self.ci[1])
        if self.value is None:
            return None
        if self.check.is_hard:
            low = high = self.value
        elif self.ci is None:
            return None
        else:
            low, high = self.ci
        if self.check.comparator in ("<", "<="):
            return float(self.check.threshold - high)
        return float(low - self.check.threshold)

    @property
    def normalised_margin(self) -> float | None:
        """margin / |threshold| (margin itself where the threshold is 0): comparable across
        checks in different units, as a tuner's least margin over a suite compares them."""
        if self.check.is_probability:
            return probability_margin(self.check.threshold, self.ci)
        margin = self.margin
        if margin is None:
            return None
        return margin / abs(self.check.threshold) if self.check.threshold != 0 else margin

    def to_dict(self) -> dict:
        check = dataclasses.asdict(self.check)
        check["overrides"] = list(check["overrides"])
        return {**check, "controller": self.controller, "verdict": self.status,
                "value": self.value, "ci": None if self.ci is None else list(self.ci),
                "n": self.n, "reason": self.reason, "worst": list(self.worst),
                "seeds_hint": self.seeds_hint, "episodes": self.n, "stopped": self.stopped,
                "decided_at": self.decided_at, "max_seeds": self.max_seeds,
                "interval": self.interval, "margin": self.margin,
                "normalised_margin": self.normalised_margin, "estimate": self.estimate}


def probability_margin(threshold: float, ci: tuple[float, float] | None) -> float | None:
    """A probability check's normalised margin: ln(threshold / the interval's upper end).

    Positive exactly when the check PASSes (upper end below the threshold), as every margin.
    Why the logarithm and not (t - high) / t, the other checks' normalisation: a probability
    lives on a log scale (estimate's interval is log-normal, p / s .. p s), and (t - high) / t
    is capped at 1 however far below the threshold P is, while one decade above the threshold
    would count -9 and two decades -99, swamping every other check in a tuner's least margin
    and its violation. ln(t / high) is +-ln 10 a decade either way, and near the threshold,
    where a least margin decides, it is (t - high) / t to first order: 1 - x = -ln x + O((1 -
    x)^2), so it compares with the other checks' normalised margins where it matters. Natural
    log, not log10, for that first-order agreement (log10 would be 2.3 times smaller there).
    None without an interval (the estimate failed); +inf for an upper end of 0."""
    if ci is None:
        return None
    high = ci[1]
    return math.inf if high <= 0 else math.log(threshold / high)


def judge_interval(value: float | None, ci: tuple[float, float] | None, comparator: str,
                   threshold: float) -> Status:
    """PASS when the whole interval satisfies `comparator threshold`, FAIL when none of it
    does, INCONCLUSIVE otherwise (and when there is no interval)."""
    if value is None or ci is None:
        return INCONCLUSIVE
    low, high = ci
    if holds(low, comparator, threshold) and holds(high, comparator, threshold):
        return PASS
    if not holds(low, comparator, threshold) and not holds(high, comparator, threshold):
        return FAIL
    return INCONCLUSIVE


def seeds_to_decide(n: int, value: float, ci: tuple[float, float], threshold: float) -> int | None:
    """Seeds at which the interval would likely clear the threshold: its reach toward the
    threshold shrinks as 1 / sqrt(n), so it clears |value - threshold| at n (reach / gap)^2."""
    gap = abs(value - threshold)
    # The half of the interval that reaches across the threshold: bootstrap intervals of a
    # skewed statistic are not symmetric.
    half = ci[1] - value if threshold > value else value - ci[0]
    if gap == 0 or not math.isfinite(half):
        return None
    return max(n + 1, math.ceil(n * (half / gap) ** 2 * 1.1))


def _rows(table: pa.Table, configuration: Configuration, seeds: range) -> pa.Table:
    mask = pc.and_(pc.equal(table.column("config_hash"), configuration.config_hash),
                   pc.and_(pc.greater_equal(table.column("seed"), seeds.start),
                           pc.less_equal(table.column("seed"), seeds[-1])))
    return table.filter(mask).sort_by("seed")


def wall_seconds(table: pa.Table | None, configuration: Configuration | None,
                 seeds: range) -> float:
    """The wall time of the configuration's episodes among `seeds`: their rows' wall_s summed
    (an episode that raised has none; a resumed row keeps the time of the run that wrote it)."""
    if (table is None or configuration is None or not len(seeds)
            or "wall_s" not in table.column_names):
        return 0.0
    return float(pc.sum(_rows(table, configuration, seeds).column("wall_s")).as_py() or 0.0)


def nonconforming_seeds(table: pa.Table, configuration: Configuration, seeds: range) -> list[int]:
    """The seeds among `seeds` whose plant was not its planning model where the scenario says
    it is (harness.stats.not_conforming)."""
    rows = _rows(table, configuration, seeds)
    return [s for s, bad in zip(rows.column("seed").to_pylist(), stats.not_conforming(rows),
                                strict=True) if bad]


def judge(check: Check, table: pa.Table, configuration: Configuration, seeds: range,
          against: Configuration | None = None) -> Verdict:
    """The verdict of one check on the campaign rows (a function of rows and check only)."""
    rows = _rows(table, configuration, seeds)
    controller = configuration.scenario.controller
    command = configuration.replay_command
    broken = broken_seeds(check, rows)
    if against is not None:
        broken += [(s, f"{against.scenario.controller}: {why}")
                   for s, why in broken_seeds(check, _rows(table, against, seeds))]
    if broken:
        worst = tuple({"seed": s, "value": None, "why": why, "command": command(s)}
                      for s, why in broken[:WORST])
        return Verdict(check, controller, FAIL, None, None, rows.num_rows,
                       f"{len(broken)} episode(s) raised or diverged (first: seed "
                       f"{broken[0][0]}, {broken[0][1]})", worst)
    values = metric_values(check, rows)
    seed_list = rows.column("seed").to_pylist()
    if check.statistic == "paired":
        other = metric_values(check, _rows(table, against, seeds))
        values = values - other
    n = int(np.count_nonzero(np.isfinite(values)))
    if n == 0:
        return Verdict(check, controller, INCONCLUSIVE, None, None, 0,
                       f"no episode reported {check.metric}")
    bad_first = check.comparator in ("<", "<=")  # large values are the bad ones
    order = np.argsort(-values if bad_first else values, kind="stable")
    if check.is_hard:
        beyond = [i for i in order if not holds(values[i], check.comparator, check.threshold)]
        worst_value = float(values[order[0]])
        if beyond:
            worst = tuple({"seed": seed_list[i], "value": float(values[i]),
                           "why": f"{check.metric} {values[i]:.4g}",
                           "command": command(seed_list[i])} for i in beyond[:WORST])
            return Verdict(check, controller, FAIL, worst_value, None, n,
                           f"{len(beyond)} of {n} episodes have {check.metric} "
                           f"{'above' if bad_first else 'below'} {check.threshold:g} (worst "
                           f"{worst_value:.4g}, seed {seed_list[order[0]]})", worst)
        return Verdict(check, controller, PASS, worst_value, None, n,
                       f"every one of {n} episodes has {check.metric} {check.comparator} "
                       f"{check.threshold:g} (worst {worst_value:.4g})")
    estimate = _estimate(check, values)
    verdict = judge_interval(estimate.value, estimate.ci, check.comparator, check.threshold)
    worst = tuple({"seed": seed_list[i], "value": float(values[i]),
                   "why": f"{'difference' if against is not None else check.metric} "
                          f"{values[i]:.4g}", "command": command(seed_list[i])}
                  for i in order[:WORST]) if verdict != PASS else ()
    hint = None
    if verdict == INCONCLUSIVE and estimate.ci is not None:
        hint = seeds_to_decide(n, estimate.value, estimate.ci, check.threshold)
    ci_text = ("no interval" if estimate.ci is None else
               f"95 % CI [{estimate.ci[0]:.4g}, {estimate.ci[1]:.4g}]")
    reason = (f"{check.statistic} {estimate.value:.4g} ({ci_text}) against "
              f"{check.comparator} {check.threshold:g} over {n} seeds")
    if hint is not None:
        reason += f"; ~{hint} seeds would likely decide it"
    return Verdict(check, controller, verdict, estimate.value, estimate.ci, n, reason, worst,
                   hint)


def broken_seeds(check: Check, rows: pa.Table) -> list[tuple[int, str]]:
    """(seed, why) of the episodes that have no value for the check: those that raised or
    diverged (harness.stats.broken_seeds), and for a requirement those whose robustness is
    undefined (null: the formula divides by zero, takes the root of a negative...). Such an
    episode satisfies nothing and has no value to average away: the check FAILs on it."""
    broken = stats.broken_seeds(rows)
    if check.requirement is None or rows.num_rows == 0:
        return broken
    named = {seed for seed, _ in broken}
    values = metric_values(check, rows)
    broken += [(seed, f"requirement {check.requirement} undefined (no finite robustness)")
               for seed, value in zip(rows.column("seed").to_pylist(), values, strict=True)
               if not np.isfinite(value) and seed not in named]
    return broken


def metric_values(check: Check, rows: pa.Table) -> np.ndarray:
    """The check's metric per row, as floats (null: NaN); a requirement's robustness is its
    column (harness.requirements.column)."""
    if check.requirement is None:
        return stats.column(rows, check.metric)
    return stats.column(rows, requirement_column(check.requirement))


def _estimate(check: Check, values: np.ndarray) -> stats.Statistic:
    values = values[np.isfinite(values)]
    if check.statistic in ("median", "paired"):
        return stats.median(values)
    if check.statistic == "p90":
        return stats.percentile(values, 90)
    if check.statistic == "p99":
        return stats.percentile(values, 99)
    if check.statistic == "mean":
        return stats.bootstrap(values, np.mean)
    # "rate": the share within the radius (a requirement: satisfied), Wilson's interval.
    if check.requirement is not None:
        return stats.rate(int(np.count_nonzero(values >= 0)), len(values))
    return stats.rate(int(np.count_nonzero(values <= check.radius)), len(values))
