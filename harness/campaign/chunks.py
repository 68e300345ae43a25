"""Chunks: how a configuration's seeds are cut for the workers, and which chunks re-run a seed
on a fresh controller (the `replayed` column)."""

from __future__ import annotations

import math
from collections.abc import Sequence

# A chunk is at most this many seeds: big enough that scheduling costs nothing next to the
# episodes, small enough that a kill loses little and the progress bar moves.
MAX_CHUNK = 25


def chunk_size(todo: int, workers: int) -> int:
    """A quarter of what is left per worker, at most MAX_CHUNK (see chunk_sizes)."""
    return max(1, min(MAX_CHUNK, math.ceil(todo / (4 * workers))))


def chunk_sizes(todo: int, workers: int) -> list[int]:
    """The sizes of a configuration's consecutive chunks of `todo` seeds: each chunk_size of
    what is left, so they shrink toward the end (MAX_CHUNK, ..., 2, 1). The workers then
    finish together: equal chunks of 25 left one worker idle for up to a chunk (~0.7 s of
    mpc-wind on MuJoCo) while another ran its last, and the one that drew the extra replay
    episodes (below) fell behind; small last chunks even both out."""
    sizes = []
    while todo > 0:
        sizes.append(chunk_size(todo, workers))
        todo -= sizes[-1]
    return sizes


# About one episode in REPLAY_EVERY of a configuration is run again on a fresh controller (the
# `replayed` column). It was one a chunk (~4 % of the episodes at 25 a chunk, ~4 % of a
# campaign's time); a controller that keeps state across reset or draws unseeded numbers
# differs on nearly every seed, so one check in a hundred episodes still flags it, at 1 %.
REPLAY_EVERY = 100


def replay_chunks(sizes: Sequence[int], *, start: int = 0, ensure: bool = True) -> set[int]:
    """Which of a configuration's chunks (of `sizes` seeds, in order) re-run their last seed
    on a fresh controller: those holding its episode number 50, 150, 250, ... (one every
    REPLAY_EVERY, none in the first chunk of a large campaign, which a worker runs on a fresh
    Setup), or, with `ensure`, the last chunk when none does: every configuration is checked
    at least once.

    Args:
      start: the configuration's episodes already on disk (a resume): the count goes on from
        there, so that validate's rounds of a few seeds each check one in REPLAY_EVERY too.
      ensure: False when one of those episodes was checked already (run_campaigns asks the
        directory): a resume owes no check of its own. Validate's rounds re-ran a seed every
        round otherwise: 70 extra episodes, ~25 %, on the shipped suite's 266.
    """
    checked, begin = set(), start
    for k, size in enumerate(sizes):
        first = -(-(begin - REPLAY_EVERY // 2) // REPLAY_EVERY)  # the marks in [begin, end)
        if REPLAY_EVERY * first + REPLAY_EVERY // 2 < begin + size:
            checked.add(k)
        begin += size
    if not checked and ensure and sizes:
        checked = {len(sizes) - 1}
    return checked
