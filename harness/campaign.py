"""Campaigns: configurations x seeds -> rows, on any executor, resumable.

A configuration is a scenario with one point of the sweep grid; every configuration runs on the
same seeds, so seed i is the same weather for all of them (comparisons are paired). A row is a
pure function of (configuration, seed): `run_chunk` computes rows in a worker, and the executor
(a process pool, a Dask LocalCluster or a remote Dask cluster, all behind the
concurrent.futures interface) only schedules chunks of seeds. Rows reach disk as chunks finish,
in Parquet part files renamed into place; a resume reads which (config_hash, seed) pairs are
there and runs the rest.

Used as a library (harness.validate builds on it):

    configs = configurations(["mpc-wind"], sweeps=[parse_sweep("steps=51,100")], sim="analytic")
    with open_executor(workers=2) as executor:
        result = run_campaign(configs, range(200), directory=path, executor=executor)
    result.rows      # pyarrow.Table of the requested (configuration, seed) rows
    result.summary   # harness.stats.summarize(...): medians, rates, paired comparisons, CIs

This is the only module that imports dask (lazily: it is an optional extra).
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import contextlib
import dataclasses
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import shlex
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from controllers.trajectory import TrajectoryError
from harness import scenarios
from harness.experiment import Setup, prepare, run_seed
from harness.files import atomic_path, check_writable, json_ready, write_text
from harness.metrics import report
from harness.scenarios import Scenario

RESULTS = "results.parquet"
MANIFEST = "campaign.json"
SUMMARY = "summary.json"
RECORDING = "campaign.rrd"
CAMPAIGNS_DIR = Path("recordings") / "campaigns"
SUCCESS_RADIUS = 0.5  # m: the report's "close to the goal"
FORMAT = 1
# Columns that name a row rather than measure it; metrics that share a name get a "run_" prefix.
IDENTITY = ("config", "config_hash", "scenario", "controller", "sim", "seed")
# Control-rate arrays kept per episode: the path for the recording, the solve times for the
# campaign's solve-time percentiles. read_rows leaves the path out unless asked.
ARRAYS = ("path_x", "path_y", "step_solve_ms")
PATH = ("path_x", "path_y")
# How often rows reach disk: a part file per this many rows or seconds, whichever comes first.
FLUSH_ROWS = 200
FLUSH_SECONDS = 5.0
# A chunk is at most this many seeds: big enough that scheduling costs nothing next to the
# episodes, small enough that a kill loses little and the progress bar moves.
MAX_CHUNK = 25
DASK_CONNECT_TIMEOUT = "10s"
PROG = "python -m harness"


def is_timing(column: str) -> bool:
    """Wall-clock columns: they differ between runs of the same episode, nothing else does."""
    words = column.split("_")
    return column == "wall_s" or "ms" in words


# ---------------------------------------------------------------------------------------------
# Configurations and sweeps


@dataclass(frozen=True)
class Sweep:
    """One --sweep KEY=V1,V2,...: a config key and the texts of its values, in order."""

    key: str
    values: tuple[str, ...]


def parse_sweep(text: str) -> Sweep:
    """`KEY=V1,V2,...`; commas inside brackets belong to a value (`task.x_goal=[1,0,0,0],[2,...]`).

    Raises:
      ValueError: no `=`, no key, or an empty value.
    """
    key, sep, rest = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ValueError(f"--sweep expects KEY=V1,V2,..., got {text!r}")
    values, depth, current = [], 0, ""
    for char in rest:
        depth += {"[": 1, "]": -1}.get(char, 0)
        if char == "," and depth == 0:
            values.append(current.strip())
            current = ""
        else:
            current += char
    values.append(current.strip())
    if any(not v for v in values):
        raise ValueError(f"--sweep {key}: empty value in {rest!r}")
    if len(set(values)) != len(values):
        raise ValueError(f"--sweep {key}: repeated value in {rest!r}")
    return Sweep(key=key, values=tuple(values))


@dataclass(frozen=True)
class Configuration:
    """A resolved scenario of a campaign.

    Attributes:
      label: how tables and views name it: the scenario, then the sweep point (`mpc-wind
        steps=100`).
      scenario: the resolved config every seed runs.
      overrides: the `KEY=VALUE` assignments applied to the named scenario (the campaign's
        --set, then the sweep point), as `run --set` takes them.
      sweep: (key, value) of the sweep point; values as their columns store them.
      config_hash: 16 hex digits of the resolved config; rows and resumes are keyed by it.
    """

    label: str
    scenario: Scenario
    overrides: tuple[str, ...]
    sweep: tuple[tuple[str, Any], ...]
    config_hash: str

    def replay_command(self, seed: int) -> str:
        """The `run` command that replays and records this configuration's episode `seed`."""
        words = [*PROG.split(), "run", self.scenario.name, "--seed", str(seed),
                 "--sim", self.scenario.sim.plant]
        if self.scenario.controller != scenarios.get(self.scenario.name).controller:
            words += ["--controller", self.scenario.controller]
        for assignment in self.overrides:
            words += ["--set", assignment]
        return shlex.join(words)


