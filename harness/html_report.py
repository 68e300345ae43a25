"""Static reports a reviewer opens in a browser: `validate --html DIR`, `campaign --html DIR`.

DIR holds, all relative so that it opens from disk, from `python -m harness view DIR` and from
any static web server:

    index.html          the verdict (or summary) table, a figure per check, the worst seeds
    report.json         what the page shows, as data; its presence marks DIR as a report
    figures/*.png       matplotlib
    recordings/*.rrd    the worst seeds of each failing check (configuration), replayed through
                        the run path (harness.experiment) and recorded (harness.record); for a
                        campaign also campaign.rrd
    open/*.html         one per recording: from disk, how to open it; served by `view`, a
                        redirect into Rerun's web viewer (harness.view)

The page is HTML and CSS from string.Template, no JavaScript. A report is built in a hidden
directory beside DIR and renamed into place, so DIR is a whole report or what it was before:
an earlier report is replaced, anything else there is refused before any episode runs.
"""

from __future__ import annotations

import contextlib
import html
import json
import os
import re
import shutil
import string
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from harness.files import OutputError, json_ready

GENERATOR = "freeflyer-harness report"
MARKER = "report.json"
FIGURES, RECORDINGS, OPEN = "figures", "recordings", "open"
VERDICT_CLASS = {"PASS": "pass", "FAIL": "fail", "INCONCLUSIVE": "inconclusive"}

STYLE = """
body { font: 14px/1.45 system-ui, sans-serif; margin: 1.5em auto; max-width: 72em;
       padding: 0 1em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.8em 0; }
th, td { border-bottom: 1px solid #ddd; padding: 0.3em 0.7em; text-align: left;
         vertical-align: top; }
th { background: #f4f4f4; }
td.number { text-align: right; font-variant-numeric: tabular-nums; }
.verdict { font-weight: bold; border-radius: 3px; padding: 0.1em 0.5em; color: white; }
.verdict.pass { background: #2e7d32; } .verdict.fail { background: #c62828; }
.verdict.inconclusive { background: #ef6c00; }
tr.fail td:first-child { border-left: 4px solid #c62828; }
tr.inconclusive td:first-child { border-left: 4px solid #ef6c00; }
tr.pass td:first-child { border-left: 4px solid #2e7d32; }
code { background: #f4f4f4; padding: 0.1em 0.3em; font-size: 0.92em; }
img { max-width: 100%; border: 1px solid #eee; }
section.check { border-top: 1px solid #ddd; }
p.note { color: #555; }
"""

PAGE = string.Template("""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="generator" content="$generator">
<link rel="icon" href="data:,">
<title>$title</title>
<style>$style</style>
</head>
<body>
<h1>$title</h1>
$body
<p class="note">Recordings: each <code>.rrd</code> link is the file, for the native viewer
(<code>rerun FILE.rrd</code>); "web viewer" opens it in Rerun's web viewer when this directory is
served by <code>python -m harness view DIR</code>.</p>
</body>
</html>
""")

OPEN_PAGE = string.Template("""<!doctype html>
<html lang="en">
<head><meta charset="utf-8"><meta name="generator" content="$generator">
<link rel="icon" href="data:,"><title>$name</title><style>$style</style></head>
<body>
<h1>$name</h1>
<p>Served by <code>python -m harness view DIR</code>, this link opens the recording in Rerun's
web viewer. Opened from disk, it cannot: open the file
<a href="../$recording">$recording</a> in the native viewer instead:</p>
<p><code>rerun $recording</code> (in the report directory), or
<code>python -m harness view $recording</code> for the web viewer.</p>
<p><a href="../index.html">back to the report</a></p>
</body>
</html>
""")


# ---------------------------------------------------------------------------------------------
# The directory


