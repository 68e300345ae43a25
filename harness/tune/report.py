"""Views of a finished study: the table of trials, the summary's lines, the JSON, the figures.

The figures are Optuna's own matplotlib visualisations (optimisation history and parameter
importances for one objective, the Pareto front for two), each written whole or not at all
(harness.files.atomic_path).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from pathlib import Path

from harness.tables import text_table
from harness.tune.verify import feasible

MAX_TABLE_ROWS = 30  # a longer study prints its best rows; the JSON has every trial


def _number(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    return str(value)


def trial_record(trial) -> dict:
    """One trial, JSON-ready."""
    return {"number": trial.number, "state": trial.state.name.lower(),
            "params": dict(trial.params), "values": trial.values,
            "assignments": trial.user_attrs.get("assignments", []),
            "episodes": trial.user_attrs.get("episodes", 0),
            "constraints": trial.user_attrs.get("constraints", []),
            "feasible": feasible(trial), "refused": trial.user_attrs.get("refused"),
            "intermediate": {str(k): v for k, v in sorted(trial.intermediate_values.items())},
            "pid": trial.user_attrs.get("pid")}


def trial_state(trial) -> str:
    """complete, pruned, fail (refused or cut short), or infeasible (complete, a constraint
    broken): the table's state column."""
    if trial.state.name == "COMPLETE" and not feasible(trial):
        return "infeasible"
    return trial.state.name.lower()


def trial_cells(trial, objective_labels: Sequence[str], keys: Sequence[str]) -> list[str]:
    """One row of the table of trials: number, state, each parameter, each objective (a pruned
    trial's last running value in parentheses), episodes."""
    values = list(trial.values) if trial.values else [None] * len(objective_labels)
    if trial.state.name == "PRUNED" and trial.intermediate_values:
        values = [f"({_number(trial.intermediate_values[max(trial.intermediate_values)])})"]
    return [str(trial.number), trial_state(trial), *(_number(trial.params.get(k)) for k in keys),
            *(v if isinstance(v, str) else _number(v) for v in values),
            str(trial.user_attrs.get("episodes", 0))]


def trials_table(trials: Sequence, objective_labels: Sequence[str],
                 keys: Sequence[str]) -> str:
    """number, state, each parameter, each objective, episodes: the best MAX_TABLE_ROWS of a
    long study (complete ones first, by the first objective), in trial order."""
    shown = list(trials)
    if len(shown) > MAX_TABLE_ROWS:
        ranked = sorted(shown, key=lambda t: (t.state.name != "COMPLETE",
                                              t.values[0] if t.values else math.inf))
        shown = sorted(ranked[:MAX_TABLE_ROWS], key=lambda t: t.number)
    header = ["trial", "state", *keys, *objective_labels, "episodes"]
    rows = [trial_cells(t, objective_labels, keys) for t in shown]
    text = text_table([header, *rows])
    if len(trials) > len(shown):
        text += f"\n({len(shown)} of {len(trials)} trials shown, the best; all in the JSON)"
    return text


def verification_lines(verification: dict, tuning_values: Sequence[float]) -> list[str]:
    """The held-out comparison in words: the tuning figure beside the held-out one (their gap
    is the over-fitting), the start's, the paired difference with its interval."""
    seeds = verification["seeds"]
    lines = [f"held out: seeds {seeds[0]}-{seeds[1]} (never seen by the study), "
             f"{verification['episodes']} episodes"]
    if verification["same_as_start"]:
        lines.append("  the best candidate is the starting configuration itself")
    for entry, tuning in zip(verification["objectives"], tuning_values, strict=True):
        paired = entry["paired"]
        ci = paired["median_difference_ci"]
        interval = "" if ci is None else f" [{ci[0]:.4g}, {ci[1]:.4g}]"
        better = "lower" if entry["direction"] == "minimize" else "higher"
        ratio = "" if entry["ratio"] is None else f" ({entry['ratio']:.3g}x the start's)"
        # The tuning figure is the best of many candidates on one set of seeds: the winner's
        # curse makes it optimistic, and the held-out figure's shortfall is the over-fitting.
        gap = entry["tuned"] - tuning
        worse = "above" if entry["direction"] == "minimize" else "below"
        lines += [
            f"  {entry['objective']}: tuning {_number(tuning)}, held out "
            f"{_number(entry['tuned'])}{_ci(entry['tuned_ci'])} ({gap:+.4g}: over-fitting "
            f"where {worse} 0), start {_number(entry['start'])}{_ci(entry['start_ci'])}"
            f"{ratio}",
            f"  paired tuned - start, median over {paired['n']} seeds: "
            f"{_number(paired['median_difference'])}{interval} (95 %; {better} is better; "
            f"Wilcoxon p {_number(paired['wilcoxon_p'])}; tuned better on "
            f"{paired['a_better_fraction']:.0%} of the seeds)"]
        broken = entry["broken"]
        if broken["tuned"] or broken["start"]:
            lines.append(f"  broken episodes (raised or diverged): tuned {broken['tuned']}, "
                         f"start {broken['start']}")
    return lines


def suite_lines(verification: dict, tuning: float) -> list[str]:
    """The held-out validate() of the tuned candidate (its verdict table) and the start's."""
    from harness.validate import table_text

    seeds = verification["seeds"]
    tuned, start = verification["tuned"], verification["start"]
    counts = " ".join(f"{k} {v}" for k, v in start["counts"].items())
    return [f"held out: seeds {seeds[0]}-{seeds[1]} (never seen by the study), "
            f"{verification['episodes']} episodes; the tuned candidate:",
            table_text(verification["reports"][0]),
            f"  least margin (interval checks, normalised): tuning {_number(tuning)}, held out "
            f"{_number(tuned['least_margin'])} (over-fitting where below the tuning figure); "
            f"the start's held out {_number(start['least_margin'])} ({counts})"]


def _ci(ci) -> str:
    return "" if ci is None else f" [{ci[0]:.4g}, {ci[1]:.4g}]"


def write_figures(optuna_study, directory: Path, *, labels: Sequence[str]) -> list[Path]:
    """Optuna's plots as PNGs in `directory`; [] without matplotlib or with < 2 complete
    trials (no history to draw)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    import optuna
    from optuna.trial import TrialState
    from optuna.visualization import matplotlib as plots

    from harness.files import atomic_path

    complete = optuna_study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if len(complete) < 2:
        return []
    if len(labels) == 1:
        wanted = {"history.png": lambda: plots.plot_optimization_history(
            optuna_study, target_name=labels[0]),
                  "importances.png": lambda: plots.plot_param_importances(
                      optuna_study, target_name=labels[0])}
    else:
        wanted = {"pareto.png": lambda: plots.plot_pareto_front(optuna_study,
                                                                target_names=list(labels))}
    written = []
    for name, draw in wanted.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            warnings.simplefilter("ignore", UserWarning)  # matplotlib's "no artists" legend
            try:
                axes = draw()
            except (ValueError, RuntimeError):
                continue  # e.g. importances of a space with one value left: nothing to draw
        figure = axes.figure
        figure.set_size_inches(9, 4.5)  # room for Optuna's legend
        figure.tight_layout()
        with atomic_path(directory / name) as tmp:
            figure.savefig(tmp, format="png", dpi=110)
        plt.close(figure)
        written.append(directory / name)
    return written
