"""Diagonal weights by channel: `--param 'task.Q[px,py]=log[0.01,100]'` samples one number for
the diagonal entries of task.Q on the robot's states px and py (task.R: its controls).

Entries no parameter names keep the starting matrix's (the scenario's, after `--set`), and the
parameters on one key make ONE `KEY=[[...]]` assignment per candidate, so the candidate still
replays with `run --set`.

The starting matrix must be diagonal. Keeping its off-diagonal entries was the other choice,
but then the ends of each range, checked one at a time before any episode (check_space), would
no longer vouch for their combinations: with off-diagonal terms two entries sampled low
together can make the matrix indefinite although each alone was accepted. On a diagonal
matrix each entry is its own condition (positive, or >= 0), so the ends checked alone are the
whole check.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from harness.errors import ParameterError
from harness.scenarios.channels import WEIGHTS, channel_indices, parse_channels

__all__ = ["WEIGHTS", "combine", "indices_of", "parse_channels", "resolve"]

def resolve(params: Sequence, scenario: Any) -> dict[str, tuple[tuple[float, ...], ...]]:
    """Check the channel parameters against `scenario` and its robot; return each selected
    key's starting matrix (its value in `scenario`) and set each parameter's indices.

    Returns:
      {key: starting matrix as tuples}; the caller binds `indices` and `start` to each Param.

    Raises:
      ParameterError: a selector on a key that is no weight matrix, an unknown channel name,
        a channel named by two parameters of one key, a key also given whole, or a starting
        matrix that is not diagonal.
    """
    from harness import robots

    robot = robots.get(scenario.robot)
    whole = {p.key for p in params if not p.channels}
    starts: dict[str, tuple[tuple[float, ...], ...]] = {}
    named: dict[tuple[str, str], str] = {}
    for param in (p for p in params if p.channels):
        if param.key not in WEIGHTS:
            raise ParameterError(f"`param` {param.text!r}: channels select diagonal entries of "
                                 f"{', '.join(WEIGHTS)}, not of {param.key}; give "
                                 f"{param.key}=KIND[...]")
        if param.key in whole:
            raise ParameterError(f"`param` {param.key} given both whole and by channels "
                                 f"({param.text!r}); give it one way")
        if param.kind == "choice":
            raise ParameterError(f"`param` {param.text!r}: a diagonal entry is a number; give "
                                 f"its channels float[...], log[...] or int[...]")
        channels = [c.name for c in getattr(robot, WEIGHTS[param.key])]
        channel_indices(robot.name, param.key, param.channels, f"`param` {param.text!r}")
        for name in param.channels:
            if (param.key, name) in named:
                raise ParameterError(f"`param` {param.key} channel {name!r} named by "
                                     f"{named[param.key, name]!r} and {param.text!r}; name "
                                     f"each channel once")
            named[param.key, name] = param.text
        if param.key not in starts:
            starts[param.key] = _diagonal_start(param, scenario, len(channels))
    return starts


def indices_of(param: Any, scenario: Any) -> tuple[int, ...]:
    """The diagonal indices of `param`'s channels in its key's matrix (resolve checked them)."""
    return channel_indices(scenario.robot, param.key, param.channels, f"`param` {param.text!r}")


def _diagonal_start(param: Any, scenario: Any, size: int) -> tuple[tuple[float, ...], ...]:
    section, field = param.key.split(".", 1)
    matrix = np.asarray(getattr(getattr(scenario, section), field), dtype=float)
    if matrix.shape != (size, size):
        raise ParameterError(f"`param` {param.text!r}: {param.key} is {matrix.shape}, not "
                             f"{size}x{size} over the robot's {WEIGHTS[param.key]}")
    if np.any(matrix != np.diag(np.diag(matrix))):
        raise ParameterError(f"`param` {param.text!r}: the starting {param.key} is not "
                             f"diagonal ({json.dumps(matrix.tolist())}); channels set diagonal "
                             f"entries of a diagonal matrix: --set {param.key} diagonal, or "
                             f"tune it whole")
    return tuple(tuple(float(v) for v in row) for row in matrix)


def combine(params: Sequence, values: Mapping[str, Any]) -> list[str]:
    """One `KEY=VALUE` per key: a whole parameter's own, and for each key selected by channels
    its starting matrix with every named diagonal entry set to its parameter's value (in the
    order the keys first appear among `params`).

    Args:
      values: each parameter's value by its name (Param.name).
    """
    out: list[str] = []
    matrices: dict[str, np.ndarray] = {}
    for param in params:
        value = values[param.name]
        if not param.channels:
            out.append(param.assignment(value))
            continue
        if param.key not in matrices:
            matrices[param.key] = np.array(param.start, dtype=float)
            out.append(param.key)  # a place held for the matrix, filled below
        for index in param.indices:
            matrices[param.key][index, index] = float(value)
    return [f"{a}={_matrix_text(matrices[a])}" if a in matrices else a for a in out]


def _matrix_text(matrix: np.ndarray) -> str:
    # JSON writes each float as its repr: the replayed matrix is the sampled one, bit for bit.
    return json.dumps(matrix.tolist(), separators=(",", ":"))
