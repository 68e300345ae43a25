"""Plants: the ideal ZOH model (analytic) and physics (MuJoCo), one interface."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Plant(Protocol):
    """What the runner drives. The analytic and MuJoCo plants are interchangeable.

    A plant steps at its own physics timestep; a control interval is dt / timestep steps.
    The disturbance is the interval's velocity kick w_k of eq. (10); each plant applies it in
    its own physical way (the analytic one adds it at the end of the interval, as the seed
    does; the MuJoCo one pushes with a constant force over the interval).
    """

    timestep: float
    steps_per_interval: int

    def reset(self, x0: np.ndarray) -> None: ...

    def advance(self, u: np.ndarray, w: np.ndarray, n_steps: int) -> np.ndarray:
        """Hold u (2,) for n_steps physics steps under the kick w (4,) of the current interval.

        Returns:
          (n_steps, 4) the state after each physics step.
        """
        ...

    def state(self) -> np.ndarray:
        """(4,) the measured state [px, py, vx, vy]."""
        ...
