"""A suite's checks as values: Check (one claim, every field checked), the controllers and
configurations a check runs, resolved before any episode. harness.validate.suite loads them
from TOML; harness.validate.probability adds the probability checks' fields."""

from __future__ import annotations

import math
from dataclasses import dataclass

from harness import robots, scenarios
from harness.campaign import MAX_EPISODES, check_budgets
from harness.errors import SuiteError
from harness.metrics import SCALARS
from harness.requirements import requirement_of
from harness.scenarios import Configuration, configurations

UNDER_TEST = "under-test"  # a check's controller: the one being validated
DEFAULT_CONTROLLER = "mpc"
STATISTICS = ("median", "p90", "p99", "mean", "max", "rate", "paired", "probability")
PROBABILITY = "probability"
# The fields a probability check takes (harness.validate.probability): what `estimate` takes.
# A [defaults] field outside them is not applied to it; one in its own table is refused.
PROBABILITY_FIELDS = ("name", "scenario", "statistic", "fails", "threshold", "budget", "method",
                      "overrides", "controller", "sim")
PROBABILITY_ONLY = ("fails", "budget", "method")
COMPARATORS = ("<", "<=", ">", ">=")
# The scalar columns of a campaign row that a check may judge (the run JSON, flattened).
METRICS = SCALARS


@dataclass(frozen=True)
class Check:
    """One claim, judged on a campaign's rows.

    Attributes:
      name: what it claims, in words.
      scenario: a scenario name (`python -m harness list`).
      overrides: `KEY=VALUE` assignments, as scenarios.with_overrides takes them.
      controller: UNDER_TEST (the controller being validated) or a fixed
        controller name or MODULE:FACTORY (e.g. "open-loop" for the report's reference plan).
      metric: a column of the campaign rows (METRICS), or "requirement:NAME": the robustness
        of a suite's [[requirement]] or a shipped one (harness.requirements.shipped).
      statistic: one of STATISTICS. "rate" is the share of episodes with metric <= radius
        (of a requirement: the share satisfied, robustness >= 0);
        "paired" is the median over seeds of (this controller's metric - `against`'s).
      comparator, threshold: the claim is `statistic comparator threshold`.
      seeds: episodes (seeds first_seed .. first_seed + seeds - 1).
      radius: for "rate".
      against: for "paired": the other controller, on the same scenario and seeds.
      hard: FAIL on any single episode beyond the threshold ("max" is always hard).
      sim: the plant, "mujoco" or "analytic".
      bounds: [lo, hi] the metric always lies in; a "mean" is sequential only with them.
      max_seeds: the sequential ceiling (None: 4 x seeds).
      formula: for a requirement metric, its STL formula (resolved when the suite is loaded).
      fails, budget, method: statistic "probability" only (harness.validate.probability):
        the failure as `estimate --fails` takes it ("METRIC OP VALUE" or
        "requirement:NAME"), estimate's episodes at most and its method; the claim is
        P(fails) < threshold. Such a check's metric is the failure's (a campaign column or
        requirement:NAME), its comparator "<" and its seeds its budget.
    """

    name: str
    scenario: str
    metric: str
    statistic: str
    comparator: str
    threshold: float
    seeds: int
    overrides: tuple[str, ...] = ()
    controller: str = UNDER_TEST
    radius: float | None = None
    against: str | None = None
    hard: bool = False
    sim: str = "mujoco"
    bounds: tuple[float, float] | None = None
    max_seeds: int | None = None
    formula: str | None = None
    fails: str | None = None
    budget: int | None = None
    method: str | None = None

    @property
    def is_probability(self) -> bool:
        return self.statistic == PROBABILITY

    @property
    def is_hard(self) -> bool:
        return self.hard or self.statistic == "max"

    @property
    def requirement(self) -> str | None:
        """NAME of a `requirement:NAME` metric, else None."""
        return requirement_of(self.metric)

    @property
    def ceiling(self) -> int:
        """max_seeds, or 4 x seeds within the episodes a campaign holds."""
        if self.max_seeds is None:
            return min(4 * self.seeds, max(self.seeds, MAX_EPISODES))
        return self.max_seeds


def resolved(label: str, check: Check) -> list[Configuration]:
    """The check's configurations (one per controller it runs, the default controller for the
    one under test), each within its budgets and its controller importable: now, before any
    episode runs.

    Raises:
      SuiteError: naming the check.
    """
    out = []
    try:
        for controller in controllers_of(check, robot_of(check).default_controller):
            out.append(configuration_of(check, controller))
            check_budgets([out[-1]])  # fits, as run requires
            if controller not in robots.builtin_controllers():
                from harness.experiment import probe_factory

                probe_factory(controller)  # no module, or no controller made: now
    except ValueError as error:
        raise SuiteError(f"{label}: {error}") from None
    return out


def _finite_number(value) -> bool:
    """A TOML number that is a finite float (a 400-digit integer is not: float() overflows)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _short(value) -> str:
    """A value as a message shows it: repr, at most 40 characters (a 400-digit number)."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}...({len(text)} characters)"


def robot_of(check: Check) -> robots.Robot:
    return robots.get(scenarios.get(check.scenario).robot)


def controllers_of(check: Check, under_test: str) -> list[str]:
    """The controller(s) a check runs: its own, and for "paired" the one it is compared with."""
    own = under_test if check.controller == UNDER_TEST else check.controller
    if check.statistic == "paired":
        return [own, under_test if check.against == UNDER_TEST else check.against]
    return [own]


def configuration_of(check: Check, controller: str,
                     requirements: tuple[tuple[str, str], ...] | None = None) -> Configuration:
    """The check's configuration with the requirements its rows must carry (default: its own
    requirement, if it judges one); validate gives every check on the same configuration the
    union of theirs, so they share episodes."""
    if requirements is None:
        requirements = ((check.requirement, check.formula),) if check.requirement else ()
    # As `--require NAME=FORMULA`: the replay command a row names carries them too.
    (configuration,) = configurations([check.scenario], overrides=check.overrides,
                                      sim=check.sim, controller=controller,
                                      requires=[f"{name}={formula}"
                                                for name, formula in requirements])
    return configuration


def overrides_and_sim(label: str, entry: dict) -> tuple[list[str], str]:
    """A check table's `overrides` (a list of KEY=VALUE strings) and `sim` (a plant), checked.

    Raises:
      SuiteError: naming the check and the field.
    """
    overrides = entry.get("overrides", [])
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise SuiteError(f"{label}: field 'overrides': expected a list of \"KEY=VALUE\" strings")
    sim = entry.get("sim", "mujoco")
    if sim not in scenarios.PLANTS:
        raise SuiteError(f"{label}: field 'sim': {sim!r} is not one of "
                         f"{', '.join(scenarios.PLANTS)}")
    return overrides, sim
