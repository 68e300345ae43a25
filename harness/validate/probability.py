"""Probability checks: `statistic = "probability"`, the claim P(fails) < threshold, judged on
`estimate`'s 95 % interval (harness.search.estimate) instead of a campaign's rows.

PASS when the interval's upper end is below the threshold, FAIL when its lower end is above it,
INCONCLUSIVE otherwise, with what the budget would need. When the levels the budget holds do
not reach the failure domain, estimate states a bound P < b (interval (0, b)): PASS when b is
below the threshold, else INCONCLUSIVE. The same in sequential and --fixed mode: estimate is
not a statistic of seeds, so neither the rounds nor --seeds apply; its random stream is seeded
by the suite's first_seed (a tuner's held-out check, on fresh seeds, is a fresh estimate).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from harness import scenarios
from harness.campaign import MAX_EPISODES
from harness.errors import ControllerError, EstimateError, SuiteError
from harness.requirements import requirement_of
from harness.scenarios import Configuration
from harness.seeds import count_problem
from harness.sequential import FAIL, INCONCLUSIVE, PASS
from harness.validate.check import (
    PROBABILITY,
    UNDER_TEST,
    Check,
    _finite_number,
    _short,
    overrides_and_sim,
    resolved,
)
from harness.validate.verdicts import Verdict

STOPPED = "budget"  # a probability check's `stopped`: estimate spends its budget


def probability_check(label: str, entry: dict[str, Any], requirements) -> Check:
    """A `statistic = "probability"` table (its fields merged over [defaults]) as a Check,
    everything `estimate` would refuse refused now, before any episode.

    Raises:
      SuiteError: one line naming the check, the field and what is accepted.
    """
    from harness.search.estimate import DEFAULT_BUDGET, DEFAULT_METHOD, METHODS
    from harness.search.failure import FailureError, parse_fails
    from harness.validate.requirements import _requirement_formula

    for field in ("name", "scenario", "fails", "threshold"):
        if field not in entry:
            raise SuiteError(f"{label}: field {field!r} is missing (a probability check needs "
                             f"name, scenario, fails and threshold)")
    for field in ("name", "scenario", "fails"):
        if not isinstance(entry[field], str):
            raise SuiteError(f"{label}: field {field!r}: expected a string, got "
                             f"{_short(entry[field])}")
    if not entry["name"].strip():
        raise SuiteError(f"{label}: field 'name': a check needs a name (what it claims)")
    if entry["scenario"] not in scenarios.names():
        raise SuiteError(f"{label}: field 'scenario': unknown scenario {entry['scenario']!r}; "
                         f"known: {', '.join(scenarios.names())}")
    threshold = entry["threshold"]
    if not (_finite_number(threshold) and 0 < threshold < 1):
        raise SuiteError(f"{label}: field 'threshold': a probability check's threshold is a "
                         f"probability strictly between 0 and 1 (e.g. 1e-3), got "
                         f"{_short(threshold)}")
    method = entry.get("method", DEFAULT_METHOD)
    if method not in METHODS:
        raise SuiteError(f"{label}: field 'method': {_short(method)} is not one of "
                         f"{', '.join(METHODS)} (estimate's --method; default "
                         f"{DEFAULT_METHOD})")
    budget = entry.get("budget", DEFAULT_BUDGET)
    if count_problem(budget) is not None:
        raise SuiteError(f"{label}: field 'budget': expected an integer >= 1 (episodes), got "
                         f"{_short(budget)}")
    if budget > MAX_EPISODES:
        raise SuiteError(f"{label}: field 'budget': {budget} is over the limit of "
                         f"{MAX_EPISODES} episodes a search holds")
    overrides, sim = overrides_and_sim(label, entry)
    if "controller" in entry and not (isinstance(entry["controller"], str)
                                      and entry["controller"].strip()):
        raise SuiteError(f"{label}: field 'controller': expected a controller name or "
                         f"MODULE:FACTORY, got {_short(entry['controller'])}")
    fails = entry["fails"]
    name = requirement_of(fails)
    formula = None
    try:
        if name is not None:  # the suite's requirement or a shipped one, as a metric takes it
            formula = _requirement_formula(label, {**entry, "metric": fails}, requirements)
        failure = parse_fails(fails, () if name is None else (name,),
                              scenarios.get(entry["scenario"]).robot)
    except FailureError as error:
        raise SuiteError(f"{label}: field 'fails': {str(error).removeprefix('--fails ')}") \
            from None
    except SuiteError as error:  # _requirement_formula names the field it read: ours is fails
        raise SuiteError(str(error).replace("field 'metric'", "field 'fails'")) from None
    check = Check(name=entry["name"], scenario=entry["scenario"], metric=failure.metric,
                  statistic=PROBABILITY, comparator="<", threshold=float(threshold),
                  seeds=budget, overrides=tuple(overrides),
                  controller=str(entry.get("controller", UNDER_TEST)), sim=sim,
                  formula=formula, fails=fails, budget=budget, method=method)
    for configuration in resolved(label, check):
        problem = estimate_problem(check, configuration)
        if problem is not None:
            raise SuiteError(f"{label}: {problem}")
    return check


def estimate_problem(check: Check, configuration: Configuration) -> str | None:
    """What `estimate` would refuse of this check before any episode, or None: a scenario no
    random number moves, a budget below its method's least."""
    from harness.search.estimate import least_budget
    from harness.search.falsify import directions
    from harness.search.points import space, still_problem

    scenario = configuration.scenario
    problem = still_problem(scenario, check.scenario)
    if problem is not None:
        return problem
    least, why = least_budget(check.method, directions(space(scenario).layout).shape[1])
    if check.budget < least:
        return (f"field 'budget': {check.budget} is too small for a trustworthy interval by "
                f"method {check.method!r} on {check.scenario}: {least} at least ({why}), or "
                f"method \"mc\"")
    return None