def config_hash(scenario: Scenario) -> str:
    """Of everything that decides an episode (the description does not)."""
    config = scenario.to_dict()
    config.pop("description", None)
    text = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def resolve(name: str, overrides: Sequence[str], *, sim: str | None = None,
            controller: str | None = None) -> Scenario:
    """As `run` resolves its arguments: --set in order, then --sim, then --controller."""
    scenario = scenarios.with_overrides(scenarios.get(name), list(overrides))
    if sim:
        scenario = scenarios.with_overrides(scenario, [f"sim.plant={sim}"])
    if controller:
        scenario = scenarios.with_overrides(scenario, [f"controller={controller}"])
    return scenario


def configurations(names: Sequence[str], *, sweeps: Sequence[Sweep] = (),
                   overrides: Sequence[str] = (), sim: str | None = None,
                   controller: str | None = None) -> tuple[Configuration, ...]:
    """Scenarios x the cartesian product of the sweeps, resolved and validated.

    Raises:
      ValueError: an unknown scenario or key, a value its field rejects, a key swept twice or
        both swept and --set, or a repeated scenario; the message names it.
    """
    if not names:
        raise ValueError("a campaign needs at least one scenario")
    if len(set(names)) != len(names):
        raise ValueError(f"repeated scenario in {' '.join(names)}")
    keys = [s.key for s in sweeps]
    if len(set(keys)) != len(keys):
        raise ValueError(f"--sweep {keys[0]} given twice; give all its values in one --sweep")
    fixed = {a.partition("=")[0].strip() for a in overrides}
    for key in keys:
        if key in fixed:
            raise ValueError(f"--sweep {key} is also given by --set; give it one way")
    out = []
    for name in names:
        for point in itertools.product(*[s.values for s in sweeps]):
            assignments = [f"{k}={v}" for k, v in zip(keys, point, strict=True)]
            scenario = resolve(name, [*overrides, *assignments], sim=sim, controller=controller)
            label = " ".join([name, *assignments])
            sweep = tuple((s.key, _column_value(s, value))
                          for s, value in zip(sweeps, point, strict=True))
            out.append(Configuration(label=label, scenario=scenario,
                                     overrides=(*overrides, *assignments), sweep=sweep,
                                     config_hash=config_hash(scenario)))
    hashes = collections.Counter(c.config_hash for c in out)
    same = [c.label for c in out if hashes[c.config_hash] > 1]
    if same:
        raise ValueError(f"configurations {' and '.join(same[:2])} resolve to the same config")
    return tuple(out)


def _column_value(sweep: Sweep, text: str) -> Any:
    """A sweep value as its column stores it: a number when every value of the sweep is one
    (so the column is numeric), the text otherwise."""
    numbers = []
    for value in sweep.values:
        try:
            number = json.loads(value)
        except json.JSONDecodeError:
            return text
        if isinstance(number, bool) or not isinstance(number, (int, float)):
            return text
        numbers.append(number)
    value = json.loads(text)
    return value if all(isinstance(n, int) for n in numbers) else float(value)


def default_directory(names: Sequence[str], sweeps: Sequence[Sweep], overrides: Sequence[str],
                      sim: str | None, controller: str | None, seeds: range) -> Path:
    """recordings/campaigns/<scenarios>[-<sweeps>][-<plant>][-set<hash>]-seeds<first>-<last>."""
    parts = ["-".join(names)]
    for sweep in sweeps:
        parts.append(f"{sweep.key.rpartition('.')[2]}{'_'.join(sweep.values)}")
    if sim:
        parts.append(sim)
    if overrides or controller:
        extra = json.dumps([list(overrides), controller]).encode()
        parts.append(f"set{hashlib.sha256(extra).hexdigest()[:6]}")
    parts.append(f"seeds{seeds.start}-{seeds.stop - 1}")
    name = "-".join(parts)
    safe = "".join(c if c.isalnum() or c in "-_.," else "_" for c in name)
    return CAMPAIGNS_DIR / safe


# ---------------------------------------------------------------------------------------------
# Rows: what a worker computes


_SETUPS: collections.OrderedDict[str, Setup] = collections.OrderedDict()
_SETUP_CACHE_SIZE = 8  # a sweep's worth of plants and compiled MPC problems per process
_BLAS_LIMITED = False


def _setup(configuration: Configuration) -> Setup:
    """This process's Setup of the configuration, built on first use.

    Reusing it over seeds gives bit-identical episodes: run_episode resets the plant and the
    controller at the start of every episode, the MPC keeps only its compiled problem across
    resets, and the wind is drawn from the seed alone (tests/test_campaign.py checks it against
    fresh runs and across worker counts).
    """
    key = configuration.config_hash
    if key in _SETUPS:
        _SETUPS.move_to_end(key)
        return _SETUPS[key]
    setup = prepare(configuration.scenario)
    _SETUPS[key] = setup
    while len(_SETUPS) > _SETUP_CACHE_SIZE:
        _SETUPS.popitem(last=False)
    return setup


def _limit_blas() -> None:
    """One BLAS thread per worker, as the CLI runs: threads spin on the MPC's 20 x 20 matrices
    (measured 300 against 174 us a solve) and workers already fill the cores."""
    global _BLAS_LIMITED
    if not _BLAS_LIMITED:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1, user_api="blas")
        _BLAS_LIMITED = True


