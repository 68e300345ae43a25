"""Views of the verdicts: the printed table, the JSON report, the JUnit XML file."""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from xml.etree import ElementTree

from harness.files import json_text
from harness.tables import text_table
from harness.validate.suite import Suite
from harness.validate.verdicts import FAIL, INCONCLUSIVE, PASS, Verdict, wall_seconds


@dataclass(frozen=True)
class Report:
    """Attributes: suite, controller (under test), verdicts, elapsed_s, episodes (run by this
    call), fixed (fixed-n verdicts, --fixed), fixed_episodes (what --fixed runs: each
    configuration on the most seeds any check asks of it); rows (the campaign rows judged)
    and judged ((configuration, paired one or None, seeds) per verdict), for views that draw
    what was judged (harness.html_report); overrides (validate's, on the controller under
    test)."""

    suite: Suite
    controller: str
    verdicts: tuple[Verdict, ...]
    elapsed_s: float
    episodes: int
    fixed: bool = True
    fixed_episodes: int | None = None
    rows: object = dataclasses.field(default=None, compare=False, repr=False)
    judged: tuple = dataclasses.field(default=(), compare=False, repr=False)
    overrides: tuple[str, ...] = ()  # applied to the controller under test (validate --set)

    @property
    def under_test(self) -> str:
        """The controller under test as a reader must know it: with its --set values."""
        return " ".join([self.controller, *(f"--set {a}" for a in self.overrides)])

    def counts(self) -> dict[str, int]:
        return {v: sum(1 for x in self.verdicts if x.status == v)
                for v in (PASS, FAIL, INCONCLUSIVE)}

    @property
    def least_margin(self) -> float:
        """The smallest normalised margin over the checks (Verdict.normalised_margin): > 0 when
        every check PASSes on its interval; -inf when a check has no margin (episodes that
        raised or diverged, nothing measured). What a tuner maximises over a suite."""
        margins = [v.normalised_margin for v in self.verdicts]
        return -math.inf if any(m is None for m in margins) else min(margins, default=math.inf)

    @property
    def failed(self) -> bool:
        return any(v.status == FAIL for v in self.verdicts)

    def to_dict(self) -> dict:
        return {"suite": str(self.suite.path), "controller": self.controller,
                "overrides": list(self.overrides), "counts": self.counts(),
                "episodes": self.episodes,
                "mode": "fixed" if self.fixed else "sequential",
                "fixed_episodes": self.fixed_episodes, "elapsed_s": self.elapsed_s,
                "least_margin": self.least_margin,
                "checks": [v.to_dict() for v in self.verdicts]}


def table_text(report: Report) -> str:
    """The verdict table as printed."""
    if report.fixed:
        header = ("check", "statistic [95 % CI]", "threshold", "seeds", "verdict")
    else:
        header = ("check", "statistic [95 % CS]", "threshold", "episodes", "stopped",
                  "verdict")
    rows = []
    for v in report.verdicts:
        check = v.check
        if check.is_probability:
            statistic = probability_text(v)
        elif v.value is None:
            statistic = "-"
        elif check.is_hard:
            statistic = f"worst {v.value:.4g}"
        elif v.ci is None:
            statistic = f"{check.statistic} {v.value:.4g} (no interval)"
        else:
            statistic = f"{check.statistic} {v.value:.3g} [{v.ci[0]:.3g}, {v.ci[1]:.3g}]"
        stopped = () if report.fixed else (v.stopped,)
        rows.append((check.name, statistic, f"{check.comparator} {check.threshold:g}",
                     str(v.n), *stopped, v.status))
    lines = [text_table([header, *rows], numbers_right=False)]
    for v in report.verdicts:
        if v.status != PASS:
            lines.append(f"{v.status}: {v.check.name}: {v.reason}")
            for worst in v.worst:
                lines.append(f"    seed {worst['seed']} ({worst['why']}): {worst['command']}")
    counts = report.counts()
    against = ("" if report.fixed or report.fixed_episodes is None
               else f" of the {report.fixed_episodes} --fixed runs")
    lines.append(f"{report.under_test}: {counts[PASS]} passed, {counts[FAIL]} failed, "
                 f"{counts[INCONCLUSIVE]} inconclusive ({report.episodes} episodes run"
                 f"{against}, {report.elapsed_s:.0f} s)")
    return "\n".join(lines)