@dataclass(frozen=True)
class Estimated:
    """One `estimate` run for the checks that ask it: found (a FailureProbability) or, when
    it gave none, the status and why; episodes run; nonconforming episodes; seed; elapsed_s."""

    found: object | None
    episodes: int
    nonconforming: int = 0
    seed: int = 0
    elapsed_s: float = 0.0
    error_status: str | None = None
    error: str | None = None


def run_estimate(check: Check, configuration: Configuration, executor, *,
                 seed: int) -> Estimated:
    """`estimate` of the check's failure on `configuration` (its under-test controller and
    overrides applied), on the executor, seeded by `seed`."""
    from controllers.trajectory import TrajectoryError
    from harness.search.estimate import estimate
    from harness.search.failure import parse_fails
    from harness.search.points import Evaluator

    scenario = configuration.scenario
    failure = parse_fails(check.fails, tuple(n for n, _ in scenario.requirements), scenario.robot)
    nonconforming = [0]

    def watch(rows: list[dict]) -> None:  # as a campaign's rows are flagged (run.py)
        nonconforming[0] += sum(1 for row in rows
                                if row.get("conformance_conforming") in (False, 0, 0.0))

    evaluator = Evaluator(configuration, failure, executor, budget=check.budget,
                          on_rows=watch)
    started = time.perf_counter()
    try:
        found = estimate(evaluator, method=check.method, seed=seed,
                         gradient=_gradient(check, configuration, failure))
    except (ControllerError, TrajectoryError) as error:  # as any check FAILs on such episodes
        return Estimated(None, evaluator.episodes, nonconforming[0], seed,
                         time.perf_counter() - started, FAIL,
                         f"an episode raised after {evaluator.episodes} of the estimate's "
                         f"episodes: {' '.join(str(error).split())}")
    except (EstimateError, ValueError) as error:  # the method gave no estimate: not a finding
        return Estimated(None, evaluator.episodes, nonconforming[0], seed,
                         time.perf_counter() - started, INCONCLUSIVE,
                         f"estimate gave no interval after {evaluator.episodes} episodes: "
                         f"{' '.join(str(error).split())}")
    return Estimated(found, evaluator.episodes, nonconforming[0], seed,
                     time.perf_counter() - started)


def _gradient(check: Check, configuration: Configuration, failure) -> str:
    """How cross entropy finds its subspace, as `estimate` decides by default: model passes
    where they apply (this process's setup of the configuration says whether its controller
    gives du/dx), else finite differences. The budget was checked against the finite
    differences' least when the suite loaded (no controller is built then), which holds for
    both."""
    if check.method != "ce" or configuration.scenario.robot != "point-mass":
        return "fd"  # the model pass is the point mass's (harness.search.gradient)
    from harness.parallel.setups import setup_for
    from harness.search.gradient import unsupported

    setup = setup_for(configuration)
    return "model" if unsupported(setup.scenario, failure, setup.controller) is None else "fd"