def run_chunk(configuration: Configuration, seeds: Sequence[int]) -> list[dict]:
    """The rows of `seeds` of one configuration: what a worker runs.

    An episode that raises is a row with `error` set; the chunk goes on.

    Returns:
      one row per seed, in order: identity columns, sweep columns, `error`, `wall_s`, the
      flattened numeric metrics of the run JSON, and the control-rate arrays `path_x`, `path_y`
      ((n + 1,) positions at each controller call and the end) and `step_solve_ms` ((m,)).
    """
    _limit_blas()
    try:
        setup = _setup(configuration)
    except Exception as error:  # e.g. a user's module missing on a remote worker
        return [error_row(configuration, seed, _one_line(error)) for seed in seeds]
    return [episode_row(configuration, setup, seed) for seed in seeds]


def episode_row(configuration: Configuration, setup: Setup, seed: int) -> dict:
    """One episode as a row (see run_chunk)."""
    started = time.perf_counter()
    try:
        run = run_seed(setup, seed)
        metrics = flatten_metrics(report(run))
    except Exception as error:
        return error_row(configuration, seed, _one_line(error))
    episode = run.episode
    solve = episode.solve_times[np.isfinite(episode.solve_times)] * 1e3
    row = _identity(configuration, seed)
    row |= {"error": None, "wall_s": time.perf_counter() - started}
    for name, value in metrics.items():
        row[f"run_{name}" if name in row else name] = value
    row |= {"path_x": episode.states[:, 0].tolist(), "path_y": episode.states[:, 1].tolist(),
            "step_solve_ms": solve.tolist()}
    return row


def error_row(configuration: Configuration, seed: int, message: str) -> dict:
    row = _identity(configuration, seed)
    row |= {"error": message, "wall_s": None}
    return row


def _identity(configuration: Configuration, seed: int) -> dict:
    scenario = configuration.scenario
    row = {"config": configuration.label, "config_hash": configuration.config_hash,
           "scenario": scenario.name, "controller": scenario.controller,
           "sim": scenario.sim.plant, "seed": int(seed)}
    row.update(configuration.sweep)
    return row


def _one_line(error: BaseException) -> str:
    return " ".join(f"{type(error).__name__}: {error}".split())


def flatten_metrics(data: dict) -> dict[str, float | None]:
    """The numeric scalars of a run JSON, nested keys joined by "_" (`solve_ms_median`), as
    floats. Strings and lists are labels and arrays, not metrics; `config` and `seed` are the
    row's identity. Keys added to the run JSON later become columns without a change here."""
    out: dict[str, float | None] = {}

    def visit(name: str, value: Any) -> None:
        if isinstance(value, dict):
            for key, inner in value.items():
                visit(f"{name}_{key}", inner)
        elif value is None or isinstance(value, (bool, int, float)):
            out[name] = None if value is None else float(value)

    for key, value in data.items():
        if key not in ("config", "seed"):
            visit(key, value)
    # `diverged` is null in a healthy run and a dict in a diverged one: left alone it would give
    # columns only to the diverged rows, and the metric columns are fixed by the first row that
    # reaches disk, so they would be dropped. Its columns are named in every row.
    if out.pop("diverged", None) is None:
        for name in DIVERGED_COLUMNS:
            out.setdefault(name, None)
    return out


DIVERGED_COLUMNS = ("diverged_time", "diverged_physics_step", "diverged_control_step")


# ---------------------------------------------------------------------------------------------
# The dataset on disk


@dataclass(frozen=True)
class Manifest:
    """campaign.json: which configurations a directory holds, and its metric columns.

    Attributes:
      configs: [{config, config_hash, scenario, overrides, sweep}] in campaign order.
      sweep_keys: the sweep columns.
      metrics: metric column names in order, fixed by the first successful row (every part file
        carries all of them, so readers see one schema), or None before it.
    """

    configs: tuple[dict, ...]
    sweep_keys: tuple[str, ...]
    metrics: tuple[str, ...] | None = None

    @classmethod
    def of(cls, configs: Sequence[Configuration]) -> Manifest:
        return cls(configs=tuple({"config": c.label, "config_hash": c.config_hash,
                                  "scenario": c.scenario.name, "overrides": list(c.overrides),
                                  "sweep": dict(c.sweep)} for c in configs),
                   sweep_keys=tuple(k for k, _ in configs[0].sweep) if configs else ())

    def to_json(self) -> str:
        return json.dumps({"format": FORMAT, "configs": list(self.configs),
                           "sweep_keys": list(self.sweep_keys),
                           "metrics": None if self.metrics is None else list(self.metrics)},
                          indent=1) + "\n"

    @classmethod
    def read(cls, directory: Path) -> Manifest:
        data = json.loads((directory / MANIFEST).read_text())
        metrics = data.get("metrics")
        return cls(configs=tuple(data["configs"]), sweep_keys=tuple(data["sweep_keys"]),
                   metrics=None if metrics is None else tuple(metrics))

    def schema(self, sweep_types: dict[str, pa.DataType]) -> pa.Schema:
        fields = [pa.field("config", pa.string()), pa.field("config_hash", pa.string()),
                  pa.field("scenario", pa.string()), pa.field("controller", pa.string()),
                  pa.field("sim", pa.string()), pa.field("seed", pa.int64())]
        # A sweep over `controller` is already the identity column of that name.
        fields += [pa.field(k, sweep_types[k]) for k in self.sweep_keys if k not in IDENTITY]
        fields += [pa.field("error", pa.string()), pa.field("wall_s", pa.float64())]
        # Every metric is float64: an error row's nulls and a count's integers then never give
        # two part files two types for one column (readers take the first file's schema).
        fields += [pa.field(m, pa.float64()) for m in self.metrics or ()]
        fields += [pa.field(a, pa.list_(pa.float64())) for a in ARRAYS]
        return pa.schema(fields)


