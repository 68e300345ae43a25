"""Side-by-side timing: every contender runs once per round, rounds interleaved, so machine
noise hits all of them alike; medians and percentiles over the rounds are reported."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def interleaved(contenders: dict[str, Callable[[], object]], *, rounds: int,
                warmup: int = 2) -> dict[str, np.ndarray]:
    """Seconds per call of each contender: {name: (rounds,)}."""
    for _ in range(warmup):
        for fn in contenders.values():
            fn()
    times = {name: np.empty(rounds) for name in contenders}
    for r in range(rounds):
        for name, fn in contenders.items():
            started = time.perf_counter()
            fn()
            times[name][r] = time.perf_counter() - started
    return times
