"""check-model for a robot with a nonlinear planning model (harness.robots NonlinearModel,
the free-flyer): MuJoCo's own linearisation of one physics step (mjd_transitionFD) against the
planning model's discrete Jacobians over the same step, at operating points across the control
box and headings, and the MJCF's actuator ranges against the robot's control set.

A departing column of B is a thruster whose direction or lever arm is not the model's: it is
named by its actuator. (The point mass's check, a whole interval by finite differences against
the exact ZOH, is harness.conformance.)"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from harness import robots
from harness.plants.mujoco_robot import RobotPlant

# mjd_transitionFD refuses RK4, so MuJoCo is linearised with (semi-implicit) Euler at its own
# timestep h and held to the planning model's RK4 Jacobians over the same h. Euler is first
# order: its step Jacobian departs from the exact flow's in the h^2 terms, by at most h^2 times
# the largest entry of df/d(x, u) (the position rows get h^2 df/d(x,u) where the flow has h^2/2
# of it). RK4 is the flow to O(h^5). Centred differences with eps = 1e-6 add eps^2 |f'''| ~
# 1e-12 and rounding 2.2e-16 / eps ~ 2e-10. So the tolerance is h^2 max|df/d(x,u)| + 1e-9
# (~8e-7 for the free-flyer at 1 ms): a thruster turned by 10 degrees moves its velocity rows
# by h |delta d| / m ~ 1.2e-5 and its torque row by ~1e-4, one moved by 2 cm its torque row by
# h 0.02 m / I ~ 1.3e-4, all far beyond it.
FD_EPS = 1e-6
ROUNDING = 1e-9
# The planning model's own step Jacobians against central differences of its own step (a
# robot's author writes f and its Jacobians apart: a wrong Jacobian would otherwise be blamed
# on the MJCF). Their error is eps^2 |third derivative of the step| / 6 ~ 1e-13 plus rounding
# 2.2e-16 |x| / eps ~ 2e-10 of the state's scale; 1e-8 of the larger of 1 and the state's
# scale leaves fifty times that, and a Jacobian 1 % off moves a 1 ms step's B by ~1e-2 h / m.
SELF_TOLERANCE = 1e-8


@dataclass(frozen=True, eq=False)
class RobotPoint:
    """One operating point: MuJoCo's step Jacobians (A_mujoco (n, n), B_mujoco (n, m)) and the
    model's (A_model, B_model) at (x (n,), u (m,)), and the tolerance derived there."""

    x: np.ndarray
    u: np.ndarray
    A_mujoco: np.ndarray
    B_mujoco: np.ndarray
    A_model: np.ndarray
    B_model: np.ndarray
    tolerance: float

    @property
    def A_error(self) -> float:
        return float(np.abs(self.A_mujoco - self.A_model).max())

    @property
    def B_error(self) -> float:
        return float(np.abs(self.B_mujoco - self.B_model).max())

    @property
    def passed(self) -> bool:
        return self.A_error <= self.tolerance and self.B_error <= self.tolerance


@dataclass(frozen=True, eq=False)
class RobotConformance:
    """points: the operating points; findings: what departs, each naming its state or
    actuator (empty when the MJCF is the model)."""

    robot: str
    points: tuple[RobotPoint, ...]
    findings: tuple[str, ...]

    @property
    def passed(self) -> bool:
        return not self.findings


# Operating points as fractions: a state moving and turned (the free-flyer's heading 0.9 and
# -2.5 rad, where a swapped sin/cos or a lost sign shows), and thrust on some actuators, not
# all, at unequal levels (a column of B swapped with another shows). Cut or repeated to the
# robot's sizes, so that every robot gets points away from rest.
_MOVING = np.array([-1.0, 0.5, 0.9, 0.05, -0.02, 0.3])
_TURNED = np.array([0.4, -0.3, -2.5, -0.1, 0.1, -0.8])
_SOME = np.array([1.0, 0, 0.47, 0, 0, 0.8, 0, 0.2])


def default_points(task, robot: robots.Robot) -> list[tuple[np.ndarray, np.ndarray]]:
    """At rest with no thrust; moving and turned with some actuators on; turned the other way
    at half of every actuator's range (harness.robots control sets: a Box's range, a NormBall's
    radius shared out)."""
    n, m = robot.state_dim, robot.control_dim
    limits = robot.control_set
    if isinstance(limits, robots.Box):
        low, high = limits.low, limits.high(task)
        some, half = low + (high - low) * np.resize(_SOME, m), np.full(m, (low + high) / 2)
    else:
        radius = limits.radius(task)
        some = radius * np.resize(_SOME, m) / max(1.0, np.linalg.norm(np.resize(_SOME, m)))
        half = np.full(m, radius / 2 / np.sqrt(m))
    return [(np.zeros(n), np.zeros(m)), (np.resize(_MOVING, n), some),
            (np.resize(_TURNED, n), half)]


def _mujoco_jacobians(plant: RobotPlant, model: mujoco.MjModel, x, u):
    """MuJoCo's (A, B) of one step in the robot's state and control order."""
    data = mujoco.MjData(model)
    n = len(plant.qpos)
    data.qpos[plant.qpos], data.qvel[plant.qvel] = x[:n], x[n:]
    data.ctrl[plant.actuators] = u
    A = np.zeros((2 * model.nv + model.na, 2 * model.nv + model.na))
    B = np.zeros((2 * model.nv + model.na, model.nu))
    mujoco.mjd_transitionFD(model, data, FD_EPS, True, A, B, None, None)
    # Tangent space: [dq (per dof), dv (per dof)]; slide and hinge dofs are their qpos.
    rows = np.concatenate([plant.qvel, model.nv + plant.qvel])
    return A[np.ix_(rows, rows)], B[np.ix_(rows, plant.actuators)]


