"""A weight matrix's diagonal entries by the robot's channel names, `task.Q[px,py]`: what
`--set 'task.Q[px,py]=5'` sets (harness.scenarios.overrides) and `tune --param
'task.Q[px,py]=log[...]'` samples (harness.tune.channels), parsed and looked up here for both.
"""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np

from harness.errors import ParameterError

# The weight keys a selector may follow, and which of the robot's channels index them.
WEIGHTS = {"task.Q": "states", "task.Q_terminal": "states", "task.R": "controls"}
_SELECTED = re.compile(r"^(?P<key>[^\[\]]+)\[(?P<inner>[^\[\]]*)\]$")


def split_selector(key: str) -> tuple[str, str | None]:
    """`task.Q[px,py]` -> ("task.Q", "px,py"); a key without brackets -> (key, None)."""
    found = _SELECTED.match(key.strip())
    return (found["key"].strip(), found["inner"]) if found else (key, None)


def parse_channels(text: str, inner: str, label: str = "`param`") -> tuple[str, ...]:
    """`px, py` (inside the brackets after the key) as names; the names are checked against a
    robot by channel_indices.

    Raises:
      ParameterError: an empty name, or one given twice in the brackets.
    """
    names = tuple(n.strip() for n in inner.split(","))
    if not all(names):
        raise ParameterError(f"{label} {text!r}: empty channel name in [{inner}]; expected "
                             f"KEY[NAME,NAME,...]=" + ("KIND[...]" if label == "`param`"
                                                       else "VALUE"))
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ParameterError(f"{label} {text!r}: channel {twice[0]!r} named twice in "
                             f"[{inner}]; name it once")
    return names


def channel_indices(robot_name: str, key: str, names: tuple[str, ...], said: str
                    ) -> tuple[int, ...]:
    """The diagonal indices of `names` among the robot's channels that index `key`.

    Raises:
      ParameterError: `said`, then the unknown name and the robot's channels.
    """
    from harness import robots

    robot = robots.get(robot_name)
    kind = WEIGHTS[key]
    channels = [c.name for c in getattr(robot, kind)]
    for name in names:
        if name not in channels:
            raise ParameterError(f"{said}: robot {robot.name} has no {kind[:-1]} {name!r}; "
                                 f"its {kind}: {', '.join(channels)}")
    return tuple(channels.index(name) for name in names)


def with_diagonal(scenario: Any, key: str, inner: str, text: str, assignment: str) -> str:
    """`--set KEY[NAMES]=VALUE` as `KEY=MATRIX`: the scenario's matrix (a number or a diagonal
    made whole) with the named diagonal entries set to VALUE (one number for all, or a list of
    one per channel), the rest kept.

    Raises:
      ParameterError: naming the assignment, what was wrong and what is accepted.
    """
    said = f"--set {assignment!r}"
    if key not in WEIGHTS:
        raise ParameterError(f"{said}: channels select diagonal entries of "
                             f"{', '.join(WEIGHTS)}, not of {key}; give {key}=VALUE")
    names = parse_channels(assignment, inner, label="--set")
    indices = channel_indices(scenario.robot, key, names, said)
    try:
        value = np.asarray(json.loads(text), dtype=float)
    except (json.JSONDecodeError, TypeError, ValueError):
        value = np.array([np.nan])
    if value.ndim > 1 or value.size not in (1, len(names)) or not np.all(np.isfinite(value)):
        raise ParameterError(f"{said}: expected a number or a list of {len(names)} numbers "
                             f"(one per channel), got {text.strip()!r}")
    from harness import robots

    section, field = key.split(".", 1)
    size = len(getattr(robots.get(scenario.robot), WEIGHTS[key]))
    matrix = np.asarray(getattr(getattr(scenario, section), field), dtype=float)
    matrix = (matrix * np.eye(size) if matrix.ndim == 0 else
              np.diag(matrix) if matrix.ndim == 1 else matrix.copy())
    if matrix.shape != (size, size):
        raise ParameterError(f"{said}: {key} is {matrix.shape}, not {size}x{size} over the "
                             f"robot's {WEIGHTS[key]}")
    matrix[indices, indices] = np.broadcast_to(value.reshape(-1), (len(names),))
    return json.dumps(matrix.tolist())