def check_target(directory: str | os.PathLike, *, label: str = "--html") -> Path:
    """Refuse now, before any episode runs, a DIR the report cannot replace.

    Raises:
      OutputError: a file in the way, a non-empty directory that is not a report, a parent
        directory that is missing or not writable, no matplotlib (one line).
    """
    if not str(directory):
        raise OutputError(f"{label}: an empty path names no directory")
    path = Path(directory)
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        raise OutputError(f"{label} {path}: a file of that name is in the way; give a "
                          f"directory")
    if path.is_dir():
        try:
            busy = any(path.iterdir())
        except OSError as error:
            raise OutputError(f"cannot write {label} {path}: {error.strerror}") from None
        if busy and not (path / MARKER).is_file():
            raise OutputError(f"{label} {path} is a directory with other files in it (no "
                              f"{MARKER}); give a new or empty directory, or an earlier "
                              f"report to replace")
    parent = Path(os.path.abspath(path)).parent
    if not parent.is_dir():
        raise OutputError(f"cannot write {label} {path}: directory {parent} does not exist")
    try:
        import matplotlib  # noqa: F401  (every check's figure)
    except ImportError:
        raise OutputError(f"{label} needs matplotlib: pip install -e '.[plot]'") from None
    try:
        Path(tempfile.mkdtemp(dir=parent, prefix=f".{path.name}.", suffix=".probe")).rmdir()
    except OSError as error:
        raise OutputError(f"cannot write {label} {path}: {error.strerror or error}") from None
    return path


@contextlib.contextmanager
def _building(directory: str | os.PathLike, label: str) -> Iterator[Path]:
    """A hidden directory beside DIR to build in, renamed over DIR when the block succeeds."""
    target = check_target(directory, label=label)
    parent = Path(os.path.abspath(target)).parent
    try:
        scratch = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.",
                                        suffix=".partial"))
    except OSError as error:
        raise OutputError(f"cannot write {label} {target}: {error.strerror}") from None
    try:
        for name in (FIGURES, RECORDINGS, OPEN):
            (scratch / name).mkdir()
        yield scratch
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(scratch, 0o777 & ~mask)  # mkdtemp makes it 0700; a report is as mkdir makes it
        _replace(scratch, target)
    except OSError as error:
        raise OutputError(f"cannot write {label} {target}: {error.strerror or error}") from None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _replace(scratch: Path, target: Path) -> None:
    """Rename the built report over DIR: over nothing or an empty directory in one rename; an
    earlier report is first renamed aside (so DIR is never a mix of two), then deleted."""
    if target.is_dir() and any(target.iterdir()):
        old = Path(tempfile.mkdtemp(dir=scratch.parent, prefix=f".{target.name}.",
                                    suffix=".old"))
        os.replace(target, old / "report")
        try:
            os.rename(scratch, target)
        except OSError:
            os.replace(old / "report", target)  # put the earlier report back
            raise
        finally:
            shutil.rmtree(old, ignore_errors=True)
        return
    os.replace(scratch, target)