def check(plant: RobotPlant, task, points=None) -> RobotConformance:
    """The robot's MJCF (plant.model) against its planning model (module docstring)."""
    robot = plant.robot
    model = copy.deepcopy(plant.model)
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER  # mjd_transitionFD refuses RK4
    h = model.opt.timestep
    planning = robot.planning_model
    checked, worst = [], {}  # worst departure per actuator column and per A entry
    points = points or default_points(task, robot)
    inconsistent = _self_check(robot, task, points, h)
    for x, u in points:
        A_mj, B_mj = _mujoco_jacobians(plant, model, x, u)
        _, A_d, B_d = planning.step_jacobians(x, u, h, task)
        A_c, B_c = planning.jacobians(x, u, task)
        tolerance = h ** 2 * max(np.abs(A_c).max(), np.abs(B_c).max()) + ROUNDING
        checked.append(RobotPoint(x, u, A_mj, B_mj, A_d, B_d, tolerance))
        where = f"at x={_vector(x)} u={_vector(u)}"
        for j in np.flatnonzero(np.abs(B_mj - B_d).max(axis=0) > tolerance):
            row = int(np.argmax(np.abs(B_mj[:, j] - B_d[:, j])))
            gap = abs(B_mj[row, j] - B_d[row, j])
            if gap > worst.get(("B", j), (0.0,))[0]:
                worst[("B", j)] = (gap, (
                    f"actuator {robot.actuators[j]!r}: its column of B departs by {gap:.3g} "
                    f"(row {robot.states[row].name}: MuJoCo {B_mj[row, j]:.6g}, model "
                    f"{B_d[row, j]:.6g}; tolerance {tolerance:.2g}) {where}: its direction, "
                    f"position or gear is not the planning model's"))
        for i, j in zip(*np.nonzero(np.abs(A_mj - A_d) > tolerance), strict=True):
            gap = abs(A_mj[i, j] - A_d[i, j])
            if gap > worst.get(("A", i, j), (0.0,))[0]:
                worst[("A", i, j)] = (gap, (
                    f"A[{robot.states[i].name}, {robot.states[j].name}] MuJoCo "
                    f"{A_mj[i, j]:.6g}, model {A_d[i, j]:.6g} (tolerance {tolerance:.2g}) "
                    f"{where}"))
    # The actuators first (what to fix), then the state entries they move; where the model's
    # Jacobians are not its own step's, that alone (MuJoCo's departures from them say nothing).
    findings = inconsistent or [
        text for key, (_, text) in sorted(worst.items(), key=lambda kv: kv[0][0] != "B")]
    low, high = robot.control_set.low, robot.control_set.high(task)
    for j, actuator in enumerate(plant.actuators):
        limited = bool(model.actuator_ctrllimited[actuator])
        span = model.actuator_ctrlrange[actuator]
        if not limited or span[0] != low or span[1] != high:
            findings.append(f"actuator {robot.actuators[j]!r}: ctrlrange "
                            f"{span.tolist() if limited else 'unlimited'} is not the control "
                            f"set [{low:g}, {high:g}]")
    return RobotConformance(robot=robot.name, points=tuple(checked), findings=tuple(findings))


def _self_check(robot: robots.Robot, task, points, h: float) -> list[str]:
    """Where the planning model's step Jacobians depart from central differences of its own
    step (SELF_TOLERANCE): one finding per matrix, naming the worst column."""
    planning, found = robot.planning_model, {}
    for x, u in points:
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        after, A_d, B_d = planning.step_jacobians(x, u, h, task)
        tolerance = SELF_TOLERANCE * max(1.0, float(np.abs(after).max()))
        for name, analytic, size in (("A", A_d, len(x)), ("B", B_d, len(u))):
            columns = []
            for e in FD_EPS * np.eye(size):
                ahead = planning.step(x + e, u, h, task) if name == "A" else \
                    planning.step(x, u + e, h, task)
                behind = planning.step(x - e, u, h, task) if name == "A" else \
                    planning.step(x, u - e, h, task)
                columns.append((ahead - behind) / (2 * FD_EPS))
            gaps = np.abs(np.column_stack(columns) - analytic).max(axis=0)
            j = int(np.argmax(gaps))
            if gaps[j] > tolerance and name not in found:
                what = (f"actuator {robot.actuators[j]!r}" if name == "B"
                        else f"state {robot.states[j].name}")
                found[name] = (f"the planning model's {name} is not its own step's: the column "
                               f"of {what} departs from central differences of its f by "
                               f"{gaps[j]:.3g} (tolerance {tolerance:.2g}) at x={_vector(x)} "
                               f"u={_vector(u)}; fix the robot's jacobians (the MJCF is not "
                               f"judged against a model at odds with itself)")
    return list(found.values())


def report_text(result: RobotConformance) -> str:
    lines = [f"robot {result.robot}: MuJoCo's mjd_transitionFD (Euler, one physics step) "
             f"against the planning model's RK4 step Jacobians at {len(result.points)} "
             f"operating points"]
    for k, point in enumerate(result.points, 1):
        lines.append(f"  point {k}: x={_vector(point.x)} u={_vector(point.u)}: max |A - A_d| "
                     f"{point.A_error:.2g}, max |B - B_d| {point.B_error:.2g} (tolerance "
                     f"{point.tolerance:.2g} = h^2 max|df/d(x,u)| + {ROUNDING:g})")
    lines += [f"  departs: {finding}" for finding in result.findings]
    lines.append("PASS: the MJCF is the planning model" if result.passed else
                 f"FAIL: {len(result.findings)} departures from the planning model")
    return "\n".join(lines)


def _vector(values) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in values) + "]"
