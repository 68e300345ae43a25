"""Physics for a robot defined as data (harness.robots): its MJCF stepped by plain mj_step at
its own rate, each control held (zero-order hold), the wind pushed as a world wrench on the
robot's body through xfrc_applied.

The state is the qpos then the qvel of the robot's joints, the control the ctrl of its
actuators (no conversion: the free-flyer's thrusts are newtons, as the MJCF's site motors
take them; MuJoCo clamps them to ctrlrange). The point mass keeps its own plant
(harness.plants.mujoco), whose kicks are velocity changes and whose figures are held bit for
bit.
"""

from __future__ import annotations

import functools
from pathlib import Path

import mujoco
import numpy as np

from harness.plants import Divergence
from harness.plants.analytic import steps_per_interval
from harness.plants.mujoco import INSTABILITY, ModelError, last_warning, load_model
from harness.robots import Robot

_KINDS = {int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE)}


def robot_indices(model: mujoco.MjModel, robot: Robot, path: str | Path
                  ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """(body, qpos addresses, qvel addresses, actuator ids) of the robot's names in `model`.

    Raises:
      ModelError: a joint, actuator or the body is missing, or a joint is not a slide or a
        hinge (one qpos and one qvel each), naming it and the file.
    """
    need = (f"robot {robot.name} needs joints {', '.join(robot.joints)} (slide or hinge), "
            f"actuators {', '.join(robot.actuators)} and body {robot.body!r}")
    joints = []
    for name in robot.joints:
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if joint < 0:
            raise ModelError(f"{path}: no joint named {name!r} ({need})")
        if int(model.jnt_type[joint]) not in _KINDS:
            raise ModelError(f"{path}: joint {name!r} is not a slide or hinge joint ({need})")
        joints.append(joint)
    actuators = []
    for name in robot.actuators:
        actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        if actuator < 0:
            raise ModelError(f"{path}: no actuator named {name!r} ({need})")
        actuators.append(actuator)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.body)
    if body < 0:
        raise ModelError(f"{path}: no body named {robot.body!r} ({need})")
    return (body, np.array([model.jnt_qposadr[j] for j in joints]),
            np.array([model.jnt_dofadr[j] for j in joints]), np.array(actuators))


@functools.lru_cache(maxsize=16)
def body_mass(path: str, body: str) -> float:
    """The mass of the MJCF's body and its subtree [kg]: what RobotPlant multiplies a force
    gust [m/s^2] by (RobotPlant.mass), read without building a plant (a requirement's wind
    signal of a finished episode)."""
    model = mujoco.MjModel.from_xml_path(path)
    return float(model.body_subtreemass[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                          body)])


class RobotPlant:
    """A robot's MJCF as a plant (the Plant protocol, with the robot's sizes).

    advance(u (m,), kick (k,), n_steps, gust=(n_steps, 2)) holds ctrl = u and the wrench of
    the kick (robot.wrench_columns of xfrc_applied) over n_steps mj_step calls; a force gust
    [m/s^2 per unit mass] adds mass * gust to F_x, F_y at every step. Returns (n_steps, n).
    """

    kick_as_force = True

    def __init__(self, robot: Robot, path: str | Path, *, dt: float, timestep: float,
                 integrator: str = "rk4"):
        if robot.wrench_columns is None:
            raise ValueError(f"robot {robot.name} has no wrench channels: it needs its own "
                             f"plant")
        self.robot = robot
        self.path = Path(path)
        self.model = model = load_model(path, timestep=timestep, integrator=integrator)
        self.body, self.qpos, self.qvel, self.actuators = robot_indices(model, robot, path)
        self.data = mujoco.MjData(model)
        self.timestep = float(timestep)
        self.dt = float(dt)
        self.steps_per_interval = steps_per_interval(dt, timestep)
        self.state_dim, self.control_dim = robot.state_dim, robot.control_dim
        self.mass = float(model.body_subtreemass[self.body])
        self._columns = np.array(robot.wrench_columns)
        self._warnings = self.data.warning.number
        self._phase = 0
        # Views of qpos and qvel where the joints' addresses are consecutive (slide and hinge
        # joints in their declared order: the usual MJCF), else the indices themselves.
        self._contiguous = all(np.array_equal(a, np.arange(a[0], a[0] + len(a)))
                               for a in (self.qpos, self.qvel))
        self._qpos_view = slice(self.qpos[0], self.qpos[-1] + 1) if self._contiguous else \
            self.qpos
        self._qvel_view = slice(self.qvel[0], self.qvel[-1] + 1) if self._contiguous else \
            self.qvel

    def reset(self, x0: np.ndarray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        n = len(self.qpos)
        self.data.qpos[self.qpos] = x0[:n]
        self.data.qvel[self.qvel] = x0[n:]
        mujoco.mj_forward(self.model, self.data)
        self._phase = 0

    def advance(self, u: np.ndarray, kick: np.ndarray, n_steps: int, *,
                gust: np.ndarray | None = None, air: np.ndarray | None = None) -> np.ndarray:
        if air is not None:
            raise ValueError(f"robot {self.robot.name}: wind.gusts=air is not modelled on it")
        if self._phase + n_steps > self.steps_per_interval:
            raise ValueError(f"a hold of {n_steps} steps from step {self._phase} crosses the "
                             f"control interval of {self.steps_per_interval} steps")
        model, data = self.model, self.data
        data.ctrl[self.actuators] = u
        wrench = data.xfrc_applied[self.body]
        wrench[:] = 0.0
        wrench[self._columns] = kick
        states = np.empty((n_steps, self.state_dim))
        n = len(self.qpos)
        unstable = self._warnings[INSTABILITY]  # a view of MuJoCo's own counts
        unstable[:] = 0  # per hold: MuJoCo's reset sets its count back to 1
        # The loop runs once per physics step: what it reads is looked up once (views where
        # the joints' addresses are contiguous), and the gusts' pushes are computed for the
        # whole hold at once (the same products and sums, element by element).
        push = None if gust is None else self.mass * np.asarray(gust)[:n_steps] + kick[:2]
        qpos, qvel = data.qpos[self._qpos_view], data.qvel[self._qvel_view]
        step = mujoco.mj_step
        for j in range(n_steps):
            if push is not None:
                wrench[:2] = push[j]
            step(model, data)
            if unstable.any():
                raise Divergence(states[:j].copy(), f"MuJoCo: {last_warning()}")
            states[j, :n] = qpos if self._contiguous else data.qpos[self.qpos]
            states[j, n:] = qvel if self._contiguous else data.qvel[self.qvel]
        self._phase = (self._phase + n_steps) % self.steps_per_interval
        return states

    def state(self) -> np.ndarray:
        return np.concatenate([self.data.qpos[self.qpos], self.data.qvel[self.qvel]])
