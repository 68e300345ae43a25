"""Sequential validation: every configuration in rounds of episodes, each check re-judged after
every round and stopped as soon as its confidence sequence decides it (docs/sequential.md).

A round is a campaign per active configuration, seeds first .. first + n_k - 1, resume=True,
in the configuration's own directory, all run at once (run_campaigns: their chunks share the
workers): resume skips the seeds already there, so a round costs only its new episodes, a
re-run on the same --out costs none, and the process pool and Dask executors work unchanged
(one executor for the whole suite). A configuration stops when every check that uses it (as
its own or as `against`) is decided, or at the largest limit among its undecided checks (hard
checks and unbounded means: their seeds; the rest: their ceiling).
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa

from harness.campaign import Job, run_campaigns
from harness.parallel import CampaignExecutor
from harness.scenarios import Configuration
from harness.seeds import seed_range
from harness.validate.check import Check
from harness.validate.report import Report
from harness.validate.stopping import judge_sequential, limit
from harness.validate.suite import Suite

# Episodes per configuration per round: at least the worker count (2 cores here). Looks cost
# the guarantee nothing (the CS covers at every n); measured on the shipped suite
# (benchmarks/validate_sequential.py, --round 10 against 5): the weak PD 321 against 271
# episodes, the MPC 261 against 256, at ~0.03 s of bookkeeping per round and configuration.
ROUND = 5


def effective(check: Check, seeds: int | None, max_seeds: int | None) -> tuple[Check, int]:
    """The check with --seeds applied (a single-seed check stays one), and its ceiling."""
    import dataclasses

    if seeds is not None and check.seeds != 1:
        check = dataclasses.replace(check, seeds=seeds)
    ceiling = max_seeds if max_seeds is not None else check.ceiling
    return check, max(ceiling, 1)


def validate_sequential(suite: Suite, planned, *, controller: str, seeds: int | None,
                        executor: CampaignExecutor, directory, progress,
                        max_seeds: int | None, round_size: int | None) -> Report:
    """Rounds until every check is decided or at its ceiling (see the module docstring)."""
    started = time.perf_counter()
    step = ROUND if round_size is None else round_size
    checks = []  # (check, own, other, ceiling)
    for check, own, other in planned:
        check, ceiling = effective(check, seeds, max_seeds)
        problem = ceiling_problem(check, ceiling)
        if problem is not None:
            raise ValueError(f"check {check.name!r}: {problem}")
        checks.append((check, own, other, ceiling))
    configs: dict[str, Configuration] = {}
    for _, own, other, _ in checks:
        for c in (own, other):
            if c is not None:
                configs[c.config_hash] = c
    done = {h: 0 for h in configs}  # seeds run per configuration
    looks: dict[str, list[int]] = {h: [] for h in configs}  # its count at each round's end
    verdicts: dict[int, object] = {}
    tables: dict[str, pa.Table] = {}
    episodes, first = 0, suite.first_seed
    with contextlib.ExitStack() as stack:
        root = Path(directory) if directory is not None else Path(
            stack.enter_context(tempfile.TemporaryDirectory(prefix="validate-")))
        while True:
            limits = _limits(checks, verdicts)
            active = [h for h in configs if done[h] < limits.get(h, 0)]
            if not active:
                break
            # Every active configuration's round at once, each its own campaign (its own
            # directory, resumed): their chunks share the workers, where one campaign after
            # another left them idle at each one's end (the shipped suite: 28 s against
            # 13 s of episodes on 2 workers).
            jobs = [Job((configs[h],), seed_range(first, min(done[h] + step, limits[h])),
                        root / h) for h in active]
            ran = run_campaigns(jobs, executor=executor, resume=True)
            for h, (rows, written, _, _) in zip(active, ran, strict=True):
                tables[h] = rows
                episodes += written
                done[h] = rows.num_rows
            for h in configs:
                looks[h].append(done[h])
            table = pa.concat_tables(list(tables.values()), promote_options="permissive")
            for index, (check, own, other, ceiling) in enumerate(checks):
                if index in verdicts:
                    continue
                used = [c.config_hash for c in (own, other) if c is not None]
                final = all(done[h] >= limits[h] for h in used)
                seen = sorted({min(looks[h][k] for h in used)
                               for k in range(len(looks[used[0]]))} - {0})
                verdict = judge_sequential(check, table, own, other, first_seed=first,
                                           ceiling=ceiling, looks=seen, final=final)
                if verdict is not None:
                    verdicts[index] = verdict
            if progress is not None:
                progress.write(f"validate: {episodes} episodes, {len(verdicts)} of "
                               f"{len(checks)} checks decided")
    final = tuple(verdicts[i] for i in range(len(checks)))
    return Report(suite=suite, controller=controller, verdicts=final,
                  elapsed_s=time.perf_counter() - started, episodes=episodes, fixed=False,
                  fixed_episodes=fixed_episodes(checks),
                  rows=pa.concat_tables(list(tables.values()), promote_options="permissive"),
                  judged=tuple((own, other, seed_range(first, max(v.n, 1)))
                               for (_, own, other, _), v in zip(checks, final, strict=True)))


def ceiling_problem(check: Check, ceiling: int) -> str | None:
    """Why a quantile check could never PASS below its ceiling, or None: its CS's end on the
    side PASS needs stays infinite until n reaches quantile_ranks' finite rank (10 episodes
    for a median, 40 for a p90, 320 for a p99)."""
    from harness import sequential

    if check.is_hard or check.statistic not in sequential.QUANTILES:
        return None
    p = sequential.QUANTILES[check.statistic]
    n = np.arange(1, max(ceiling, 1) + 1)
    low, high = sequential.quantile_ranks(p, n)
    finite = (high + 1 <= n) if check.comparator in ("<", "<=") else (low >= 1)
    if finite.any():
        return None
    return (f"its ceiling of {ceiling} episodes is below what a {check.statistic}'s "
            f"confidence sequence needs before it can PASS; raise max_seeds (--max-seeds) or "
            f"use --fixed")


def _limits(checks, verdicts) -> dict[str, int]:
    """Per configuration: the most episodes an undecided check using it may still need."""
    out: dict[str, int] = {}
    for index, (check, own, other, ceiling) in enumerate(checks):
        if index in verdicts:
            continue
        for c in (own, other):
            if c is not None:
                out[c.config_hash] = max(out.get(c.config_hash, 0), limit(check, ceiling))
    return out


def fixed_episodes(checks) -> int:
    """The episodes --fixed would run: each configuration on the most seeds asked of it."""
    most: dict[str, int] = {}
    for check, own, other, _ in checks:
        for c in (own, other):
            if c is not None:
                most[c.config_hash] = max(most.get(c.config_hash, 0), check.seeds)
    return sum(most.values())
