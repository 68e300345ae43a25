import json
import os
import signal
import subprocess
import sys

import pytest

from harness.cli import main


@pytest.fixture(autouse=True)
def in_a_scratch_directory(tmp_path, monkeypatch):
    """Runs write recordings/ under the working directory: keep them out of the clone."""
    monkeypatch.chdir(tmp_path)


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_list_names_the_seed_scenarios(capsys):
    code, out, _ = run_cli(capsys, "list")
    assert code == 0 and "lqr-nominal" in out and "lqr-wind" in out


def test_show_prints_the_resolved_config_with_overrides(capsys):
    code, out, _ = run_cli(capsys, "show", "lqr-wind", "--set", "task.a_max=3", "--sim",
                           "analytic")
    config = json.loads(out[: out.index("# settable")])
    assert code == 0
    assert config["task"]["a_max"] == 3.0 and config["sim"]["plant"] == "analytic"


def test_run_writes_the_json_with_the_documented_keys(capsys, tmp_path):
    path = tmp_path / "out.json"
    code, out, _ = run_cli(capsys, "run", "lqr-nominal", "--sim", "analytic", "--json",
                           str(path))
    assert code == 0 and "final position error" in out
    data = json.loads(path.read_text())
    for key in ("scenario", "sim", "seed", "controller", "config", "plan", "final_state",
                "final_position_error", "final_state_error", "max_control_norm",
                "control_bound_violation", "realised_cost", "solve_ms", "steps"):
        assert key in data
    assert set(data["plan"]) == {"objective", "status", "solve_ms"}
    assert set(data["solve_ms"]) == {"median", "p95", "max"}
    assert data["final_position_error"] <= 1e-6
    # Eq. (8) on the executed nominal path is the plan's own objective (same trajectory).
    assert data["realised_cost"] == pytest.approx(data["plan"]["objective"], rel=1e-6)
    assert path.exists()
    assert not [p.name for p in tmp_path.rglob(".*")]  # no temporary file left anywhere


def test_a_users_controller_runs_by_import_path(capsys, tmp_path):
    path = tmp_path / "brake.json"
    code, _, err = run_cli(capsys, "run", "lqr-wind", "--sim", "analytic", "--controller",
                           "user_controllers:make_brake", "--json", str(path))
    assert code == 0, err
    data = json.loads(path.read_text())
    assert data["controller"] == "user_controllers:make_brake"
    assert data["max_control_norm"] <= 2.0 + 1e-12


