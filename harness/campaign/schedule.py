"""Scheduling: chunks of seeds to the executor, rows to disk as they come, a dead worker's
chunk re-run once; `run_campaign` is the library's entry point."""

from __future__ import annotations

import collections
import concurrent.futures as cf
import contextlib
import itertools
import os
import tempfile
import time
from collections.abc import Iterable, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import pyarrow as pa

from harness.campaign.chunks import chunk_sizes, replay_chunks
from harness.campaign.dataset import (
    FLUSH_ROWS,
    FLUSH_SECONDS,
    PartWriter,
    PartWriters,
    exclusive,
    prepare_directory,
    replayed_configurations,
    requested_rows,
    sweep_types,
)
from harness.campaign.manifest import CODE_COLUMN
from harness.campaign.progress import Progress
from harness.campaign.rows import REPLAYED, SUCCESS_RADIUS, error_row, run_chunk
from harness.campaign.size import check_budgets, check_size
from harness.errors import ParameterError, one_line
from harness.parallel.executors import WORKER_POLL, CampaignExecutor, no_workers, open_executor
from harness.scenarios import Configuration


@dataclass(frozen=True)
class CampaignResult:
    """What a campaign produced.

    Attributes:
      directory: where the dataset, manifest and summary are.
      configurations: in campaign order.
      seeds: the seeds asked for.
      rows: the requested rows (without the paths), read back from disk.
      summary: harness.stats.summarize of the rows (JSON-ready); None if not asked for.
      episodes_run: episodes this call ran (the rest were on disk already).
      elapsed_s: wall time of this call.
      worker_deaths: chunks whose worker process died (their seeds were re-run once).
    """

    directory: Path
    configurations: tuple[Configuration, ...]
    seeds: range
    rows: pa.Table
    summary: dict | None
    episodes_run: int
    elapsed_s: float
    worker_deaths: int


class Interrupted(KeyboardInterrupt):
    """A Ctrl-C: the rows that had finished are on disk (`written` of them, this run)."""

    def __init__(self, written: int):
        super().__init__(written)
        self.written = written


def run_campaign(configs: Sequence[Configuration], seeds: Iterable[int], *,
                 directory: str | os.PathLike | None = None,
                 executor: CampaignExecutor | None = None, workers: int | None = None,
                 resume: bool = False, radius: float = SUCCESS_RADIUS,
                 progress: Progress | None = None, flush_rows: int = FLUSH_ROWS,
                 flush_seconds: float = FLUSH_SECONDS,
                 allow_version_mix: bool = False, held: bool = False,
                 summarize: bool = True) -> CampaignResult:
    """Run every configuration on every seed; return the rows and their summary.

    Args:
      configs: from configurations().
      seeds: wind seeds, the same for every configuration (contiguous: a range).
      directory: the campaign directory; None runs in a temporary one, deleted after.
      executor: from open_executor(); default a process pool of `workers`.
      resume: skip the (config_hash, seed) pairs already in `directory`.
      radius: success radius of the summary, m.
      progress: a Progress, or None for none.
      allow_version_mix: resume a directory written by other code (the rows' code_version
        column says which wrote each).
      held: the caller holds `directory` already (harness.campaign.exclusive).
      summarize: compute the summary (its bootstrap intervals are ~80 % of a resumed call's
        cost); validate's rounds judge the rows themselves and pass False (summary: None).

    Raises:
      Interrupted: on Ctrl-C, after the finished rows are written.
    """
    seeds = _as_range(seeds)
    configs = tuple(configs)
    check_size(len(configs), seeds)
    check_budgets(configs)
    if directory is None:
        with tempfile.TemporaryDirectory(prefix="campaign-") as scratch:
            return run_campaign(configs, seeds, directory=scratch, executor=executor,
                                workers=workers, radius=radius, progress=progress,
                                flush_rows=flush_rows, flush_seconds=flush_seconds,
                                summarize=summarize)
    directory = Path(directory)
    (rows, written, elapsed, deaths), = run_campaigns(
        [Job(configs, seeds, directory)], executor=executor, workers=workers, resume=resume,
        progress=progress, flush_rows=flush_rows, flush_seconds=flush_seconds,
        allow_version_mix=allow_version_mix, held=held)
    summary = None
    if summarize:
        # Here, not at the top: workers fork from a server that preloads this package, and need
        # no scipy (harness.stats) to run episodes; nor does the first episode wait for it.
        from harness import stats

        summary = stats.summarize(rows, configs, seeds=seeds, radius=radius,
                                  episodes_run=written, elapsed_s=elapsed)
        summary |= reproducibility(rows, configs)
    return CampaignResult(directory=directory, configurations=configs, seeds=seeds, rows=rows,
                          summary=summary, episodes_run=written, elapsed_s=elapsed,
                          worker_deaths=deaths)


