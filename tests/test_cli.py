import json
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
