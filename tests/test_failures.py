"""Faults are reported as what they are: a diverged simulation is never a success, a
controller's exception is the controller's error, a task without a feasible plan still runs
the MPC, and every controller's wall time is reported."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.cli import main
from harness.plants.analytic import AnalyticPlant
from harness.runner import run_episode

ROOT = Path(__file__).resolve().parent.parent
STIFF = (ROOT / "models" / "point_mass.xml").read_text().replace('stiffness="0"',
                                                                   'stiffness="1e7"')


@pytest.fixture(autouse=True)
def in_a_scratch_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def cli(*argv, cwd):
    return subprocess.run([sys.executable, "-m", "harness", *argv], cwd=cwd,
                          capture_output=True, text=True,
                          env={"PYTHONPATH": f"{ROOT}:{ROOT / 'tests'}", "PATH": "/usr/bin"})


def test_mujocos_divergence_reset_is_reported_as_diverged(tmp_path):
    """The issue's reproduction: MuJoCo warns and resets to qpos0 (the goal). The run must say
    diverged (where and why) in the summary, the JSON and the exit code, with MuJoCo's text in
    the harness's one message, not ~100 raw warning lines nor a MUJOCO_LOG.TXT."""
    result = cli("run", "mpc-wind", "--no-record", "--strict", "--json", "out.json",
                 "--set", "task.wind_covariance=1e20", cwd=tmp_path)
    assert result.returncode == 1
    assert "DIVERGED" in result.stdout and "final position error" not in result.stdout
    assert "WARNING" not in result.stdout + result.stderr
    assert result.stderr.count("\n") == 1 and "diverged at t=0.000 s" in result.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    data = json.loads((tmp_path / "out.json").read_text())
    assert data["diverged"]["reason"].startswith("MuJoCo: Nan, Inf or huge value in QACC")
    assert data["diverged"]["physics_step"] == 0  # the first step already blew up
    assert data["final_position_error"] is None and data["final_state"] is None
    assert data["realised_cost"] is None


def test_a_stiff_model_under_euler_diverges_where_it_does(tmp_path, capsys):
    """k = 1e7 N/m on 1 kg: omega h = 3.2 at 1 kHz, beyond semi-implicit Euler's stability
    limit of 2, so the state grows by |eigenvalue| ~ 8 per step from the first: it passes
    MuJoCo's 1e10 within a few dozen steps, not at step 0 and not after the first interval."""
    (tmp_path / "stiff.xml").write_text(STIFF)
    code = main(["run", "lqr-wind", "--no-record", "--json", "out.json", "--set",
                 f"sim.model={tmp_path / 'stiff.xml'}", "--set", "sim.integrator=euler"])
    assert code == 1
    data = json.loads((tmp_path / "out.json").read_text())
    assert 0 < data["diverged"]["physics_step"] < 100
    assert data["steps"] == 1  # the episode stops at the call whose hold diverged
    assert data["final_position_error"] is None


def test_the_analytic_plant_treats_a_non_finite_state_the_same_way(task, plan):
    from controllers.trajectory import OpenLoop

    kicks = np.zeros((task.K + 1, 4))
    kicks[3, 2] = 1e300
    kicks[4, 2] = 1e300  # 1e300 + 1e300 * ... overflows to inf in the next interval
    episode = run_episode(OpenLoop(plan), AnalyticPlant(dt=task.dt, timestep=0.001), task,
                          kicks)
    assert episode.divergence is not None
    assert episode.divergence.physics_step == 399  # the kick lands at the end of interval 3
    assert "non-finite" in episode.divergence.reason
    assert np.all(np.isfinite(episode.physics_states))