def _sweep_types(configs: Sequence[Configuration]) -> dict[str, pa.DataType]:
    types = {}
    for key, value in configs[0].sweep if configs else ():
        types[key] = (pa.int64() if isinstance(value, int) else
                      pa.float64() if isinstance(value, float) else pa.string())
    return types


def _parts(directory: Path) -> list[Path]:
    return sorted((directory / RESULTS).glob("part-*.parquet"))


def read_rows(directory: str | os.PathLike, *, columns: Sequence[str] | None = None,
              arrays: bool = False) -> pa.Table | None:
    """The campaign's rows as one table (None when there are none yet).

    Args:
      columns: the columns to read (default all but the path, unless `arrays`).
    """
    dataset = Path(directory) / RESULTS
    if not _parts(Path(directory)):
        return None
    if columns is None and not arrays:
        names = pq.read_schema(_parts(Path(directory))[0]).names
        columns = [n for n in names if n not in PATH]
    return pq.read_table(dataset, columns=None if columns is None else list(columns))


class PartWriter:
    """Buffers rows and writes them as part files, each under a temporary name and renamed.

    A part is written when FLUSH_ROWS rows wait or the oldest has waited FLUSH_SECONDS, and at
    the end; a kill loses at most the unwritten tail. Rows wait until the first successful
    episode has fixed the metric columns (see Manifest.metrics).
    """

    def __init__(self, directory: Path, manifest: Manifest,
                 sweep_types: dict[str, pa.DataType], *, flush_rows: int = FLUSH_ROWS,
                 flush_seconds: float = FLUSH_SECONDS):
        self.directory = directory
        self.manifest = manifest
        self.sweep_types = sweep_types
        self.flush_rows, self.flush_seconds = flush_rows, flush_seconds
        self.rows: list[dict] = []
        self.since: float | None = None
        existing = [int(p.stem.split("-")[1]) for p in _parts(directory)]
        self.next_part = max(existing, default=-1) + 1
        self.written = 0

    def add(self, rows: Iterable[dict]) -> None:
        rows = list(rows)
        if rows and self.since is None:
            self.since = time.monotonic()
        self.rows += rows
        if self.manifest.metrics is None:
            first = next((r for r in self.rows if r["error"] is None), None)
            if first is not None:
                known = set(IDENTITY) | set(self.manifest.sweep_keys) | {"error", "wall_s"}
                metrics = tuple(k for k in first if k not in known and k not in ARRAYS)
                self.manifest = dataclasses.replace(self.manifest, metrics=metrics)
                write_text(self.directory / MANIFEST, self.manifest.to_json())

    def seconds_left(self) -> float | None:
        """Until the buffered rows are due on disk, or None when nothing waits."""
        if self.since is None:
            return None
        return max(0.0, self.since + self.flush_seconds - time.monotonic())

    def due(self) -> bool:
        return bool(self.rows) and (len(self.rows) >= self.flush_rows
                                    or self.seconds_left() == 0.0)

    def flush(self, *, final: bool = False) -> None:
        if not self.rows or (self.manifest.metrics is None and not final):
            return
        schema = self.manifest.schema(self.sweep_types)
        columns = {name: [row.get(name) for row in self.rows] for name in schema.names}
        table = pa.Table.from_pydict(columns, schema=schema)
        path = self.directory / RESULTS / f"part-{self.next_part:05d}.parquet"
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        self.next_part += 1
        self.written += len(self.rows)
        self.rows, self.since = [], None


def prepare_directory(directory: Path, configs: Sequence[Configuration], *,
                      resume: bool) -> tuple[Manifest, set[tuple[str, int]]]:
    """Create or reopen a campaign directory; the (config_hash, seed) pairs already done.

    Raises:
      ValueError: DIR is not empty and --resume was not given; DIR holds another campaign's
        configurations or is not a campaign directory; DIR cannot be written.
    """
    wanted = Manifest.of(configs)
    if directory.exists() and not directory.is_dir():
        raise ValueError(f"--out {directory} is a file; give a directory")
    if directory.is_dir() and any(p.name != LOCK for p in directory.iterdir()):
        if not resume:
            raise ValueError(f"--out {directory} is not empty; add --resume to continue the "
                             f"campaign there, or choose another --out")
        if not (directory / MANIFEST).is_file():
            raise ValueError(f"--out {directory} is not a campaign directory (no {MANIFEST})")
        found = Manifest.read(directory)
        have = {c["config_hash"]: c["config"] for c in found.configs}
        want = {c["config_hash"]: c["config"] for c in wanted.configs}
        if have != want:
            extra = sorted(set(have) - set(want)) or sorted(set(want) - set(have))
            name = have.get(extra[0]) or want.get(extra[0]) if extra else "?"
            raise ValueError(f"--out {directory} holds another campaign's configurations "
                             f"({len(have)} there, {len(want)} asked; {name!r} differs); "
                             f"resume only the same scenarios, sweeps, --set and --sim")
        for leftover in (directory / RESULTS).glob(".*.partial"):
            leftover.unlink()  # a part a kill interrupted: its rows are not in the dataset
        done = set()
        table = read_rows(directory, columns=["config_hash", "seed"])
        if table is not None:
            done = set(zip(table.column("config_hash").to_pylist(),
                           table.column("seed").to_pylist(), strict=True))
        check_writable(directory / SUMMARY)
        return dataclasses.replace(wanted, metrics=found.metrics), done
    try:
        (directory / RESULTS).mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f"cannot create --out {directory}: {error.strerror}") from None
    check_writable(directory / MANIFEST)
    write_text(directory / MANIFEST, wanted.to_json())
    return wanted, set()


