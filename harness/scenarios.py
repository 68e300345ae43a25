"""Named, declarative scenario configs: the seed's figures and what a user derives from them.

A scenario is a frozen value; `--set KEY=VALUE` and `with_overrides` make a new one with
dataclasses.replace, so configs pickle, compare and print, and nothing is global.
"""

from __future__ import annotations

import dataclasses
import json
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.mpc import MPCConfig
from controllers.task import Task

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
PLANTS = ("mujoco", "analytic")
INTEGRATORS = ("rk4", "euler", "implicit", "implicitfast")
BUILTIN_CONTROLLERS = ("open-loop", "mpc")


@dataclass(frozen=True)
class SimConfig:
    """The plant.

    Attributes:
      plant: "mujoco" (physics) or "analytic" (the ideal ZOH model).
      model: MJCF file; a bare name is looked up in the project's models/ directory.
      integrator: MuJoCo integrator, one of INTEGRATORS (RK4 reproduces the ZOH model exactly).
      timestep: physics timestep in seconds; must divide the task's dt.
      mass: kg the harness assumes when it turns accelerations into forces (ctrl = mass * u,
        wind force = mass * w / dt); the model's own mass may differ (plant mismatch).
    """

    plant: str = "mujoco"
    model: str = "point_mass.xml"
    integrator: str = "rk4"
    timestep: float = 0.001
    mass: float = 1.0

    def __post_init__(self):
        if self.plant not in PLANTS:
            raise ValueError(f"sim.plant must be one of {', '.join(PLANTS)}, got {self.plant!r}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"sim.integrator must be one of {', '.join(INTEGRATORS)}, "
                             f"got {self.integrator!r}")
        for name in ("timestep", "mass"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"sim.{name} must be a finite number > 0, got {value!r}")

    @property
    def model_path(self) -> Path:
        path = Path(self.model)
        if path.exists() or path.is_absolute() or len(path.parts) > 1:
            return path
        return MODELS_DIR / path


@dataclass(frozen=True)
class Scenario:
    """Everything one run needs but the wind seed.

    Attributes:
      name, description: shown by `list` and `show`.
      task: the problem (start, goal, bounds, weights, dt, wind covariance).
      controller: "open-loop" (execute the trajectory plan), "mpc" (the seed's MPC, options in
        `mpc`), or "module:factory" for a user's controller, `factory()` returning an object
        with reset(task) and act(t, x).
      mpc: options of the "mpc" controller.
      sim: the plant.
      steps: control intervals to run; None means K + 1, the length of the plan.
      replan_every: physics steps between controller calls; None means once per dt. The
        controller still plans on the dt model; the harness holds its control in between.
    """

    name: str
    description: str
    task: Task = field(default_factory=Task)
    controller: str = "open-loop"
    mpc: MPCConfig = field(default_factory=MPCConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    steps: int | None = None
    replan_every: int | None = None

    def __post_init__(self):
        if self.controller not in BUILTIN_CONTROLLERS and ":" not in self.controller:
            raise ValueError(f"controller must be one of {', '.join(BUILTIN_CONTROLLERS)} "
                             f"or module:factory, got {self.controller!r}")
        for name in ("steps", "replan_every"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                      or value < 1):
                raise ValueError(f"{name} must be an integer >= 1 or null, got {value!r}")

    @property
    def n_intervals(self) -> int:
        return self.task.K + 1 if self.steps is None else self.steps

    def to_dict(self) -> dict[str, Any]:
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Task):
                value = value.to_dict()
            elif dataclasses.is_dataclass(value):
                value = dataclasses.asdict(value)
            out[f.name] = value
        return out


_NO_WIND = np.zeros((4, 4))


def _lqr_nominal() -> Scenario:
    return Scenario(
        name="lqr-nominal",
        description="Seed Fig. 1: the trajectory plan executed open loop, no wind",
        task=Task(wind_covariance=_NO_WIND))


def _lqr_wind() -> Scenario:
    return Scenario(
        name="lqr-wind",
        description="Seed Fig. 2: the same plan, open loop, in the seed's wind (it drifts away)")


def _mpc_wind() -> Scenario:
    return Scenario(
        name="mpc-wind",
        description="Seed Fig. 3: receding-horizon MPC (N = 10) in the seed's wind",
        controller="mpc")


def _mpc_nominal() -> Scenario:
    return Scenario(
        name="mpc-nominal",
        description="The seed's MPC without wind",
        task=Task(wind_covariance=_NO_WIND),
        controller="mpc")


_REGISTRY = {
    "lqr-nominal": _lqr_nominal,
    "lqr-wind": _lqr_wind,
    "mpc-wind": _mpc_wind,
    "mpc-nominal": _mpc_nominal,
}


def names() -> list[str]:
    return list(_REGISTRY)


def get(name: str) -> Scenario:
    """A fresh default config of the named scenario."""
    try:
        return _REGISTRY[name]()
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(_REGISTRY)}") from None


def settable_keys(scenario: Scenario) -> list[str]:
    keys = []
    for f in dataclasses.fields(scenario):
        value = getattr(scenario, f.name)
        if f.name in ("name", "description"):
            continue
        if dataclasses.is_dataclass(value):
            keys += [f"{f.name}.{g.name}" for g in dataclasses.fields(value)]
        else:
            keys.append(f.name)
    return keys


def with_overrides(scenario: Scenario, assignments: list[str]) -> Scenario:
    """Apply `KEY=VALUE` strings (e.g. "task.a_max=3", "sim.plant=analytic").

    Values are JSON (numbers, lists, null) or bare words for text fields.

    Raises:
      ValueError: unknown key (the message lists the settable ones), unparsable or invalid
        value (the message names the key and what it accepts).
    """
    for assignment in assignments:
        key, sep, text = assignment.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set expects KEY=VALUE, got {assignment!r}")
        keys = settable_keys(scenario)
        if key not in keys:
            raise ValueError(f"unknown key {key!r}; settable: {', '.join(keys)}")
        head, _, leaf = key.rpartition(".")
        try:
            if head:
                inner = getattr(scenario, head)
                value = _parse(key, text, _field_type(inner, leaf))
                scenario = dataclasses.replace(
                    scenario, **{head: dataclasses.replace(inner, **{leaf: value})})
            else:
                value = _parse(key, text, _field_type(scenario, leaf))
                scenario = dataclasses.replace(scenario, **{leaf: value})
        except ValueError as error:
            message = str(error)
            raise ValueError(message if message.startswith(key) else f"{key}: {message}") \
                from None
    return scenario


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
