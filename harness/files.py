"""Result files are written whole or not at all, and only regular files are replaced.

A regular file (or a symlink to one, which is followed) is written under a temporary name
beside it, flushed to disk, checked, and renamed over it: a crash, an interrupt or a full disk
leaves at most a hidden `.name.*.partial` file, never a truncated file under the final name.

Anything else (a device such as /dev/null or /dev/full, a FIFO, /dev/stdout) is written
through, as a shell redirection would: renaming a regular file over a device node or a FIFO
would destroy it, and refusing would forbid `--json /dev/stdout` and `--json >(jq .)`.

Every failure is an OutputError (a ValueError) naming the file and the reason in one line.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import math
import os
import re
import stat
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from harness.errors import OutputError


def _reason(error: OSError) -> str:
    return error.strerror or str(error)


def _describe(path: str | os.PathLike, label: str | None) -> str:
    return f"{label} {path}" if label else str(path)


def _links(path: str | os.PathLike) -> Iterator[str]:
    """`path` made absolute, then each name its symlink chain leads to."""
    current = os.path.abspath(path)
    for _ in range(40):  # the kernel's own limit on a symlink chain
        yield current
        if not os.path.islink(current):
            return
        current = os.path.normpath(os.path.join(os.path.dirname(current),
                                                os.readlink(current)))


def _through_process_fd(path: str | os.PathLike) -> bool:
    """True when `path` is, or links through, an open file of a process (/dev/stdout,
    /dev/fd/N, /proc/self/fd/N): it names a stream the caller holds, not a place in a
    directory, so it is written through even when that stream is a regular file."""
    return any(name.startswith(("/proc/", "/dev/fd/")) for name in _links(path))


def _own_descriptor(path: str | os.PathLike) -> int | None:
    """N when `path` names this process's descriptor N (/dev/stdout, /dev/fd/N,
    /proc/self/fd/N), else None. Written through N itself: a new descriptor opened on it would
    have its own offset, and over a shell's `> file` overwrite what was printed there."""
    own = ("/proc/self/fd/", f"/proc/{os.getpid()}/fd/", "/dev/fd/")
    for name in _links(path):
        for prefix in own:
            if name.startswith(prefix) and name[len(prefix):].isdigit():
                return int(name[len(prefix):])
    return None


def _target(path: str | os.PathLike, label: str | None) -> tuple[Path, bool]:
    """(the file to write, whether to write it by rename).

    A symlink is followed to its final target, which is what gets replaced (a dangling one is
    created); a non-regular file is written through in place.
    """
    if not str(path):
        raise OutputError(f"{label + ': ' if label else ''}an empty path names no file")
    if _through_process_fd(path):
        return Path(path), False
    try:
        mode = os.stat(path).st_mode  # follows symlinks
    except FileNotFoundError:
        return Path(os.path.realpath(path)), True
    except OSError as error:
        raise OutputError(f"cannot write {_describe(path, label)}: {_reason(error)}") from None
    if stat.S_ISDIR(mode):
        raise OutputError(f"{_describe(path, label)} is a directory; give a file name")
    if stat.S_ISREG(mode):
        return Path(os.path.realpath(path)), True
    return Path(path), False


def check_writable(path: str | os.PathLike, *, label: str | None = None) -> Path:
    """Fail now, before an episode runs, if `path` cannot be written.

    Args:
      label: how the user named it (e.g. "--json"), put in front of the path in messages.

    Raises:
      OutputError: the path is empty or a directory, its directory is missing or not
        writable, or a name in it is too long.
    """
    target, by_rename = _target(path, label)
    if not by_rename:
        if not os.access(target, os.W_OK):
            raise OutputError(f"cannot write {_describe(path, label)}: permission denied")
        return Path(path)
    parent = target.parent
    try:
        if not parent.is_dir():
            raise OutputError(f"cannot write {_describe(path, label)}: directory {parent} "
                              f"does not exist")
        with tempfile.NamedTemporaryFile(dir=parent, prefix=f".{target.name}.",
                                         suffix=".probe"):
            pass
    except OSError as error:
        raise OutputError(f"cannot write {_describe(path, label)}: {_reason(error)}") from None
    return Path(path)


def make_directory(path: str | os.PathLike, *, label: str | None = None,
                   parents: bool = False) -> Path:
    """Create the directory `path` unless it is there.

    Raises:
      OutputError: the path is empty, a file of that name is in the way, or the parent is not
        writable (read-only working directory, name too long, ...).
    """
    if not str(path):
        raise OutputError(f"{label + ': ' if label else ''}an empty path names no directory")
    path = Path(path)
    try:
        path.mkdir(parents=parents, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"cannot create {_describe(path, label)}: a file of that name is in "
                          f"the way") from None
    except OSError as error:
        raise OutputError(f"cannot create {_describe(path, label)}: {_reason(error)}") from None
    return path