# ---------------------------------------------------------------------------------------------
# Pieces


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _number(value, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def _interval(value, ci, *, percent: bool = False) -> str:
    if value is None:
        return "-"
    if percent:
        text = f"{100 * value:.1f} %"
        return text if ci is None else f"{text} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"
    return f"{value:.3g}" if ci is None else f"{value:.3g} [{ci[0]:.3g}, {ci[1]:.3g}]"


def _badge(verdict: str) -> str:
    return f'<span class="verdict {VERDICT_CLASS.get(verdict, "")}">{_e(verdict)}</span>'


def _table(header: list[str], rows: list[list[str]], *, table_id: str,
           classes: list[str] | None = None, numeric: set[int] = frozenset()) -> str:
    """An HTML table; cells are HTML already (escape text with _e)."""
    head = "".join(f"<th>{h}</th>" for h in header)
    body = []
    for index, row in enumerate(rows):
        css = f' class="{classes[index]}"' if classes else ""
        cells = "".join(f'<td class="number">{c}</td>' if i in numeric else f"<td>{c}</td>"
                        for i, c in enumerate(row))
        body.append(f"<tr{css}>{cells}</tr>")
    return (f'<table id="{table_id}"><thead><tr>{head}</tr></thead><tbody>'
            + "\n".join(body) + "</tbody></table>")


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_") or "run"


def judged_values(rows: pa.Table, configuration, seeds: range, metric: str,
                  against=None) -> tuple[np.ndarray, np.ndarray]:
    """(seeds, values) a check judged: `metric` of `configuration`'s rows on `seeds`, in seed
    order; with `against`, the per-seed difference (this minus against), as "paired" judges."""
    def select(config) -> pa.Table:
        mask = pc.and_(pc.equal(rows.column("config_hash"), config.config_hash),
                       pc.and_(pc.greater_equal(rows.column("seed"), seeds.start),
                               pc.less(rows.column("seed"), seeds.stop)))
        return rows.filter(mask).sort_by("seed")

    def column(table: pa.Table) -> np.ndarray:
        if metric not in table.column_names:
            return np.full(table.num_rows, np.nan)
        return np.asarray(table.column(metric).to_numpy(zero_copy_only=False), dtype=float)

    own = select(configuration)
    values = column(own)
    if against is not None:
        other = select(against)
        if other.column("seed").to_pylist() != own.column("seed").to_pylist():
            raise ValueError(f"{configuration.label} and {against.label} were not run on the "
                             f"same seeds")
        values = values - column(other)
    return np.asarray(own.column("seed").to_pylist(), dtype=np.int64), values


class _Recorder:
    """Replays seeds through the run path and writes their recordings into the report; one
    Setup (plan, plant, compiled controller) per configuration."""

    def __init__(self, root: Path):
        self.root = root
        self._setups: dict[str, object] = {}

    def _run(self, configuration, seed: int):
        from harness.experiment import prepare, run_seed

        setup = self._setups.get(configuration.config_hash)
        if setup is None:
            setup = self._setups[configuration.config_hash] = prepare(configuration.scenario)
        return run_seed(setup, seed)

    def replay(self, name: str, configurations: list, seed: int,
               metric: str | None = None) -> dict:
        """Record `seed` of each configuration (side by side when two) as recordings/NAME.rrd.

        Returns:
          {"recording", "open", "replayed"} (the metric of the replayed first run), or
          {"error": one line} when the episode raised on replay.
        """
        from harness.campaign import flatten_metrics
        from harness.metrics import report
        from harness.record import write_recording

        try:
            runs = [self._run(c, seed) for c in configurations]
        except Exception as error:  # a controller that raises: the report says so, in a line
            return {"error": " ".join(f"{type(error).__name__}: {error}".split())}
        prefixes = None
        if len(runs) > 1:
            prefixes = [_slug(c.scenario.controller) for c in configurations]
            if len(set(prefixes)) < len(prefixes):
                prefixes = [f"{p}_{i}" for i, p in enumerate(prefixes)]
        relative = f"{RECORDINGS}/{name}.rrd"
        write_recording(self.root / relative, runs, prefixes=prefixes)
        replayed = None
        if metric is not None:
            value = flatten_metrics(report(runs[0])).get(metric)
            replayed = None if value is None else float(value)
        return {"recording": relative, "open": write_open_page(self.root, name),
                "replayed": replayed}


def write_open_page(root: Path, name: str) -> str:
    """open/NAME.html for recordings/NAME.rrd; returns its relative path."""
    relative = f"{OPEN}/{name}.html"
    (root / relative).write_text(OPEN_PAGE.substitute(
        generator=GENERATOR, style=STYLE, name=_e(f"{name}.rrd"),
        recording=_e(f"{RECORDINGS}/{name}.rrd")))
    return relative


def _recording_links(entry: dict) -> str:
    if "error" in entry:
        return f"replay failed: {_e(entry['error'])}"
    recording = entry["recording"]
    return (f'<a class="rrd" href="{_e(recording)}">{_e(Path(recording).name)}</a> · '
            f'<a class="web-viewer" href="{_e(entry["open"])}">web viewer</a>')


def _write_page(root: Path, title: str, body: str, data: dict) -> None:
    clean, replaced = json_ready({"generator": GENERATOR, **data})
    if replaced:
        clean["non_finite"] = replaced
    (root / MARKER).write_text(json.dumps(clean, indent=1, allow_nan=False) + "\n")
    (root / "index.html").write_text(PAGE.substitute(generator=GENERATOR, title=_e(title),
                                                     style=STYLE, body=body))


# ---------------------------------------------------------------------------------------------
# validate --html


def _statistic_text(verdict) -> str:
    check = verdict.check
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
            _, values = judged_values(report.rows, own, seeds, check.metric, other)
            figure = f"{FIGURES}/{anchor}.png"
            write_verdict_figure(root / figure, verdict, values)
            rows.append([f'<a href="#{anchor}">{_e(check.name)}</a>', _e(check.scenario),
                         _e(verdict.controller if other is None else
                            f"{verdict.controller} vs {check.against}"),
                         _e(_statistic_text(verdict)),
                         _e(f"{check.comparator} {check.threshold:g}"), str(verdict.n),
                         _badge(verdict.verdict)])
            worst = []
            for w in verdict.worst:
                entry = dict(w)
                if verdict.verdict == "FAIL":
                    entry.update(recorder.replay(
                        f"{anchor}-seed{w['seed']}",
                        [own] if other is None else [own, other], w["seed"],
                        None if other is not None else check.metric))
                worst.append(entry)
            entries.append({**verdict.to_dict(), "figure": figure, "worst": worst})
            sections.append(_check_section(anchor, verdict, figure, worst, check.metric))
        counts = report.counts()
        title = f"validate {report.suite.name}: {report.controller}"
        head = (f"<p>{_e(report.controller)}: <b>{counts['PASS']} passed, {counts['FAIL']} "
                f"failed, {counts['INCONCLUSIVE']} inconclusive</b> ({report.episodes} episodes "
                f"run, {report.elapsed_s:.0f} s); suite <code>{_e(report.suite.path)}</code>. "
                f"Each claim is judged on its statistic's 95 % interval: PASS when the whole "
                f"interval is on the good side of the threshold, FAIL when it is wholly on the "
                f"bad side, INCONCLUSIVE otherwise.</p>")
        table = _table(["check", "scenario", "controller", "statistic [95 % CI]", "threshold",
                        "episodes", "verdict"], rows, table_id="verdicts",
                       classes=[VERDICT_CLASS[v.verdict] for v in report.verdicts],
                       numeric={5})
        _write_page(root, title, head + table + "\n".join(sections),
                    {"kind": "validate", "suite": str(report.suite.path),
                     "controller": report.controller, "counts": counts,
                     "episodes": report.episodes, "elapsed_s": report.elapsed_s,
                     "checks": entries})
    return Path(directory) / "index.html"


def _check_section(anchor: str, verdict, figure: str, worst: list[dict], metric: str) -> str:
    check = verdict.check
    parts = [f'<section class="check {VERDICT_CLASS[verdict.verdict]}" id="{anchor}">',
             f"<h2>{_e(check.name)} {_badge(verdict.verdict)}</h2>",
             f"<p>{_e(verdict.reason)}</p>",
             f'<img src="{_e(figure)}" alt="{_e(check.name)}: {_e(check.statistic)} of '
             f'{_e(metric)}">']
    if verdict.seeds_hint is not None:
        parts.append(f"<p>About {verdict.seeds_hint} seeds would likely decide it.</p>")
    if worst:
        recorded = verdict.verdict == "FAIL"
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


# ---------------------------------------------------------------------------------------------
# campaign --html


def write_campaign_report(directory: str | os.PathLike, result, *, radius: float,
                          recording: str | os.PathLike | None = None,
                          label: str = "--html") -> Path:
    """The report of a campaign: the summary table, the paired comparisons, the ECDF (and the
    sweep) figure, the campaign recording, and each configuration's worst seeds replayed.

    Args:
      result: a harness.campaign.CampaignResult.
      recording: its campaign.rrd, copied in (None: none was written).

    Returns:
      DIR/index.html.
    """
    from harness.plot import write_campaign_figures

    summary = result.summary
    with _building(directory, label) as root:
        recorder = _Recorder(root)
        figures = [p.relative_to(root).as_posix()
                   for p in write_campaign_figures(root / FIGURES, result, radius=radius)]
        rows, classes = [], []
        for c in summary["configs"]:
            error, solve = c["final_position_error"], c["solve_ms"]
            broken = c["errors"] + c.get("diverged", 0)
            classes.append("fail" if broken else "pass")
            rows.append([_e(c["config"]), str(c["n"]), str(c["errors"]),
                         str(c.get("diverged", 0)),
                         _e(_interval(error["median"], error["median_ci"])),
                         _e(_interval(error["p90"], error["p90_ci"])),
                         _e(_interval(c["success_rate"]["value"], c["success_rate"]["ci"],
                                      percent=True)),
                         _e(_number(c["realised_cost"]["median"], 5)),
                         _e(_number(c["max_control_norm"], 5)),
                         str(c["bound_violation_episodes"]), str(c["solver_failures"]),
                         "-" if solve["median"] is None else
                         f"{solve['median']:.2f}/{solve['p99']:.2f}"])
        table = _table(["config", "n", "errors", "diverged", "median final error [m] (95 % CI)",
                        "p90 [m] (95 % CI)", f"within {radius:g} m (95 % CI)", "median cost",
                        "max ||u||", "bound viol.", "solver fail.", "solve ms med/p99"],
                       rows, table_id="summary", classes=classes,
                       numeric=set(range(1, 12)))
        body = [f"<p>{summary['episodes']} episodes, seeds {summary['seeds'][0]}-"
                f"{summary['seeds'][1]}, the same seeds for every configuration (paired); "
                f"campaign directory <code>{_e(result.directory)}</code>.</p>", table]
        if summary["paired"]:
            items = []
            for p in summary["paired"]:
                ci = p["median_difference_ci"]
                items.append(f"<li>{_e(p['a'])} vs {_e(p['b'])}: median difference "
                             f"{_e(_interval(p['median_difference'], ci))} m, a closer on "
                             f"{_e(_number(100 * (p['a_better_fraction'] or 0)))} % of "
                             f"{p['n']} seeds, Wilcoxon p = {_e(_number(p['wilcoxon_p'], 2))}"
                             f"</li>")
            body.append("<h2>Paired on the same seeds (final position error a - b)</h2><ul>"
                        + "".join(items) + "</ul>")
        body.append("<h2>Final position error</h2>")
        body += [f'<img src="{_e(f)}" alt="{_e(Path(f).stem)}">' for f in figures]
        campaign_entry = None
        if recording is not None and Path(recording).is_file():
            shutil.copyfile(recording, root / RECORDINGS / "campaign.rrd")
            campaign_entry = {"recording": f"{RECORDINGS}/campaign.rrd",
                              "open": write_open_page(root, "campaign")}
            body.append("<h2>The campaign recording</h2><p>Every episode's path, the final "
                        "positions around the goal and a histogram of the final errors: "
                        f"{_recording_links(campaign_entry)}</p>")
        body.append("<h2>Worst seeds</h2>")
        worst_data = []
        by_hash = {c.config_hash: c for c in result.configurations}
        for index, c in enumerate(summary["configs"], start=1):
            configuration = by_hash[c["config_hash"]]
            cells = []
            for w in c["worst"]:
                entry = {**w, **recorder.replay(f"config-{index:02d}-seed{w['seed']}",
                                                [configuration], w["seed"],
                                                "final_position_error")}
                worst_data.append({"config": c["config"], **entry})
                why = _e(w["why"])
                if w["final_position_error"] is not None:
                    why += f", final error {w['final_position_error']:.4g} m"
                if entry.get("replayed") is not None:
                    why += f" (replayed: {entry['replayed']:.4g})"
                cells.append([str(w["seed"]), why, f"<code>{_e(w['command'])}</code>",
                              _recording_links(entry)])
            body.append(f"<h3>{_e(c['config'])}</h3>")
            body.append(_table(["seed", "why", "replay and record", "recording"], cells,
                               table_id=f"config-{index:02d}-worst"))
        names = " ".join(c["config"] for c in summary["configs"])
        _write_page(root, f"campaign {names}", "\n".join(body),
                    {"kind": "campaign", "summary": summary, "figures": figures,
                     "recording": campaign_entry, "worst": worst_data})
    return Path(directory) / "index.html"