# ---------------------------------------------------------------------------------------------
# Executors


def start_method() -> str:
    """forkserver where there is one (Linux, macOS), else spawn.

    Not fork: the parent may hold threads (Rerun's and tqdm's, a Dask client's loop) and BLAS
    pools that a forked child inherits in whatever state they were, which can deadlock. The
    fork server is a clean process that imports the harness once (preloaded below) and forks
    each worker from there, so a worker starts in milliseconds instead of re-importing CVXPY
    and MuJoCo as spawn would (~1.5 s each).
    """
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


def _preloaded_context() -> multiprocessing.context.BaseContext:
    context = multiprocessing.get_context(start_method())
    if context.get_start_method() == "forkserver":
        # Takes effect when the fork server starts (once per process).
        context.set_forkserver_preload(["harness.campaign", "harness.plants.mujoco"])
    return context


class CampaignExecutor:
    """A concurrent.futures.Executor and what the scheduler needs to know about it.

    Attributes:
      executor: submit(fn, *args) -> concurrent.futures.Future.
      workers: processes that run chunks at once.
      description: for the log line ("2 worker processes", "Dask at tcp://...").
    """

    def __init__(self, executor: cf.Executor, workers: int, description: str,
                 restart: Callable[[], cf.Executor] | None = None):
        self.executor, self.workers, self.description = executor, workers, description
        self._restart = restart

    def submit(self, fn, *args) -> cf.Future:
        return self.executor.submit(fn, *args)

    def restart(self) -> None:
        """After a worker process died: a process pool is broken for good and is replaced;
        Dask replaces its workers itself."""
        if self._restart is not None:
            self.executor.shutdown(wait=False, cancel_futures=True)
            self.executor = self._restart()


@contextlib.contextmanager
def open_executor(*, workers: int | None = None,
                  dask: str | None = None) -> Iterator[CampaignExecutor]:
    """A process pool of `workers` (default: the cores), or Dask: "local" starts a LocalCluster
    of `workers` single-threaded worker processes, "tcp://HOST:PORT" connects to a scheduler.

    Raises:
      ValueError: workers < 1, Dask not installed, or the scheduler cannot be reached.
    """
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if dask is None:
        count = workers or os.cpu_count() or 1
        context = _preloaded_context()

        def pool() -> cf.Executor:
            return cf.ProcessPoolExecutor(max_workers=count, mp_context=context)

        executor = CampaignExecutor(pool(), count, f"{count} worker process"
                                    f"{'es' if count > 1 else ''}", restart=pool)
        try:
            yield executor
        finally:
            executor.executor.shutdown(wait=True, cancel_futures=True)
        return
    try:
        import distributed
    except ImportError:
        raise ValueError("--dask needs the dask extra: pip install -e '.[dask]'") from None
    with contextlib.ExitStack() as stack:
        if dask == "local":
            import dask as dask_config

            count = workers or os.cpu_count() or 1
            # Dask's nannies start workers by spawn; from our preloaded fork server instead,
            # they start with the harness imported (seconds saved per worker).
            stack.enter_context(dask_config.config.set(
                {"distributed.worker.multiprocessing-method": _preloaded_context()
                 .get_start_method()}))
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=count, threads_per_worker=1, processes=True,
                dashboard_address=None))
            client = stack.enter_context(distributed.Client(cluster))
            description = f"Dask LocalCluster of {count} worker processes"
        else:
            try:
                client = stack.enter_context(
                    distributed.Client(dask, timeout=DASK_CONNECT_TIMEOUT))
            except (OSError, ValueError, TypeError) as error:
                raise ValueError(f"--dask {dask}: cannot reach the scheduler: "
                                 f"{_one_line(error)}") from None
            count = sum(w.get("nthreads", 1)
                        for w in client.scheduler_info()["workers"].values()) or 1
            description = f"Dask at {dask} ({count} worker threads)"
        # pure=False: a chunk re-run after a worker died must run again, not be deduplicated.
        yield CampaignExecutor(client.get_executor(pure=False), count, description)


# ---------------------------------------------------------------------------------------------
# Execution


