"""Suites: a TOML file parsed into frozen Check values, every field checked before any episode.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness import robots, scenarios
from harness.campaign import MAX_EPISODES, check_size
from harness.errors import SuiteError
from harness.metrics import scalars_of
from harness.requirements import requirement_of
from harness.seeds import count_problem, seed_problem, seed_range
from harness.validate.check import (
    COMPARATORS,
    PROBABILITY,
    PROBABILITY_FIELDS,
    PROBABILITY_ONLY,
    STATISTICS,
    UNDER_TEST,
    Check,
    _finite_number,
    _short,
    overrides_and_sim,
    resolved,
    robot_of,
)
from harness.validate.requirements import (
    Requirement,
    _check_unused,
    _requirement_formula,
    _requirements,
)

# The shipped suites are package data of harness (pyproject's package-data).
SUITES_DIR = Path(__file__).resolve().parent.parent / "suites"
DEFAULT_SUITE = SUITES_DIR / "default.toml"
# Each built-in robot's shipped suite: what `validate` would be run on for its controller.
ROBOT_SUITES = {"point-mass": DEFAULT_SUITE, "freeflyer": SUITES_DIR / "freeflyer.toml"}


def shipped_suite_of(robot: str) -> Path:
    """The shipped suite of a built-in robot.

    Raises:
      ValueError: a robot that ships none (another package's), naming the ones that do.
    """
    if robot not in ROBOT_SUITES:
        raise ValueError(f"robot {robot} has no shipped suite (those of "
                         f"{', '.join(ROBOT_SUITES)} do); name a SUITE.toml")
    return ROBOT_SUITES[robot]


@dataclass(frozen=True)
class Suite:
    """Attributes: name (the file's stem), path, checks, first_seed, requirements."""

    name: str
    path: Path
    checks: tuple[Check, ...]
    first_seed: int = 0
    requirements: tuple[Requirement, ...] = ()


_FIELDS = {f.name for f in dataclasses.fields(Check)} - {"formula"}
_REQUIRED = ("name", "scenario", "metric", "statistic", "comparator", "threshold", "seeds")


def load_suite(path: str | Path | None = None) -> Suite:
    """Parse and validate a suite file (default: the shipped one).

    Raises:
      SuiteError: unreadable TOML, or a check with an unknown or missing field, an unknown
        scenario, metric, statistic, comparator or controller; one line naming it.
    """
    path = Path(path) if path is not None else DEFAULT_SUITE
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))  # a BOM is no TOML error
    except FileNotFoundError:
        raise SuiteError(f"suite {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise SuiteError(f"suite {path}: cannot read it: {error}") from None
    except tomllib.TOMLDecodeError as error:
        raise SuiteError(f"suite {path}: not valid TOML: {error}") from None
    defaults = data.get("defaults", {})
    unknown = set(data) - {"defaults", "check", "requirement"}
    if unknown:
        raise SuiteError(f"suite {path}: unknown table(s) {', '.join(sorted(unknown))}; a "
                         f"suite has [defaults], [[requirement]] and [[check]]")
    requirements = _requirements(path, data.get("requirement", []))
    if not isinstance(defaults, dict) or set(defaults) - (_FIELDS | {"first_seed"}):
        raise SuiteError(f"suite {path}: [defaults] may set {', '.join(sorted(_FIELDS))}, "
                         f"first_seed")
    first_seed = defaults.pop("first_seed", 0)
    problem = seed_problem(first_seed)
    if problem is not None:
        raise SuiteError(f"suite {path}: [defaults] first_seed {problem}")
    raw = data.get("check", [])
    if not isinstance(raw, list) or not raw:
        raise SuiteError(f"suite {path}: no [[check]] tables")
    checks, names = [], set()
    for index, entry in enumerate(raw):
        if not isinstance(entry, dict):
            raise SuiteError(f"suite {path}: check #{index + 1}: expected a [[check]] table, "
                             f"got {_short(entry)}")
        label = f"suite {path}: check {_short(entry.get('name', f'#{index + 1}'))}"
        check = _check(label, _merged(label, defaults, entry), requirements)
        if check.seeds > MAX_EPISODES:
            raise SuiteError(f"{label}: field 'seeds': {check.seeds:.3g} is over the limit of "
                             f"{MAX_EPISODES} episodes a campaign holds")
        try:  # the seeds the campaign will store: within its int64 column
            check_size(1, seed_range(first_seed, check.seeds))
        except ValueError as error:
            raise SuiteError(f"{label}: field 'first_seed': {str(error).replace('`', '')}") \
                from None
        if check.name in names:
            raise SuiteError(f"{label}: the name is used twice")
        names.add(check.name)
        checks.append(check)
    _check_unused(path, requirements, checks)
    return Suite(name=path.stem, path=path, checks=tuple(checks), first_seed=first_seed,
                 requirements=tuple(requirements.values()))


def _merged(label: str, defaults: dict[str, Any], entry: dict[str, Any]) -> dict[str, Any]:
    """The check's table over [defaults], each default applied only where the check's
    statistic uses it (a suite may default `seeds` for its quantile checks and `budget` for
    its probability checks); a field of the check's own table that its statistic does not use
    is refused, naming what it takes."""
    statistic = entry.get("statistic", defaults.get("statistic"))
    unknown = set(entry) - _FIELDS
    if unknown:  # said as before, whatever the statistic
        raise SuiteError(f"{label}: unknown field {sorted(unknown)[0]!r}; fields: "
                         f"{', '.join(sorted(_FIELDS))}")
    if statistic == PROBABILITY:
        stray = sorted(set(entry) - set(PROBABILITY_FIELDS))
        if stray:
            raise SuiteError(f"{label}: field {stray[0]!r}: a probability check is judged on "
                             f"estimate's 95 % interval of P(fails) against threshold, not on "
                             f"a {stray[0]}; it takes {', '.join(PROBABILITY_FIELDS)}")
        applied = {k: v for k, v in defaults.items() if k in PROBABILITY_FIELDS}
    else:
        stray = sorted(set(entry) & set(PROBABILITY_ONLY))
        if stray:
            raise SuiteError(f"{label}: field {stray[0]!r}: only statistic \"probability\" "
                             f"takes {', '.join(PROBABILITY_ONLY)} (this check's is "
                             f"{_short(statistic)}); remove it")
        applied = {k: v for k, v in defaults.items() if k not in PROBABILITY_ONLY}
    return {**applied, **entry}


def _sequential_fields(label: str, entry: dict[str, Any]) -> dict[str, Any]:
    """bounds and max_seeds, checked."""
    out: dict[str, Any] = {}
    bounds = entry.get("bounds")
    if bounds is not None:
        if not (isinstance(bounds, list) and len(bounds) == 2
                and all(isinstance(b, (int, float)) and not isinstance(b, bool)
                        and math.isfinite(b) for b in bounds) and bounds[0] < bounds[1]):
            raise SuiteError(f"{label}: field 'bounds': expected [lo, hi] with lo < hi, got "
                             f"{bounds!r}")
        out["bounds"] = (float(bounds[0]), float(bounds[1]))
    max_seeds = entry.get("max_seeds")
    if max_seeds is not None:
        if count_problem(max_seeds) is not None:
            raise SuiteError(f"{label}: field 'max_seeds': expected an integer >= 1, got "
                             f"{_short(max_seeds)}")
        if max_seeds > MAX_EPISODES:
            raise SuiteError(f"{label}: field 'max_seeds': {max_seeds} is over the limit of "
                             f"{MAX_EPISODES} episodes a campaign holds")
        out["max_seeds"] = max_seeds
    return out


def _check(label: str, entry: dict[str, Any], requirements: dict[str, Requirement]) -> Check:
    unknown = set(entry) - _FIELDS
    if unknown:
        raise SuiteError(f"{label}: unknown field {sorted(unknown)[0]!r}; fields: "
                         f"{', '.join(sorted(_FIELDS))}")
    if entry.get("statistic") == PROBABILITY:
        from harness.validate.probability import probability_check

        return probability_check(label, entry, requirements)
    for field in _REQUIRED:
        if field not in entry:
            raise SuiteError(f"{label}: field {field!r} is missing")
    if entry["scenario"] not in scenarios.names():
        raise SuiteError(f"{label}: field 'scenario': unknown scenario {entry['scenario']!r}; "
                         f"known: {', '.join(scenarios.names())}")
    # What the scenario's robot's runs report (the free-flyer's heading and fuel too; another
    # robot's no point-mass cost): a check on any other metric would judge nothing.
    robot = scenarios.get(entry["scenario"]).robot
    known = scalars_of(robot)
    if not isinstance(entry["metric"], str) or (entry["metric"] not in known
                                                and requirement_of(entry["metric"]) is None):
        whose = "" if robot == robots.DEFAULT else f" (runs of robot {robot} report)"
        raise SuiteError(f"{label}: field 'metric': unknown metric {entry['metric']!r}; "
                         f"known{whose}: {', '.join(known)}, requirement:NAME")
    if entry["statistic"] not in STATISTICS:
        raise SuiteError(f"{label}: field 'statistic': {entry['statistic']!r} is not one of "
                         f"{', '.join(STATISTICS)}")
    if entry["comparator"] not in COMPARATORS:
        raise SuiteError(f"{label}: field 'comparator': {entry['comparator']!r} is not one of "
                         f"{', '.join(COMPARATORS)}")
    _check_types(label, entry)
    threshold = entry["threshold"]
    seeds = entry["seeds"]
    if count_problem(seeds) is not None:
        raise SuiteError(f"{label}: field 'seeds': expected an integer >= 1, got "
                         f"{_short(seeds)}")
    if not str(entry["name"]).strip():
        raise SuiteError(f"{label}: field 'name': a check needs a name (what it claims)")
    radius = entry.get("radius")
    is_requirement = requirement_of(entry["metric"]) is not None
    formula = _requirement_formula(label, entry, requirements) if is_requirement else None
    if entry["statistic"] == "rate" and not is_requirement and not (_finite_number(radius)
                                                                    and radius > 0):
        raise SuiteError(f"{label}: field 'radius': statistic 'rate' needs a radius in m > 0, "
                         f"got {_short(radius)}")
    if not isinstance(entry.get("hard", False), bool):
        raise SuiteError(f"{label}: field 'hard': expected true or false, got "
                         f"{entry['hard']!r}")
    if entry.get("hard") and entry["statistic"] != "max":
        raise SuiteError(f"{label}: field 'hard': a hard check judges every episode, not the "
                         f"{entry['statistic']}: use statistic = \"max\" for that (it is "
                         f"always hard), or remove hard")
    if entry["statistic"] == "paired" and entry.get("against") == entry.get("controller",
                                                                            UNDER_TEST):
        raise SuiteError(f"{label}: field 'against': a paired check compares two different "
                         f"controllers, got {entry['against']!r} against itself")
    if entry["statistic"] == "paired" and not isinstance(entry.get("against"), str):
        raise SuiteError(f"{label}: field 'against': statistic 'paired' needs the controller "
                         f"to compare with")
    overrides, sim = overrides_and_sim(label, entry)
    check = Check(name=str(entry["name"]), scenario=entry["scenario"], metric=entry["metric"],
                  statistic=entry["statistic"], comparator=entry["comparator"],
                  threshold=float(threshold), seeds=seeds, overrides=tuple(overrides),
                  controller=str(entry.get("controller", UNDER_TEST)),
                  radius=None if entry.get("radius") is None else float(entry["radius"]),
                  against=entry.get("against"), hard=bool(entry.get("hard", False)), sim=sim,
                  formula=formula, **_sequential_fields(label, entry))
    resolved(label, check)  # the overrides and controllers resolve now, before any episode
    return check


def _check_types(label: str, entry: dict[str, Any]) -> None:
    """The fields' types, and fields the check's statistic would ignore."""
    if not _finite_number(entry["threshold"]):
        raise SuiteError(f"{label}: field 'threshold': expected a finite number, got "
                         f"{_short(entry['threshold'])}")
    for field in ("name", "scenario", "metric", "statistic", "comparator"):
        if not isinstance(entry[field], str):
            raise SuiteError(f"{label}: field {field!r}: expected a string, got "
                             f"{_short(entry[field])}")
    if "controller" in entry and not (isinstance(entry["controller"], str)
                                      and entry["controller"].strip()):
        raise SuiteError(f"{label}: field 'controller': expected a controller name or "
                         f"MODULE:FACTORY, got {_short(entry['controller'])}")
    if "radius" in entry and entry["statistic"] != "rate":
        raise SuiteError(f"{label}: field 'radius': only statistic 'rate' uses a radius (this "
                         f"check's is {entry['statistic']!r}); remove it")
    if "against" in entry and entry["statistic"] != "paired":
        raise SuiteError(f"{label}: field 'against': only statistic 'paired' compares with "
                         f"another controller (this check's is {entry['statistic']!r}); remove it")


def under_test_of(suite: Suite) -> str:
    """The controller a suite validates when none is named: the default of the robot its
    checks' scenarios fly (Robot.default_controller: DEFAULT_CONTROLLER, the MPC, for the
    built-in robots; a robot of another package names its own).

    Raises:
      SuiteError: the checks fly robots with different defaults (name the controller then).
    """
    found = {robot_of(check).default_controller for check in suite.checks}
    if len(found) > 1:
        raise SuiteError(f"suite {suite.path}: its checks fly robots whose default controllers "
                         f"differ ({', '.join(sorted(found))}); name the one under test")
    return found.pop()
