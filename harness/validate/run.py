"""Running a suite: each configuration's campaign once, then every check judged."""

from __future__ import annotations

import time
from pathlib import Path

import pyarrow as pa

from harness.campaign import Configuration, open_executor, run_campaign
from harness.seeds import seed_range
from harness.validate.report import Report
from harness.validate.suite import DEFAULT_CONTROLLER, Suite, configuration_of, controllers_of
from harness.validate.verdicts import judge


def validate(suite: Suite, *, controller: str = DEFAULT_CONTROLLER, seeds: int | None = None,
             workers: int | None = None, dask: str | None = None,
             directory: str | Path | None = None, progress=None) -> Report:
    """Run every check's campaign (each configuration once, on the most seeds any check asks
    of it) and judge the checks.

    Args:
      controller: the controller under test (a built-in name or MODULE:FACTORY).
      seeds: every check's seed count instead of the suite's (a single-seed check stays one).
      directory: where the campaigns are kept (one per seed count); None: a temporary one.
    """
    started = time.perf_counter()
    plan = []  # (check, its configuration, the paired one or None, seeds)
    for check in suite.checks:
        n = check.seeds if seeds is None or check.seeds == 1 else seeds
        names = controllers_of(check, controller)
        own = configuration_of(check, names[0])
        other = configuration_of(check, names[1]) if check.statistic == "paired" else None
        plan.append((check, own, other, seed_range(suite.first_seed, n)))
    needed: dict[str, tuple[Configuration, int]] = {}
    for _, own, other, span in plan:
        for configuration in (own, other):
            if configuration is not None:
                before = needed.get(configuration.config_hash, (configuration, 0))[1]
                needed[configuration.config_hash] = (configuration, max(before, len(span)))
    by_count: dict[int, list[Configuration]] = {}
    for configuration, count in needed.values():
        by_count.setdefault(count, []).append(configuration)
    tables, episodes = [], 0
    with open_executor(workers=workers, dask=dask) as executor:
        for count, configs in sorted(by_count.items()):
            where = None if directory is None else Path(directory) / f"seeds-{count}"
            result = run_campaign(configs, seed_range(suite.first_seed, count),
                                  directory=where, executor=executor, resume=where is not None
                                  and where.exists(), progress=progress)
            tables.append(result.rows)
            episodes += result.episodes_run
    table = pa.concat_tables(tables, promote_options="permissive")
    verdicts = tuple(judge(check, table, own, span, other) for check, own, other, span in plan)
    return Report(suite=suite, controller=controller, verdicts=verdicts,
                  elapsed_s=time.perf_counter() - started, episodes=episodes, rows=table,
                  judged=tuple((own, other, span) for _, own, other, span in plan))