@dataclass(frozen=True)
class CampaignResult:
    """What a campaign produced.

    Attributes:
      directory: where the dataset, manifest and summary are.
      configurations: in campaign order.
      seeds: the seeds asked for.
      rows: the requested rows (without the paths), read back from disk.
      summary: harness.stats.summarize of the rows (JSON-ready).
      episodes_run: episodes this call ran (the rest were on disk already).
      elapsed_s: wall time of this call.
      worker_deaths: chunks whose worker process died (their seeds were re-run once).
    """

    directory: Path
    configurations: tuple[Configuration, ...]
    seeds: range
    rows: pa.Table
    summary: dict
    episodes_run: int
    elapsed_s: float
    worker_deaths: int


def chunk_size(todo: int, workers: int) -> int:
    """About four chunks per worker per configuration, so the last ones balance the load."""
    return max(1, min(MAX_CHUNK, math.ceil(todo / (4 * workers))))


# A campaign's rows and its list of pending chunks live in the parent's memory: ten million
# episodes (~2 GB of rows at ~200 B each, weeks of CPU at ~30 ms each) is beyond any use here.
MAX_EPISODES = 10_000_000
# Seeds are an int64 column.
MAX_SEED = 2**63 - 1


def check_size(n_configs: int, seeds: range) -> None:
    """Refuse a campaign too large to hold or with seeds beyond the int64 column.

    Raises:
      ValueError: naming --seeds (or --first-seed) and the limit.
    """
    if seeds.stop - 1 > MAX_SEED:
        raise ValueError(f"--first-seed + --seeds - 1 = {seeds.stop - 1} is beyond the "
                         f"largest seed a campaign stores ({MAX_SEED}, an int64)")
    episodes = n_configs * len(seeds)
    if episodes > MAX_EPISODES:
        raise ValueError(f"{n_configs} configuration(s) x --seeds {len(seeds)} = {episodes} "
                         f"episodes, over the limit of {MAX_EPISODES}; run fewer seeds (a "
                         f"median's interval narrows as 1/sqrt(seeds): 10 000 is plenty)")


def run_campaign(configs: Sequence[Configuration], seeds: Iterable[int], *,
                 directory: str | os.PathLike | None = None,
                 executor: CampaignExecutor | None = None, workers: int | None = None,
                 resume: bool = False, radius: float = SUCCESS_RADIUS,
                 progress: Progress | None = None, flush_rows: int = FLUSH_ROWS,
                 flush_seconds: float = FLUSH_SECONDS) -> CampaignResult:
    """Run every configuration on every seed; return the rows and their summary.

    Args:
      configs: from configurations().
      seeds: wind seeds, the same for every configuration (contiguous: a range).
      directory: the campaign directory; None runs in a temporary one, deleted after.
      executor: from open_executor(); default a process pool of `workers`.
      resume: skip the (config_hash, seed) pairs already in `directory`.
      radius: success radius of the summary, m.
      progress: a Progress, or None for none.
    """
    from harness import stats

    seeds = _as_range(seeds)
    configs = tuple(configs)
    check_size(len(configs), seeds)
    if directory is None:
        with tempfile.TemporaryDirectory(prefix="campaign-") as scratch:
            return run_campaign(configs, seeds, directory=scratch, executor=executor,
                                workers=workers, radius=radius, progress=progress,
                                flush_rows=flush_rows, flush_seconds=flush_seconds)
    directory = Path(directory)
    with contextlib.ExitStack() as stack:
        stack.enter_context(_exclusive(directory))
        manifest, done = prepare_directory(directory, configs, resume=resume)
        started = time.perf_counter()
        if executor is None:
            executor = stack.enter_context(open_executor(workers=workers))
        writer = PartWriter(directory, manifest, _sweep_types(configs), flush_rows=flush_rows,
                            flush_seconds=flush_seconds)
        deaths = _execute(configs, seeds, done, executor, writer, progress)
    elapsed = time.perf_counter() - started
    rows = requested_rows(directory, configs, seeds)
    summary = stats.summarize(rows, configs, seeds=seeds, radius=radius,
                              episodes_run=writer.written, elapsed_s=elapsed)
    return CampaignResult(directory=directory, configurations=configs, seeds=seeds, rows=rows,
                          summary=summary, episodes_run=writer.written, elapsed_s=elapsed,
                          worker_deaths=deaths)


LOCK = ".campaign.lock"


@contextlib.contextmanager
def _exclusive(directory: Path) -> Iterator[None]:
    """Hold DIR for this campaign: a second campaign (or a resume) there at the same time
    would write the same seeds twice. An advisory lock (flock) that the kernel drops when the
    process dies, so a killed campaign never leaves DIR locked.

    Raises:
      ValueError: another process holds DIR.
    """
    import fcntl

    try:
        directory.mkdir(parents=True, exist_ok=True)
        handle = open(directory / LOCK, "a+")  # noqa: SIM115 (held for the block)
    except OSError as error:
        raise ValueError(f"cannot create --out {directory}: {error.strerror}") from None
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(f"--out {directory} is in use by another campaign running now; "
                             f"wait for it, or choose another --out") from None
        yield


def _as_range(seeds: Iterable[int]) -> range:
    if isinstance(seeds, range) and seeds.step == 1:
        return seeds
    values = sorted(seeds)
    if not values or values != list(range(values[0], values[-1] + 1)):
        raise ValueError("seeds must be a non-empty run of consecutive integers")
    return range(values[0], values[-1] + 1)


