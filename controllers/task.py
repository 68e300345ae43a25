"""The free-flyer problem of the seed report, as one validated, frozen value."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controllers.model import CONTROL_DIM, STATE_DIM, double_integrator, zoh

# Symmetry and semi-definiteness are checked to this relative tolerance: user matrices typed as
# decimals are symmetric only to rounding, and an eigenvalue of -1e-12 * ||Q|| is zero.
_MATRIX_RTOL = 1e-9


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.flags.writeable = False
    return array


def _vector(name: str, value: Any, n: int) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a list of {n} numbers, got {value!r}") from None
    if array.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got shape {array.shape}: {value!r}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return _frozen(array)


def _matrix(name: str, value: Any, n: int, *, definite: bool) -> np.ndarray:
    """A weight given as a scalar (times I), a diagonal (n,) or a full (n, n) matrix."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, {n} numbers or a {n}x{n} matrix, "
                         f"got {value!r}") from None
    if array.ndim == 0:
        array = array * np.eye(n)
    elif array.shape == (n,):
        array = np.diag(array)
    if array.shape != (n, n):
        raise ValueError(f"{name} must be a number, {n} numbers or a {n}x{n} matrix, "
                         f"got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    scale = max(np.abs(array).max(), 1.0)
    if np.abs(array - array.T).max() > _MATRIX_RTOL * scale:
        raise ValueError(f"{name} must be symmetric, got {array.tolist()}")
    array = (array + array.T) / 2
    smallest = np.linalg.eigvalsh(array).min()
    if definite and smallest <= _MATRIX_RTOL * scale:
        raise ValueError(f"{name} must be positive definite, smallest eigenvalue {smallest:.3g}")
    if not definite and smallest < -_MATRIX_RTOL * scale:
        raise ValueError(f"{name} must be positive semi-definite, "
                         f"smallest eigenvalue {smallest:.3g}")
    return _frozen(array)


@dataclass(frozen=True, eq=False)
class Task:
    """Start, goal, bounds, weights and horizon; defaults are the seed report's problem.

    Weights accept a scalar (times I), a diagonal or a full matrix and are stored as matrices.
    Change a field with `dataclasses.replace(task, a_max=3.0)`; every value is validated.

    Attributes:
      x_start: (4,) initial state [px, py, vx, vy].
      x_goal: (4,) desired final state.
      a_max: bound on the acceleration norm, ||u_k||_2 <= a_max.
      K: the trajectory has controls u_0..u_K and states x_0..x_{K+1}.
      dt: control interval in seconds (zero-order hold).
      Q, Q_terminal: (4, 4) state weights, symmetric PSD.
      R: (2, 2) control weight, symmetric PD.
      wind_covariance: (4, 4) covariance of the per-step disturbance w_k (eq. 10), PSD.
    """

    x_start: Any = (-4.0, 0.0, -1.0, 2.0)
    x_goal: Any = (0.0, 0.0, 0.0, 0.0)
    a_max: float = 2.0
    K: int = 50
    dt: float = 0.1
    Q: Any = 3.0
    Q_terminal: Any = 5.0
    R: Any = 1.0
    wind_covariance: Any = field(default=(0.0, 0.0, 0.1, 0.1))

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        put("x_start", _vector("x_start", self.x_start, STATE_DIM))
        put("x_goal", _vector("x_goal", self.x_goal, STATE_DIM))
        if isinstance(self.K, bool) or not isinstance(self.K, (int, np.integer)) or self.K < 1:
            raise ValueError(f"K must be an integer >= 1, got {self.K!r}")
        put("K", int(self.K))
        for name in ("a_max", "dt"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
                    or not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
            put(name, float(value))
        put("Q", _matrix("Q", self.Q, STATE_DIM, definite=False))
        put("Q_terminal", _matrix("Q_terminal", self.Q_terminal, STATE_DIM, definite=False))
        put("R", _matrix("R", self.R, CONTROL_DIM, definite=True))
        put("wind_covariance",
            _matrix("wind_covariance", self.wind_covariance, STATE_DIM, definite=False))

    def discrete_model(self) -> tuple[np.ndarray, np.ndarray]:
        """(A_d: (4, 4), B_d: (4, 2)), the exact ZOH model over dt that controllers plan on."""
        return zoh(*double_integrator(), self.dt)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: arrays as nested lists."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _plain(value: Any) -> Any:
    return value.tolist() if isinstance(value, np.ndarray) else value
