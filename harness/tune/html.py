"""`tune --html DIR`: the study as a page, built whole beside DIR and renamed into place
(harness.html_report.page._building), like validate's and campaign's reports.

The page holds what was tuned (the space, objectives, constraints, sampler, pruner, the tuning
and held-out seeds), the wall time and the episodes spent and saved, the table of trials (the
rows `tune` prints, every trial, the best one highlighted; with two objectives the Pareto
front's trials marked), the held-out comparison (tuned against the start on fresh seeds, the
paired difference, the over-fitting gap; a suite's verdicts), the line that uses the tuned
values, and Optuna's own figures. report.json (kind "tune") holds the same as data.
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from harness.html_report.page import (
    FIGURES,
    OPEN,
    RECORDINGS,
    VERDICT_CLASS,
    _badge,
    _building,
    _e,
    _table,
    _write_page,
)
from harness.tune.report import _number, trial_cells, trial_record, trial_state


def write_tune_report(directory: str | os.PathLike, *, study, trials: Sequence, best: Sequence,
                      verification: dict | None, held_out: range | None, data: dict,
                      lines: Sequence[str], figures: Sequence[Path],
                      label: str = "--html") -> Path:
    """The report of a finished study.

    Args:
      study: the harness.tune.Study that ran; trials: its Optuna FrozenTrials, in order.
      best: harness.tune.best_trials (the best, or the Pareto front best first on the first
        objective); verification: what verify (verify_suite) returned, or None.
      data: what tune.json holds (episodes, elapsed_s, run, ...); lines: the summary printed.
      figures: Optuna's figures as tune wrote them (copied into DIR/figures).

    Returns:
      DIR/index.html.

    Raises:
      OutputError: DIR cannot be (re)placed; nothing is left under DIR but what was there.
    """
    with _building(directory, label) as root:
        shown = []
        for path in figures:
            relative = f"{FIGURES}/{Path(path).name}"
            shutil.copyfile(path, root / relative)
            shown.append(relative)
        if verification is not None and "reports" not in verification:
            shown.append(_held_out_figure(root, verification, best[0].values))
        marks = _marks(study, best)
        body = [_spec_section(study, held_out, trials, data),
                _trials_section(study, trials, marks, best),
                _verification_section(study, verification, best, data),
                _figures_section(study, shown),
                "<h2>As printed</h2><pre>" + _e("\n".join(lines).strip("\n")) + "</pre>"]
        title = f"tune {_target(study)}"
        records = [{**trial_record(t), "mark": marks.get(t.number)} for t in trials]
        report = {k: v for k, v in data.items() if k not in ("trials", "figures")}
        _write_page(root, title, "\n".join(body),
                    {"kind": "tune", "target": _target(study), **report, "trials": records,
                     "tuning": _tuning(study, held_out), "figures": shown},
                    recordings=False)
        for empty in (RECORDINGS, OPEN):  # made for every report; a study records nothing
            (root / empty).rmdir()
    return Path(directory) / "index.html"


def _target(study) -> str:
    spec = study.problem.spec()
    return spec.get("scenario") or spec.get("suite")


def _marks(study, best) -> dict[int, str]:
    """Trial number -> "best" (one objective), "front" or "front, verified" (two)."""
    if len(study.objectives) == 1:
        return {best[0].number: "best"} if best else {}
    marks = {t.number: "front" for t in best}
    if best:
        marks[best[0].number] = "front, verified"
    return marks


def _tuning(study, held_out) -> dict:
    """What was tuned, as data: the space, objectives, constraints, sampler, pruner, seeds."""
    return {"params": [{"text": p.text, "name": p.name, "key": p.key,
                        "channels": list(p.channels), "kind": p.kind, "low": p.low,
                        "high": p.high, "choices": list(p.choices)} for p in study.params],
            "objectives": [{"text": m.text, "label": m.label, "direction": m.direction}
                           for m in study.objectives],
            "constraints": [c.text for c in study.constraints], "sampler": study.sampler,
            "sampler_seed": study.seed, "pruner": study.pruner,
            "startup_trials": study.startup_trials, "round": study.round_size,
            "seeds": [study.seeds.start, study.seeds.stop - 1],
            "held_out_seeds": None if held_out is None else [held_out.start, held_out.stop - 1],
            "storage": study.storage, "study": study.name, "problem": study.problem.spec()}


def _range(param) -> str:
    if param.kind == "choice":
        return ", ".join(param.choices)
    scale = " (log)" if param.kind == "log" else ""
    return f"[{_number(param.low)}, {_number(param.high)}]{scale}"


def _seeds(seeds: range) -> str:
    return f"{seeds.start}-{seeds.stop - 1} ({len(seeds)} seeds)"


def _pruner_text(study) -> str:
    if len(study.objectives) > 1:
        return "none (two objectives: Optuna prunes single-objective trials only)"
    if study.round_size is None:
        return ("none" if study.pruner == "none" else
                f"{study.pruner}, not applied (a candidate is scored whole)")
    return (f"{study.pruner} after {study.startup_trials} startup trials, in rounds of "
            f"{study.round_size} seeds (a heuristic stop: nothing claimed rests on a pruned "
            f"figure)")


def _spec_section(study, held_out, trials, data) -> str:
    spec = study.problem.spec()
    counts: dict[str, int] = {}
    for t in trials:
        counts[trial_state(t)] = counts.get(trial_state(t), 0) + 1
    episodes = data["episodes"]
    fixed = " ".join(spec.get("overrides", ())) or "none"
    rows = [["target", f"<code>{_e(_target(study))}</code>"
             + (f" on the {_e(spec['sim'])} plant" if spec.get("sim") else "")
             + (f", controller {_e(spec['controller'])}" if spec.get("controller") else "")],
            ["fixed --set", _e(fixed)],
            ["objectives", "<br>".join(f"{_e(m.direction)} {_e(m.label)}"
                                       for m in study.objectives)],
            ["constraints", _e("; ".join(c.text for c in study.constraints) or (
                "no check may FAIL" if "suite" in spec else "none"))],
            ["sampler", _e(f"{study.sampler}, seed "
                           f"{'random' if study.seed is None else study.seed}")],
            ["pruner", _e(_pruner_text(study))],
            ["tuning seeds", _e(_seeds(study.seeds) + ", the same for every candidate")],
            ["held-out seeds", _e("none (--verify-seeds 0)" if held_out is None else
                                  _seeds(held_out) + ", never seen by the study")],
            ["trials", _e(f"{len(trials)}: " + ", ".join(f"{v} {k}" for k, v in counts.items()))],
            ["episodes", _e(f"{episodes['tuning']} tuning, {episodes['saved_by_pruning']} "
                            f"saved by the pruner, {episodes['verification']} held out")],
            ["wall time", _e(f"{data['elapsed_s']:.1f} s (this run: the study and the held-out "
                             f"check)")],
            ["storage", f"<code>{_e(study.storage)}</code>, study {_e(study.name)}"]]
    params = _table(["parameter", "kind", "range", "as given"],
                    [[f"<code>{_e(p.name)}</code>", _e(p.kind), _e(_range(p)),
                      f"<code>{_e(p.text)}</code>"] for p in study.params], table_id="params")
    return ("<h2>What was tuned</h2>" + params
            + _table(["setting", "value"], rows, table_id="study"))


def _trials_section(study, trials, marks, best) -> str:
    keys = [p.name for p in study.params]
    labels = [m.label for m in study.objectives]
    rows, classes = [], []
    for t in trials:
        mark = marks.get(t.number)
        note = t.user_attrs.get("refused") or t.user_attrs.get("broken") or ""
        rows.append([*(_e(c) for c in trial_cells(t, labels, keys)),
                     f'<span class="mark">{_e(mark)}</span>' if mark else "", _e(note)])
        css = [trial_state(t), *(["front"] if mark and mark.startswith("front") else []),
               *(["best"] if best and t.number == best[0].number else [])]
        classes.append(" ".join(css))
    numeric = set(range(2, 3 + len(keys) + len(labels)))
    table = _table(["trial", "state", *map(_e, keys), *map(_e, labels), "episodes", "", "note"],
                   rows, table_id="trials", classes=classes, numeric=numeric)
    if len(study.objectives) == 1:
        said = (f"The best is trial {best[0].number} (highlighted)." if best else
                "No feasible candidate: no trial is the best.")
    else:
        said = (f"The Pareto front: {len(best)} trial{'s' if len(best) != 1 else ''} marked "
                f"<i>front</i>; trial {best[0].number}, its best on {_e(labels[0])}, is the one "
                f"verified (highlighted)." if best else "No feasible candidate: no front.")
    return (f"<h2>Trials</h2><p>Every trial, in order. {said} A pruned trial's value is its "
            f"running statistic when it was dropped, in parentheses.</p>" + table)


def _verification_section(study, verification, best, data) -> str:
    parts = ["<h2>Held out</h2>"]
    if not best:
        return parts[0] + "<p>No feasible candidate, nothing to verify.</p>"
    if verification is None:
        parts.append("<p>Not verified (--verify-seeds 0): the tuning figure is optimistic.</p>")
    else:
        seeds = verification["seeds"]
        parts.append(f"<p>Trial {best[0].number} and the start (the scenario's own values with "
                     f"the fixed --set) on seeds {seeds[0]}-{seeds[1]}, never seen by the "
                     f"study: {verification['episodes']} episodes.</p>")
        parts.append(_suite_part(verification, best[0].values[0])
                     if "reports" in verification else
                     _scenario_part(verification, best[0].values))
    parts.append(f"<p>Use it: <code id=\"use-it\">{_e(data['run'])}</code></p>")
    return "\n".join(parts)


def _ci(ci) -> str:
    return "" if ci is None else f" [{_number(ci[0])}, {_number(ci[1])}]"


def _scenario_part(verification: dict, tuning_values) -> str:
    rows = []
    for entry, tuning in zip(verification["objectives"], tuning_values, strict=True):
        paired = entry["paired"]
        better = "lower" if entry["direction"] == "minimize" else "higher"
        fraction = paired["a_better_fraction"]
        rows.append([_e(entry["objective"]), _e(_number(tuning)),
                     _e(_number(entry["tuned"]) + _ci(entry["tuned_ci"])),
                     _e(f"{entry['tuned'] - tuning:+.4g}"),
                     _e(_number(entry["start"]) + _ci(entry["start_ci"])),
                     _e("-" if entry["ratio"] is None else f"{entry['ratio']:.3g}x"),
                     _e(_number(paired["median_difference"])
                        + _ci(paired["median_difference_ci"]) + f" ({better} is better)"),
                     _e(_number(paired["wilcoxon_p"])),
                     _e("-" if fraction is None else f"{fraction:.0%} of {paired['n']}")])
    note = ("<p>The best candidate is the starting configuration itself.</p>"
            if verification["same_as_start"] else "")
    return note + _table(
        ["objective", "tuning", "held out, tuned [95 %]", "over-fitting (held out - tuning)",
         "held out, start [95 %]", "tuned / start", "paired tuned - start, median [95 %]",
         "Wilcoxon p", "tuned better on"], rows, table_id="held-out",
        numeric=set(range(1, 9))) + (
        "<p class=\"note\">The tuning figure is the best of many candidates on the same seeds "
        "(the winner's curse makes it optimistic); a held-out figure worse than it is the "
        "over-fitting (a gap above 0 for an objective minimised, below 0 for one maximised). "
        "The paired difference is the median of the per-seed differences with "
        "its BCa interval.</p>")


def _suite_part(verification: dict, tuning: float) -> str:
    from harness.html_report.verdicts import _statistic_text

    tuned_report, start_report = verification["reports"]
    rows, classes = [], []
    for entry, a, b in zip(verification["checks"], tuned_report.verdicts,
                           start_report.verdicts, strict=True):
        rows.append([_e(entry["name"]), _badge(entry["tuned"]), _e(_statistic_text(a)),
                     _e(_number(entry["tuned_margin"])), _badge(entry["start"]),
                     _e(_statistic_text(b)), _e(_number(entry["start_margin"]))])
        classes.append(VERDICT_CLASS.get(entry["tuned"], ""))
    tuned, start = verification["tuned"], verification["start"]
    counts = ", ".join(f"{k} {v}" for k, v in tuned["counts"].items())
    start_counts = ", ".join(f"{k} {v}" for k, v in start["counts"].items())
    return (f"<p>Least normalised margin over the interval checks: tuning {_e(_number(tuning))}"
            f", held out {_e(_number(tuned['least_margin']))} (over-fitting where below the "
            f"tuning figure); the start's held out {_e(_number(start['least_margin']))}. "
            f"Verdicts, tuned: {_e(counts)}; start: {_e(start_counts)}.</p>"
            + _table(["check", "tuned", "statistic [95 %]", "margin", "start",
                      "statistic [95 %]", "margin"], rows, table_id="verdicts",
                     classes=classes, numeric={3, 6}))


def _figures_section(study, shown: Sequence[str]) -> str:
    parts = ["<h2>Figures</h2>"]
    if not any(Path(f).name != "held-out.png" for f in shown):
        parts.append("<p>No figure of Optuna's: fewer than two complete trials (no history "
                     "to draw).</p>")
    captions = {"history.png": "Optuna's optimisation history",
                "importances.png": "Optuna's parameter importances (PED-ANOVA)",
                "pareto.png": "Optuna's Pareto front",
                "held-out.png": "the tuning figure against the held-out ones, tuned and start"}
    for relative in shown:
        caption = captions.get(Path(relative).name, Path(relative).stem)
        parts.append(f'<figure><img src="{_e(relative)}" alt="{_e(caption)}">'
                     f"<figcaption>{_e(caption)}</figcaption></figure>")
    return "\n".join(parts)


def _held_out_figure(root: Path, verification: dict, tuning_values) -> str:
    """figures/held-out.png: per objective, the tuning figure, the held-out tuned and start
    statistics with their intervals (the over-fitting is the first two's gap)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    entries = verification["objectives"]
    figure, axes = plt.subplots(1, len(entries), figsize=(4.5 * len(entries), 3.2),
                                squeeze=False)
    for ax, entry, tuning in zip(axes[0], entries, tuning_values, strict=True):
        names = ["tuning (best)", "held out, tuned", "held out, start"]
        values = [tuning, entry["tuned"], entry["start"]]
        for x, (value, ci) in enumerate(zip(values, [None, entry["tuned_ci"],
                                                     entry["start_ci"]], strict=True)):
            if value is None or not math.isfinite(value):
                continue  # broken episodes decided it: the table says so
            color = ("C2", "C0", "C1")[x]
            if ci is not None:
                ax.errorbar([x], [value], yerr=[[value - ci[0]], [ci[1] - value]], fmt="o",
                            capsize=6, color=color)
            else:
                ax.plot([x], [value], "o", color=color)
        ax.set_xticks(range(3), names)
        ax.set_xlim(-0.5, 2.5)
        ax.set_title(entry["objective"], fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    figure.tight_layout()
    relative = f"{FIGURES}/held-out.png"
    figure.savefig(root / relative, format="png", dpi=100)
    plt.close(figure)
    return relative