def requested_rows(directory: Path, configs: Sequence[Configuration], seeds: range,
                   *, arrays: bool = False) -> pa.Table:
    """The rows of these configurations and seeds (a resumed DIR may hold more seeds)."""
    import pyarrow.compute as pc

    table = read_rows(directory, arrays=arrays)
    if table is None:
        raise ValueError(f"{directory}: no rows were written")
    mask = pc.and_(pc.is_in(table.column("config_hash"),
                            value_set=pa.array([c.config_hash for c in configs])),
                   pc.and_(pc.greater_equal(table.column("seed"), seeds.start),
                           pc.less(table.column("seed"), seeds.stop)))
    return table.filter(mask)


def _execute(configs: Sequence[Configuration], seeds: range, done: set[tuple[str, int]],
             executor: CampaignExecutor, writer: PartWriter,
             progress: Progress | None) -> int:
    """Schedule the chunks not on disk, write rows as they come, re-run a dead worker's once.

    Returns the number of chunks whose worker died.
    """
    pending: collections.deque[tuple[Configuration, tuple[int, ...], bool]] = collections.deque()
    for config in configs:
        todo = [s for s in seeds if (config.config_hash, s) not in done]
        size = chunk_size(len(todo), executor.workers)
        pending += [(config, tuple(todo[i:i + size]), False) for i in range(0, len(todo), size)]
    total = sum(len(c[1]) for c in pending)
    if progress is not None:
        progress.start(total, skipped=len(seeds) * len(configs) - total,
                       where=executor.description)
    # Two chunks per worker in flight: none idles between chunks, and the queue of arguments
    # and results stays small however many episodes there are.
    limit = 2 * executor.workers
    in_flight: dict[cf.Future, tuple[Configuration, tuple[int, ...], bool]] = {}
    deaths = 0
    try:
        while pending or in_flight:
            while pending and len(in_flight) < limit:
                # A re-run after a death runs alone: a broken pool fails every chunk in flight,
                # and only a chunk that was alone when its worker died is the one to blame.
                alone = pending[0][2] or any(c[2] for c in in_flight.values())
                if alone and in_flight:
                    break
                chunk = pending.popleft()
                try:
                    in_flight[executor.submit(run_chunk, chunk[0], chunk[1])] = chunk
                except BrokenProcessPool:
                    pending.appendleft(chunk)
                    executor.restart()
            finished, _ = cf.wait(list(in_flight), timeout=writer.seconds_left(),
                                  return_when=cf.FIRST_COMPLETED)
            broken = False
            for future in finished:
                config, chunk_seeds, retried = in_flight.pop(future)
                try:
                    rows = future.result()
                except Exception as error:  # the worker died (or could not unpickle)
                    deaths += 1
                    broken |= isinstance(error, BrokenProcessPool)
                    rows = _after_death(config, chunk_seeds, retried, error, pending, progress)
                writer.add(rows)
                if progress is not None and rows:
                    progress.update(len(rows))
            if broken:
                # Every chunk in flight on a broken pool has failed with it; the loop above
                # collects them as they come, then a fresh pool takes the re-runs.
                for future in cf.as_completed(list(in_flight)):
                    config, chunk_seeds, retried = in_flight.pop(future)
                    try:
                        rows = future.result()
                    except Exception as error:
                        deaths += 1
                        rows = _after_death(config, chunk_seeds, retried, error, pending,
                                            progress)
                    writer.add(rows)
                    if progress is not None and rows:
                        progress.update(len(rows))
                executor.restart()
            if writer.due():
                writer.flush()
    finally:
        writer.flush(final=True)
        if progress is not None:
            progress.close()
    return deaths


def _after_death(config: Configuration, seeds: tuple[int, ...], retried: bool,
                 error: BaseException, pending: collections.deque,
                 progress: Progress | None) -> list[dict]:
    """A worker died running `seeds`: re-run each seed once on its own (so the one that kills
    its worker is found and the others finish); a seed that kills it again is an error row."""
    what = f"{config.label} seed{'s' if len(seeds) > 1 else ''} {_seed_text(seeds)}"
    if retried:
        message = f"the worker process died twice running this episode ({_one_line(error)})"
        if progress is not None:
            progress.write(f"campaign: {what}: worker died again; recorded as an error row")
        return [error_row(config, seed, message) for seed in seeds]
    if progress is not None:
        progress.write(f"campaign: a worker process died running {what} ({_one_line(error)}); "
                       f"re-running them once")
    pending.extendleft((config, (seed,), True) for seed in reversed(seeds))
    return []


def _seed_text(seeds: Sequence[int]) -> str:
    return str(seeds[0]) if len(seeds) == 1 else f"{seeds[0]}-{seeds[-1]}"


# ---------------------------------------------------------------------------------------------
# Progress


