"""One campaign per directory at a time: an advisory lock taken before anything in DIR is read,
made or removed."""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from harness.errors import ParameterError

LOCK = ".campaign.lock"
@contextlib.contextmanager
def exclusive(directory: Path) -> Iterator[None]:
    """Hold `directory` for this campaign: a second campaign (or a resume) there at the same
    time would write the same seeds twice, or remove the other's files. An advisory lock
    (flock) that the kernel drops when the process dies, so a killed campaign never leaves DIR
    locked. Not re-entrant: a second holder in this process is refused too (a caller that
    holds DIR passes run_campaign `held=True`).

    Raises:
      ParameterError: another process holds DIR ("in use"), or DIR cannot be created.
    """
    handle = _acquire(directory)
    with handle:
        yield


def _acquire(directory: Path):
    for _ in range(5):
        try:
            directory.mkdir(parents=True, exist_ok=True)
            handle = open(directory / LOCK, "a+")  # noqa: SIM115 (held for the block)
        except OSError as error:
            raise ParameterError(f"cannot create `directory` {directory}: "
                                 f"{error.strerror}") from None
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            raise ParameterError(f"`directory` {directory} is in use by another campaign "
                                 f"running now; wait for it, or choose another "
                                 f"`directory`") from None
        # The holder before us may have removed DIR's lock file as it left (remove_empty):
        # then we locked a file no one else will see; start over on the one at the path.
        try:
            same = os.path.samestat(os.fstat(handle.fileno()), os.stat(directory / LOCK))
        except FileNotFoundError:
            same = False
        if same:
            return handle
        handle.close()
    raise ParameterError(f"`directory` {directory} is in use by another campaign running now "
                         f"(its lock file keeps changing); choose another `directory`")
