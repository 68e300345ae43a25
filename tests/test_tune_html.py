"""`tune --html DIR`: the page read back (parsed) against tune.json and Optuna's storage, read
here on their own: one row per trial with its values, the best one marked, the Pareto front's
trials marked as Optuna's own best_trials, a suite's held-out verdicts, the figures PNGs; DIR
refused before any trial, never left half-written, served by `view`."""

import json
import math
import sys
from html import escape
from pathlib import Path

import optuna
import pytest
from test_html_report import Page, _get
from test_tune_suite import SUITE

from harness import cli
from harness.commands import view

PNG = b"\x89PNG\r\n\x1a\n"
# A small study on the analytic plant: rounds of one seed and one startup trial, so that the
# pruner drops a candidate (trial 1 with --seed 0).
SINGLE = ["tune", "mpc-wind", "--sim", "analytic", "--param", "task.R=log[0.3,3]",
          "--trials", "4", "--seeds", "3", "--verify-seeds", "4", "--workers", "1",
          "--round", "1", "--startup-trials", "1", "--seed", "0", "--quiet"]


def run_tune(argv, where: Path) -> tuple[int, Path, Path]:
    out, html = where / "out", where / "report"
    code = cli.main([*argv, "--out", str(out), "--html", str(html)])
    return code, out, html


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    code, out, html = run_tune(SINGLE, tmp_path_factory.mktemp("single"))
    assert code == 0
    return json.loads((out / "tune.json").read_text()), html


def page_of(html: Path) -> Page:
    return Page((html / "index.html").read_text())


def number(value) -> str:
    """How the table of trials writes a value (4 significant digits), said here on its own."""
    if value is None:
        return "-"
    return f"{value:.4g}" if isinstance(value, float) and math.isfinite(value) else str(value)


def expected_row(trial: dict, keys: list[str], objectives: int) -> list[str]:
    """A tune.json trial as the row `tune` prints: number, state, parameters, objectives (a
    pruned one's last running value in parentheses), episodes."""
    state = trial["state"]
    if state == "complete" and not trial["feasible"]:
        state = "infeasible"
    values = [number(v) for v in trial["values"]] if trial["values"] else ["-"] * objectives
    if state == "pruned":
        last = max(trial["intermediate"], key=int)
        values = [f"({number(trial['intermediate'][last])})"]
    return [str(trial["number"]), state, *(number(trial["params"][k]) for k in keys), *values,
            str(trial["episodes"])]


def test_one_row_per_trial_with_the_values_of_tune_json(single):
    data, html = single
    page = page_of(html)
    header, *rows = page.tables["trials"]
    assert header[:4] == ["trial", "state", "task.R", "median final_position_error"]
    assert len(rows) == len(data["trials"]) == 4
    for row, trial in zip(rows, data["trials"], strict=True):
        assert row[:5] == expected_row(trial, ["task.R"], 1), trial
    assert [r[1] for r in rows].count("pruned") == 1  # the pruner ran, and its row says so
    assert "pruned" in page.row_classes["trials"][1 + [r[1] for r in rows].index("pruned")]


def test_the_best_trial_is_marked_and_is_the_least_feasible_value(single):
    data, html = single
    page = page_of(html)
    complete = [t for t in data["trials"] if t["state"] == "complete" and t["feasible"]]
    least = min(complete, key=lambda t: t["values"][0])
    assert data["best"][0]["number"] == least["number"]
    rows, classes = page.tables["trials"][1:], page.row_classes["trials"][1:]
    marked = [row[0] for row, css in zip(rows, classes, strict=True)
              if "best" in css.split()]
    assert marked == [str(least["number"])]
    assert [row[0] for row in rows if row[5] == "best"] == [str(least["number"])]


