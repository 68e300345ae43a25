"""Sequential verdicts: a check judged on the rows so far, by harness.sequential.judge.

A function of the rows, the check and the looks (the episode counts at which it was read):
None while undecided, a Verdict once its confidence sequence (CS) is wholly on one side of the
threshold, or INCONCLUSIVE at its ceiling. The CS covers at every n at once, so reading it
after every round and stopping at the first decision keeps its 95 %; episodes beyond the
decision (in flight, or run for another check) only narrow it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pyarrow as pa

from harness import sequential
from harness.scenarios import Configuration
from harness.validate.check import Check
from harness.validate.verdicts import (
    FAIL,
    INCONCLUSIVE,
    PASS,
    WORST,
    Verdict,
    _rows,
    broken_seeds,
    judge,
    metric_values,
)

# Below this gap (in units of the CS's half-width at the ceiling) more seeds are not worth a
# hint: the truth is near the threshold.
NEAR = 0.25


def rows_of(table: pa.Table, configuration: Configuration) -> int:
    """How many rows a configuration has in the table."""
    import pyarrow.compute as pc

    return int(pc.sum(pc.equal(table.column("config_hash"), configuration.config_hash)).as_py()
               or 0)


def limit(check: Check, ceiling: int) -> int:
    """Episodes the check may need: hard checks and unbounded means their seeds, the rest the
    ceiling."""
    if check.is_hard or (check.statistic == "mean" and check.bounds is None):
        return check.seeds
    return ceiling


def judge_sequential(check: Check, table: pa.Table, own: Configuration,
                     other: Configuration | None, *, first_seed: int, ceiling: int,
                     looks: list[int], final: bool = False) -> Verdict | None:
    """The check's verdict on every seed its configuration(s) have so far, or None to run on.

    Args:
      ceiling: max_seeds. looks: the episode counts at earlier round ends.
      final: no more episodes will come (its configurations are at their limit): decide now.
    """
    n = rows_of(table, own) if other is None else min(rows_of(table, own),
                                                      rows_of(table, other))
    span = range(first_seed, first_seed + n)
    if n == 0:
        return None
    own_rows = _rows(table, own, span)
    other_rows = _rows(table, other, span) if other is not None else None
    broken = broken_seeds(check, own_rows) + (
        broken_seeds(check, other_rows) if other_rows is not None else [])
    if broken or check.is_hard:  # the fixed-n judge names them (no interval to compute)
        fixed = judge(check, table, own, span, other)
        if broken:
            return _as(fixed, "decided", n, ceiling)
        call = sequential.judge("max", check.comparator, check.threshold,
                                _values(check, own_rows, other_rows),
                                max_seeds=check.seeds, seeds=check.seeds)
        if call.status is None and not final:
            return None
        # PASS is only ever at its seeds: "seeds", as for fixed-n; a FAIL is decided.
        return _as(fixed, "decided" if call.status == FAIL else "seeds", n, ceiling,
                   call.decided_at)
    if check.statistic == "mean" and check.bounds is None:
        if n < check.seeds and not final:
            return None
        verdict = judge(check, table, own, range(first_seed, first_seed + min(n, check.seeds)),
                        other)
        return dataclasses.replace(verdict, reason=f"{verdict.reason}; fixed-n (no bounds: no "
                                   f"confidence sequence for a mean)", max_seeds=ceiling)
    return _by_sequence(check, own, own_rows.column("seed").to_pylist(),
                        _values(check, own_rows, other_rows), ceiling=ceiling,
                        looks=looks, final=final, paired=other is not None)


def _values(check: Check, own_rows: pa.Table, other_rows: pa.Table | None) -> np.ndarray:
    """The check's values on its rows (own minus the other configuration's, paired)."""
    values = metric_values(check, own_rows)
    if other_rows is not None:
        values = values - metric_values(check, other_rows)
    return values


def _as(verdict: Verdict, stopped: str, n: int, ceiling: int,
        decided_at: int | None = None) -> Verdict:
    return dataclasses.replace(verdict, stopped=stopped, max_seeds=ceiling,
                               decided_at=decided_at if decided_at is not None else n)


def _by_sequence(check: Check, own: Configuration, seeds: list[int], values: np.ndarray, *,
                 ceiling: int, looks: list[int], final: bool, paired: bool) -> Verdict | None:
    finite = values[np.isfinite(values)]
    statistic, radius, judged = check.statistic, check.radius, values
    if statistic == "rate" and check.requirement is not None:
        judged, radius = -values, 0.0  # satisfied: robustness >= 0, i.e. -robustness <= 0
    base = Verdict(check, own.scenario.controller, INCONCLUSIVE, None, None, len(finite), "",
                   interval="CS", max_seeds=ceiling)
    if statistic == "mean":
        outside = finite[(finite < check.bounds[0]) | (finite > check.bounds[1])]
        if outside.size:
            return dataclasses.replace(
                base, status=FAIL, stopped="decided", decided_at=len(finite),
                reason=f"{check.metric} {outside[0]:.4g} is outside the declared bounds "
                       f"[{check.bounds[0]:g}, {check.bounds[1]:g}]: the mean's confidence "
                       f"sequence needs them")
    if len(finite) == 0:
        return dataclasses.replace(base, stopped="ceiling", reason=f"no episode reported "
                                   f"{check.metric}") if final else None
    call = sequential.judge(statistic, check.comparator, check.threshold, judged,
                            max_seeds=len(finite) if final else ceiling, looks=looks,
                            radius=radius, bounds=check.bounds)
    if call.status is None:
        return None
    low, high = call.interval
    value = point(check, finite)
    hint = None
    reason = (f"{statistic} {value:.4g} (95 % CS [{low:.4g}, {high:.4g}]) against "
              f"{check.comparator} {check.threshold:g} over {call.n} seeds")
    if call.stopped == sequential.CEILING:
        hint = seeds_hint(call.n, value, (low, high), check.threshold)
        reason += (f"; at the ceiling (max_seeds {ceiling}): " +
                   (f"~{hint} seeds would likely decide it" if hint is not None
                    else "the truth is near the threshold"))
    else:
        reason += f"; decided at {call.decided_at} seeds"
    worst = ()
    if call.status != PASS:
        order = np.argsort(-values if check.comparator in ("<", "<=") else values,
                           kind="stable")
        order = [i for i in order if np.isfinite(values[i])][:WORST]
        what = "difference" if paired else check.metric
        worst = tuple({"seed": seeds[i], "value": float(values[i]),
                       "why": f"{what} {values[i]:.4g}", "command": own.replay_command(seeds[i])}
                      for i in order)
    return dataclasses.replace(base, status=call.status, value=value, ci=(low, high),
                               n=call.n, reason=reason, worst=worst, seeds_hint=hint,
                               stopped=call.stopped, decided_at=call.decided_at)


def point(check: Check, values: np.ndarray) -> float:
    """The statistic itself, as harness.stats computes it under --fixed."""
    if check.statistic in ("median", "paired"):
        return float(np.median(values))
    if check.statistic in ("p90", "p99"):
        return float(np.percentile(values, 90 if check.statistic == "p90" else 99))
    if check.statistic == "mean":
        return float(np.mean(values))
    if check.requirement is not None:
        return float(np.mean(values >= 0))
    return float(np.mean(values <= check.radius))


def seeds_hint(n: int, value: float, interval: tuple[float, float],
               threshold: float) -> int | None:
    """Seeds at which the CS would likely clear the threshold: its half-width w_n shrinks as
    sqrt(log n / n), so it clears the gap |value - threshold| where w_n < gap; None when the
    gap is within a quarter of w_n (the truth is near the threshold) or w_n is not finite."""
    half = interval[1] - value if threshold > value else value - interval[0]
    gap = abs(value - threshold)
    if not math.isfinite(half) or gap <= NEAR * half:
        return None
    scale = half / math.sqrt(math.log(n) / n)
    m = n + 1
    while scale * math.sqrt(math.log(m) / m) >= gap:
        m = math.ceil(m * 1.1)
    return m


__all__ = ["INCONCLUSIVE", "judge_sequential", "limit", "rows_of", "seeds_hint"]
