"""A suite as the objective: a candidate is scored by validate() on its checks, and the study
maximises the least normalised margin over its interval checks (Verdict.normalised_margin:
how far a check's interval lies on its good side, over its threshold). A candidate that FAILs
any check is infeasible (the constraint: the FAILed checks' worst margin, > 0 when one FAILs).

Hard checks (`max`, `hard = true`) are constraints only: their margin is their worst episode's
distance to the threshold, and a `worst 0 <= 0` check (no solver failure, the norm bound) has
margin 0 whenever it passes, which would cap Report.least_margin at 0 and leave the study
nothing to climb. A suite of hard checks only is scored by Report.least_margin itself.

Every check runs under --fixed on the study's seeds (each check's seeds the tuning seeds'
count, a one-seed check one): the same episodes for every candidate, paired, where sequential
stopping would give each candidate other seeds. The held-out check is validate() again, on
fresh seeds, for the tuned candidate and the start.
"""

from __future__ import annotations

import dataclasses
import math
import shlex
from collections.abc import Sequence
from dataclasses import dataclass

from harness import scenarios
from harness.parallel import CampaignExecutor
from harness.tune.objective import BROKEN_VIOLATION
from harness.tune.rounds import CandidateRefused
from harness.tune.space import Param, check_space
from harness.validate import FAIL, Report, Suite, under_test_of, validate


@dataclass(frozen=True)
class LeastMargin:
    """The objective of a suite (duck-typed as a harness.tune.objective.Measure: text, label,
    direction)."""

    text: str
    direction: str = "maximize"

    @property
    def label(self) -> str:
        return "least margin"


@dataclass(frozen=True)
class SuiteProblem:
    """Attributes: suite (loaded), controller (None: the suite's default, mpc), overrides
    (fixed `KEY=VALUE` before the candidate's, for the controller under test)."""

    suite: Suite
    controller: str | None = None
    overrides: tuple[str, ...] = ()
    constrained = True  # no check may FAIL (not a field: the same for every suite)

    def spec(self) -> dict:
        return {"suite": str(self.suite.path), "controller": self.controller,
                "overrides": list(self.overrides)}

    def check(self, params: Sequence[Param]) -> tuple[Param, ...]:
        """Every parameter settable, and each end of its range accepted, in every check's
        scenario (as the check's own overrides and the fixed ones leave it).

        Returns:
          the parameters as check_space binds them; channels must start from the same matrix
          in every check (one candidate's assignment goes to all of them).

        Raises:
          ParameterError: naming `param` and the check.
        """
        from harness.errors import ParameterError

        seen, resolved, first = set(), None, None
        for check in self.suite.checks:
            if (check.scenario, check.overrides) in seen:
                continue
            seen.add((check.scenario, check.overrides))
            start = scenarios.with_overrides(scenarios.get(check.scenario),
                                             [*check.overrides, *self.overrides])
            try:
                bound = check_space(params, start, overrides=(*check.overrides, *self.overrides))
            except ParameterError as error:
                raise ParameterError(f"{error} (in check {check.name!r})") from None
            if resolved is None:
                resolved, first = bound, check.name
            for mine, theirs in zip(bound, resolved, strict=True):
                if mine.start != theirs.start:
                    raise ParameterError(f"`param` {mine.text!r}: {mine.key} starts as "
                                         f"{[list(r) for r in mine.start]} in check "
                                         f"{check.name!r} but {[list(r) for r in theirs.start]}"
                                         f" in {first!r}; one candidate's matrix goes to every "
                                         f"check: --set {mine.key}, or tune it whole")
        return resolved

    def report(self, assignments: Sequence[str], seeds: range, *,
               executor: CampaignExecutor) -> Report:
        """validate() of the candidate, every check on `seeds` (--fixed).

        Raises:
          CandidateRefused: a check's scenario refuses the assignments.
        """
        suite = dataclasses.replace(self.suite, first_seed=seeds.start)
        try:
            return validate(suite, controller=self.controller or under_test_of(self.suite),
                            overrides=(*self.overrides, *assignments), executor=executor,
                            seeds=len(seeds), fixed=True)
        except CandidateRefused:
            raise
        except ValueError as error:
            raise CandidateRefused(" ".join(str(error).split())) from None

    def scores(self, assignments: Sequence[str], study, *, executor: CampaignExecutor,
               trial=None) -> tuple[list[float], list[float], int]:
        """([least margin], [FAILed checks' worst margin], episodes) on the tuning seeds."""
        report = self.report(assignments, study.seeds, executor=executor)
        if trial is not None:
            trial.set_user_attr("verdicts", [str(v.status) for v in report.verdicts])
        return [least_interval_margin(report)], [violation(report)], report.episodes

    def run_line(self, assignments: Sequence[str], seed: int) -> str:
        """Where the tuned values go: the `validate` command with them as `--set` (the suite's
        own seeds: `seed` is the held-out check's, which `validate` has no flag for)."""
        words = ["python", "-m", "harness", "validate", str(self.suite.path)]
        if self.controller is not None:
            words += ["--controller", self.controller]
        for assignment in (*self.overrides, *assignments):
            words += ["--set", assignment]
        return shlex.join(words)


def least_interval_margin(report: Report) -> float:
    """The least normalised margin over the interval (not hard) checks; -inf when one has no
    margin (broken episodes, nothing measured); Report.least_margin when all are hard."""
    soft = [v.normalised_margin for v in report.verdicts if not v.check.is_hard]
    if not soft:
        return report.least_margin
    return -math.inf if any(m is None for m in soft) else min(soft)


def violation(report: Report) -> float:
    """<= 0 when no check FAILs; else how far the worst FAILed check is on the bad side
    (normalised; BROKEN_VIOLATION when it has no margin: episodes that broke)."""
    worst = 0.0
    for verdict in report.verdicts:
        if verdict.status == FAIL:
            margin = verdict.normalised_margin
            gap = BROKEN_VIOLATION if margin is None or not math.isfinite(margin) else -margin
            worst = max(worst, gap if gap > 0 else math.ulp(0.0))  # a FAIL is never feasible
    return worst


def verify_suite(problem: SuiteProblem, assignments: Sequence[str], seeds: range, *,
                 executor: CampaignExecutor) -> dict:
    """validate() of the tuned candidate and of the start on held-out `seeds`: their verdicts
    and least margins, JSON-ready (with the two Reports under "reports", not JSON)."""
    tuned = problem.report(assignments, seeds, executor=executor)
    start = problem.report((), seeds, executor=executor)
    return {"seeds": [seeds.start, seeds.stop - 1], "episodes": tuned.episodes + start.episodes,
            "tuned": {"least_margin": least_interval_margin(tuned), "counts": tuned.counts()},
            "start": {"least_margin": least_interval_margin(start), "counts": start.counts()},
            "checks": [{"name": a.check.name, "tuned": str(a.status), "start": str(b.status),
                        "tuned_margin": a.normalised_margin, "start_margin": b.normalised_margin}
                       for a, b in zip(tuned.verdicts, start.verdicts, strict=True)],
            "reports": (tuned, start)}
