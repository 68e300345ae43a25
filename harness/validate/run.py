"""Running a suite: sequential rounds by default (harness.validate.rounds), or under `fixed`
each configuration's campaign once on the most seeds any check asks of it, then every check
judged on its fixed-n interval."""

from __future__ import annotations

import contextlib
import dataclasses
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import pyarrow as pa

from harness.campaign import REPLAYED, Job, run_campaigns
from harness.campaign.schedule import reproducibility
from harness.parallel import (
    WORKER_TIMEOUT,
    CampaignExecutor,
    InlineExecutor,
    inline_executor,
    open_executor,
)
from harness.scenarios import Configuration
from harness.seeds import seed_range
from harness.sequential import INCONCLUSIVE, PASS
from harness.validate.check import (
    UNDER_TEST,
    Check,
    configuration_of,
    controllers_of,
    robot_of,
)
from harness.validate.report import Report
from harness.validate.suite import Suite, under_test_of
from harness.validate.verdicts import judge, nonconforming_seeds

_DECIDED_BY_THE_CHECK = {
    "controller": "the controller under test is validate's --controller (controller= from "
                  "Python), not an override",
    "sim.plant": "each check's plant is its suite's `sim` field, not an override",
}


def plan(suite: Suite, controller: str, overrides: Sequence[str] = ()
         ) -> list[tuple[Check, Configuration, Configuration | None]]:
    """(check, its configuration, the paired one or None) for every check. Checks on the same
    scenario, overrides, plant and controller share one configuration, whose rows carry every
    requirement any of them judges. `overrides` apply after each check's own, to the
    configurations of the controller under test only (a check's fixed reference controller,
    e.g. the open-loop plan, stays as the suite states it).

    Raises:
      ValueError: an override of what each check decides itself (its plant, and the
        controller, which is `controller`): it would be ignored, and the replay lines, which
        carry it, would then run another episode than the one judged.
    """
    for assignment in overrides:
        key = assignment.partition("=")[0].strip()
        if key in _DECIDED_BY_THE_CHECK:
            raise ValueError(f"{assignment}: {_DECIDED_BY_THE_CHECK[key]}")

    def configs_of(check: Check, requirements=None) -> list[Configuration]:
        mine = [check.controller == UNDER_TEST]
        if check.statistic == "paired":
            mine.append(check.against == UNDER_TEST)
        return [configuration_of(dataclasses.replace(
                    check, overrides=(*check.overrides, *overrides)) if ours else check,
                    name, None if requirements is None else requirements[i])
                for i, (name, ours) in enumerate(zip(controllers_of(check, controller), mine,
                                                     strict=True))]

    base = []
    wanted: dict[str, dict[str, str]] = {}
    for check in suite.checks:
        try:
            configs = configs_of(check, [() for _ in controllers_of(check, controller)])
        except ValueError as error:  # an override this check's robot does not take, say
            robot = robot_of(check).name
            said = str(error).replace(f" for robot {robot}", "")  # said once, in front
            lead, _, said = said.partition(": ") if said.startswith("--set ") else ("", "", said)
            raise ValueError(f"{lead + ': ' if lead else ''}check {check.name!r} (scenario "
                             f"{check.scenario}, robot {robot}): {said}") from None
        for configuration in configs:
            needs = wanted.setdefault(configuration.config_hash, {})
            if check.requirement is not None:
                needs[check.requirement] = check.formula
        base.append((check, configs))
    out = []
    for check, configs in base:
        resolved = configs_of(check, [tuple(sorted(wanted[c.config_hash].items()))
                                      for c in configs])
        out.append((check, resolved[0], resolved[1] if len(resolved) > 1 else None))
    return out


def controller_spec(controller) -> str:
    """The controller under test as the spec its configurations run (a built-in name or
    MODULE:FACTORY), from what a program hands validate():

    - a string: as `--controller` takes it;
    - a factory (a callable returning a controller) that workers can import by its module and
      name (a module-level function or class): that MODULE:FACTORY;
    - any other factory (a lambda, a closure) or a controller object (reset and act): a spec
      of this process only (harness.experiment.register_local), run by an inline executor. An
      object is reused over episodes as a factory's product is: reset starts each episode.

    Raises:
      ValueError: neither a string, nor callable, nor an object with reset and act.
    """
    import importlib

    from harness.experiment import register_local

    if isinstance(controller, str):
        return controller
    is_object = callable(getattr(controller, "reset", None)) and callable(
        getattr(controller, "act", None)) and not isinstance(controller, type)
    if is_object:
        return register_local(lambda: controller, type(controller).__name__)
    if not callable(controller):
        raise ValueError(f"controller {controller!r}: expected a name, MODULE:FACTORY, a "
                         f"factory returning a controller, or a controller (reset and act)")
    module, name = getattr(controller, "__module__", None), getattr(controller,
                                                                    "__qualname__", "")
    if module and module != "__main__" and name.isidentifier():
        try:
            if getattr(importlib.import_module(module), name, None) is controller:
                return f"{module}:{name}"
        except Exception:  # noqa: BLE001 - not importable by name: it runs in this process
            pass
    return register_local(controller, getattr(controller, "__name__", "controller"))


