"""`validate --html`: the verdict table, a figure of what each check judged, and the failing
checks' worst seeds replayed and recorded."""

from __future__ import annotations

import os
from pathlib import Path

from harness.html_report.page import (
    FIGURES,
    VERDICT_CLASS,
    _badge,
    _building,
    _e,
    _Recorder,
    _recording_links,
    _table,
    _write_page,
    judged_values,
)
from harness.requirements import column as requirement_column

# ---------------------------------------------------------------------------------------------
# validate --html


def _statistic_text(verdict) -> str:
    check = verdict.check
    if check.is_probability:
        from harness.validate.report import probability_text

        return probability_text(verdict)
    if verdict.value is None:
        return "-"
    if check.is_hard:
        return f"worst {verdict.value:.4g}"
    if verdict.ci is None:
        return f"{check.statistic} {verdict.value:.4g} (no interval)"
    return f"{check.statistic} {verdict.value:.3g} [{verdict.ci[0]:.3g}, {verdict.ci[1]:.3g}]"


def write_validate_report(directory: str | os.PathLike, report, *,
                          label: str = "--html") -> Path:
    """The report of a validate run.

    Args:
      report: a harness.validate.Report with its rows and what each verdict judged
        (`report.rows`, `report.judged`: (configuration, paired configuration or None, seeds)
        per verdict), as validate() returns it.

    Returns:
      DIR/index.html.

    Raises:
      OutputError: DIR cannot be (re)placed; nothing is left under DIR but what was there.
    """
    from harness.plot import write_verdict_figure

    judged = list(report.judged)
    if len(judged) != len(report.verdicts) or report.rows is None:
        raise ValueError("the report carries no rows: run it with harness.validate.validate")
    with _building(directory, label) as root:
        recorder = _Recorder(root)
        rows, sections, entries = [], [], []
        for index, (verdict, (own, other, seeds)) in enumerate(
                zip(report.verdicts, judged, strict=True), start=1):
            check = verdict.check
            anchor = f"check-{index:02d}"
            # A requirement's robustness is its req_NAME column (what the check judged).
            metric = (check.metric if check.requirement is None else
                      requirement_column(check.requirement))
            figure = None  # a probability check judged estimate's points, not seeds' rows
            if not check.is_probability:
                _, values = judged_values(report.rows, own, seeds, metric, other)
                figure = f"{FIGURES}/{anchor}.png"
                write_verdict_figure(root / figure, verdict, values)
            rows.append([f'<a href="#{anchor}">{_e(check.name)}</a>', _e(check.scenario),
                         _e(verdict.controller if other is None else
                            f"{verdict.controller} vs {check.against}"),
                         _e(_statistic_text(verdict)),
                         _e(f"{check.comparator} {check.threshold:g}"), str(verdict.n),
                         _badge(verdict.status)])
            worst = []
            for w in verdict.worst:
                entry = dict(w)
                if verdict.status == "FAIL":
                    entry.update(recorder.replay(
                        f"{anchor}-seed{w['seed']}",
                        [own] if other is None else [own, other], w["seed"],
                        None if other is not None else check.metric))
                worst.append(entry)
            entries.append({**verdict.to_dict(), "figure": figure, "worst": worst})
            sections.append(_check_section(anchor, verdict, figure, worst, check.metric))
        counts = report.counts()
        title = f"validate {report.suite.name}: {report.under_test}"
        head = (f"<p>{_e(report.under_test)}: <b>{counts['PASS']} passed, {counts['FAIL']} "
                f"failed, {counts['INCONCLUSIVE']} inconclusive</b> ({report.episodes} episodes "
                f"run, {report.elapsed_s:.0f} s); suite <code>{_e(report.suite.path)}</code>. "
                f"Each claim is judged on its statistic's 95 % interval (an anytime-valid "
                f"confidence sequence, or with --fixed a fixed-n confidence interval): PASS "
                f"when the whole interval is on the good side of the threshold, FAIL when it is "
                f"wholly on the bad side, INCONCLUSIVE otherwise.</p>")
        table = _table(["check", "scenario", "controller", "statistic [95 % interval]",
                        "threshold",
                        "episodes", "verdict"], rows, table_id="verdicts",
                       classes=[VERDICT_CLASS[v.status] for v in report.verdicts],
                       numeric={5})
        _write_page(root, title, head + table + "\n".join(sections),
                    {"kind": "validate", "suite": str(report.suite.path),
                     "controller": report.controller, "overrides": list(report.overrides),
                     "counts": counts,
                     "episodes": report.episodes, "elapsed_s": report.elapsed_s,
                     "checks": entries})
    return Path(directory) / "index.html"


def _check_section(anchor: str, verdict, figure: str | None, worst: list[dict], metric: str) -> str:
    check = verdict.check
    parts = [f'<section class="check {VERDICT_CLASS[verdict.status]}" id="{anchor}">',
             f"<h2>{_e(check.name)} {_badge(verdict.status)}</h2>",
             f"<p>{_e(verdict.reason)}</p>"]
    if figure is not None:
        parts.append(f'<img src="{_e(figure)}" alt="{_e(check.name)}: {_e(check.statistic)} '
                     f'of {_e(metric)}">')
    if verdict.seeds_hint is not None:
        parts.append(f"<p>About {verdict.seeds_hint} seeds would likely decide it.</p>")
    if worst:
        recorded = verdict.status == "FAIL"
        header = ["seed", "why", "replay and record", *(["recording"] if recorded else [])]
        cells = []
        for w in worst:
            why = _e(w["why"])
            if w.get("replayed") is not None:
                why += f" (replayed: {w['replayed']:.4g})"
            cells.append([str(w["seed"]), why, f"<code>{_e(w['command'])}</code>",
                          *([_recording_links(w)] if recorded else [])])
        parts.append("<p>Its worst seeds:</p>")
        parts.append(_table(header, cells, table_id=f"{anchor}-worst"))
    parts.append("</section>")
    return "\n".join(parts)


