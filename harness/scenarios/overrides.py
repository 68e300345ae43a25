"""Changing a scenario: `--set KEY=VALUE` (with_overrides), `--require` (with_requirements),
and the hash of what decides an episode."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import typing
from typing import Any

from controllers.mpc import MPCConfig
from harness.scenarios.channels import split_selector, with_diagonal
from harness.scenarios.configs import Scenario
from harness.scenarios.robot_checks import POINT_MASS_SIM


def config_hash(scenario: Scenario) -> str:
    """16 hex digits of everything that decides an episode (the description does not): rows,
    resumes and weather files are keyed by it."""
    config = scenario.to_dict()
    config.pop("description", None)
    text = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def with_requirements(scenario: Scenario, specs: list[str]) -> Scenario:
    """Add `--require` specs (NAME=FORMULA, or a shipped NAME) to the scenario, checked.

    Raises:
      ValueError: a malformed spec or formula, or a name given twice (one line naming it).
    """
    if not specs:
        return scenario
    from harness.requirements import parse_require

    pairs = [parse_require(text, scenario) for text in specs]
    return dataclasses.replace(scenario,
                               requirements=(*scenario.requirements, *pairs)).check()


# Another robot's plant has no physics for these: its mass and thrusters are its MJCF's, it
# measures its state exactly, and its wind is kicks and force gusts (the air's density and
# viscosity act only through wind.gusts=air, which only the point mass flies).
POINT_MASS_ONLY = frozenset([f"sim.{name}" for name, _ in POINT_MASS_SIM]
                             + ["sensor.noise_std", "wind.density", "wind.viscosity"])

def settable_keys(scenario: Scenario) -> list[str]:
    keys = []
    for f in dataclasses.fields(scenario):
        value = getattr(scenario, f.name)
        # --require sets requirements; the robot comes with the scenario (its task and
        # controllers are its own), so it is not a key.
        if f.name in ("name", "description", "requirements", "robot"):
            continue
        if f.name == "mpc" and scenario.robot != "point-mass" and type(value) is MPCConfig:
            continue  # the point mass's MPC options, which another robot's controllers ignore
        if dataclasses.is_dataclass(value):
            # A nested value (the free-flyer task's robot figures) is not one key's text.
            keys += [f"{f.name}.{g.name}" for g in dataclasses.fields(value)
                     if not dataclasses.is_dataclass(getattr(value, g.name))]
        else:
            keys.append(f.name)
    if scenario.robot != "point-mass":  # what the robot's plant has no physics for
        keys = [k for k in keys if k not in POINT_MASS_ONLY]
    return keys


def with_overrides(scenario: Scenario, assignments: list[str]) -> Scenario:
    """Apply `KEY=VALUE` strings (e.g. "task.a_max=3", "sim.plant=analytic").

    Values are JSON (numbers, lists, null) or bare words for text fields.

    Raises:
      ValueError: unknown key (the message lists the settable ones), unparsable or invalid
        value (the message names the key and what it accepts).
    """
    switched_off = False  # mpc.offset_free=false given explicitly (the default is false too)
    for assignment in assignments:
        key, sep, text = assignment.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set expects KEY=VALUE, got {assignment!r}")
        key, selected = split_selector(key)  # task.Q[px,py]: diagonal entries by channel
        keys = settable_keys(scenario)
        if key not in keys:
            robot = "" if scenario.robot == "point-mass" else f" for robot {scenario.robot}"
            raise ValueError(f"unknown key {key!r}{robot}; settable: {', '.join(keys)}")
        if selected is not None:
            text = with_diagonal(scenario, key, selected, text, assignment)
        head, _, leaf = key.rpartition(".")
        try:
            if head:
                inner = getattr(scenario, head)
                value = _parse(key, text, _field_type(inner, leaf))
                if key == "mpc.offset_free":
                    switched_off = value is False
                scenario = dataclasses.replace(
                    scenario, **{head: dataclasses.replace(inner, **{leaf: value})})
            else:
                value = _parse(key, text, _field_type(scenario, leaf))
                scenario = dataclasses.replace(scenario, **{leaf: value})
        except ValueError as error:
            message = str(error)
            raise ValueError(message if message.startswith(key) else f"{key}: {message}") \
                from None
    if switched_off and scenario.controller == "mpc-offset-free":
        raise ValueError("mpc.offset_free=false contradicts controller=mpc-offset-free (the MPC "
                         "with the estimator on); use controller=mpc for the plain one")
    return scenario.check()


def _field_type(obj: Any, name: str) -> Any:
    return typing.get_type_hints(type(obj))[name]


def _parse(key: str, text: str, kind: Any) -> Any:
    text = text.strip()
    optional = type(None) in typing.get_args(kind)
    if optional:
        if text.lower() in ("null", "none"):
            return None
        kind = next(k for k in typing.get_args(kind) if k is not type(None))
    if kind is str:
        return text[1:-1] if len(text) > 1 and text[0] == text[-1] == '"' else text
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        value = text
    if kind is bool:
        if isinstance(value, bool):
            return value
        raise ValueError(f"{key}: expected true or false, got {text!r}")
    if kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ValueError(f"{key}: expected an integer{' or null' if optional else ''}, "
                         f"got {text!r}")
    if kind is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise ValueError(f"{key}: expected a number, got {text!r}")
    # Array-valued task fields: a number, a list or a nested list, validated by Task.
    if isinstance(value, str):
        raise ValueError(f"{key}: expected a number or a JSON list such as [1, 2], got {text!r}")
    return value