def validate(suite: Suite, *,
             controller: str | Callable[[], object] | object | None = None,
             overrides: Sequence[str] = (), executor: CampaignExecutor | None = None,
             seeds: int | None = None,
             workers: int | None = None, dask: str | None = None,
             directory: str | Path | None = None, progress=None, fixed: bool = False,
             max_seeds: int | None = None, round_size: int | None = None,
             worker_timeout: float = WORKER_TIMEOUT) -> Report:
    """Run the suite's campaigns and judge its checks.

    Args:
      controller: the controller under test: a built-in name or MODULE:FACTORY, a factory, or
        a controller object (controller_spec says how each runs); None: the default of the
        suite's robot (under_test_of: the MPC for the built-in robots).
      overrides: `KEY=VALUE` assignments (as `--set` takes them) applied to every
        configuration of the controller under test, after the check's own: e.g. candidate
        weights `("task.Q=10", "mpc.horizon=15")`.
      executor: an open CampaignExecutor to run on (a tuner's, reused over calls); None: one
        opened for this call from `workers`, `dask` and `worker_timeout`.
      seeds: every check's seed count instead of the suite's (a single-seed check stays one).
      directory: where the campaigns are kept; None: a temporary one.
      fixed: every check on its `seeds` with fixed-n intervals (as before sequential
        verdicts); else rounds of `round_size` episodes, each check stopped when decided.
      max_seeds: every sequential check's ceiling instead of its own (default 4 x seeds).

    Raises:
      ValueError: a controller or an override that does not resolve in some check, or a
        controller of this process only with `workers`, `dask` or an executor's workers.
    """
    from harness import robots
    from harness.experiment import is_local, probe_factory

    spec = controller_spec(under_test_of(suite) if controller is None else controller)
    planned = plan(suite, spec, tuple(overrides))
    if spec not in robots.builtin_controllers():
        probe_factory(spec)  # a factory making no controller: refused before any episode
    with contextlib.ExitStack() as stack:
        if executor is None:
            if is_local(spec):
                if workers not in (None, 1) or dask is not None:
                    raise ValueError(f"controller {spec}: a lambda, closure or controller "
                                     f"object runs in this process only; give a module-level "
                                     f"factory to run on workers or Dask")
                executor = inline_executor()
            else:
                executor = stack.enter_context(open_executor(
                    workers=workers, dask=dask, worker_timeout=worker_timeout))
        elif is_local(spec) and not isinstance(executor.executor, InlineExecutor):
            raise ValueError(f"controller {spec}: a lambda, closure or controller object runs "
                             f"in this process only, not on {executor.description}; give a "
                             f"module-level factory")
        started = time.perf_counter()
        # Probability checks run `estimate`, not campaigns (harness.validate.probability); the
        # others run as they always have, sequential or --fixed.
        campaigns = [entry for entry in planned if not entry[0].is_probability]
        report = None
        if campaigns and fixed:
            report = _validate_fixed(suite, campaigns, spec, seeds, directory, progress,
                                     executor)
        elif campaigns:
            from harness.validate.rounds import validate_sequential

            report = validate_sequential(suite, campaigns, controller=spec, seeds=seeds,
                                         executor=executor, directory=directory,
                                         progress=progress, max_seeds=max_seeds,
                                         round_size=round_size)
        if report is not None:
            report = flag_nonconforming(flag_unreproduced(report))
        from harness.validate.probability import run_probability_checks

        estimated, spent = run_probability_checks(suite, planned, executor, progress)
    return dataclasses.replace(_merged(suite, spec, planned, report, estimated, spent, fixed,
                                       time.perf_counter() - started),
                               overrides=tuple(overrides))


def _merged(suite: Suite, controller: str, planned, report: Report | None, estimated: dict,
            spent: int, fixed: bool, elapsed: float) -> Report:
    """The campaigns' report and the probability checks' verdicts in the suite's order. A
    probability check judged no campaign rows: its `judged` entry is (None, None, range(0)),
    and the `spent` episodes of their estimates count in `episodes` and in `fixed_episodes`
    (--fixed runs them the same)."""
    if not estimated and report is not None:
        return report
    verdicts, judged = [], []
    campaign = iter(() if report is None else zip(report.verdicts, report.judged, strict=True))
    for index in range(len(planned)):
        if index in estimated:
            verdicts.append(estimated[index])
            judged.append((None, None, range(0)))
        else:
            verdict, what = next(campaign)
            verdicts.append(verdict)
            judged.append(what)
    return Report(suite=suite, controller=controller, verdicts=tuple(verdicts),
                  elapsed_s=elapsed, episodes=spent + (0 if report is None else report.episodes),
                  fixed=fixed, fixed_episodes=spent + (0 if report is None else
                                                       report.fixed_episodes or 0),
                  # no campaign: no rows, but a table (the HTML report reads it)
                  rows=pa.table({}) if report is None else report.rows,
                  judged=tuple(judged))


