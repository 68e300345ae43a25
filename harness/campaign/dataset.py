"""The dataset on disk: the manifest, Parquet part files renamed into place, the lock.

Rows reach disk as chunks finish, in part files written under a temporary name and renamed; a
resume reads which (config_hash, seed) pairs are there.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from harness.campaign.configs import Configuration
from harness.campaign.rows import ARRAYS, IDENTITY, PATH
from harness.errors import ParameterError
from harness.files import atomic_path, check_writable, write_text

RESULTS = "results.parquet"
MANIFEST = "campaign.json"
SUMMARY = "summary.json"
RECORDING = "campaign.rrd"
FORMAT = 1
# How often rows reach disk: a part file per this many rows or seconds, whichever comes first.
FLUSH_ROWS = 200
FLUSH_SECONDS = 5.0
LOCK = ".campaign.lock"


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


def sweep_types(configs: Sequence[Configuration]) -> dict[str, pa.DataType]:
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
      ParameterError: DIR is not empty and `resume` is false; DIR holds another campaign's
        configurations or is not a campaign directory; DIR cannot be written.
    """
    wanted = Manifest.of(configs)
    if directory.exists() and not directory.is_dir():
        raise ParameterError(f"`directory` {directory} is a file; give a directory")
    if directory.is_dir() and any(p.name != LOCK for p in directory.iterdir()):
        if not resume:
            # "--resume" stays a flag here: tests/test_campaign.py holds the library's message
            # to the CLI's words.
            raise ParameterError(f"`directory` {directory} is not empty; add --resume to "
                                 f"continue the campaign there, or choose another `directory`")
        if not (directory / MANIFEST).is_file():
            raise ParameterError(f"`directory` {directory} is not a campaign directory (no "
                                 f"{MANIFEST})")
        found = Manifest.read(directory)
        have = {c["config_hash"]: c["config"] for c in found.configs}
        want = {c["config_hash"]: c["config"] for c in wanted.configs}
        if have != want:
            extra = sorted(set(have) - set(want)) or sorted(set(want) - set(have))
            name = have.get(extra[0]) or want.get(extra[0]) if extra else "?"
            raise ParameterError(f"`directory` {directory} holds another campaign's configurations "
                                 f"({len(have)} there, {len(want)} asked; {name!r} differs); "
                                 f"resume only the same scenarios, sweeps, `overrides` and `sim`")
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
        raise ParameterError(f"cannot create `directory` {directory}: {error.strerror}") from None
    check_writable(directory / MANIFEST)
    write_text(directory / MANIFEST, wanted.to_json())
    return wanted, set()


@contextlib.contextmanager
def exclusive(directory: Path) -> Iterator[None]:
    """Hold `directory` for this campaign: a second campaign (or a resume) there at the same time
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
        raise ParameterError(f"cannot create `directory` {directory}: {error.strerror}") from None
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ParameterError(f"`directory` {directory} is in use by another campaign running "
                                 f"now; wait for it, or choose another `directory`") from None
        yield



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


def remove_empty(directory: Path) -> None:
    with contextlib.suppress(OSError):
        (directory / MANIFEST).unlink(missing_ok=True)
        (directory / LOCK).unlink(missing_ok=True)
        (directory / RESULTS).rmdir()
        directory.rmdir()
