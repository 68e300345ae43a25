"""`list` and `show`: the scenarios (with their robots) and one's resolved configuration."""

from __future__ import annotations

import sys

from harness import robots, scenarios
from harness.errors import PROG
from harness.files import json_text
from harness.scenarios import resolve


def command_list(args) -> int:
    """The scenarios; with a broken installed robot, the built-in ones and then, on stderr, what
    is broken (exit 2: an installation to fix, not one to list around silently)."""
    try:
        known, broken = scenarios.names(), None
    except robots.PluginError as error:
        known, broken = scenarios.builtin_names(), error
    found = [scenarios.get(name) for name in known]
    width = max(len(s.name) for s in found)
    robot_width = max(len(s.robot) for s in found)
    for scenario in found:
        print(f"{scenario.name:<{width}}  {scenario.robot:<{robot_width}}  "
              f"{scenario.description}")
    if broken is not None:
        print(f"{PROG}: error: {broken}", file=sys.stderr)
        return 2
    return 0


def command_show(args) -> int:
    scenario = resolve(args.scenario, args.overrides, sim=args.sim, controller=args.controller,
                       requires=args.requires)
    print(json_text(_shown(scenario), indent=2, number_rows=True), end="")
    print(f"# settable with --set: {', '.join(scenarios.settable_keys(scenario))}")
    # The robot as comments after the JSON, so that the JSON above still parses alone.
    for line in robots.get(scenario.robot).describe(scenario.task):
        print(f"# {line}")
    return 0


def _shown(scenario) -> dict:
    """The config as JSON, without the point mass's plant keys on another robot: they are not
    its keys (settable_keys leaves them out; --set refuses them as unknown)."""
    data = scenario.to_dict()
    if scenario.robot != "point-mass":
        for key in scenarios.POINT_MASS_ONLY:
            section, field = key.split(".")
            data.get(section, {}).pop(field, None)
        data = {k: v for k, v in data.items() if v != {}}
    return data
