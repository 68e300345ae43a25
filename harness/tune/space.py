"""The search space: `--param KEY=KIND[...]` parsed into Param values, checked against the
scenario before any episode runs.

A parameter is any key `--set` takes (harness.scenarios.settable_keys): a candidate is the
scenario with one more `KEY=VALUE` assignment per parameter, resolved exactly as `run --set`
resolves it, so a tuned value replays with `run --set`.

    float[LOW,HIGH]    a real number, uniform in [LOW, HIGH]
    log[LOW,HIGH]      a real number, uniform in log between LOW > 0 and HIGH
    int[LOW,HIGH]      an integer in [LOW, HIGH], both ends integers
    choice[V1,V2,...]  one of the values, each as `--set` would take it (`[1,0]` is one value)

A weight key followed by channel names, `task.Q[px,py]=log[0.01,100]`, samples one number for
those diagonal entries (harness.tune.channels): the parameters on one matrix make one
assignment of it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from harness import scenarios
from harness.errors import ParameterError
from harness.scenarios import Scenario, parse_sweep
from harness.tune import channels as weights

KINDS = ("float", "log", "int", "choice")
_FORM = re.compile(r"^\s*([A-Za-z_][\w.]*)\s*(?:\[([^\]=]*)\])?\s*=\s*([a-z]+)\s*\[(.*)\]\s*$",
                   re.DOTALL)
ACCEPTED = ("KEY=float[LOW,HIGH], KEY=log[LOW,HIGH], KEY=int[LOW,HIGH] or KEY=choice[V1,V2,...] "
            "(a weight's diagonal by channels: KEY[NAME,...]=KIND[...])")


@dataclass(frozen=True)
class Param:
    """One dimension of the search space.

    Attributes:
      text: as the user wrote it.
      key: a settable config key (`task.Q`, `mpc.horizon`).
      kind: one of KINDS.
      low, high: the range of float, log and int (ints for int); None for choice.
      choices: the texts of a choice's values, in order; () otherwise.
      channels: the robot's channel names after a weight key (`task.Q[px,py]`); () for the
        key whole.
      indices, start: set by check_space for channels: their diagonal indices, and the
        key's starting matrix (the scenario's, after the fixed overrides).
    """

    text: str
    key: str
    kind: str
    low: float | int | None = None
    high: float | int | None = None
    choices: tuple[str, ...] = ()
    channels: tuple[str, ...] = ()
    indices: tuple[int, ...] = ()
    start: tuple[tuple[float, ...], ...] = ()

    @property
    def name(self) -> str:
        """Optuna's name of the parameter: the key, or the key and its channels."""
        return f"{self.key}[{','.join(self.channels)}]" if self.channels else self.key

    def suggest(self, trial) -> Any:
        """The value an Optuna trial proposes for this parameter."""
        if self.kind == "choice":
            return trial.suggest_categorical(self.name, list(self.choices))
        if self.kind == "int":
            return trial.suggest_int(self.name, self.low, self.high)
        return trial.suggest_float(self.name, self.low, self.high, log=self.kind == "log")

    def assignment(self, value: Any) -> str:
        """`KEY=VALUE` as `--set` takes it: repr of a float (exact: it replays bit for bit);
        for channels, the starting matrix with their entries set to `value`."""
        if self.channels:
            return weights.combine([self], {self.name: value})[0]
        if self.kind == "int":
            return f"{self.key}={int(value)}"
        if self.kind == "choice":
            return f"{self.key}={value}"
        return f"{self.key}={float(value)!r}"


