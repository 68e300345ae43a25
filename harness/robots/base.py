"""What a robot definition holds (harness.robots): frozen values and plain functions, nothing
of MuJoCo or Rerun (the plant and the recorders read the names and draw from them)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Channel:
    """One named coordinate (a state, a control, a disturbance channel) and its unit."""

    name: str
    unit: str

    def __str__(self) -> str:
        return f"{self.name} [{self.unit}]"


@dataclass(frozen=True)
class NormBall:
    """||u||_2 <= radius, the radius a field of the task (the point mass: task.a_max)."""

    radius_field: str

    def radius(self, task: Any) -> float:
        return float(getattr(task, self.radius_field))

    def describe(self, task: Any) -> str:
        return f"||u||_2 <= task.{self.radius_field} = {self.radius(task):g}"

    def excess(self, controls: np.ndarray, task: Any) -> np.ndarray:
        """(p,) how far each control row's norm is outside the ball (0 inside)."""
        controls = np.asarray(controls, dtype=float)
        if controls.size == 0:
            return np.zeros(len(controls))
        return np.maximum(np.linalg.norm(controls, axis=1) - self.radius(task), 0.0)


# A control counts as outside its box beyond this, in its units (newtons for a thruster): the
# controllers clip to the box and MuJoCo clamps ctrl to ctrlrange, so anything past rounding
# (1e-12 N of a 1.5 N thrust) would be a controller or plant that does not respect it.
BOX_ATOL = 1e-9


@dataclass(frozen=True)
class Box:
    """low <= u_i <= high for every actuator i; low fixed (0: a thruster only pushes), high
    a number, or the name of a field of the task's robot figures (the free-flyer's
    "f_max": task.robot.f_max, which its task carries with the mass and lever arms)."""

    low: float
    high_field: float | str

    def high(self, task: Any) -> float:
        if isinstance(self.high_field, str):
            return float(getattr(task.robot, self.high_field))
        return float(self.high_field)

    def describe(self, task: Any) -> str:
        where = f"task.robot.{self.high_field} = " if isinstance(self.high_field, str) else ""
        return f"{self.low:g} <= u_i <= {where}{self.high(task):g}"

    def excess(self, controls: np.ndarray, task: Any) -> np.ndarray:
        """(p,) how far each control row is outside the box (0 inside), in control units."""
        controls = np.asarray(controls, dtype=float)
        if controls.size == 0:
            return np.zeros(len(controls))
        over = np.maximum(controls - self.high(task), self.low - controls)
        return np.maximum(over.max(axis=1), 0.0)


@dataclass(frozen=True)
class LinearModel:
    """x' = A x + B u, discretised by the exact ZOH (controllers.model.zoh): the runner's
    ZOHPropagator predicts its holds."""

    matrices: Callable[[], tuple[np.ndarray, np.ndarray]]
    integrator: str = "exact ZOH"


@dataclass(frozen=True)
class NonlinearModel:
    """x' = f(x, u) + G w, with its Jacobians, discretised by RK4 over a held control.

    Attributes:
      step: step(x (..., n), u (..., m), dt, task, substeps=, disturbance=(..., k)) -> x'
        (..., n): `substeps` RK4 steps over dt holding u and the disturbance w.
      step_jacobians: step_jacobians(x (n,), u (m,), dt, task) -> (x', A_d (n, n),
        B_d (n, m)) of one RK4 step, exact for the discrete map.
      jacobians: jacobians(x, u, task) -> (A (n, n), B (n, m)) = (df/dx, df/du), continuous.
      integrator: how it is discretised, in words.
    """

    step: Callable[..., np.ndarray]
    step_jacobians: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]
    jacobians: Callable[..., tuple[np.ndarray, np.ndarray]]
    integrator: str = "RK4 over the held control"


@dataclass(frozen=True)
class Drawing:
    """How a recording draws the robot in the plane.

    Attributes:
      outline: (k, 2) body-frame corners of its outline [m] (a closed polygon), drawn turned by
        the heading state when there is one.
      heading: index of the heading state, or None (the body does not turn).
      thrusters: (m, 2) body-frame position of each actuator's thrust and (m, 2) its unit
        direction, or None where a control is no thruster (the point mass's acceleration).
    """

    outline: tuple[tuple[float, float], ...]
    heading: int | None = None
    thruster_positions: tuple[tuple[float, float], ...] | None = None
    thruster_directions: tuple[tuple[float, float], ...] | None = None


