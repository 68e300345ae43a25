"""What counts as a failure: `--fails "METRIC OP VALUE"` or `--fails requirement:NAME`, as a
margin g that is negative exactly when the episode fails (the limit-state function of the
reliability literature; searches push it down, estimators count g < 0).

METRIC is any scalar of the run JSON as a campaign column names it (`final_position_error`,
`max_control_norm`, `act_ms_max`, `solve_ms_p95`, ...); `requirement:NAME` is the robustness of a
requirement (failure: robustness < 0). A diverged episode is a failure whatever the metric: it
has no final state to score.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from harness.metrics import (
    POINT_MASS_SCALARS,
    ROBOT_SCALARS,
    SCALARS,  # noqa: F401 (the point mass's metrics: tests read them here)
    scalars_of,
)
from harness.requirements import METRIC as REQUIREMENT
from harness.requirements import column as requirement_column
from harness.requirements import requirement_of

OPERATORS = ("<=", ">=", "<", ">")
# A diverged episode has no value to compute a margin from: it counts as failing by this much
# (finite, so that quantile levels and gradients stay numbers; beyond any physical margin).
DIVERGED_MARGIN = -1e9
_EXPRESSION = re.compile(r"^\s*(\S+?)\s*(<=|>=|<|>)\s*(\S+)\s*$")


class FailureError(ValueError):
    """A --fails expression that cannot be judged: one line naming what is wrong."""


@dataclass(frozen=True)
class Failure:
    """`metric op threshold` (the episode fails when it holds), or a requirement's robustness
    below 0 (metric "requirement:NAME", op "<", threshold 0).

    Attributes:
      text: as the user wrote it.
      metric: a SCALARS name or "requirement:NAME".
      op: one of OPERATORS; threshold: a finite number.
    """

    text: str
    metric: str
    op: str
    threshold: float

    @property
    def requirement(self) -> str | None:
        return requirement_of(self.metric)

    @property
    def column(self) -> str:
        """The row column the failure reads (req_NAME for a requirement)."""
        return requirement_column(self.requirement) if self.requirement else self.metric

    @property
    def strict(self) -> bool:
        """True when g = 0 is not a failure (`<` and `>`): fails iff g < 0; else g <= 0."""
        return self.op in ("<", ">")

    def margin(self, value: float | None, *, diverged: bool = False) -> float:
        """g: negative (or zero, for <= and >=) exactly when the episode fails."""
        if diverged:
            return DIVERGED_MARGIN
        if value is None or not math.isfinite(value):
            raise FailureError(f"--fails {self.text!r}: the episode reports no finite "
                               f"{self.metric} ({value}); choose a metric this controller "
                               f"reports")
        if self.op in (">", ">="):
            return self.threshold - value
        return value - self.threshold

    def fails(self, g: float) -> bool:
        return g < 0 if self.strict else g <= 0


def parse_fails(text: str, requirements: tuple[str, ...] = (), robot: str = "point-mass"
                ) -> Failure:
    """`METRIC OP VALUE` or `requirement:NAME`, checked before any episode runs.

    Args:
      requirements: the names the scenario has (`--require`), for requirement:NAME.
      robot: the robot the scenario flies: METRIC must be one its runs report
        (harness.metrics.scalars_of).

    Raises:
      FailureError: an unknown metric or requirement, a metric the robot's runs do not
        report, an operator other than < <= > >=, a value that is not a finite number.
    """
    name = requirement_of(text)
    if name is not None:
        if name not in requirements:
            known = ", ".join(requirements) or "none: add one with --require NAME=FORMULA"
            raise FailureError(f"--fails {text!r}: no requirement {name!r}; this run's "
                               f"requirements: {known}")
        return Failure(text=text, metric=f"{REQUIREMENT}{name}", op="<", threshold=0.0)
    found = _EXPRESSION.match(text)
    if not found:
        raise FailureError(f"--fails {text!r}: expected \"METRIC OP VALUE\" (OP one of "
                           f"{' '.join(OPERATORS)}, e.g. \"final_position_error > 3\") or "
                           f"requirement:NAME")
    metric, op, value = found.groups()
    known = scalars_of(robot)
    if metric not in known:
        if metric in POINT_MASS_SCALARS or metric in ROBOT_SCALARS:
            whose = ("the point mass's" if metric in POINT_MASS_SCALARS else
                     "measured on robots with thrusters")
            raise FailureError(f"--fails {text!r}: {metric} is {whose}, and a run of robot "
                               f"{robot} does not report it; its metrics: {', '.join(known)}, "
                               f"or requirement:NAME")
        raise FailureError(f"--fails {text!r}: unknown metric {metric!r}; metrics: "
                           f"{', '.join(known)}, or requirement:NAME")
    try:
        threshold = float(value)
    except ValueError:
        threshold = math.nan
    if not math.isfinite(threshold):
        raise FailureError(f"--fails {text!r}: the value {value!r} is not a finite number")
    return Failure(text=text, metric=metric, op=op, threshold=threshold)
