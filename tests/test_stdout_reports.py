"""`--json -` and `--junit -` write the document to standard output and everything else the
command prints to stderr (stdout then holds the document alone); `--html -` (a directory) is
refused in one line. No file named `-` is left behind."""

import json
import os
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import pytest

from harness.cli import main

ROOT = Path(__file__).resolve().parents[1]

SUITE = '''
[[check]]
name = "the plan reaches the goal"
scenario = "lqr-nominal"
controller = "open-loop"
sim = "analytic"
metric = "final_position_error"
statistic = "max"
comparator = "<="
threshold = 1e-6
seeds = 2
'''


def harness(tmp_path, *argv):
    """The command as a process: its own descriptors 1 and 2, as a shell's pipe gives them."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")])}
    result = subprocess.run([sys.executable, "-m", "harness", *argv], capture_output=True,
                            text=True, cwd=tmp_path, env=env, timeout=600)
    assert not (tmp_path / "-").exists(), "a file named - was written"
    return result


def in_process(tmp_path, monkeypatch, capfd, *argv):
    """The command in this process, descriptors 1 and 2 captured (capfd: the document goes to
    descriptor 1, what is printed to sys.stderr): the same streams as a process of its own
    (each of which costs ~3 s of imports), which `run` above is."""
    monkeypatch.chdir(tmp_path)
    code = main(list(argv))
    captured = capfd.readouterr()
    assert not (tmp_path / "-").exists(), "a file named - was written"
    return subprocess.CompletedProcess(argv, code, captured.out, captured.err)


def test_run_json_dash_is_the_json_on_stdout_and_the_summary_on_stderr(tmp_path):
    result = harness(tmp_path, "run", "lqr-nominal", "--sim", "analytic", "--no-record",
                     "--json", "-")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)  # stdout is the JSON alone
    assert data["scenario"] == "lqr-nominal"
    assert "final position error" in result.stderr


def test_validate_json_dash_and_junit_dash(tmp_path, monkeypatch, capfd):
    (tmp_path / "s.toml").write_text(SUITE)
    for flag in ("--json", "--junit"):
        result = in_process(tmp_path, monkeypatch, capfd, "validate", "s.toml", "--fixed",
                            "--workers", "1", "--quiet", flag, "-")
        assert result.returncode == 0, result.stderr
        if flag == "--json":
            assert json.loads(result.stdout)["counts"]["PASS"] == 1
        else:
            assert ElementTree.fromstring(result.stdout).get("tests") == "1"
        assert "the plan reaches the goal" in result.stderr  # the table, on stderr


def test_campaign_json_dash(tmp_path, monkeypatch, capfd):
    result = in_process(tmp_path, monkeypatch, capfd, "campaign", "lqr-nominal", "--sim",
                        "analytic", "--seeds", "2", "--workers", "1", "--no-record", "--quiet",
                        "--out", "c", "--json", "-")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["configs"]
    assert "lqr-nominal" in result.stderr


def test_estimate_json_dash(tmp_path, monkeypatch, capfd):
    result = in_process(tmp_path, monkeypatch, capfd, "estimate", "lqr-wind", "--sim",
                        "analytic", "--fails", "final_position_error > 100", "--method", "mc",
                        "--budget", "20", "--workers", "1", "--quiet", "--out", "e", "--json",
                        "-")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["episodes"] == 20
    assert "estimate lqr-wind" in result.stderr


@pytest.mark.parametrize("argv", [
    ["validate", "--html", "-"],
    ["campaign", "lqr-nominal", "--seeds", "2", "--html", "-"],
    ["tune", "lqr-wind", "--param", "task.R=log[0.1,1]", "--html", "-"],
])
def test_html_dash_is_refused_in_one_line(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--html -" in err and "directory" in err, err
    assert not (tmp_path / "-").exists()


def test_two_documents_on_stdout_are_refused(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["validate", "--json", "-", "--junit", "-"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--json - and --junit -" in err, err
