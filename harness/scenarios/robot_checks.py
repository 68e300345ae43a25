"""What a scenario's robot decides about it: which controllers fit, and which of the point
mass's config keys another robot has no physics for yet (refused in one line, naming the key,
never ignored)."""

from __future__ import annotations

import numpy as np

from controllers.mpc import MPCConfig
from harness import robots

# The point mass's sections' defaults that another robot's plant reads as they are: any other
# value would be a physics the free-flyer's plant does not model (yet), so it is refused.


# The point mass's plant options another robot has no physics for (its mass and thrusters
# come from its MJCF), with the value that leaves them out: a robot's scenario must keep these
# (check_robot), and --set does not offer them (scenarios.overrides).
POINT_MASS_SIM = (("mass", 1.0), ("mass_scale", 1.0), ("actuator_tau", 0.0), ("thrust_scale", 1.0))

def check_controller(scenario) -> None:
    """The scenario's robot is known and its controller is one of the robot's (or a user's
    module:factory).

    Raises:
      ValueError: naming the controller, the robot and the controllers that fit it.
    """
    robot = robots.get(scenario.robot)
    if scenario.controller in robot.controllers or ":" in scenario.controller:
        return
    if scenario.robot == robots.DEFAULT:
        raise ValueError(f"controller must be one of {', '.join(robot.controllers)} "
                         f"or module:factory, got {scenario.controller!r}")
    raise ValueError(f"controller {scenario.controller!r} does not fit robot {robot.name}: its "
                     f"controllers are {', '.join(robot.controllers)} (or module:factory)")


def on_robot_channels(scenario):
    """The scenario's task, with a wind covariance given as one number spread over its robot's
    disturbance channels where the task cannot know how many there are (a RobotTask)."""
    task = scenario.task
    if isinstance(task, robots.RobotTask):
        return task.on_channels(len(robots.get(scenario.robot).disturbances))
    return task


def _check_sizes(scenario, robot: robots.Robot) -> None:
    """A task of a robot of another package has the robot's sizes (the built-in robots' tasks
    check their own)."""
    task, n, k = scenario.task, robot.state_dim, len(robot.disturbances)
    for name in ("x_start", "x_goal"):
        if np.shape(getattr(task, name, None)) != (n,):
            raise ValueError(f"task.{name} has {np.size(getattr(task, name, None))} numbers; "
                             f"robot {robot.name} has {n} states "
                             f"({', '.join(c.name for c in robot.states)})")
    if np.shape(getattr(task, "wind_covariance", None)) != (k, k):
        raise ValueError(f"task.wind_covariance must be one number, {k} numbers or a {k} x {k} "
                         f"matrix: robot {robot.name}'s wind drives "
                         f"{', '.join(c.name for c in robot.disturbances)}")
    if not hasattr(task, "steps"):
        raise ValueError(f"robot {robot.name}'s task is a {type(task).__name__}, which has no "
                         f"`steps`: give its scenarios a harness.robots.RobotTask")
    try:
        robot.control_set.describe(task)
    except AttributeError as error:  # a limit named as a field the task does not have
        raise ValueError(f"robot {robot.name}: its control set's limit is read from the task "
                         f"({error}); a {type(task).__name__} has no such field: give the "
                         f"limit as a number, e.g. Box(0.0, 1.5)") from None
    try:
        error = np.asarray(robot.goal_error(task.x_start, task.x_goal), dtype=float)
    except Exception as raised:  # the robot's own function: say whose it is
        raise ValueError(f"robot {robot.name}: goal_error(x_start, x_goal) raised "
                         f"{type(raised).__name__}: {raised}") from None
    if error.shape != (n,):
        raise ValueError(f"robot {robot.name}: goal_error(x, goal) must return the state's "
                         f"error, {n} numbers (angles wrapped), got shape {error.shape}")


def check_robot(scenario) -> None:
    """Another robot than the point mass: the keys it has no physics for refused.

    Raises:
      ValueError: the key, its value and why.
    """
    robot, sim = scenario.robot, scenario.sim
    _check_sizes(scenario, robots.get(robot))
    if type(scenario.mpc) is MPCConfig and scenario.mpc != MPCConfig():
        raise ValueError(f"mpc.* are the point mass's MPC options; robot {robot}'s controllers "
                         f"do not read them")
    if sim.plant != "mujoco":
        raise ValueError(f"sim.plant={sim.plant}: robot {robot} runs on MuJoCo only (its "
                         f"ideal model is checked against it by check-model instead)")
    for name, ideal in POINT_MASS_SIM:
        if getattr(sim, name) != ideal:
            raise ValueError(f"sim.{name}={getattr(sim, name):g} is a point-mass key: robot "
                             f"{robot}'s plant takes its mass and thrusters from its MJCF; "
                             f"leave it at {ideal:g}")
    if scenario.wind.gusts == "air":
        raise ValueError(f"wind.gusts=air is not modelled for robot {robot}; use none or force")
    if scenario.sensor.noisy:
        raise ValueError(f"sensor.noise_std is the point mass's [px, py, vx, vy]; robot {robot} "
                         f"measures its state exactly (leave it at 0)")
