"""The 3-DoF thruster free-flyer (controllers/freeflyer, models/freeflyer.xml): state
[x, y, theta, vx, vy, omega] on slide x, slide y and hinge yaw, eight one-way site thrusters
t0..t7 in [0, f_max], the wind a world-frame force and torque on the body (xfrc_applied),
planned on the RK4 model of controllers/freeflyer/dynamics.py."""

from __future__ import annotations

from controllers.freeflyer import dynamics
from controllers.freeflyer.robot import (
    CONTROL_NAMES,
    CONTROL_UNITS,
    DISTURBANCE_NAMES,
    DISTURBANCE_UNITS,
    MJCF_ACTUATORS,
    MJCF_BODY,
    MJCF_JOINTS,
    STATE_NAMES,
    STATE_UNITS,
    FreeFlyer,
)
from harness.robots.base import Box, Channel, Drawing, NonlinearModel, Robot


def _step(x, u, dt, task, *, substeps=1, disturbance=None):
    return dynamics.step(x, u, dt, task.robot, substeps=substeps, disturbance=disturbance)


def _step_jacobians(x, u, dt, task):
    return dynamics.step_jacobians(x, u, dt, task.robot)


def _jacobians(x, u, task):
    return dynamics.jacobians(x, u, task.robot)


def _plan(task):
    """The nominal manoeuvre by SCvx (controllers/freeflyer/scvx.py), ~1 s.

    Raises:
      TrajectoryError: a subproblem had no solution (the planner's message).
      ValueError: the task's control intervals are not a whole number of the plan's.
    """
    from controllers.freeflyer.scvx import PlanningError, plan_manoeuvre
    from controllers.trajectory import TrajectoryError

    try:
        return plan_manoeuvre(task)
    except PlanningError as error:
        raise TrajectoryError(error.status, f"SCvx: {error}") from None
    except ValueError as error:  # the task's length does not fit the plan's intervals
        raise ValueError(f"task.duration={task.duration:g} s with task.dt={task.dt:g} s: the "
                         f"SCvx plan's {error}") from None


def _build_controller(name, scenario, plan):
    """A function returning a fresh built-in controller `name` of the free-flyer."""
    if name == "open-loop":
        from controllers.freeflyer.scvx import OpenLoopPlan

        return lambda: OpenLoopPlan(plan)
    if name == "mpc":
        from controllers.freeflyer.mpc import FreeFlyerMPC

        config = scenario.mpc
        return lambda: FreeFlyerMPC(config, reference=plan)
    from controllers.freeflyer.pd import PDController

    return PDController


_ROBOT = FreeFlyer()
_HALF = 0.15  # m: half the hull's side in models/freeflyer.xml (geom "hull")

FREEFLYER = Robot(
    name="freeflyer",
    description="3-DoF air-bearing free-flyer (KTH ATMOS), 8 one-way thrusters in a box",
    model="freeflyer.xml",
    states=tuple(Channel(n, u) for n, u in zip(STATE_NAMES, STATE_UNITS, strict=True)),
    controls=tuple(Channel(n, u) for n, u in zip(CONTROL_NAMES, CONTROL_UNITS, strict=True)),
    joints=MJCF_JOINTS,
    actuators=MJCF_ACTUATORS,
    body=MJCF_BODY,
    control_set=Box(0.0, "f_max"),
    disturbances=tuple(Channel(n, u) for n, u in zip(DISTURBANCE_NAMES, DISTURBANCE_UNITS,
                                                      strict=True)),
    controllers=("open-loop", "mpc", "pd"),
    build_controller=_build_controller,
    planner=_plan,
    planning_model=NonlinearModel(step=_step, step_jacobians=_step_jacobians,
                                  jacobians=_jacobians),
    goal_error=dynamics.goal_error,
    drawing=Drawing(outline=((-_HALF, -_HALF), (_HALF, -_HALF), (_HALF, _HALF),
                             (-_HALF, _HALF)),
                    heading=2,
                    thruster_positions=tuple(map(tuple, _ROBOT.positions.tolist())),
                    thruster_directions=tuple(map(tuple, _ROBOT.directions.tolist()))),
    wrench_columns=(0, 1, 5),  # F_x, F_y and the torque about z
    # The shipped `arrives` (inside this for the last second): the suite's 5 cm that the MPC
    # holds in the wind. Measured (MuJoCo, seeds 0-7 of ff-wind): the MPC's largest distance
    # in the last second 12-20 mm (the plan still turning there; final errors median 3.2 mm,
    # p90 7.3 mm over 200 seeds), so it holds with 2.5x room; the PD's final p90 is 63 mm
    # (seed 4: 58 mm), which it breaks on some seeds; open loop's 1.2 m median on nearly all.
    arrives_radius=0.05,
)
