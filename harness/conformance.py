"""Is the MJCF plant the planning model? Linearise one control interval of physics and compare
it with the (A_d, B_d) the controllers plan on."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from controllers.task import Task
from harness.plants.mujoco import MujocoPlant

# Centred differences have no truncation error on a linear map and O(eps^2) on a smooth one
# (~1e-8 here); rounding is n steps x 2.2e-16 x |x| (~4) / (2 eps) = 4e-10 for 100 steps.
# The tolerance 1e-6 sits two decades above both, yet 50x below the smallest real departure
# we care to see (Euler at 1 kHz misplaces B_d by h dt / 2 = 5e-5).
FD_EPS = 1e-4
DEFAULT_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class Conformance:
    """Physics over one control interval against the planning model.

    Attributes:
      A_plant: (4, 4), B_plant: (4, 2) physics linearised over dt (B per unit acceleration).
      A_model: (4, 4), B_model: (4, 2) the exact ZOH model.
      tolerance: largest entry difference allowed.
    """

    A_plant: np.ndarray
    B_plant: np.ndarray
    A_model: np.ndarray
    B_model: np.ndarray
    tolerance: float

    @property
    def A_error(self) -> float:
        return float(np.abs(self.A_plant - self.A_model).max())

    @property
    def B_error(self) -> float:
        return float(np.abs(self.B_plant - self.B_model).max())

    @property
    def passed(self) -> bool:
        return max(self.A_error, self.B_error) <= self.tolerance

    def worst_entries(self) -> list[tuple[str, float, float]]:
        """(name, plant, model) of the largest difference in A and in B."""
        out = []
        for name, plant, model in (("A", self.A_plant, self.A_model),
                                   ("B", self.B_plant, self.B_model)):
            i, j = np.unravel_index(np.argmax(np.abs(plant - model)), plant.shape)
            out.append((f"{name}[{i},{j}]", float(plant[i, j]), float(model[i, j])))
        return out


def simulate_interval(plant: MujocoPlant, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """x_{k+1} (4,) after one control interval of physics from x holding u, no wind."""
    model, data, robot = plant.model, plant.data, plant.robot
    mujoco.mj_resetData(model, data)
    data.qpos[robot.qpos], data.qvel[robot.qvel] = x[:2], x[2:]
    data.ctrl[robot.actuators] = plant.mass * np.asarray(u)
    mujoco.mj_step(model, data, plant.steps_per_interval)
    return np.concatenate([data.qpos[robot.qpos], data.qvel[robot.qvel]])


def linearise_interval(plant: MujocoPlant, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray,
                                                                                     np.ndarray]:
    """d x_{k+1} = A dx_k + B du_k over one control interval of physics, about (x, u).

    Centred finite differences of the whole interval through mj_step, so they see the
    integrator, damping, mass, gear and anything else in the file. (MuJoCo's own
    mjd_transitionFD refuses RK4, the default; for the other integrators the tests check this
    against mjd_transitionFD composed over the physics steps.) B is per unit commanded
    acceleration, ctrl = mass * u.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    A = np.empty((4, 4))
    B = np.empty((4, 2))
    for i in range(4):
        step = np.zeros(4)
        step[i] = FD_EPS
        A[:, i] = (simulate_interval(plant, x + step, u)
                   - simulate_interval(plant, x - step, u)) / (2 * FD_EPS)
    for i in range(2):
        step = np.zeros(2)
        step[i] = FD_EPS
        B[:, i] = (simulate_interval(plant, x, u + step)
                   - simulate_interval(plant, x, u - step)) / (2 * FD_EPS)
    return A, B


def check_model(plant: MujocoPlant, task: Task, *,
                tolerance: float = DEFAULT_TOLERANCE) -> Conformance:
    """Linearise physics at the task's start state with zero control and compare."""
    A_plant, B_plant = linearise_interval(plant, task.x_start, np.zeros(2))
    A_model, B_model = task.discrete_model()
    return Conformance(A_plant, B_plant, A_model, B_model, float(tolerance))