@pytest.mark.parametrize("argv, message", [
    (["run", "nope"], "unknown scenario 'nope'; known: lqr-nominal"),
    (["run", "lqr-wind", "--set", "task.foo=1"], "unknown key 'task.foo'; settable: task.x_start"),
    (["run", "lqr-wind", "--set", "task.a_max=abc"], "task.a_max: expected a number"),
    (["run", "lqr-wind", "--set", "task.K=2.5"], "task.K: expected an integer"),
    (["run", "lqr-wind", "--set", "task.a_max=-1"], "a_max must be a finite number > 0"),
    (["run", "lqr-wind", "--set", "task.x_start=[1,2]"], "x_start must have shape (4,)"),
    (["run", "lqr-wind", "--set", "sim.plant=gazebo"], "sim.plant must be one of mujoco"),
    (["run", "lqr-wind", "--set", "nokey"], "--set expects KEY=VALUE"),
    (["run", "lqr-wind", "--sim", "analytic", "--set", "task.a_max=0.05"], "infeasible"),
    (["run", "lqr-wind", "--controller", "nosuchmodule:make"], "no module named 'nosuchmodule'"),
    (["run", "lqr-wind", "--json", "/nonexistent-dir/x.json"], "does not exist"),
    (["run", "lqr-wind", "--seed", "x"], "invalid int value"),
    (["frobnicate"], "invalid choice"),
    (["run", "lqr-wind", "--seed", "-1"], "argument --seed: must be an integer >= 0, got -1"),
    (["check-model", "--tol", "-1"], "argument --tol: must be a finite number > 0, got -1"),
    (["check-model", "--tol", "nan"], "argument --tol: must be a finite number > 0, got nan"),
    (["run", "lqr-wind", "--json", ""], "--json: an empty path names no file"),
    (["run", "lqr-wind", "--record", ""], "--record: an empty path names no file"),
    (["run", "lqr-wind", "--json", "same", "--record", "same"],
     "--json and --record name the same file same"),
    (["run", "lqr-wind", "--json", "a" * 300], "cannot write --json aaaa"),
    (["run", "lqr-wind", "--seed", "9" * 300], "File name too long"),
    (["run", "lqr-wind", "--sim", "analytic", "--set", "task.x_start=[1e6,0,0,0]", "--set",
      "task.a_max=1e6"], "failed numerically (status 'infeasible') though the problem is "
                         "feasible (a_max >= 1.54e+05"),
    (["run", "lqr-wind", "--set", "task.dt=1e300"], "task.dt=1e+300 / sim.timestep=0.001 = "
                                                    "1e+303 physics steps per interval"),
    (["run", "mpc-wind", "--set", "sim.timestep=1e-12"], "sim.timestep=1e-12 = 1e+11 physics"),
    (["run", "mpc-wind", "--no-record", "--set", "steps=10000000000"],
     "x steps=1e+10 intervals: 1e+12 physics steps need ~100 TB of memory, over the limit"),
    (["run", "mpc-wind", "--set", "mpc.horizon=100000000"],
     "mpc.horizon=100000000: the condensed MPC's (2N)^2 and (4N)(2N) matrices need"),
    (["run", "mpc-wind", "--set", "task.K=99999999999999999999999"],
     "x task.K + 1 = 1e+23 intervals: 1e+25 physics steps need"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, message):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_module_entry_point_has_no_traceback():
    result = subprocess.run([sys.executable, "-m", "harness", "run", "nope"],
                            capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.startswith("python -m harness: error: unknown scenario")


@pytest.mark.parametrize("buffered", [True, False])
def test_a_reader_that_goes_away_stops_it_quietly(buffered):
    """`show mpc-wind | head -1`: the reader closes the pipe before the command writes; the
    command stops as a Unix filter does, exit 141 (SIGPIPE's) and nothing on stderr, not
    "error: Broken pipe" nor Python's "Exception ignored" at exit (where a buffered stdout,
    Python's default on a pipe, would otherwise meet the closed pipe)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    if not buffered:
        env["PYTHONUNBUFFERED"] = "1"
    read, write = os.pipe()
    os.close(read)  # gone before anything is written: the first write meets EPIPE
    with os.fdopen(write, "w") as stdout:
        result = subprocess.run([sys.executable, "-m", "harness", "show", "mpc-wind"],
                                stdout=stdout, stderr=subprocess.PIPE, text=True, timeout=60,
                                env=env)
    assert (result.returncode, result.stderr) == (141, "")


def test_a_broken_pipe_that_is_not_stdout_is_an_error(capsys, monkeypatch):
    """Another pipe breaking (a Dask connection, say) is an error of the command like any
    other: one line and exit 2, never the quiet exit of a closed standard output."""
    import harness.cli as cli

    def broken(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setitem(cli.COMMANDS, "list", broken)
    code, out, err = run_cli(capsys, "list")
    assert code == 2 and err == "python -m harness: error: Broken pipe\n", err


def test_physics_rate_bound_check_catches_a_controller_over_a_max(capsys, tmp_path):
    path = tmp_path / "greedy.json"
    code, out, _ = run_cli(capsys, "run", "lqr-wind", "--controller",
                           "user_controllers:make_greedy", "--json", str(path))
    data = json.loads(path.read_text())
    assert code == 0
    assert data["control_bound_violation"] == pytest.approx(0.25 * 2.0, rel=1e-9)
    assert data["bound_violation_steps"] == data["physics_steps"] == 5100
    assert "5100 physics steps over" in out


def test_run_defaults_to_mujoco_and_twin_reports_the_difference(capsys, tmp_path):
    path = tmp_path / "twin.json"
    code, out, _ = run_cli(capsys, "run", "lqr-nominal", "--twin", "--json", str(path))
    data = json.loads(path.read_text())
    assert code == 0 and data["sim"] == "mujoco"
    # No wind and RK4: physics is the model, to rounding.
    assert data["twin"]["max_state_difference"] <= 1e-8
    assert data["model_residual"]["max"] <= 1e-8
    assert data["final_position_error"] <= 1e-6


def test_strict_turns_solver_failures_into_exit_1(capsys, tmp_path):
    path = tmp_path / "flaky.json"
    argv = ["run", "lqr-wind", "--sim", "analytic", "--no-record", "--controller",
            "user_controllers:make_flaky", "--json", str(path)]
    assert main(argv) == 0  # without --strict a failure is counted, not fatal
    assert json.loads(path.read_text())["solver_failures"] == 17  # steps 3, 6, ..., 51
    capsys.readouterr()
    assert main(argv + ["--strict"]) == 1
    assert "17 solver failures" in capsys.readouterr().err


def test_the_budget_refuses_before_anything_is_built(capsys, monkeypatch):
    import harness.commands.run as cli

    monkeypatch.setattr(cli, "run_scenario", lambda *a, **k: pytest.fail("episode ran"))
    monkeypatch.setattr(cli, "prepare", lambda *a, **k: pytest.fail("set-up ran"))
    assert main(["run", "mpc-wind", "--set", "sim.timestep=1e-7"]) == 2
    assert "at most" in capsys.readouterr().err


def test_a_long_run_is_announced_and_shows_progress(capsys, monkeypatch, tmp_path):
    import harness.budget as budget

    path = tmp_path / "long.json"
    argv = ["run", "mpc-wind", "--sim", "analytic", "--no-record", "--json", str(path)]
    assert main(argv) == 0
    plain = json.loads(path.read_text())
    assert "progress" not in capsys.readouterr().err
    monkeypatch.setattr(budget, "ANNOUNCE_AFTER", 0.0)  # as if the run were a long one
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "mpc-wind: this run is estimated at" in err
    lines = [line for line in err.splitlines() if line.startswith("progress: ")]
    assert 5 <= len(lines) <= 10 and lines[-1].startswith("progress: 100% of 5.1e+03 physics")
    watched = json.loads(path.read_text())
    assert watched["final_state"] == plain["final_state"]  # watching changes nothing


def test_json_has_no_bare_infinity_and_says_what_was_null():
    from harness.files import json_text as _json_text

    text = _json_text({"realised_cost": float("inf"), "model_residual": {"max": float("nan")}})

    def refuse(name):
        raise AssertionError(f"bare {name} in the JSON")

    data = json.loads(text, parse_constant=refuse)
    assert data["realised_cost"] is None and data["model_residual"]["max"] is None
    assert data["non_finite"] == {"realised_cost": "inf", "model_residual.max": "nan"}


def test_a_file_where_the_recordings_directory_goes_is_one_line(tmp_path, capsys):
    (tmp_path / "recordings").write_text("")
    code, _, err = run_cli(capsys, "run", "lqr-nominal", "--sim", "analytic")
    assert code == 2
    assert err == ("python -m harness: error: cannot create the recordings directory "
                   "recordings: a file of that name is in the way\n")


@pytest.fixture
def read_only_directory(tmp_path):
    """A directory this process cannot write: a read-only tmpfs for root (who ignores mode
    bits), mode 0555 for anyone else."""
    directory = tmp_path / "ro"
    directory.mkdir()
    if os.geteuid() != 0:
        directory.chmod(0o555)
        yield directory
        directory.chmod(0o755)
        return
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(directory)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot make a read-only directory here")
    try:
        yield directory
    finally:
        os.chdir(tmp_path)  # a test may have gone into it: a busy mount does not unmount
        subprocess.run(["umount", str(directory)], check=True)


def test_a_read_only_working_directory_is_one_line(read_only_directory, capsys, monkeypatch):
    monkeypatch.chdir(read_only_directory)
    assert main(["run", "lqr-nominal", "--sim", "analytic", "--json", "out.json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot write --json out.json:" in err
    assert main(["run", "lqr-nominal", "--sim", "analytic"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot create the recordings directory recordings" in err


def test_a_full_disk_on_json_is_one_line_and_names_what_was_written(capsys, tmp_path,
                                                                    monkeypatch):
    import harness.files as files

    real = files.write_bytes

    def full_for_json(path, data, **kwargs):
        if str(path).endswith(".json"):
            raise files.OutputError(f"cannot write --json {path}: No space left on device")
        return real(path, data, **kwargs)

    monkeypatch.setattr(files, "write_bytes", full_for_json)
    png = tmp_path / "figs"
    code, out, err = run_cli(capsys, "run", "lqr-nominal", "--sim", "analytic", "--no-record",
                             "--json", "out.json", "--png", str(png))
    assert code == 2
    assert err == ("python -m harness: error: cannot write --json out.json: No space left on "
                   f"device (not written: out.json, {png / 'lqr-nominal-analytic-seed0.png'})\n")


def sigint_default() -> None:
    """In the child, before exec: Ctrl-C's default action. A shell starts background jobs
    (`make test &`, nohup, some CI runners) with SIGINT ignored, and Python then installs no
    KeyboardInterrupt handler: the Ctrl-C these tests press would be lost."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


INTERRUPTED_EPISODE = """
import signal, sys
import harness.experiment as experiment
from harness.cli import main

original = experiment.run_seed
def interrupted(setup, *args, **kwargs):
    act = setup.controller.act
    def act_then_ctrl_c(t, x):
        if t >= 1.0:
            # Ctrl-C, mid-episode: raised in this thread, now (os.kill to our own pid may be
            # taken by another thread and raised bytecodes later, wherever the main thread is)
            signal.raise_signal(signal.SIGINT)
        return act(t, x)
    setup.controller.act = act_then_ctrl_c
    return original(setup, *args, **kwargs)
experiment.run_seed = interrupted
sys.exit(main(sys.argv[1:]))
"""


def test_ctrl_c_during_the_episode_exits_130_and_says_nothing_was_written(tmp_path):
    # No time limit but a hang's: the interrupt is raised by the episode itself, however slow
    # the machine is.
    result = subprocess.run([sys.executable, "-c", INTERRUPTED_EPISODE, "run", "lqr-nominal",
                             "--sim", "analytic", "--json", "out.json"],
                            capture_output=True, text=True, cwd=tmp_path, timeout=600,
                            preexec_fn=sigint_default)
    assert result.returncode == 130, result.stderr
    assert result.stderr == ("python -m harness: interrupted; not written: out.json, "
                             "recordings/lqr-nominal-analytic-seed0.rrd\n")
    assert not (tmp_path / "out.json").exists()


def test_an_unforeseen_os_error_is_still_one_line(capsys, monkeypatch):
    import harness.commands.run as cli

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", "somewhere")

    monkeypatch.setattr(cli, "run_scenario", refuse)
    code, _, err = run_cli(capsys, "run", "lqr-nominal", "--sim", "analytic", "--no-record")
    assert code == 2 and err == "python -m harness: error: somewhere: Permission denied\n"
