"""The dataset on disk: Parquet part files renamed into place, the lock, the directory's checks.

Rows reach disk as chunks finish, in part files written under a temporary name and renamed; a
resume reads which (config_hash, seed) pairs are there. Whatever touches a directory holds its
lock first (exclusive), and every file read back is checked: a part this harness did not
write, a (config_hash, seed) row in two parts, a manifest that is not one, another code
version, are each refused in one line naming the file.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import json
import os
import re
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from harness.campaign import version
from harness.campaign.lock import LOCK, exclusive
from harness.campaign.manifest import CODE_COLUMN, FORMAT, MANIFEST, Manifest
from harness.campaign.rows import ARRAYS, IDENTITY, PATH, REPLAYED
from harness.errors import ParameterError
from harness.files import atomic_path, check_writable, write_text
from harness.scenarios import Configuration

__all__ = ["CODE_COLUMN", "FORMAT", "LOCK", "MANIFEST", "Manifest", "exclusive"]  # re-exported

RESULTS = "results.parquet"
SUMMARY = "summary.json"
RECORDING = "campaign.rrd"
# How often rows reach disk: a part file per this many rows or seconds, whichever comes first.
FLUSH_ROWS = 200
FLUSH_SECONDS = 5.0
PART = re.compile(r"part-(\d{5,})\.parquet")
CODE_METADATA = b"harness_code"  # each part file's schema metadata: the code that wrote it


def sweep_types(configs: Sequence[Configuration]) -> dict[str, pa.DataType]:
    types = {}
    for key, value in configs[0].sweep if configs else ():
        types[key] = (pa.int64() if isinstance(value, int) else
                      pa.float64() if isinstance(value, float) else pa.string())
    return types


def _parts(directory: Path) -> list[Path]:
    """The part files, in order. Raises ParameterError on a file no writer of ours made (a
    copy, a rename): its rows would be read as if they were the campaign's."""
    results = directory / RESULTS
    if not results.is_dir():
        return []
    parts = []
    for path in sorted(results.iterdir()):
        if path.name.startswith("."):
            continue  # a writer's temporary file (.part-*.partial): not in the dataset yet
        if not (PART.fullmatch(path.name) and path.is_file()):
            raise ParameterError(f"`directory` {path}: not a part file this harness wrote "
                                 f"(part-NNNNN.parquet); move it out of {results}")
        parts.append(path)
    return parts


# Parts read before, without their path arrays: a part is never rewritten once renamed into
# place (PartWriter), so one whose file is the same (inode, size, mtime) is the same table. A
# sequential validate resumes each configuration's directory every round and reads all of its
# parts twice a round (the seeds done, then the rows): 1 462 reads for the shipped suite's 36
# rounds, ~30 % of its wall time, where 266 episodes make ~80 parts. Bounded in rows, least
# recently read first out; a campaign's final table is the size of its rows anyway.
_CACHE: collections.OrderedDict[Path, tuple[tuple[int, int, int], pa.Table]] = (
    collections.OrderedDict())
CACHE_ROWS = 100_000
_cached_rows = 0


def _read_part(path: Path, *, arrays: bool) -> pa.Table:
    """The part's columns, its path arrays only with `arrays` (the recording's: not cached)."""
    try:
        stat = path.stat()
        key = (stat.st_ino, stat.st_size, stat.st_mtime_ns)
        if not arrays and path in _CACHE and _CACHE[path][0] == key:
            _CACHE.move_to_end(path)
            return _CACHE[path][1]
        file = pq.ParquetFile(path)
        names = file.schema_arrow.names
        table = file.read(columns=None if arrays else [c for c in names if c not in PATH])
    except (OSError, pa.ArrowException) as error:
        reason = " ".join(str(error).split())
        raise ParameterError(f"`directory` {path}: not a readable Parquet part ({reason}); "
                             f"move it out, and --resume runs its episodes again") from None
    if not arrays:
        global _cached_rows
        if path in _CACHE:  # the file changed: its old table goes
            _cached_rows -= _CACHE.pop(path)[1].num_rows
        _CACHE[path] = key, table
        _cached_rows += table.num_rows
        while _cached_rows > CACHE_ROWS and len(_CACHE) > 1:
            _cached_rows -= _CACHE.popitem(last=False)[1][1].num_rows
    return table


def read_rows(directory: str | os.PathLike, *, columns: Sequence[str] | None = None,
              arrays: bool = False) -> pa.Table | None:
    """The campaign's rows as one table (None when there are none yet).

    Parts written by different versions may differ in columns (a metric added to the run
    JSON): the table has every column, null where a part lacks it.

    Args:
      columns: the columns to read (default all but the path, unless `arrays`).

    Raises:
      ParameterError: a file that is not a part, a part that cannot be read, or a
        (config_hash, seed) row in more than one part; naming the files.
    """
    parts = _parts(Path(directory))
    if not parts:
        return None
    arrays = arrays or any(c in PATH for c in columns or ())
    tables = [_read_part(p, arrays=arrays) for p in parts]
    _refuse_duplicates(parts, tables)
    if columns is not None:
        tables = [t.select([c for c in columns if c in t.column_names]) for t in tables]
    table = pa.concat_tables(tables, promote_options="permissive")
    return table if columns is None else table.select(list(columns))


