"""What one episode of a robot other than the point mass builds (harness.experiment calls
these where the point mass has its own): its plant from its definition, its plan (plan()
serves the point mass too: one cache of plans a process), its controllers, and why its physics
departs from its planning model, each from the robot's definition (harness.robots), so that a
robot of another package runs as the free-flyer does."""

from __future__ import annotations

from collections.abc import Callable

from controllers.trajectory import planned, remembered
from harness import robots
from harness.scenarios import Scenario


def build_plant(scenario: Scenario):
    """The robot's MJCF as a plant (harness.plants.mujoco_robot.RobotPlant)."""
    from harness.plants.mujoco_robot import RobotPlant

    sim = scenario.sim
    return RobotPlant(robots.get(scenario.robot), sim.model_path, dt=scenario.task.dt,
                      timestep=sim.timestep, integrator=sim.integrator)


def plan(scenario: Scenario):
    """The scenario's nominal plan: the point mass's trajectory program
    (controllers.trajectory.planned), or the robot's planner (Robot.planner: the free-flyer's
    SCvx manoeuvre, ~1 s); what its open loop flies and its MPC tracks and every view's
    reference; None for a robot without a planner. A pure function of the task, so it is
    planned once per task in a process (controllers.trajectory.remembered: a campaign's
    configurations and a compare's scenarios share it, and a pool's workers are handed what
    the campaign's process solved); the plan is never changed by its users.

    Raises:
      TrajectoryError: the task has no plan (the planner's message).
      ValueError: the task does not fit the planner (its message names the key).
    """
    if scenario.robot == robots.DEFAULT:
        return planned(scenario.task)
    planner = robots.get(scenario.robot).planner
    if planner is None:
        return None
    return remembered((scenario.robot, scenario.task.to_dict()),
                      lambda: planner(scenario.task))


def controller_factory(scenario: Scenario, plan) -> Callable[[], object] | None:
    """A fresh built-in controller of the robot per call (Robot.build_controller), or None for
    a user's module:factory (harness.experiment loads those the same way for every robot)."""
    robot = robots.get(scenario.robot)
    if scenario.controller not in robot.controllers:
        return None
    factory = robot.build_controller(scenario.controller, scenario, plan)
    instance = not isinstance(factory, type) and callable(getattr(factory, "act", None))
    if not callable(factory) or instance:  # a controller itself, not what makes one
        raise ValueError(f"robot {robot.name}: build_controller({scenario.controller!r}, ...) "
                         f"must return a function making a fresh controller (e.g. its class), "
                         f"got {type(factory).__name__}")
    return factory


def departures(scenario: Scenario) -> tuple[str, ...]:
    """Why the physics is not the planning model, each named (timing; the MJCF itself is held
    to the model by check-model and, per episode, by the conformance residual)."""
    timing, found = scenario.timing, []
    if timing.delay_steps:
        found.append(f"timing.delay_steps={timing.delay_steps}: each control reaches the "
                     f"actuator late")
    if timing.latency != "none":
        found.append(f"timing.latency={timing.latency}: each control waits for its own solve")
    return tuple(found)