class Job(NamedTuple):
    """One campaign of run_campaigns: its configurations on its seeds, in its directory."""

    configs: tuple[Configuration, ...]
    seeds: range
    directory: Path


def run_campaigns(jobs: Sequence[Job], *, executor: CampaignExecutor | None = None,
                  workers: int | None = None, resume: bool = False,
                  progress: Progress | None = None, flush_rows: int = FLUSH_ROWS,
                  flush_seconds: float = FLUSH_SECONDS, allow_version_mix: bool = False,
                  held: bool = False) -> list[tuple[pa.Table, int, float, int]]:
    """Several campaigns, each in its own directory, on one executor at once: their chunks
    share the workers, so none waits for another's last chunk (validate's rounds: a campaign
    per configuration, each a few seeds, would otherwise leave workers idle at every end).

    Returns, per job: its requested rows, the episodes run, the wall time of this call, and
    the chunks whose worker died (the same for every job).
    """
    with contextlib.ExitStack() as stack:
        writers, work = [], []
        for job in jobs:
            if not held:
                stack.enter_context(exclusive(job.directory))
            manifest, done = prepare_directory(job.directory, job.configs, resume=resume,
                                               allow_version_mix=allow_version_mix)
            writers.append(PartWriter(job.directory, manifest, sweep_types(job.configs),
                                      flush_rows=flush_rows, flush_seconds=flush_seconds))
            work.append((job.configs, job.seeds, done,
                         replayed_configurations(job.directory) if done else set()))
        started = time.perf_counter()
        if executor is None:
            executor = stack.enter_context(open_executor(workers=workers))
        deaths = _execute(work, executor, PartWriters(writers), progress)
    elapsed = time.perf_counter() - started
    return [(requested_rows(job.directory, job.configs, job.seeds), writer.written, elapsed,
             deaths) for job, writer in zip(jobs, writers, strict=True)]

def reproducibility(rows: pa.Table, configs: Sequence[Configuration]) -> dict:
    """The summary's word on replays and code: per configuration, the seeds whose row did not
    reproduce on a fresh controller (its replay command would show another episode), and the
    code versions that wrote the rows (more than one only with allow_version_mix)."""
    import pyarrow.compute as pc

    out = {"not_reproduced": [], "code_versions": []}
    if CODE_COLUMN in rows.column_names:
        out["code_versions"] = sorted(v for v in pc.unique(rows.column(CODE_COLUMN))
                                      .to_pylist() if v is not None)
    if REPLAYED not in rows.column_names:
        return out
    for config in configs:
        mine = rows.filter(pc.and_(pc.equal(rows.column("config_hash"), config.config_hash),
                                   pc.equal(rows.column(REPLAYED), 0.0)))
        checked = rows.filter(pc.and_(pc.equal(rows.column("config_hash"), config.config_hash),
                                      pc.is_valid(rows.column(REPLAYED))))
        if mine.num_rows:
            out["not_reproduced"].append({"config": config.label, "checked": checked.num_rows,
                                          "seeds": sorted(mine.column("seed").to_pylist())})
    return out


def _as_range(seeds: Iterable[int]) -> range:
    if isinstance(seeds, range) and seeds.step == 1:
        return seeds
    values = sorted(seeds)
    if not values or values != list(range(values[0], values[-1] + 1)):
        raise ParameterError("`seeds` must be a non-empty run of consecutive integers")
    return range(values[0], values[-1] + 1)


def _execute(work: Sequence[tuple[Sequence[Configuration], range, set[tuple[str, int]],
                                  set[str]]],
             executor: CampaignExecutor, writers: PartWriters,
             progress: Progress | None) -> int:
    """Schedule the chunks not on disk, write rows as they come, re-run a dead worker's once.

    Args:
      work: per campaign, its configurations, seeds, the (config_hash, seed) pairs on disk,
        and the configurations with a replay-checked row there; writers holds its PartWriter
        at the same index.

    Returns the number of chunks whose worker died.
    """
    pending: collections.deque[Chunk] = collections.deque()
    asked = 0
    for job, (configs, seeds, done, replayed) in enumerate(work):
        asked += len(seeds) * len(configs)
        for config in configs:
            todo = [s for s in seeds if (config.config_hash, s) not in done]
            sizes = chunk_sizes(len(todo), executor.workers)
            checked = replay_chunks(sizes, start=sum(h == config.config_hash for h, _ in done),
                                    ensure=config.config_hash not in replayed)
            ends = itertools.accumulate(sizes)
            pending += [Chunk(config, tuple(todo[end - size:end]), False, k in checked, job)
                        for k, (size, end) in enumerate(zip(sizes, ends, strict=True))]
    total = sum(len(c.seeds) for c in pending)
    if progress is not None:
        progress.start(total, skipped=asked - total, where=executor.description)
    # Two chunks per worker in flight: none idles between chunks, and the queue of arguments
    # and results stays small however many episodes there are.
    limit = 2 * executor.workers
    in_flight: dict[cf.Future, Chunk] = {}
    deaths = 0
    try:
        deaths = _loop(pending, in_flight, limit, executor, writers, progress)
    except KeyboardInterrupt:
        # Ctrl-C: keep the chunks that have finished, stop the rest at once (the workers are
        # killed mid-chunk: waiting for them is what a user who pressed Ctrl-C did not ask).
        for future in [f for f in in_flight if f.done() and not f.cancelled()]:
            with contextlib.suppress(Exception):
                writers.add(in_flight[future].job, future.result())
        executor.abandon()
        writers.flush(final=True)
        raise Interrupted(sum(w.written for w in writers.writers)) from None
    finally:
        writers.flush(final=True)
        if progress is not None:
            progress.close()
    return deaths