def parse_param(text: str) -> Param:
    """`KEY=KIND[...]`, the syntax alone (the key is checked against a scenario by check_space).

    Raises:
      ParameterError: naming `param`, the text, what was wrong and what is accepted.
    """
    found = _FORM.match(text)
    if not found:
        raise ParameterError(f"`param` {text!r}: expected {ACCEPTED}")
    key, selected, kind, inner = found.groups()
    if kind not in KINDS:
        raise ParameterError(f"`param` {text!r}: unknown kind {kind!r}; expected {ACCEPTED}")
    if selected is not None:
        whole = text[:found.start(2) - 1] + text[found.end(2) + 1:]
        try:
            param = parse_param(whole)
        except ParameterError as error:  # said of the text as the user gave it
            raise ParameterError(str(error).replace(repr(whole), repr(text), 1)) from None
        return dataclasses.replace(param, text=text,
                                   channels=weights.parse_channels(text, selected))
    if kind == "choice":
        try:
            values = parse_sweep(f"{key}={inner}").values
        except ParameterError as error:
            raise ParameterError(f"`param` {text!r}: {str(error).split(': ', 1)[-1]}") from None
        if len(values) < 2:
            raise ParameterError(f"`param` {text!r}: a choice needs at least 2 values")
        return Param(text=text, key=key, kind=kind, choices=values)
    parts = [p.strip() for p in inner.split(",")]
    if len(parts) != 2:
        raise ParameterError(f"`param` {text!r}: {kind}[LOW,HIGH] takes 2 numbers, got "
                             f"{len(parts)}")
    if kind == "int":
        bounds = [_integer(text, p) for p in parts]
    else:
        bounds = [_number(text, p) for p in parts]
    low, high = bounds
    if not low < high:
        raise ParameterError(f"`param` {text!r}: LOW must be below HIGH, got {parts[0]} and "
                             f"{parts[1]}")
    if kind == "log" and low <= 0:
        raise ParameterError(f"`param` {text!r}: log[LOW,HIGH] needs LOW > 0, got {parts[0]} "
                             f"(use float[...] for a range through 0)")
    return Param(text=text, key=key, kind=kind, low=low, high=high)


def _number(text: str, part: str) -> float:
    try:
        value = float(part)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise ParameterError(f"`param` {text!r}: {part!r} is not a finite number")
    return value


def _integer(text: str, part: str) -> int:
    try:
        value = json.loads(part)
    except json.JSONDecodeError:
        value = None
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(f"`param` {text!r}: int[LOW,HIGH] takes integers, got {part!r} "
                             f"(use float[...] or log[...] for a real range)")
    return value


def check_space(params: Sequence[Param], scenario: Scenario,
                overrides: Sequence[str] = ()) -> tuple[Param, ...]:
    """Every parameter names a settable key, a whole key once and not also fixed by
    `overrides` (a key selected by channels may be: it is then their starting matrix), and the
    scenario accepts each end of its range (each value of a choice), as `--set` would.

    Returns:
      the parameters, those with channels bound to their indices and starting matrix (the
      key's value in `scenario`).

    Raises:
      ParameterError: naming `param`, the key, and what is accepted.
    """
    if not params:
        raise ParameterError(f"`param`: give at least one parameter ({ACCEPTED})")
    keys = scenarios.settable_keys(scenario)
    for param in params:
        if param.key not in keys:
            raise ParameterError(f"`param` {param.text!r}: unknown key {param.key!r}; "
                                 f"settable: {', '.join(keys)}")
    starts = weights.resolve(params, scenario)
    resolved = tuple(dataclasses.replace(p, indices=weights.indices_of(p, scenario),
                                         start=starts[p.key]) if p.channels else p
                     for p in params)
    fixed = {a.partition("=")[0].strip() for a in overrides}
    seen: set[str] = set()
    for param in resolved:
        if not param.channels and param.key in seen:
            raise ParameterError(f"`param` {param.key} given twice; give it once")
        if not param.channels and param.key in fixed:
            raise ParameterError(f"`param` {param.key} is also fixed by `overrides`; give it "
                                 f"one way")
        seen.add(param.key)
        ends = param.choices or (param.low, param.high)
        for value in ends:
            try:
                scenarios.with_overrides(scenario, [param.assignment(value)])
            except ValueError as error:
                raise ParameterError(f"`param` {param.text!r}: the scenario refuses "
                                     f"{param.assignment(value)}: {error}") from None
    return resolved


def candidate(params: Sequence[Param], trial) -> list[str]:
    """The `KEY=VALUE` assignments of the values `trial` proposes: one per whole key, one per
    matrix selected by channels (harness.tune.channels.combine)."""
    return weights.combine(params, {p.name: p.suggest(trial) for p in params})
