"""Static reports a reviewer opens in a browser: `validate --html DIR`, `campaign --html DIR`
(and `tune --html DIR`, harness.tune.html, on this machinery).

DIR holds, all relative so that it opens from disk, from `python -m harness view DIR` and from
any static web server:

    index.html          the verdict (or summary) table, a figure per check, the worst seeds
    report.json         what the page shows, as data; its presence marks DIR as a report
    figures/*.png       matplotlib
    recordings/*.rrd    the worst seeds of each failing check (configuration), replayed through
                        the run path (harness.experiment) and recorded (harness.record); for a
                        campaign also campaign.rrd
    open/*.html         one per recording: from disk, how to open it; served by `view`, a
                        redirect into Rerun's web viewer (harness.commands.view)

The page is HTML and CSS from string.Template, no JavaScript. A report is built in a hidden
directory beside DIR and renamed into place, so DIR is a whole report or what it was before:
an earlier report is replaced, anything else there is refused before any episode runs.

This module: the page template, building a report directory whole, the HTML helpers and the
replays shared by both kinds of report."""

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
from harness.summary_text import interval_text, number_text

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
tr.best td { background: #e8f5e9; font-weight: bold; }
tr.front td:first-child { border-left: 4px solid #1565c0; }
tr.pruned td, tr.fail td, tr.infeasible td { color: #777; }
span.mark { font-weight: bold; color: #1b5e20; }
pre { background: #f8f8f8; padding: 0.6em; overflow-x: auto; font-size: 0.88em; }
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
$note
</body>
</html>
""")

RECORDINGS_NOTE = """<p class="note">Recordings: each <code>.rrd</code> link is the file, for the
native viewer (<code>rerun FILE.rrd</code>); "web viewer" opens it in Rerun's web viewer when this
directory is served by <code>python -m harness view DIR</code>.</p>"""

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


def check_target(directory: str | os.PathLike, *, label: str = "--html",
                 inside: dict[str, str | os.PathLike | None] | None = None) -> Path:
    """Refuse now, before any episode runs, a DIR the report cannot replace.

    Args:
      inside: the command's other outputs by flag (--json, --out, ...): none may be DIR or in
        it, since the report replaces DIR whole (one written there first made DIR refused
        after every episode had run, or was left behind by the refusal).

    Raises:
      OutputError: a file in the way, a non-empty directory that is not a report, a parent
        directory that is missing or not writable, an output inside it, no matplotlib (one
        line).
    """
    if not str(directory):
        raise OutputError(f"{label}: an empty path names no directory")
    path = Path(directory)
    home = Path(os.path.realpath(path))
    for flag, other in (inside or {}).items():
        if other is None or not str(other) or str(other).startswith("/dev/"):
            continue
        target = Path(os.path.realpath(other))
        if target == home or home in target.parents:
            raise OutputError(f"{flag} {other} is inside {label} {path}, which the report "
                              f"replaces whole; put it elsewhere")
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        raise OutputError(f"{label} {path}: a file of that name is in the way; give a "
                          f"directory")
    if path.is_dir():
        try:
            busy = any(path.iterdir())
        except OSError as error:
            raise OutputError(f"cannot write {label} {path}: {error.strerror}") from None
        if busy and not _is_report(path):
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


def report_problem(path: Path) -> str | None:
    """Why the report in `path` cannot be served whole (`view`), or None: its report.json is
    corrupt or another program's, or recordings it names are gone."""
    marker = path / MARKER
    try:
        data = json.loads(marker.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as error:
        reason = " ".join(str(getattr(error, "strerror", None) or error).split())
        return (f"{marker} is corrupt ({reason}); write the report again with validate, "
                f"campaign or tune --html")
    if not isinstance(data, dict) or data.get("generator") != GENERATOR:
        return (f"{marker} was not written by this harness's report (no generator "
                f"{GENERATOR!r}); write the report again")
    named = sorted(set(_named_recordings(data)))
    missing = [name for name in named if not (path / name).is_file()]
    if missing:
        return (f"{path}: {len(missing)} of the {len(named)} recordings its report names are "
                f"gone (first {missing[0]}); write the report again")
    return None


def _named_recordings(data) -> list[str]:
    """Every "recording": "recordings/NAME.rrd" a report's JSON holds, at any depth."""
    if isinstance(data, dict):
        found = [data["recording"]] if isinstance(data.get("recording"), str) else []
        return found + [r for value in data.values() for r in _named_recordings(value)]
    if isinstance(data, list):
        return [r for value in data for r in _named_recordings(value)]
    return []


def _is_report(path: Path) -> bool:
    """An earlier report of ours: its report.json says it was written by this generator (a
    file of that name alone, written by anyone, is not enough to replace the directory)."""
    try:
        return json.loads((path / MARKER).read_text()).get("generator") == GENERATOR
    except (OSError, ValueError, AttributeError):
        return False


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


# The summary's own number formats (the page shows what `campaign` prints).
_number, _interval = number_text, interval_text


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
        from harness.metrics import flatten_metrics, report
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


def _write_page(root: Path, title: str, body: str, data: dict, *,
                recordings: bool = True) -> None:
    """index.html and report.json; `recordings`: the page's note on opening them (a report
    without recordings, tune's, has none)."""
    clean, replaced = json_ready({"generator": GENERATOR, **data})
    if replaced:
        clean["non_finite"] = replaced
    (root / MARKER).write_text(json.dumps(clean, indent=1, allow_nan=False) + "\n")
    (root / "index.html").write_text(PAGE.substitute(generator=GENERATOR, title=_e(title),
                                                     style=STYLE, body=body,
                                                     note=RECORDINGS_NOTE if recordings else ""))