def _temporary_beside(target: Path) -> tuple[int, Path]:
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".partial")
    os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes it 0600; a result file is as open() makes it
    return fd, Path(tmp)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, label: str | None = None) -> Iterator[Path]:
    """Yield a path for a writer that takes a file name (e.g. matplotlib's savefig).

    For a regular target: a temporary path beside it, renamed over it only if the block
    succeeds. For a non-regular target: the path itself (written through).

    Raises:
      OutputError: the temporary file cannot be made or renamed (the message names `path`).
    """
    target, by_rename = _target(path, label)
    if not by_rename:
        yield target
        return
    try:
        fd, tmp = _temporary_beside(target)
        os.close(fd)
    except OSError as error:
        raise OutputError(f"cannot write {_describe(path, label)}: {_reason(error)}") from None
    try:
        yield tmp
        os.replace(tmp, target)
    except OSError as error:
        raise OutputError(f"cannot write {_describe(path, label)}: {_reason(error)}") from None
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(path: str | os.PathLike, data: bytes, *, label: str | None = None,
                verify: Callable[[Path], None] | None = None) -> Path:
    """Write `data` to `path` whole, or raise and leave what was there.

    A regular target gets every byte written and fsync'ed into a temporary file (a full disk
    is an error here, not after the rename), its size checked, `verify(temporary path)` run,
    and only then the rename. A non-regular target is written through.

    Args:
      label: how the user named the file (e.g. "--record"), for messages.
      verify: raises (any exception) when the written file is not what it must be.

    Raises:
      OutputError: any OSError on the way, or a short file; the message names `path`.
    """
    where = _describe(path, label)
    descriptor = _own_descriptor(path)
    if descriptor is not None:
        for stream in (sys.stdout, sys.stderr):  # what was printed before comes first
            with contextlib.suppress(Exception):
                stream.flush()
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(descriptor, view):]
        except OSError as error:
            raise OutputError(f"cannot write {where}: {_reason(error)}") from None
        return Path(path)
    target, by_rename = _target(path, label)
    try:
        if not by_rename:
            _write_through(target, data, where)
            return target
        fd, tmp = _temporary_beside(target)
    except OSError as error:
        raise OutputError(f"cannot write {where}: {_reason(error)}") from None
    try:
        with open(fd, "wb") as stream:
            stream.write(data)
            stream.flush()
            # Delayed allocation may report a full disk only when the data goes to disk: make
            # that happen now, while the temporary file can still be thrown away.
            os.fsync(stream.fileno())
            written = os.fstat(stream.fileno()).st_size
        if written != len(data):
            raise OutputError(f"cannot write {where}: {written} of {len(data)} bytes written")
        if verify is not None:
            verify(tmp)
        os.replace(tmp, target)
    except OSError as error:
        raise OutputError(f"cannot write {where}: {_reason(error)}") from None
    finally:
        tmp.unlink(missing_ok=True)
    return target


def _write_through(target: Path, data: bytes, where: str) -> None:
    # A FIFO without a reader would block open() forever: ask without blocking, then write
    # blocking (the reader sets the pace).
    try:
        fd = os.open(target, os.O_WRONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as error:
        if error.errno == errno.ENXIO:
            raise OutputError(f"cannot write {where}: no process is reading the FIFO") from None
        raise
    fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~os.O_NONBLOCK)
    with open(fd, "wb") as stream:
        stream.write(data)


def write_text(path: str | os.PathLike, text: str, *, label: str | None = None) -> Path:
    return write_bytes(path, text.encode(), label=label)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def json_ready(data):
    """`data` with every non-finite float replaced by None, and the replaced keys.

    JSON has no Infinity or NaN (Python's json writes them, other readers reject the file).

    Returns:
      (clean data, {dotted key: "inf" | "-inf" | "nan"}) for what was replaced.
    """
    replaced: dict[str, str] = {}

    def clean(value, key):
        if isinstance(value, float) and not math.isfinite(value):
            replaced[key] = str(value)
            return None
        if isinstance(value, dict):
            return {k: clean(v, f"{key}.{k}" if key else str(k)) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v, f"{key}[{i}]") for i, v in enumerate(value)]
        return value

    return clean(data, ""), replaced


_NUMBER_LIST = re.compile(r"\[\s*([-+0-9.eE]+(?:,\s*[-+0-9.eE]+)*)\s*\]")


def json_text(data: dict, *, indent: int = 1, number_rows: bool = False) -> str:
    """The one JSON writer of the harness: every command's JSON file goes through it.

    JSON has no Infinity or NaN: such a value is written as null and named, with what it was,
    under "non_finite" (e.g. {"realised_cost": "inf"}), so a reader can tell null from absent;
    allow_nan=False makes sure none slips through.

    Args:
      indent: spaces per level.
      number_rows: each innermost list of numbers on one line (matrices read as rows).
    """
    data, replaced = json_ready(data)
    if replaced:
        data = {**data, "non_finite": replaced}
    text = json.dumps(data, indent=indent, allow_nan=False)
    if number_rows:
        text = _NUMBER_LIST.sub(_one_line_list, text)
    return text + "\n"


def _one_line_list(match: re.Match) -> str:
    return "[" + ", ".join(n.strip() for n in match.group(1).split(",")) + "]"
