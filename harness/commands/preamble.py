"""What every command checks before it starts, in one place: the executor options, outputs
that name one file twice, and an output that would land among a directory's own files."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path

from harness.errors import UsageError, flags_named

# The executors' parameters as every command's flags (harness.errors.ParameterError).
EXECUTOR_FLAGS = {"workers": "--workers", "dask": "--dask", "worker_timeout": "--worker-timeout"}


def check_executor_options(workers: int | None, dask: str | None,
                           worker_timeout: float) -> None:
    """--workers >= 1 and not with a scheduler's address, --worker-timeout > 0 s.

    Raises:
      ParameterError: the option named by its flag.
    """
    from harness.errors import ParameterError
    from harness.parallel import check_workers

    with flags_named(EXECUTOR_FLAGS):
        check_workers(workers, dask)
        if isinstance(worker_timeout, bool) or not (
                isinstance(worker_timeout, (int, float)) and worker_timeout > 0):
            raise ParameterError(f"`worker_timeout` must be a number of seconds > 0, got "
                                 f"{worker_timeout!r}")


def distinct(paths: Mapping[str, str | Path | None]) -> None:
    """{flag: path}: two options naming one file would overwrite one result with the other
    (/dev/ streams may be shared).

    Raises:
      UsageError: the two flags and the file.
    """
    seen: dict[str, str] = {}
    for flag, path in paths.items():
        if path is None:
            continue
        key = os.path.realpath(path)
        if key in seen and not str(path).startswith("/dev/"):
            raise UsageError(f"{seen[key]} and {flag} name the same file {path}; give each its "
                             f"own")
        seen[key] = flag


def refuse_inside(path: str | Path | None, flag: str, directory: str | Path, where: str,
                  *, owned: Callable[[str], bool] = lambda entry: True,
                  what: str = "where the command writes its own files") -> None:
    """An output `path` may not be `directory` or lie in one of its entries that `owned` (of
    the entry's name) says the command writes: the next run would read it as one of them, or
    it would replace one. /dev/ streams pass.

    Args:
      where: how the message names the directory (`--out DIR`).
      what: what those entries are, for the message.

    Raises:
      UsageError: the flag, the path and the directory.
    """
    if path is None or str(path).startswith("/dev/"):
        return
    target, home = Path(os.path.realpath(path)), Path(os.path.realpath(directory))
    if target == home or (home in target.parents
                          and owned(target.relative_to(home).parts[0])):
        raise UsageError(f"{flag} {path} is inside {where}, {what}; give a path outside them")