@dataclass(frozen=True)
class Robot:
    """One robot, as data.

    Attributes:
      name: how scenarios name it (Scenario.robot) and `list` shows it.
      description: one line.
      model: its MJCF file: a bare name in the project's models/, or a path (a robot of
        another package ships its own; its scenarios name it in sim.model).
      states, controls: the state and control channels, in order, with units.
      joints: MuJoCo joints whose qpos then qvel are the state, in the state's order.
      actuators: MuJoCo actuators whose ctrl is the control, in the control's order.
      body: the MuJoCo body the wind pushes (xfrc_applied).
      control_set: NormBall or Box.
      disturbances: the channels the wind drives, as the kicks' columns (the point mass: the
        velocity kicks of the seed's eq. 10; the free-flyer: world force and torque).
      controllers: its built-in controller names (a scenario may name any of them, or a
        user's module:factory).
      build_controller: build_controller(name, scenario, plan) -> a function returning a fresh
        controller of that built-in name (one of `controllers`); None for the point mass, whose
        controllers harness.experiment builds.
      planner: planner(task) -> its nominal plan (an object whose `states` (K + 1, n) every
        view draws as the reference; `converged`, `iterations`, `defect`, `fuel` and
        `solve_time` [s] are reported where it has them), raising
        controllers.trajectory.TrajectoryError where the task has none; None: the robot has
        no planner, and its controllers run without a reference.
      default_controller: what `validate` validates on it when no controller is named: one of
        `controllers` or a MODULE:FACTORY (the MPC of the built-in robots).
      scenarios: the named scenarios it brings, name -> a function returning the Scenario (a
        robot of another package; the built-in robots' are in harness.scenarios.named).
      planning_model: LinearModel or NonlinearModel.
      goal_error: goal_error(x (..., n), goal (n,)) -> (..., n), angles wrapped.
      position: the state indices of the position in the plane.
      drawing: how a recording draws it.
      wrench_columns: the columns of MuJoCo's xfrc_applied[body] (F_x, F_y, F_z, T_x, T_y,
        T_z = 0..5) each disturbance channel pushes, held as a constant wrench over its
        control interval (harness.plants.mujoco_robot); None for the point mass, whose kicks
        are velocity changes its own plant turns into a force (harness.plants.mujoco).
      arrives_radius: the radius [m, the position's unit] of its shipped `arrives`
        requirement: inside it around the goal position for the episode's last second
        (harness.requirements.shipped; the point mass's is the seed's 0.5 m).
    """

    name: str
    description: str
    model: str
    states: tuple[Channel, ...]
    controls: tuple[Channel, ...]
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    body: str
    control_set: NormBall | Box
    disturbances: tuple[Channel, ...]
    controllers: tuple[str, ...]
    planning_model: LinearModel | NonlinearModel
    goal_error: Callable[[np.ndarray, np.ndarray], np.ndarray]
    drawing: Drawing
    position: tuple[int, int] = (0, 1)
    wrench_columns: tuple[int, ...] | None = None
    build_controller: Callable[[str, Any, Any], Callable[[], Any]] | None = None
    planner: Callable[[Any], Any] | None = None
    scenarios: Mapping[str, Callable[[], Any]] = field(default_factory=dict)
    default_controller: str = "mpc"
    arrives_radius: float = 0.1

    def __post_init__(self):
        if 2 * len(self.joints) != len(self.states):
            raise ValueError(f"robot {self.name}: its state is the qpos then the qvel of its "
                             f"joints, 2 states a joint: {len(self.joints)} joints need "
                             f"{2 * len(self.joints)} states, got {len(self.states)}")
        names = [c.name for c in (*self.states, *self.controls)]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"robot {self.name}: {repeated[0]!r} names two of its state and "
                             f"control channels; give each its own name (requirements and "
                             f"trajectory files read them by name)")
        n = len(self.states)
        if len(self.position) != 2 or len(set(self.position)) != 2 or not all(
                isinstance(i, int) and 0 <= i < n for i in self.position):
            raise ValueError(f"robot {self.name}: position must be two different state indices "
                             f"(0 to {n - 1}) of its position in the plane, got "
                             f"{self.position!r}")
        if len(self.actuators) != len(self.controls):
            raise ValueError(f"robot {self.name}: {len(self.controls)} controls need as many "
                             f"actuators, got {len(self.actuators)}")
        columns = self.wrench_columns
        if columns is not None and (len(columns) != len(self.disturbances)
                                    or not set(columns) <= set(range(6))):
            raise ValueError(f"robot {self.name}: wrench_columns must give one column of "
                             f"xfrc_applied (0-5: F_x, F_y, F_z, T_x, T_y, T_z) per disturbance "
                             f"channel ({len(self.disturbances)}), got {columns!r}")
        if self.controllers and self.build_controller is None and self.name != "point-mass":
            raise ValueError(f"robot {self.name}: built-in controllers "
                             f"{', '.join(self.controllers)} need build_controller")
        if ":" not in self.default_controller and self.default_controller not in self.controllers:
            raise ValueError(f"robot {self.name}: default_controller {self.default_controller!r} "
                             f"(what validate runs when none is named) is none of its "
                             f"controllers ({', '.join(self.controllers) or 'none'}); name one "
                             f"of them or a MODULE:FACTORY")

    @property
    def state_dim(self) -> int:
        return len(self.states)

    @property
    def control_dim(self) -> int:
        return len(self.controls)

    def describe(self, task: Any) -> list[str]:
        """What `show` prints of it: one line per part."""
        return [f"robot {self.name}: {self.description}",
                f"  state:    {', '.join(map(str, self.states))} (MuJoCo qpos, qvel of joints "
                f"{', '.join(self.joints)})",
                f"  control:  {', '.join(map(str, self.controls))} (ctrl of actuators "
                f"{', '.join(self.actuators)}); {self.control_set.describe(task)}",
                f"  wind:     {', '.join(map(str, self.disturbances))} on body {self.body!r}",
                f"  model:    {type(self.planning_model).__name__} "
                f"({self.planning_model.integrator}); MJCF {self.model}",
                f"  controllers: {', '.join(self.controllers)} (or module:factory)"]