def test_the_held_out_comparison_and_the_use_it_line(single):
    data, html = single
    page = page_of(html)
    text = (html / "index.html").read_text()
    _, row = page.tables["held-out"]
    entry = data["verification"]["objectives"][0]
    tuning = data["best"][0]["values"][0]
    assert row[0] == "median final_position_error"
    assert row[1] == number(tuning)
    low, high = entry["tuned_ci"]
    assert row[2] == f"{number(entry['tuned'])} [{number(low)}, {number(high)}]"
    assert row[3] == f"{entry['tuned'] - tuning:+.4g}"  # the over-fitting gap
    assert row[4].startswith(number(entry["start"]))
    paired = entry["paired"]
    assert row[6].startswith(f"{number(paired['median_difference'])} "
                             f"[{number(paired['median_difference_ci'][0])}, ")
    assert f'<code id="use-it">{escape(data["run"])}</code>' in text
    study = dict(page.tables["study"][1:])
    assert study["held-out seeds"].startswith("3-6 (4 seeds)")
    assert study["tuning seeds"].startswith("0-2 (3 seeds)")
    assert study["sampler"] == "tpe, seed 0"
    saved = data["episodes"]["saved_by_pruning"]
    assert study["episodes"] == (f"{data['episodes']['tuning']} tuning, {saved} saved by the "
                                 f"pruner, {data['episodes']['verification']} held out")
    assert page.tables["params"][1] == ["task.R", "log", "[0.3, 3] (log)", "task.R=log[0.3,3]"]


def test_the_figures_are_pngs_and_report_json_says_tune(single):
    data, html = single
    page = page_of(html)
    names = {Path(src).name for src in page.images}
    assert {"history.png", "importances.png", "held-out.png"} <= names
    for src in page.images:
        assert (html / src).read_bytes()[:8] == PNG, src
    report = json.loads((html / "report.json").read_text())
    assert report["kind"] == "tune" and report["target"] == "mpc-wind"
    assert report["figures"] == page.images
    assert [t["number"] for t in report["trials"]] == [t["number"] for t in data["trials"]]
    assert report["tuning"]["sampler"] == "tpe" and report["tuning"]["held_out_seeds"] == [3, 6]
    assert sorted(p.name for p in html.parent.iterdir()) == ["out", "report"]  # no scratch
    assert sorted(p.name for p in html.iterdir()) == ["figures", "index.html", "report.json"]


def test_view_serves_the_tune_report(single):
    _, html = single
    with view.Server(html, 0) as server:
        page = _get(f"http://127.0.0.1:{server.site.port}/index.html")
        assert page.status == 200 and page.read().decode() == (html / "index.html").read_text()
        figure = _get(f"http://127.0.0.1:{server.site.port}/figures/history.png")
        assert figure.read()[:8] == PNG


def test_two_objectives_mark_optunas_pareto_front(tmp_path):
    """Error against realised cost over Q and R: a front of 5 of the 6 trials (--seed 0)."""
    argv = ["tune", "mpc-wind", "--sim", "analytic", "--param", "task.Q=log[0.1,30]",
            "--param", "task.R=log[0.1,10]",
            "--objective", "median final_position_error", "--objective",
            "median realised_cost", "--trials", "6", "--seeds", "2", "--verify-seeds", "2",
            "--workers", "1", "--seed", "0", "--quiet"]
    code, out, html = run_tune(argv, tmp_path)
    assert code == 0
    data = json.loads((out / "tune.json").read_text())
    stored = optuna.load_study(study_name="tune", storage=f"sqlite:///{out / 'study.db'}")
    front = {t.number for t in stored.best_trials}
    page = page_of(html)
    rows, classes = page.tables["trials"][1:], page.row_classes["trials"][1:]
    assert len(rows) == 6
    assert 1 < len(front) < 6  # a front that is neither one trial nor every one
    assert {int(r[0]) for r, c in zip(rows, classes, strict=True) if "front" in c.split()} \
        == front
    assert {int(r[0]) for r in rows if r[7].startswith("front")} == front
    verified = [int(r[0]) for r, c in zip(rows, classes, strict=True) if "best" in c.split()]
    assert verified == [data["best"][0]["number"]] and verified[0] in front
    for row, trial in zip(rows, data["trials"], strict=True):
        assert row[:7] == expected_row(trial, ["task.Q", "task.R"], 2)
    assert "figures/pareto.png" in page.images
    assert (html / "figures" / "pareto.png").read_bytes()[:8] == PNG
    assert len(page.tables["held-out"]) == 3  # a row per objective