@pytest.mark.parametrize("factory, where", [
    ("make_raising", "Raising.act() raised ValueError at t=0.500 s: matrix not positive"),
    ("make_raising_reset", "RaisingReset.reset() raised KeyError"),
    ("make_failing_factory", "make_failing_factory() raised RuntimeError: no licence"),
    ("make_nothing", "returned object, which has no reset(task) and no act(t, x)"),
    ("make_bad_solve", "last_solve at t=0.000 s is a str, expected controllers.SolveInfo"),
    ("make_complex", "expected a control of shape (2,)"),
    ("make_column", "expected 2 finite numbers of shape (2,)"),
])
def test_a_controllers_fault_is_one_line_naming_it_and_exit_1(capsys, factory, where):
    code = main(["run", "lqr-wind", "--sim", "analytic", "--json", "out.json",
                 "--controller", f"user_controllers:{factory}"])
    out, err = capsys.readouterr()
    assert code == 1
    assert err.count("\n") == 1 and "controller error" in err and where in err, err
    assert not Path("out.json").exists() and not list(Path(".").rglob("*.rrd"))


def test_a_controller_module_that_raises_on_import_is_a_controller_error(capsys):
    code = main(["run", "lqr-wind", "--sim", "analytic", "--no-record",
                 "--controller", "broken_controller_module:make"])
    err = capsys.readouterr().err
    assert code == 1 and "importing broken_controller_module raised ZeroDivisionError" in err


def test_the_mpc_runs_without_a_feasible_plan_and_says_so(capsys):
    """a_max = 1 cannot bring the robot to rest at the goal in 51 steps (the plan's equality
    constraint), but the MPC has no goal constraint: it runs, and the summary says there is
    no reference plan."""
    code = main(["run", "mpc-wind", "--sim", "analytic", "--json", "out.json", "--set",
                 "task.a_max=1"])
    out = capsys.readouterr().out
    assert code == 0
    assert "no feasible" in out or "none:" in out
    data = json.loads(Path("out.json").read_text())
    assert data["plan"]["objective"] is None and "infeasible" in data["plan"]["error"]
    assert data["max_control_norm"] <= 1 + 1e-7
    assert Path("recordings/mpc-wind-analytic-seed0.rrd").stat().st_size > 0
    # The open-loop plan cannot run without its plan: that stays a usage error.
    assert main(["run", "lqr-wind", "--sim", "analytic", "--no-record", "--set",
                 "task.a_max=1"]) == 2


def test_every_controllers_wall_time_is_reported(capsys):
    code = main(["run", "lqr-wind", "--sim", "analytic", "--no-record", "--json", "out.json",
                 "--controller", "user_controllers:make_brake"])
    out = capsys.readouterr().out
    data = json.loads(Path("out.json").read_text())
    assert code == 0 and data["solve_ms"]["median"] is None
    assert 0 < data["act_ms"]["median"] <= data["act_ms"]["p95"] <= data["act_ms"]["max"]
    assert "controller time per call  median" in out


def test_a_half_percent_overshoot_is_counted_at_every_physics_step(capsys):
    """1.005 a_max is 5e-3 relative over the bound, far beyond BOUND_RTOL (1e-7)."""
    main(["run", "lqr-wind", "--sim", "analytic", "--no-record", "--json", "out.json",
          "--controller", "user_controllers:make_overshoot"])
    data = json.loads(Path("out.json").read_text())
    assert data["bound_violation_steps"] == data["physics_steps"] == 5100
    assert data["control_bound_violation"] == pytest.approx(0.005 * 2.0, rel=1e-9)


def test_a_discount_too_small_for_double_precision_is_one_line(capsys):
    """1e-20 over a 10-step horizon weighs the last stage 1e-180 of the first: the condensed
    Hessian would be singular ("Singular matrix" from deep inside the MPC's reset)."""
    code = main(["run", "mpc-wind", "--sim", "analytic", "--no-record", "--set",
                 "mpc.discount=1e-20"])
    err = capsys.readouterr().err
    assert code == 2 and "mpc.discount=1e-20 with mpc.horizon=10" in err
    assert "Singular" not in err and err.count("\n") == 1