class Progress:
    """Episodes done, episodes/s and ETA on stderr: a tqdm bar on a terminal, a plain line
    every PLAIN_EVERY seconds otherwise (a log file should not fill with carriage returns)."""

    PLAIN_EVERY = 10.0

    def __init__(self, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.bar = None

    def start(self, total: int, *, skipped: int, where: str) -> None:
        self.total, self.done, self.started = total, 0, time.monotonic()
        self.last = self.started
        note = f", {skipped} already in the directory" if skipped else ""
        self.write(f"campaign: {total} episodes on {where}{note}")
        if self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="episode", file=self.stream, dynamic_ncols=True,
                            smoothing=0.1)

    def update(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
            return
        now = time.monotonic()
        if now - self.last >= self.PLAIN_EVERY or self.done == self.total:
            self.last = now
            self.write(self._plain(now))

    def _plain(self, now: float) -> str:
        from tqdm import tqdm

        meter = tqdm.format_meter(self.done, self.total, now - self.started, unit="episode",
                                  bar_format="{n_fmt}/{total_fmt} episodes "
                                             "[{elapsed}<{remaining}, {rate_fmt}]")
        return f"campaign: {meter}"

    def write(self, line: str) -> None:
        if self.bar is not None:
            self.bar.write(line, file=self.stream)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


# ---------------------------------------------------------------------------------------------
# The command


def command(*, names: Sequence[str], seeds: int, first_seed: int = 0,
            sweeps: Sequence[str] = (), overrides: Sequence[str] = (), sim: str | None = None,
            controller: str | None = None, workers: int | None = None, dask: str | None = None,
            out: str | None = None, resume: bool = False, radius: float = SUCCESS_RADIUS,
            record: bool = True, png: bool = False, json_path: str | None = None,
            quiet: bool = False, html: str | None = None) -> int:
    """`python -m harness campaign`: validate everything, run, write and print the outputs.

    Raises:
      ValueError: bad input, before any episode runs (the CLI prints it as one line, exit 2).
    """
    from harness import stats

    if seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    if first_seed < 0:
        raise ValueError(f"--first-seed must be >= 0, got {first_seed}")
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"--radius must be a number > 0, got {radius}")
    seed_range = range(first_seed, first_seed + seeds)
    parsed = [parse_sweep(s) for s in sweeps]
    configs = configurations(names, sweeps=parsed, overrides=overrides, sim=sim,
                             controller=controller)
    check_size(len(configs), seed_range)
    for config in configs:
        # Plans, plants and controller factories fail here (an infeasible a_max, a missing
        # MJCF, a user's factory that cannot be imported) rather than as a column of errors.
        try:
            prepare(config.scenario)
        except (ValueError, TrajectoryError) as error:
            raise ValueError(f"{config.label}: {error}") from None
    directory = Path(out) if out else default_directory(names, parsed, overrides, sim,
                                                        controller, seed_range)
    if json_path:
        check_writable(json_path)
    if html:
        from harness.html_report import check_target, write_campaign_report

        check_target(html)
    if png:
        from harness.plot import require_matplotlib

        require_matplotlib()
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    manifest_existed = (directory / MANIFEST).is_file()
    # Refusals (a non-empty DIR, another campaign's) come now, before Dask is reached; the run
    # below then reopens the directory this call has just made or checked.
    prepare_directory(directory, configs, resume=resume)
    progress = None if quiet else Progress()
    try:
        with open_executor(workers=workers, dask=dask) as executor:
            result = run_campaign(configs, seed_range, directory=directory, executor=executor,
                                  resume=True, radius=radius, progress=progress)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; the finished episodes are in {directory}: the same command "
              f"with --resume runs the rest", file=sys.stderr)
        return 130
    except ValueError:
        if not manifest_existed and not any((directory / RESULTS).glob("part-*")):
            _remove_empty(directory)  # e.g. an unreachable scheduler: leave nothing behind
        raise
    text = stats.summary_table(result.summary)
    summary_json = _summary_json(result.summary)
    write_text(directory / SUMMARY, summary_json)
    if json_path:
        write_text(json_path, summary_json)
    print(text)
    written = [directory / SUMMARY, directory / RESULTS]
    if record:
        from harness.campaign_record import write_campaign_recording

        written.append(write_campaign_recording(directory / RECORDING, result, radius=radius))
    if png:
        from harness.plot import write_campaign_figures

        written += write_campaign_figures(directory, result, radius=radius)
    if json_path:
        written.append(Path(json_path))
    if html:
        written.append(write_campaign_report(html, result, radius=radius,
                                             recording=directory / RECORDING if record else None))
    print("wrote " + ", ".join(str(p) for p in written))
    if record:
        print(f"  (open the recording with: rerun {directory / RECORDING})")
    # The numbers are written either way; an episode that raised or diverged is a failure of
    # the configuration, not a statistic, so the exit code says so.
    broken = sum(c["errors"] + c.get("diverged", 0) for c in result.summary["configs"])
    if broken:
        print(f"{PROG}: {broken} episode(s) raised or diverged (see errors and diverged "
              f"above)", file=sys.stderr)
        return 1
    return 0


def _summary_json(summary: dict) -> str:
    """JSON has no NaN or Infinity: such a value is written as null (listed in non_finite)."""
    clean, replaced = json_ready(summary)
    if replaced:
        clean["non_finite"] = replaced
    return json.dumps(clean, indent=1, allow_nan=False) + "\n"


def _remove_empty(directory: Path) -> None:
    with contextlib.suppress(OSError):
        (directory / MANIFEST).unlink(missing_ok=True)
        (directory / LOCK).unlink(missing_ok=True)
        (directory / RESULTS).rmdir()
        directory.rmdir()