def test_a_suite_study_shows_the_held_out_verdicts(tmp_path):
    suite = tmp_path / "small.toml"
    suite.write_text(SUITE)
    argv = ["tune", str(suite), "--param", "task.R=log[0.3,3]", "--trials", "2", "--seeds",
            "4", "--verify-seeds", "4", "--workers", "1", "--seed", "0", "--quiet"]
    code, out, html = run_tune(argv, tmp_path)
    assert code == 0
    data = json.loads((out / "tune.json").read_text())
    page = page_of(html)
    header, *rows = page.tables["verdicts"]
    checks = data["verification"]["checks"]
    assert [r[0] for r in rows] == [c["name"] for c in checks] == ["holds on in the wind",
                                                                    "no solver failure"]
    assert [(r[1], r[4]) for r in rows] == [(c["tuned"], c["start"]) for c in checks]
    for row, check in zip(rows, checks, strict=True):  # tuned, then the start
        assert (row[3], row[6]) == (number(check["tuned_margin"]), number(check["start_margin"]))
    assert rows[0][3] != rows[0][6]  # (so that the columns' order is seen)
    assert f'<code id="use-it">{escape(data["run"])}</code>' in (html / "index.html").read_text()
    assert json.loads((html / "report.json").read_text())["kind"] == "tune"


def _refused(capsys, argv, where: Path) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert not (where / "out" / "study.db").exists()  # before any trial: no study opened
    return err


@pytest.mark.parametrize("place, message", [
    ("a-file", "a file of that name is in the way"),
    ("notes", "is a directory with other files in it"),
    ("missing/report", "does not exist"),
    ("/proc/harness-report", "cannot write"),
    ("out", "--out"),  # the study's own directory inside the report, replaced whole
])
def test_a_bad_dir_is_one_line_and_exit_2_before_any_trial(tmp_path, capsys, monkeypatch,
                                                           place, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-file").write_text("x")
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("mine")
    argv = [*SINGLE, "--out", str(tmp_path / "out"), "--html", place]
    err = _refused(capsys, argv, tmp_path)
    assert message in err and "--html" in err
    assert (tmp_path / "notes" / "todo.txt").read_text() == "mine"


def test_without_matplotlib_html_is_refused_up_front(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    argv = [*SINGLE, "--out", str(tmp_path / "out"), "--html", str(tmp_path / "report")]
    assert "--html needs matplotlib" in _refused(capsys, argv, tmp_path)
    assert not (tmp_path / "report").exists()


def test_ctrl_c_leaves_no_report_and_an_earlier_one_whole(single, tmp_path, monkeypatch,
                                                          capsys):
    """Interrupted in the study: no DIR. Interrupted while the page is built (the study is
    done: the same command resumes it, only the held-out check runs again): DIR is the
    earlier report, untouched, and no scratch directory is left beside it."""
    import harness.commands.tune as tune_command
    import harness.tune.html as tune_html

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(tune_command, "run_study", interrupted)
        code, _, html = run_tune(SINGLE, tmp_path)
    assert code == 130 and not html.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    code, _, html = run_tune(SINGLE, tmp_path)
    assert code == 0
    before = {p.relative_to(html): p.read_bytes() for p in html.rglob("*") if p.is_file()}
    monkeypatch.setattr(tune_html, "_figures_section", interrupted)
    code, _, _ = run_tune(SINGLE, tmp_path)
    assert code == 130
    after = {p.relative_to(html): p.read_bytes() for p in html.rglob("*") if p.is_file()}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "report"]
    capsys.readouterr()


def test_a_study_without_a_feasible_candidate_still_gets_its_page(tmp_path):
    """Every episode raises (a physics timestep that does not divide the control interval):
    exit 1, and the page has the trials, no best, and says there is nothing to verify."""
    argv = ["tune", "mpc-wind", "--sim", "analytic", "--set", "steps=5", "--trials", "2",
            "--seeds", "2", "--verify-seeds", "2", "--workers", "1", "--quiet", "--param",
            "sim.timestep=choice[0.003,0.007]", "--seed", "1"]
    code, out, html = run_tune(argv, tmp_path)
    assert code == 1
    data = json.loads((out / "tune.json").read_text())
    page = page_of(html)
    rows, classes = page.tables["trials"][1:], page.row_classes["trials"][1:]
    assert len(rows) == len(data["trials"]) == 2
    assert not any("best" in c.split() for c in classes)
    assert all("episodes raised" in row[-1] for row in rows)  # the note says why
    text = (html / "index.html").read_text()
    assert "No feasible candidate, nothing to verify" in text and "use-it" not in text