class Chunk(NamedTuple):
    """Seeds of one configuration handed to a worker as one call of run_chunk.

    Attributes:
      retried: a re-run, seed by seed, after its worker died.
      replay: re-run the last seed on a fresh controller (chunks.replay_chunks).
      job: which of run_campaigns' campaigns (its writer) the rows are for.
    """

    config: Configuration
    seeds: tuple[int, ...]
    retried: bool
    replay: bool
    job: int = 0


def _timeout(writer: PartWriters, executor: CampaignExecutor) -> float | None:
    due = writer.seconds_left()
    if executor.live_workers is None:
        return due
    return WORKER_POLL if due is None else min(due, WORKER_POLL)


def _loop(pending: collections.deque, in_flight: dict, limit: int, executor: CampaignExecutor,
          writer: PartWriters, progress: Progress | None) -> int:
    deaths, idle = 0, None
    while pending or in_flight:
        while pending and len(in_flight) < limit:
            # A re-run after a death runs alone: a broken pool fails every chunk in flight,
            # and only a chunk that was alone when its worker died is the one to blame.
            alone = pending[0].retried or any(c.retried for c in in_flight.values())
            if alone and in_flight:
                break
            chunk = pending.popleft()
            try:
                in_flight[executor.submit(run_chunk, chunk.config, chunk.seeds,
                                          chunk.replay)] = chunk
            except BrokenProcessPool:
                pending.appendleft(chunk)
                executor.restart()
        finished, _ = cf.wait(list(in_flight), timeout=_timeout(writer, executor),
                              return_when=cf.FIRST_COMPLETED)
        idle = no_workers(executor, idle if not finished else None, progress)
        broken = False
        for future in finished:
            chunk = in_flight.pop(future)
            try:
                rows = future.result()
            except executor.deaths as error:
                deaths += 1
                broken |= isinstance(error, BrokenProcessPool)
                rows = _after_death(chunk, error, pending, progress)
            writer.add(chunk.job, rows)
            if progress is not None and rows:
                progress.update(len(rows))
        if broken:
            # Every chunk in flight on a broken pool has failed with it; the loop above
            # collects them as they come, then a fresh pool takes the re-runs.
            for future in cf.as_completed(list(in_flight)):
                chunk = in_flight.pop(future)
                try:
                    rows = future.result()
                except executor.deaths as error:
                    deaths += 1
                    rows = _after_death(chunk, error, pending, progress)
                writer.add(chunk.job, rows)
                if progress is not None and rows:
                    progress.update(len(rows))
            executor.restart()
        if writer.due():
            writer.flush()
    return deaths


def _after_death(chunk: Chunk, error: BaseException, pending: collections.deque,
                 progress: Progress | None) -> list[dict]:
    """A worker died running the chunk's seeds: re-run each seed once on its own (so the one
    that kills its worker is found and the others finish); a seed that kills it again is an
    error row."""
    config, seeds, retried = chunk.config, chunk.seeds, chunk.retried
    what = f"{config.label} seed{'s' if len(seeds) > 1 else ''} {_seed_text(seeds)}"
    if retried:
        message = f"the worker process died twice running this episode ({one_line(error)})"
        if progress is not None:
            progress.write(f"campaign: {what}: worker died again; recorded as an error row")
        return [error_row(config, seed, message) for seed in seeds]
    if progress is not None:
        progress.write(f"campaign: a worker process died running {what} ({one_line(error)}); "
                       f"re-running them once")
    pending.extendleft(Chunk(config, (seed,), True, False, chunk.job)
                       for seed in reversed(seeds))
    return []


def _seed_text(seeds: Sequence[int]) -> str:
    return str(seeds[0]) if len(seeds) == 1 else f"{seeds[0]}-{seeds[-1]}"
