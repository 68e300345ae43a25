"""Progress of a campaign on stderr."""

from __future__ import annotations

import sys
import time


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
