"""What a seed is, said once: every command, suite and campaign checks seeds here.

numpy's SeedSequence takes integers >= 0 only, and a campaign stores seeds in an int64 column
(MAX_SEED).
"""

from __future__ import annotations

from harness.errors import ParameterError

MAX_SEED = 2**63 - 1


def seed_problem(value) -> str | None:
    """Why `value` is not a seed ("must be an integer >= 0, got -1"), or None when it is one.

    Any size: one episode takes any seed numpy does; only a campaign's column bounds them
    (seed_range).
    """
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        return f"must be an integer >= 0, got {value!r}"
    return None


def count_problem(value) -> str | None:
    """Why `value` is not a number of seeds ("must be >= 1, got 0"), or None."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        return f"must be >= 1, got {value!r}"
    return None


def seed_range(first: int, count: int) -> range:
    """Seeds first .. first + count - 1.

    Raises:
      ParameterError: naming `first_seed` or `seeds`: a first seed that is not one, a count
        below 1, or a last seed beyond MAX_SEED.
    """
    problem = seed_problem(first)
    if problem is not None:
        raise ParameterError(f"`first_seed` {problem}")
    problem = count_problem(count)
    if problem is not None:
        raise ParameterError(f"`seeds` {problem}")
    if first + count - 1 > MAX_SEED:
        raise ParameterError(f"`first_seed` + `seeds` - 1 = {first + count - 1} is beyond the "
                             f"largest seed a campaign stores ({MAX_SEED}, an int64)")
    return range(first, first + count)