def probability_text(verdict: Verdict) -> str:
    """A probability check's statistic cell: P with its interval, or the bound estimate
    stated where its levels did not reach the failure domain."""
    if verdict.ci is None:
        return "-"
    if verdict.value is None:
        return f"P < {verdict.ci[1]:.3g} (not reached)"
    return f"P {verdict.value:.3g} [{verdict.ci[0]:.3g}, {verdict.ci[1]:.3g}]"


def json_report(report: Report) -> str:
    """The verdicts as JSON, through the harness's one JSON writer (no NaN, no Infinity)."""
    return json_text(report.to_dict())


# What XML 1.0 forbids (C0 controls but tab, newline and carriage return; surrogates; U+FFFE
# and U+FFFF) and ANSI escape sequences (a controller's coloured exception): CI parsers reject
# the first, and the second is noise in a report.
_ANSI = re.compile(r"\x1b\[[0-?]*[ -/]*[@-~]|\x1b[@-_]")
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")


def xml_safe(text: str) -> str:
    """`text` without ANSI codes, and with each character XML 1.0 forbids written as \\xNN."""
    return _NOT_XML.sub(lambda m: f"\\x{ord(m.group()):02x}", _ANSI.sub("", str(text)))


def _seconds(report: Report, index: int, verdict: Verdict) -> float:
    """The wall time of the episodes verdict `index` is judged on (JUnit's testcase time)."""
    if verdict.estimate is not None:
        return verdict.estimate.get("elapsed_s") or 0.0
    if index >= len(report.judged):  # a Report built without what was judged
        return 0.0
    own, other, span = report.judged[index]
    return sum(wall_seconds(report.rows, c, span) for c in (own, other))


def junit_xml(report: Report) -> str:
    """One testsuite, one testcase per check: FAIL as <failure>, INCONCLUSIVE as <skipped>.
    Every text goes through xml_safe, so the file parses whatever a message held."""
    counts = report.counts()
    suite = ElementTree.Element("testsuite", {
        "name": f"harness validate {report.suite.name}", "tests": str(len(report.verdicts)),
        "failures": str(counts[FAIL]), "errors": "0", "skipped": str(counts[INCONCLUSIVE]),
        "time": f"{report.elapsed_s:.3f}"})
    properties = ElementTree.SubElement(suite, "properties")
    ElementTree.SubElement(properties, "property", {"name": "controller",
                                                    "value": report.controller})
    for assignment in report.overrides:  # validate --set: what was validated, not the default
        ElementTree.SubElement(properties, "property", {"name": "set", "value": assignment})
    suite.append(ElementTree.Comment(
        " testcase time: the wall time of the episodes its verdict is judged on (their rows' "
        "wall_s; a probability check's: its estimate's); checks sharing a campaign each count "
        "its episodes, so the testcases' times may sum to more than the testsuite's "))
    for index, v in enumerate(report.verdicts):
        case = ElementTree.SubElement(suite, "testcase", {
            "classname": f"{report.suite.name}.{v.check.scenario}", "name": v.check.name,
            "time": f"{_seconds(report, index, v):.3f}"})
        details = "\n".join([v.reason] + [f"seed {w['seed']} ({w['why']}): {w['command']}"
                                          for w in v.worst])
        if v.status == FAIL:
            ElementTree.SubElement(case, "failure", {"message": v.reason,
                                                     "type": "FAIL"}).text = details
        elif v.status == INCONCLUSIVE:
            ElementTree.SubElement(case, "skipped", {"message": v.reason})
        own = ElementTree.SubElement(case, "properties")
        fields = v.to_dict()
        for key in ("episodes", "stopped", "decided_at", "max_seeds", "interval"):
            value = fields[key]
            ElementTree.SubElement(own, "property", {"name": key, "value": "" if value is None
                                                     else str(value)})
        if v.ci is not None:
            ElementTree.SubElement(own, "property", {
                "name": f"95 % {v.interval}", "value": f"[{v.ci[0]:.6g}, {v.ci[1]:.6g}]"})
        for key in ("method", "failures_seen", "reached") if v.estimate else ():
            ElementTree.SubElement(own, "property", {"name": f"estimate {key}",
                                                     "value": str(v.estimate[key])})
        ElementTree.SubElement(case, "system-out").text = details
    for element in suite.iter():
        element.attrib = {k: xml_safe(v) for k, v in element.attrib.items()}
        if element.text is not None:
            element.text = xml_safe(element.text)
    ElementTree.indent(suite)
    return ElementTree.tostring(suite, encoding="unicode", xml_declaration=True) + "\n"
