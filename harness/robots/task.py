"""RobotTask: the problem of a robot of another package, as one frozen value (the point mass
has controllers.task.Task, the free-flyer controllers.freeflyer.FreeFlyerTask): from x_start
to x_goal in `duration` seconds, each control held for dt, in the wind's kicks.

Its sizes are checked against its robot when a scenario is (harness.scenarios.robot_checks):
this value knows the numbers, the robot knows how many there must be.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np


def _state(name: str, value: Any) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        array = np.array([np.nan])
    if array.ndim != 1 or not len(array) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be a list of finite numbers (one per state), "
                         f"got {value!r}")
    array.flags.writeable = False
    return array


def _covariance(value: Any) -> np.ndarray:
    """A number (the same variance on every channel: kept (1, 1) until the robot says how many
    channels), the diagonal, or a full symmetric PSD matrix."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        array = np.array([[np.nan]])
    if array.ndim == 0:
        array = array.reshape(1, 1)
    elif array.ndim == 1:
        array = np.diag(array)
    if array.ndim != 2 or array.shape[0] != array.shape[1] or not np.all(np.isfinite(array)):
        raise ValueError(f"wind_covariance must be a number, one number per disturbance channel "
                         f"or a square matrix of finite numbers, got {value!r}")
    scale = max(1.0, float(np.abs(array).max()))
    # Symmetric and PSD to the rounding of numbers typed as decimals (as controllers.task).
    if np.abs(array - array.T).max() > 1e-9 * scale or \
            np.linalg.eigvalsh((array + array.T) / 2).min() < -1e-9 * scale:
        raise ValueError(f"wind_covariance must be symmetric positive semi-definite, "
                         f"got {value!r}")
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class RobotTask:
    """Go from x_start to x_goal in `duration` seconds, each control held for dt.

    Attributes:
      x_start, x_goal: (n,) states, in the robot's state order.
      dt: control interval [s] (zero-order hold).
      duration: episode length [s], a whole number of control intervals.
      wind_covariance: (k, k) covariance of the per-interval kick on the robot's k disturbance
        channels (its world wrench, held over the interval: the seed's eq. (10) law); a number
        is a variance on every channel, k numbers the diagonal. 0: no kicks.
    """

    x_start: Any
    x_goal: Any
    dt: float = 0.1
    duration: float = 10.0
    wind_covariance: Any = 0.0

    def __post_init__(self):
        object.__setattr__(self, "x_start", _state("x_start", self.x_start))
        object.__setattr__(self, "x_goal", _state("x_goal", self.x_goal))
        object.__setattr__(self, "wind_covariance", _covariance(self.wind_covariance))
        for name in ("dt", "duration"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float, np.number)) and not isinstance(value, bool)
                    and np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        intervals = self.duration / self.dt
        if abs(intervals - round(intervals)) > 1e-9 * intervals:
            raise ValueError(f"duration {self.duration} is not a whole number of control "
                             f"intervals dt = {self.dt}")

    def on_channels(self, k: int) -> RobotTask:
        """This task with its wind covariance on the robot's k channels: a number given alone
        is the same variance on each (the Scenario holding it knows k; this value does not)."""
        cov = self.wind_covariance
        if cov.shape == (1, 1) and k != 1:
            return replace(self, wind_covariance=float(cov[0, 0]) * np.eye(k))
        return self

    def to_dict(self) -> dict[str, Any]:
        return {"x_start": self.x_start.tolist(), "x_goal": self.x_goal.tolist(),
                "dt": self.dt, "duration": self.duration,
                "wind_covariance": self.wind_covariance.tolist()}

    @property
    def steps(self) -> int:
        """Control intervals in the episode."""
        return round(self.duration / self.dt)
