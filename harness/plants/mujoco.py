"""Physics: the MJCF point mass stepped by MuJoCo at its own rate under a zero-order hold."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from harness.plants.analytic import steps_per_interval

INTEGRATORS = {
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
JOINTS = ("x", "y")
ACTUATORS = ("ax", "ay")
_REQUIREMENT = ("the harness needs slide joints 'x' and 'y' on one body and motors 'ax', 'ay' "
                "on them")
_CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


class ModelError(ValueError):
    """An MJCF file that is missing, invalid, or lacks what the harness drives."""


def load_model(path: str | Path, *, timestep: float, integrator: str) -> mujoco.MjModel:
    """Load an MJCF and set the physics options the config asks for.

    Raises:
      ModelError: the file is missing or invalid; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: no such MJCF file")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as error:
        detail = " ".join(str(error).split())
        raise ModelError(f"{path}: invalid MJCF: {detail}") from None
    model.opt.timestep = timestep
    model.opt.integrator = INTEGRATORS[integrator]
    return model


class RobotIndices:
    """Where the robot lives in a model: its body, qpos/qvel addresses and actuators.

    Raises:
      ModelError: a joint or actuator is missing or of the wrong kind, naming it and the file.
    """

    def __init__(self, model: mujoco.MjModel, path: str | Path):
        joints = []
        for name in JOINTS:
            joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if joint < 0:
                raise ModelError(f"{path}: no joint named {name!r} ({_REQUIREMENT})")
            if model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_SLIDE:
                raise ModelError(f"{path}: joint {name!r} is not a slide joint ({_REQUIREMENT})")
            joints.append(joint)
        bodies = {int(model.jnt_bodyid[j]) for j in joints}
        if len(bodies) != 1:
            raise ModelError(f"{path}: joints 'x' and 'y' are on different bodies "
                             f"({_REQUIREMENT})")
        actuators = []
        for name, joint in zip(ACTUATORS, joints, strict=True):
            actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if actuator < 0:
                raise ModelError(f"{path}: no actuator named {name!r} ({_REQUIREMENT})")
            if (model.actuator_trntype[actuator] != mujoco.mjtTrn.mjTRN_JOINT
                    or model.actuator_trnid[actuator, 0] != joint):
                raise ModelError(f"{path}: actuator {name!r} does not drive joint "
                                 f"{JOINTS[ACTUATORS.index(name)]!r} ({_REQUIREMENT})")
            actuators.append(actuator)
        self.body = bodies.pop()
        self.qpos = np.array([model.jnt_qposadr[j] for j in joints])
        self.qvel = np.array([model.jnt_dofadr[j] for j in joints])
        self.actuators = np.array(actuators)


class MujocoPlant:
    """The MJCF robot as a plant: each control held for a whole hold (zero-order hold) while
    MuJoCo steps at its own timestep, every physics state kept.

    The wind kick w_k of an interval (a velocity change, eq. 10) becomes the constant force
    mass * w_k[v] / dt on the body over that interval, so the interval's velocity change is
    exactly w_k[v]. Position then differs from the analytic model, which adds the kick at the
    end of the interval: a constant push moves the body by w_k[v] dt / 2 within the interval.
    Open loop, the difference after k intervals is (dt / 2) sum_{j<k} w_j[v] (tests hold it).

    Args:
      path: MJCF file with the joints and actuators of RobotIndices.
      dt: control interval; must be an integer multiple of timestep.
      timestep, integrator: MuJoCo options, overriding the file's.
      mass: kg assumed to turn accelerations into forces (ctrl = mass * u).
    """

    def __init__(self, path: str | Path, *, dt: float, timestep: float, integrator: str = "rk4",
                 mass: float = 1.0):
        self.path = Path(path)
        self.model = load_model(path, timestep=timestep, integrator=integrator)
        self.data = mujoco.MjData(self.model)
        self.robot = RobotIndices(self.model, path)
        self.timestep = float(timestep)
        self.steps_per_interval = steps_per_interval(dt, timestep)
        self.dt = float(dt)
        self.mass = float(mass)
        model = self.model
        n_control = mujoco.mj_stateSize(model, _CONTROL_SPEC)
        n_state = mujoco.mj_stateSize(model, _STATE_SPEC)
        # rollout writes into preallocated buffers; a hold is at most one interval long.
        self._control = np.zeros((1, self.steps_per_interval, n_control))
        self._states = np.zeros((1, self.steps_per_interval, n_state))
        # Column layout of the specs: CTRL (nu) then XFRC_APPLIED (nbody x 6);
        # FULLPHYSICS starts with TIME (1), QPOS (nq), QVEL (nv).
        self._ctrl_columns = self.robot.actuators
        self._force_columns = model.nu + 6 * self.robot.body + np.arange(2)
        self._qpos_columns = 1 + self.robot.qpos
        self._qvel_columns = 1 + model.nq + self.robot.qvel
        self._full_state = np.zeros((1, n_state))  # (nbatch, nstate), as rollout takes it
        self._phase = 0
        # One single-threaded Rollout for the plant's life: rollout.rollout() would build a new
        # one per call. Checks are skipped because the buffers above have the checked shapes.
        self._rollout = rollout.Rollout(nthread=0)

    def reset(self, x0: np.ndarray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.robot.qpos] = x0[:2]
        self.data.qvel[self.robot.qvel] = x0[2:]
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_getState(self.model, self.data, self._full_state[0], _STATE_SPEC)
        self._phase = 0

    def advance(self, u: np.ndarray, w: np.ndarray, n_steps: int) -> np.ndarray:
        if self._phase + n_steps > self.steps_per_interval:
            raise ValueError(f"a hold of {n_steps} steps from step {self._phase} crosses the "
                             f"control interval of {self.steps_per_interval} steps")
        control = self._control[:, :n_steps]
        control[0, :, self._ctrl_columns] = (self.mass * np.asarray(u))[:, None]
        control[0, :, self._force_columns] = (self.mass * w[2:4] / self.dt)[:, None]
        states = self._states[:, :n_steps]
        self._rollout.rollout([self.model], [self.data], self._full_state, control,
                              control_spec=_CONTROL_SPEC, state=states, nstep=n_steps,
                              skip_checks=True)
        self._full_state = states[:, -1].copy()
        self._phase = (self._phase + n_steps) % self.steps_per_interval
        held = np.empty((n_steps, 4))
        held[:, :2] = states[0, :, self._qpos_columns].T
        held[:, 2:] = states[0, :, self._qvel_columns].T
        return held

    def state(self) -> np.ndarray:
        x = np.empty(4)
        x[:2] = self._full_state[0, self._qpos_columns]
        x[2:] = self._full_state[0, self._qvel_columns]
        return x