def judge_probability(check: Check, controller: str, run: Estimated) -> Verdict:
    """The check's verdict on an estimate: PASS when the 95 % interval's upper end is below
    the threshold, FAIL when its lower end is above it, INCONCLUSIVE otherwise (a pure
    function of the estimate and the check)."""
    if run.found is None:
        return Verdict(check, controller, run.error_status, None, None, run.episodes,
                       run.error, stopped=STOPPED)
    found = run.found
    low, high = found.ci
    t = check.threshold
    # The interval's upper end below the threshold: P(fails) < t holds at 95 %; its lower
    # end above: it does not. An unreached bound is (0, b): it can PASS, never FAIL.
    if high < t:
        status = PASS
    elif found.reached and low > t:
        status = FAIL
    else:
        status = INCONCLUSIVE
    hint = budget_hint(check.budget, found, t) if status == INCONCLUSIVE else None
    reason = _reason(check, found, status, hint)
    if run.nonconforming:
        reason = (f"{run.nonconforming} episode(s) ran on a plant that is not its planning "
                  f"model: their figures are not the physics'; judged on them: {reason}")
        status = INCONCLUSIVE if status == PASS else status
    details = {"method": found.method, "episodes": found.episodes,
               "failures_seen": found.failures_seen, "reached": found.reached,
               "probability": found.probability if found.reached else None,
               "upper_bound": None if found.reached else found.probability,
               "cov": found.cov, "seed": run.seed, "budget_hint": hint,
               "elapsed_s": run.elapsed_s}
    return Verdict(check, controller, status, found.probability if found.reached else None,
                   (float(low), float(high)), found.episodes, reason, stopped=STOPPED,
                   estimate=details)


def budget_hint(budget: int, found, threshold: float) -> int | None:
    """About the budget that would likely decide an INCONCLUSIVE check, or None when no
    budget is likely to (the estimate sits on the threshold) or the levels did not reach the
    failure domain (then a larger budget goes further into the tail, by how much unknown).
    The interval is log-normal, p / s .. p s with ln s ~ 1 / sqrt(episodes), so it clears the
    threshold at budget (ln s / |ln(p / t)|)^2, 10 % more for the levels' overhead."""
    if not found.reached or found.probability <= 0:
        return None
    half = math.log(found.ci[1] / found.probability)
    gap = abs(math.log(found.probability / threshold))
    if gap == 0 or not math.isfinite(half) or half <= 0:
        return None
    return max(budget + 1, math.ceil(budget * (half / gap) ** 2 * 1.1))


def _reason(check: Check, found, status, hint: int | None) -> str:
    low, high = found.ci
    t = check.threshold
    spent = (f"{found.episodes} episodes, {found.failures_seen} failed; {found.method}")
    if not found.reached:
        head = (f"P({check.fails}) < {high:.4g} (a bound: the levels of budget {check.budget} "
                f"did not reach the failure domain) against < {t:g}; {spent}")
        if status == PASS:
            return head
        from harness.search.estimate import MIN_LEVEL

        left = check.budget - found.episodes
        if left >= MIN_LEVEL:  # as `estimate` says it
            return (f"{head}; the bound is not below the threshold, and {left} of the "
                    f"budget's episodes were left unspent, so a larger budget alone would "
                    f"not help")
        return (f"{head}; the bound is not below the threshold: a larger budget goes further "
                f"into the tail")
    head = (f"P({check.fails}) = {found.probability:.4g} (95 % CI [{low:.4g}, {high:.4g}]) "
            f"against < {t:g}; {spent}")
    if status == PASS:
        return head
    if status == FAIL:
        return f"{head}; the interval's lower end is {low / t:.3g} x the threshold"
    where = (f"the interval straddles the threshold ({low / t:.3g} to {high / t:.3g} x it)")
    if hint is None:
        return f"{head}; {where}, and the estimate sits on it: the truth is near the threshold"
    return (f"{head}; {where}: a larger budget narrows it, ~{hint} episodes would likely "
            f"decide it")


def run_probability_checks(suite, planned, executor, progress=None
                           ) -> tuple[dict[int, Verdict], int]:
    """({index in planned: verdict} of the probability checks among `planned` (run.plan's),
    episodes run). Checks asking the same estimate (configuration, fails, budget, method)
    share one run, as checks on one configuration share a campaign; each judges it against
    its own threshold."""
    out, runs, episodes = {}, {}, 0
    for index, (check, own, _) in enumerate(planned):
        if not check.is_probability:
            continue
        key = (own.config_hash, check.fails, check.budget, check.method)
        if key not in runs:
            if progress is not None:
                progress.write(f"validate: estimating P({check.fails}) for {check.name!r} "
                               f"({check.budget} episodes at most, {check.method})")
            runs[key] = run_estimate(check, own, executor, seed=suite.first_seed)
            episodes += runs[key].episodes
        out[index] = judge_probability(check, own.scenario.controller, runs[key])
    return out, episodes
