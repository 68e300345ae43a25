"""Robots as data: one definition per robot (a module here, and its MJCF in models/) holding
what the harness reads instead of writing `4` or `2`: its state and control names and units,
where they live in MuJoCo, its control set, its planning model, its goal error, the channels
the wind drives, its built-in controllers and how a recording draws it.

  base        Robot and its parts (Channel, NormBall, Box, LinearModel, NonlinearModel,
              Drawing)
  point_mass  the seed's 4-state point mass (the first robot, not a special case)
  freeflyer   the 3-DoF thruster free-flyer (KTH's ATMOS figures, controllers/freeflyer)

  task        RobotTask: the problem of a robot of another package
  continuous  continuous_model(f, jacobians, G): its planning model from its dynamics alone

A scenario names its robot (Scenario.robot); `get(name)` is its definition.

A robot of another package is found through the entry-point group "harness.robots" (each
entry a module attribute holding its Robot, whose `scenarios` then join the named ones):

    [project.entry-points."harness.robots"]
    thrusterbot = "thrusterbot:ROBOT"

They are loaded on the first lookup that needs them, in every process (a campaign's workers
find them as the parent did), so a command that names no robot never imports one.
"""

from harness.robots.base import (
    BOX_ATOL,
    Box,
    Channel,
    Drawing,
    LinearModel,
    NonlinearModel,
    NormBall,
    Robot,
)
from harness.robots.continuous import continuous_model
from harness.robots.freeflyer import FREEFLYER
from harness.robots.point_mass import POINT_MASS
from harness.robots.task import RobotTask

_BUILTIN = {robot.name: robot for robot in (POINT_MASS, FREEFLYER)}
DEFAULT = POINT_MASS.name
GROUP = "harness.robots"
_plugins: dict[str, Robot] | None = None


class PluginError(ValueError):
    """An installed robot's entry point could not be loaded, or is no Robot: said in one line
    naming the entry point and its package (a usage error: the command refuses)."""


def _registry() -> dict[str, Robot]:
    """The built-in robots, then those of the installed packages' "harness.robots" entry
    points (loaded once per process)."""
    global _plugins
    if _plugins is None:
        from importlib.metadata import entry_points

        found, owners = {}, {}
        for point in entry_points(group=GROUP):
            where = f"robot entry point {point.name!r} ({point.value}"
            if point.dist is not None:
                where += f", package {point.dist.name}"
            where += ")"
            try:
                robot = point.load()
            except Exception as error:  # a broken package's import: its error, named
                raise PluginError(f"{where}: loading it raised {type(error).__name__}: "
                                  f"{error}") from error
            if not isinstance(robot, Robot):
                raise PluginError(f"{where}: is a {type(robot).__name__}, not a "
                                  f"harness.robots.Robot")
            taken = ("a built-in robot" if robot.name in _BUILTIN else
                     f"entry point {owners[robot.name]!r}" if robot.name in found else None)
            if taken is not None:
                raise PluginError(f"{where}: robot name {robot.name!r} is taken by {taken}; "
                                  f"give it another")
            found[robot.name], owners[robot.name] = robot, point.name
        _plugins = found
    return {**_BUILTIN, **_plugins}


def names() -> list[str]:
    return list(_registry())


def builtin_controllers() -> set[str]:
    """Every robot's built-in controller names: a name outside them is a user's
    module:factory (whether a name fits a scenario's robot is the scenario's check)."""
    return {name for robot in _registry().values() for name in robot.controllers}


def plugin_scenarios() -> dict[str, tuple[Robot, object]]:
    """name -> (robot, function returning the Scenario) of every installed robot's scenarios."""
    return {name: (robot, make) for robot in _registry().values()
            if robot.name not in _BUILTIN for name, make in robot.scenarios.items()}


def get(name: str) -> Robot:
    """The definition of the named robot.

    Raises:
      ValueError: no robot of that name (the message lists the known ones).
    """
    if name in _BUILTIN:  # the common case imports no entry point
        return _BUILTIN[name]
    known = _registry()
    try:
        return known[name]
    except KeyError:
        raise ValueError(f"unknown robot {name!r}; known: {', '.join(known)}") from None


__all__ = ["BOX_ATOL", "DEFAULT", "FREEFLYER", "GROUP", "POINT_MASS", "Box", "Channel", "Drawing",
           "LinearModel", "NonlinearModel", "NormBall", "PluginError", "Robot", "RobotTask",
           "builtin_controllers", "continuous_model", "get", "names", "plugin_scenarios"]
