"""The tuned values through a suite: `validate --set` overrides the controller under test (its
statistic is the one of the episodes `run --set` gives), a bad `--set` is one line, `tune
SCENARIO --validate SUITE` validates the best candidate's values, and a suite tune's `use it:`
line is a `validate` command."""

import json
import shlex

import numpy as np
import pytest
from test_tune import episode_values

from harness import cli
from harness.tune.suite import SuiteProblem
from harness.validate import load_suite

# No test here reads the study's PNGs (tests/conftest.py's no_tune_figures).
pytestmark = pytest.mark.usefixtures("no_tune_figures")


SUITE = """
[defaults]
first_seed = 0
sim = "analytic"

[[check]]
name = "holds on in the wind"
scenario = "mpc-wind"
metric = "final_position_error"
statistic = "median"
comparator = "<="
threshold = 1.5
seeds = 4
"""


@pytest.fixture(scope="module")
def suite_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("suite") / "small.toml"
    path.write_text(SUITE)
    return path


def test_validate_set_overrides_the_controller_under_test(suite_path, tmp_path, capsys):
    out = tmp_path / "v.json"
    # R = 1000 I barely pushes: the robot drifts in the wind, several metres against ~1 m.
    argv = ["validate", str(suite_path), "--fixed", "--workers", "2", "--quiet", "--json",
            str(out), "--set", "task.R=1000"]
    assert cli.main(argv) == 1  # the check FAILs with it ...
    (check,) = json.loads(out.read_text())["checks"]
    assert check["value"] == pytest.approx(np.median(episode_values(["task.R=1000"],
                                                                    range(4))), rel=1e-12)
    assert cli.main(argv[:-2]) == 0  # ... and PASSes without it
    capsys.readouterr()
    assert cli.main([*argv[:-1], "task.QQ=1"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--set" in err and "task.QQ" in err, err


def test_tune_validate_runs_the_suite_on_the_tuned_values(suite_path, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["tune", "mpc-wind", "--sim", "analytic", "--param", "task.R=log[0.5,2]",
            "--trials", "2", "--seeds", "2", "--verify-seeds", "2", "--workers", "2",
            "--out", str(out), "--seed", "0", "--quiet", "--pruner", "none", "--validate",
            str(suite_path)]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    data = json.loads((out / "tune.json").read_text())
    assert f"validate {suite_path} with the tuned values" in printed
    assert "holds on in the wind" in printed
    (check,) = data["validated"]["checks"]
    tuned = episode_values(data["best"][0]["assignments"], range(check["n"]))
    assert check["value"] == pytest.approx(np.median(tuned), rel=1e-12)
    # The line it prints is the validate command that gives the same verdict.
    (line,) = [x for x in printed.splitlines() if x.startswith("validate it: ")]
    words = shlex.split(line.removeprefix("validate it: "))
    assert words[:5] == ["python", "-m", "harness", "validate", str(suite_path)]
    assert words[5::2] == ["--set"] * len(data["best"][0]["assignments"])
    assert words[6::2] == data["best"][0]["assignments"]
    assert cli.main([*words[3:], "--quiet", "--json", str(tmp_path / "again.json")]) == 0
    (again,) = json.loads((tmp_path / "again.json").read_text())["checks"]
    assert (again["verdict"], again["value"]) == (check["verdict"], check["value"])


def test_tuned_values_that_fail_the_suite_exit_1(suite_path, tmp_path, capsys):
    """R of 500-2000 I barely pushes (see above): the best of such candidates FAILs the check,
    and tune says so as validate does, with exit 1 (its study and tune.json still written)."""
    out = tmp_path / "out"
    argv = ["tune", "mpc-wind", "--sim", "analytic", "--param", "task.R=log[500,2000]",
            "--trials", "2", "--seeds", "2", "--verify-seeds", "0", "--workers", "1",
            "--out", str(out), "--seed", "0", "--quiet", "--pruner", "none", "--validate",
            str(suite_path)]
    assert cli.main(argv) == 1
    data = json.loads((out / "tune.json").read_text())
    assert data["validated"]["counts"]["FAIL"] == 1 and data["best"]
    assert "FAIL" in capsys.readouterr().out


def test_tune_validate_is_refused_with_a_suite_and_a_bad_path(suite_path, tmp_path, capsys):
    base = ["tune", "--param", "task.R=log[0.5,2]", "--trials", "1", "--seeds", "2",
            "--out", str(tmp_path / "out")]
    assert cli.main([*base[:1], str(suite_path), *base[1:], "--validate"]) == 2
    assert "--validate with a suite" in capsys.readouterr().err
    assert cli.main([*base[:1], "mpc-wind", *base[1:], "--validate",
                     str(tmp_path / "none.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert not (tmp_path / "out" / "study.db").exists()


def test_a_suite_tunes_use_it_line_is_a_validate_command(suite_path):
    problem = SuiteProblem(load_suite(suite_path), overrides=("mpc.horizon=12",))
    line = problem.run_line(["task.Q=[[1.5,0,0,0],[0,1.5,0,0],[0,0,1,0],[0,0,0,1]]"], 40)
    words = shlex.split(line)
    assert words[:5] == ["python", "-m", "harness", "validate", str(suite_path)]
    assert words[5:] == ["--set", "mpc.horizon=12", "--set",
                         "task.Q=[[1.5,0,0,0],[0,1.5,0,0],[0,0,1,0],[0,0,0,1]]"]


def test_what_validate_set_applied_is_in_every_report(suite_path, tmp_path, capsys):
    """A PASS with --set is not the default controller's PASS: the totals line, the JSON and
    the JUnit properties say what was set."""
    argv = ["validate", str(suite_path), "--fixed", "--workers", "1", "--quiet", "--json",
            str(tmp_path / "v.json"), "--junit", str(tmp_path / "v.xml"),
            "--set", "task.R=2", "--set", "mpc.horizon=12"]
    cli.main(argv)
    printed = capsys.readouterr().out
    assert "\nmpc --set task.R=2 --set mpc.horizon=12: " in printed
    data = json.loads((tmp_path / "v.json").read_text())
    assert (data["controller"], data["overrides"]) == ("mpc", ["task.R=2", "mpc.horizon=12"])
    import xml.etree.ElementTree as ElementTree

    suite = ElementTree.parse(tmp_path / "v.xml").getroot()
    assert [p.get("value") for p in suite.find("properties") if p.get("name") == "set"] == \
        ["task.R=2", "mpc.horizon=12"]


@pytest.mark.parametrize("assignment, said", [
    ("controller=open-loop", "is validate's --controller"),
    ("sim.plant=mujoco", "is its suite's `sim` field"),
])
def test_validate_set_refuses_what_each_check_decides(suite_path, capsys, assignment, said):
    """Each check sets its plant and the controller: an override of either would be ignored
    while the replay lines carry it, so it is refused, in one line, before any episode."""
    assert cli.main(["validate", str(suite_path), "--set", assignment]) == 2
    err = capsys.readouterr().err
    assert said in err and assignment in err and err.count("\n") == 1, err
    from harness.validate import validate

    with pytest.raises(ValueError, match=said.replace("`", ".")):
        validate(load_suite(suite_path), overrides=(assignment,))


def test_a_reader_gone_early_still_gets_every_report_file(suite_path, tmp_path):
    """`validate ... --junit r.xml | head -1`: the files are written before the table is
    printed, so a closed pipe cuts the printing short, never the report CI reads."""
    import os
    import subprocess
    import sys

    # The pipe is the point, not the statistic: one seed's episode writes the same files.
    one = tmp_path / "one.toml"
    one.write_text(SUITE.replace("seeds = 4", "seeds = 1"))
    read, write = os.pipe()
    os.close(read)
    with os.fdopen(write, "w") as stdout:
        done = subprocess.run([sys.executable, "-m", "harness", "validate", str(one),
                               "--fixed", "--workers", "1", "--quiet", "--json", "v.json",
                               "--junit", "v.xml"], cwd=tmp_path, stdout=stdout,
                              stderr=subprocess.PIPE, text=True, timeout=300)
    assert done.returncode == 141 and done.stderr == "", done.stderr
    assert json.loads((tmp_path / "v.json").read_text())["checks"]
    assert (tmp_path / "v.xml").read_text().startswith("<?xml")


def test_a_parameter_the_controller_never_reads_is_said(tmp_path, capsys):
    """The weak PD never reads task.Q: every trial scores the same, and tune says the
    parameters may not reach the controller instead of presenting a 'best'."""
    # Five steps: the MPC's final error already moves with Q (the warning asks for equal
    # scores, exactly), and the weak PD's never does, at any length.
    argv = ["tune", "mpc-wind", "--sim", "analytic", "--set", "steps=5", "--controller",
            "user_controllers:make_weak_pd", "--param", "task.Q[px,py]=log[0.5,5]",
            "--trials", "2", "--seeds", "2", "--verify-seeds", "0", "--workers", "1",
            "--out", str(tmp_path / "out"), "--seed", "0", "--quiet", "--pruner", "none"]
    assert cli.main(argv) == 0
    assert "warning: every complete trial scored the same" in capsys.readouterr().out
    # ... and the shipped MPC, which reads it, is not warned about.
    mpc = [a for a in argv if a not in ("--controller", "user_controllers:make_weak_pd")]
    mpc[mpc.index("--out") + 1] = str(tmp_path / "mpc")
    assert cli.main(mpc) == 0
    assert "warning" not in capsys.readouterr().out