def _refuse_duplicates(parts: list[Path], tables: list[pa.Table]) -> None:
    seen: dict[tuple[str, int], int] = {}
    for index, table in enumerate(tables):
        keys = list(zip(table.column("config_hash").to_pylist(),
                        table.column("seed").to_pylist(), strict=True))
        unique = set(keys)
        twice = None
        if len(unique) != len(keys):
            twice = next(k for k, n in collections.Counter(keys).items() if n > 1), index
        for key in unique:
            first = seen.setdefault(key, index)
            if first != index and twice is None:
                twice = key, first
        if twice is not None:
            key, first = twice
            where = " and ".join(sorted({parts[first].name, parts[index].name}))
            raise ParameterError(
                f"`directory` {parts[index].parent}: the row (config_hash {key[0]}, seed "
                f"{key[1]}) is in {where} twice: a part copied or written twice would count "
                f"its episodes twice; remove the copy")


class PartWriter:
    """Buffers rows and writes them as part files, each under a temporary name and renamed.

    A part is written when FLUSH_ROWS rows wait or the oldest has waited FLUSH_SECONDS, and at
    the end; a kill loses at most the unwritten tail. Rows wait until the first successful
    episode has fixed the metric columns (see Manifest.metrics); a row with a metric the
    manifest lacks (newer code on a resume) adds its column.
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
        existing = [int(PART.fullmatch(p.name).group(1)) for p in _parts(directory)]
        self.next_part = max(existing, default=-1) + 1
        self.written = 0
        self.version = version.version_text(manifest.code or version.current())

    def add(self, rows: Iterable[dict]) -> None:
        rows = list(rows)
        if rows and self.since is None:
            self.since = time.monotonic()
        self.rows += rows
        known = set(IDENTITY) | set(self.manifest.sweep_keys) | {"error", "wall_s",
                                                                  CODE_COLUMN}
        for row in rows:
            if row["error"] is not None:
                continue
            have = self.manifest.metrics or ()
            new = tuple(k for k in row if k not in known and k not in ARRAYS and k not in have)
            if new:
                self.manifest = dataclasses.replace(self.manifest, metrics=(*have, *new))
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
        schema = self.manifest.schema(self.sweep_types).with_metadata(
            {CODE_METADATA: json.dumps(self.manifest.code).encode()})
        for row in self.rows:  # rows the parent made (a dead worker's) carry no version
            row.setdefault(CODE_COLUMN, self.version)
        columns = {name: [row.get(name) for row in self.rows] for name in schema.names}
        table = pa.Table.from_pydict(columns, schema=schema)
        # Recreated if someone removed it while we ran: these rows are then not lost.
        (self.directory / RESULTS).mkdir(parents=True, exist_ok=True)
        path = self.directory / RESULTS / f"part-{self.next_part:05d}.parquet"
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        self.next_part += 1
        self.written += len(self.rows)
        self.rows, self.since = [], None



class PartWriters:
    """Several campaigns' PartWriters behind the one interface the scheduler uses: rows go to
    their campaign's (by index), and it waits for whichever is due first."""

    def __init__(self, writers: Sequence[PartWriter]):
        self.writers = list(writers)

    def add(self, job: int, rows: Iterable[dict]) -> None:
        self.writers[job].add(rows)

    def seconds_left(self) -> float | None:
        waits = [w.seconds_left() for w in self.writers]
        return min((w for w in waits if w is not None), default=None)

    def due(self) -> bool:
        return any(w.due() for w in self.writers)

    def flush(self, *, final: bool = False) -> None:
        for writer in self.writers:
            if final or writer.due():
                writer.flush(final=final)

