"""A suite's requirements: [[requirement]] tables (name, formula, description) and the
formula of a check's `metric = "requirement:NAME"` (the suite's, else a shipped one), each
checked against the episodes of the scenario the check runs, before any episode."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness import scenarios
from harness.errors import SuiteError
from harness.requirements import requirement_of
from harness.scenarios import resolve


@dataclass(frozen=True)
class Requirement:
    """A suite's [[requirement]]: a named STL formula (harness.requirements)."""

    name: str
    formula: str
    description: str = ""


def _requirements(path: Path, raw: Any) -> dict[str, Requirement]:
    """The [[requirement]] tables: name, formula, optional description; formulas are compiled
    against each check's episode where a check uses them (_check), the unused ones here."""
    from harness.requirements import NAME

    if not isinstance(raw, list):
        raise SuiteError(f"suite {path}: requirement: expected [[requirement]] tables")
    out: dict[str, Requirement] = {}
    for index, entry in enumerate(raw):
        name = entry.get("name") if isinstance(entry, dict) else None
        label = f"suite {path}: requirement {name if name else f'#{index + 1}'!r}"
        if not isinstance(entry, dict):
            raise SuiteError(f"{label}: expected a table with name, formula, description")
        unknown = set(entry) - {"name", "formula", "description"}
        if unknown:
            raise SuiteError(f"{label}: unknown field {sorted(unknown)[0]!r}; fields: "
                             f"description, formula, name")
        if not isinstance(name, str) or not NAME.match(name):
            raise SuiteError(f"{label}: field 'name': letters, digits and _ (not starting with "
                             f"a digit), got {name!r}")
        if name in out:
            raise SuiteError(f"{label}: field 'name': the name is used twice")
        known = _shipped_names()
        if name in known:
            raise SuiteError(f"{label}: field 'name': {name!r} is a shipped requirement's "
                             f"({known[name]}); give yours another name, or drop the table to "
                             f"judge the shipped one")
        formula = entry.get("formula")
        if not isinstance(formula, str) or not formula.strip():
            raise SuiteError(f"{label}: field 'formula': expected an STL formula, got "
                             f"{formula!r}")
        description = entry.get("description", "")
        if not isinstance(description, str):
            raise SuiteError(f"{label}: field 'description': expected text")
        out[name] = Requirement(name, formula.strip(), description)
    return out


def _shipped_names() -> dict[str, str]:
    """Every shipped requirement's name, whatever the scenario (its formula for the message):
    the point mass's (bound, arrives, wall) and a Box robot's (bound_low besides), which a
    suite's table may not take: it would replace the shipped one on that robot's checks."""
    from harness.requirements import shipped

    return {**shipped(scenarios.get("ff-nominal")), **shipped(scenarios.get("mpc-wind"))}


def _formula_problem(name: str, formula: str, scenario: str, sim: str,
                     overrides=()) -> str | None:
    """Why the formula cannot be monitored on this scenario's episodes, or None (bad overrides
    are the check's problem, reported where its configuration is resolved)."""
    try:
        resolved = resolve(scenario, list(overrides), sim=sim)
    except ValueError:
        return None
    try:
        scenarios.with_requirements(resolved, [f"{name}={formula}"])
    except ValueError as error:
        return str(error).removeprefix(f"requirement {name!r}: ")
    return None


def _check_unused(path: Path, requirements: dict[str, Requirement], checks) -> None:
    """A table no check uses is still checked: on the scenario of each of the suite's robots
    (the first check of each; the point mass's mpc-wind in a suite without checks), and
    refused when it fits none of them (the problem said for the first)."""
    used = {c.requirement for c in checks}
    where = {}
    for check in checks:
        where.setdefault(scenarios.get(check.scenario).robot, (check.scenario, check.sim))
    for requirement in requirements.values():
        if requirement.name not in used:
            problems = [_formula_problem(requirement.name, requirement.formula, scenario, sim)
                        for scenario, sim in where.values() or [("mpc-wind", "analytic")]]
            problem = None if None in problems else problems[0]
            if problem is not None:
                raise SuiteError(f"suite {path}: requirement {requirement.name!r}: field "
                                 f"'formula': {problem}")


def _requirement_formula(label: str, entry: dict[str, Any],
                         requirements: dict[str, Requirement]) -> str:
    """The formula of a check's `requirement:NAME` metric: the suite's, else a shipped one."""
    from harness.requirements import shipped

    name = requirement_of(entry["metric"])
    sim = entry.get("sim", "mujoco")
    if name in requirements:
        formula = requirements[name].formula
        overrides = entry.get("overrides", [])
        problem = _formula_problem(name, formula, entry["scenario"], sim,
                                   overrides if isinstance(overrides, list) else ())
        if problem is not None:
            raise SuiteError(f"{label.partition(': check')[0]}: requirement {name!r}: field "
                             f"'formula': {problem} (on scenario {entry['scenario']!r}, as "
                             f"check {entry['name']!r} runs it)")
        return formula
    try:  # for the episodes the check runs (`arrives` is its last second)
        overrides = entry.get("overrides", [])
        check_scenario = resolve(entry["scenario"], list(overrides), sim=sim)
    except (ValueError, TypeError):  # bad overrides: reported where the check is resolved
        check_scenario = scenarios.get(entry["scenario"])
    known = shipped(check_scenario)
    if name not in known:
        raise SuiteError(f"{label}: field 'metric': unknown requirement {name!r}; known: "
                         f"{', '.join([*requirements, *known])} (a suite's [[requirement]] "
                         f"or a shipped one)")
    return known[name]