def _validate_fixed(suite: Suite, planned, controller: str, seeds: int | None, directory,
                    progress, executor: CampaignExecutor) -> Report:
    """Each configuration's campaign once on the most seeds any check asks of it, then every
    check judged on its fixed-n interval."""
    started = time.perf_counter()
    checks = []  # (check, its configuration, the paired one or None, seeds)
    for check, own, other in planned:
        n = check.seeds if seeds is None or check.seeds == 1 else seeds
        checks.append((check, own, other, seed_range(suite.first_seed, n)))
    needed: dict[str, tuple[Configuration, int]] = {}
    for _, own, other, span in checks:
        for configuration in (own, other):
            if configuration is not None:
                before = needed.get(configuration.config_hash, (configuration, 0))[1]
                needed[configuration.config_hash] = (configuration, max(before, len(span)))
    # One campaign per seed count and set of requirements: a campaign's metric columns are
    # fixed by its first row, so configurations whose rows carry different req columns
    # cannot share one (a suite without requirements runs exactly as before).
    by_count: dict[tuple[int, tuple[str, ...]], list[Configuration]] = {}
    for configuration, count in needed.values():
        names = tuple(sorted(name for name, _ in configuration.scenario.requirements))
        by_count.setdefault((count, names), []).append(configuration)
    with contextlib.ExitStack() as stack:
        root = Path(directory) if directory is not None else Path(
            stack.enter_context(tempfile.TemporaryDirectory(prefix="validate-")))
        # All at once (their chunks share the workers), each campaign resumed where --out
        # holds it already.
        jobs = [Job(tuple(configs), seed_range(suite.first_seed, count),
                    root / (f"seeds-{count}" + "".join(f"-{name}" for name in names)))
                for (count, names), configs in sorted(by_count.items())]
        ran = run_campaigns(jobs, executor=executor, resume=True, progress=progress)
    table = pa.concat_tables([rows for rows, _, _, _ in ran], promote_options="permissive")
    episodes = sum(written for _, written, _, _ in ran)
    verdicts = tuple(judge(check, table, own, span, other) for check, own, other, span in checks)
    return Report(suite=suite, controller=controller, verdicts=verdicts,
                  elapsed_s=time.perf_counter() - started, episodes=episodes, fixed=True,
                  fixed_episodes=episodes, rows=table,
                  judged=tuple((own, other, span) for _, own, other, span in checks))


def flag_nonconforming(report: Report) -> Report:
    """No PASS on rows whose plant was not its planning model where the scenario says it is
    (harness.metrics.conformance): such a verdict becomes INCONCLUSIVE, and any other verdict
    says so in its reason. What those rows measured is not the physics they claim to be."""
    rows = report.rows
    if rows is None or "conformance_conforming" not in rows.column_names:
        return report
    flagged = []
    for verdict, (own, other, span) in zip(report.verdicts, report.judged, strict=True):
        bad = sorted({seed for c in (own, other) if c is not None
                      for seed in nonconforming_seeds(rows, c, span)})
        if bad:
            why = (f"{len(bad)} episode(s) ran on a plant that is not its planning model "
                   f"(seeds {bad[:5]}): their figures are not the physics'")
            verdict = dataclasses.replace(
                verdict, status=INCONCLUSIVE if verdict.status == PASS else verdict.status,
                reason=f"{why}; judged on them: {verdict.reason}", seeds_hint=None)
        flagged.append(verdict)
    return dataclasses.replace(report, verdicts=tuple(flagged))


def flag_unreproduced(report: Report) -> Report:
    """Say, in each verdict's reason, when rows it was judged on did not reproduce on a fresh
    controller (the campaign re-runs ~1 seed in 100, column `replayed` = 0): the verdict
    stands on the rows there are, but their replay commands may not show what was judged."""
    rows = report.rows
    if rows is None or REPLAYED not in rows.column_names:
        return report
    flagged = []
    for verdict, (own, other, _) in zip(report.verdicts, report.judged, strict=True):
        judged = [c for c in (own, other) if c is not None]
        bad = [seed for found in reproducibility(rows, judged)["not_reproduced"]
               for seed in found["seeds"]]
        if bad:
            verdict = dataclasses.replace(
                verdict, reason=f"{verdict.reason}; WARNING: {len(bad)} re-run seed(s) did not "
                                f"reproduce on a fresh controller (seeds {sorted(bad)[:5]}): "
                                f"the controller keeps state across reset or is not seeded")
        flagged.append(verdict)
    return dataclasses.replace(report, verdicts=tuple(flagged))