def prepare_directory(directory: Path, configs: Sequence[Configuration], *, resume: bool,
                      allow_version_mix: bool = False) -> tuple[Manifest, set[tuple[str, int]]]:
    """Create or reopen a campaign directory; the (config_hash, seed) pairs already done.

    Call it holding the directory (exclusive): it removes a killed writer's temporary parts.

    Raises:
      ParameterError: DIR is not empty and `resume` is false; DIR holds another campaign's
        configurations, rows written by other code (unless `allow_version_mix`), a malformed
        manifest or part, lost its results.parquet/, or is not a campaign directory; DIR
        cannot be written.
    """
    code = version.current_with_git()
    wanted = Manifest.of(configs, code=code)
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
        _same_configurations(directory, found, wanted)
        if not (directory / RESULTS).is_dir():
            raise ParameterError(f"`directory` {directory} has its {MANIFEST} but no {RESULTS}/"
                                 f": the rows were deleted or moved; put them back, or remove "
                                 f"{directory} to start the campaign again")
        mixed = _same_code(directory, found.code, code, allow_version_mix)
        for leftover in (directory / RESULTS).glob(".*.partial"):
            leftover.unlink()  # a part a kill interrupted: its rows are not in the dataset
        done = set()
        table = read_rows(directory, columns=["config_hash", "seed"])
        if table is not None:
            done = set(zip(table.column("config_hash").to_pylist(),
                           table.column("seed").to_pylist(), strict=True))
        check_writable(directory / SUMMARY)
        manifest = dataclasses.replace(wanted, metrics=found.metrics,
                                       code={**code, "mixed": True} if mixed else found.code
                                       or code)
        if mixed or found.code is None:
            write_text(directory / MANIFEST, manifest.to_json())
        return manifest, done
    try:
        (directory / RESULTS).mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ParameterError(f"cannot create `directory` {directory}: {error.strerror}") from None
    check_writable(directory / MANIFEST)
    write_text(directory / MANIFEST, wanted.to_json())
    return wanted, set()


def _same_configurations(directory: Path, found: Manifest, wanted: Manifest) -> None:
    """Raises ParameterError naming what differs: a configuration added or removed, one whose
    overrides changed under the same label, or one spelled differently."""
    have = {c["config_hash"]: c for c in found.configs}
    want = {c["config_hash"]: c for c in wanted.configs}
    if set(have) == set(want):
        for key, entry in want.items():
            if have[key]["config"] != entry["config"]:
                raise ParameterError(
                    f"`directory` {directory} holds {have[key]['config']!r}, asked "
                    f"{entry['config']!r}: the same configuration spelled differently; "
                    f"resume it spelled as it was")
        return
    by_label = {c["config"]: c for c in found.configs}
    for entry in wanted.configs:
        if entry["config_hash"] in have:
            continue
        old = by_label.get(entry["config"])
        if old is None:
            what = f"{entry['config']!r} is not there"
        elif old.get("overrides") != entry["overrides"]:
            what = (f"{entry['config']!r} has overrides {old.get('overrides')} there, "
                    f"{entry['overrides']} asked")
        else:
            what = (f"{entry['config']!r} resolves to another config now (a changed `sim`, "
                    f"controller, requirement or scenario default)")
        break
    else:
        missing = [c["config"] for c in found.configs if c["config_hash"] not in want]
        what = f"{missing[0]!r} is there and not asked"
    raise ParameterError(f"`directory` {directory} holds another campaign's configurations "
                         f"({len(have)} there, {len(want)} asked; {what}); resume only the "
                         f"same scenarios, sweeps, `overrides` and `sim`")


def _same_code(directory: Path, there: dict | None, here: dict, allow: bool) -> bool:
    """Whether this resume mixes code versions; raises ParameterError when not allowed."""
    if there is not None and version.version_text(there) == version.version_text(here):
        return False
    if there is None and read_rows(directory, columns=["seed"]) is None:
        return False  # nothing written yet: no rows to mix with
    if not allow:
        raise ParameterError(f"`directory` {directory} was written by code "
                             f"{version.describe(there)}, this is {version.describe(here)}: "
                             f"its rows and these would mix two versions; resume with that "
                             f"code, or add `allow_version_mix` (column {CODE_COLUMN} then says "
                             f"which code wrote each row)")
    return True


def requested_rows(directory: Path, configs: Sequence[Configuration], seeds: range,
                   *, arrays: bool = False) -> pa.Table:
    """The rows of these configurations and seeds (a resumed DIR may hold more seeds)."""
    import pyarrow.compute as pc

    table = read_rows(directory, arrays=arrays)
    if table is None:
        raise ValueError(f"{directory}: no rows were written")
    mask = pc.and_(pc.is_in(table.column("config_hash"),
                            value_set=pa.array([c.config_hash for c in configs])),
                   # seeds[-1], not seeds.stop: the last seed may be the int64 column's largest
                   pc.and_(pc.greater_equal(table.column("seed"), seeds.start),
                           pc.less_equal(table.column("seed"), seeds[-1])))
    return table.filter(mask)


def replayed_configurations(directory: Path) -> set[str]:
    """The config_hash of each configuration with a row in `directory` that was re-run on a
    fresh controller (a non-null `replayed`)."""
    import pyarrow.compute as pc

    table = read_rows(directory)
    if table is None or REPLAYED not in table.column_names:
        return set()
    checked = table.filter(pc.is_valid(table.column(REPLAYED)))
    return set(checked.column("config_hash").to_pylist())


def remove_empty(directory: Path) -> None:
    """Remove what a refused or failed first run made (call it holding the lock: the lock file
    goes last, and a process that locked it meanwhile finds it unlinked and starts over)."""
    with contextlib.suppress(OSError):
        (directory / MANIFEST).unlink(missing_ok=True)
        (directory / RESULTS).rmdir()
        (directory / LOCK).unlink(missing_ok=True)
        directory.rmdir()
