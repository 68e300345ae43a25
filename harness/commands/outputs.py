"""The files a command means to write, so that an error or Ctrl-C can say which it wrote."""

from __future__ import annotations

import os
import stat


class Outputs:
    """The files a command means to write, so that an error or Ctrl-C can say which it wrote.

    A regular file counts as written when a new file is under its name (every write renames a
    new file into place, so the identity changes exactly then); a device or FIFO once its
    write returned.
    """

    def __init__(self):
        self._planned: dict[str, tuple | None] = {}
        self._through: set[str] = set()

    def plan(self, path: str | os.PathLike) -> None:
        self._planned.setdefault(str(path), _identity(path))

    def wrote(self, path: str | os.PathLike) -> None:
        self._through.add(str(path))

    def _written(self, path: str) -> bool:
        now = _identity(path)
        return path in self._through or (now is not None and now[0] and
                                         now != self._planned[path])

    def report(self) -> str:
        """'wrote A; not written: B', or '' when the command meant to write nothing."""
        written = [p for p in self._planned if self._written(p)]
        missing = [p for p in self._planned if p not in written]
        parts = [f"wrote {', '.join(written)}"] if written else []
        if missing:
            parts.append(f"not written: {', '.join(missing)}")
        return "; ".join(parts)


def _identity(path) -> tuple | None:
    """(is regular, device, inode, mtime, size), or None when there is nothing there."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return (stat.S_ISREG(st.st_mode), st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size)

