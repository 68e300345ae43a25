"""A robot of another package, run without a line of the harness changed: the documented
example (docs/examples/thrusterbot, a puck with four one-way thrusters) installed the way
`pip install` of its pyproject.toml leaves it, a package and a distribution on the path whose
"harness.robots" entry point names its Robot, then flown through list, show, run,
check-model, campaign and validate.

Its physics is held to an independent computation: the puck is a double integrator, whose
state after a held thrust and wind force is p + v t + a t^2 / 2 exactly; RK4 integrates that
polynomial exactly too, so the robot's planning model, and MuJoCo's physics of its MJCF, must
reach it to rounding."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness import robots
from harness.cli import main

EXAMPLE = Path(__file__).resolve().parent.parent / "docs" / "examples" / "thrusterbot"


def _install(where: Path, entry: str = "thrusterbot:ROBOT") -> Path:
    """The example as an installed package: its module and a dist-info declaring the entry
    point (what `pip install` of a package with that pyproject table leaves on the path)."""
    shutil.copytree(EXAMPLE / "thrusterbot", where / "thrusterbot")
    shutil.copy(EXAMPLE / "suite.toml", where / "suite.toml")
    info = where / "thrusterbot-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: thrusterbot\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[harness.robots]\nthrusterbot = {entry}\n")
    return where


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """The package on this process's path, the registry reloaded with it (and after)."""
    _install(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(robots, "_plugins", None)
    yield tmp_path
    sys.modules.pop("thrusterbot", None)


def _subprocess(where: Path, *argv: str) -> subprocess.CompletedProcess:
    """The command as a user runs it, with the package on PYTHONPATH (workers inherit it)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(where), *filter(None, [os.environ.get("PYTHONPATH")])]))
    return subprocess.run([sys.executable, "-m", "harness", *argv], cwd=where, env=env,
                          capture_output=True, text=True, timeout=300)


def test_its_planning_model_is_the_double_integrator_exactly(installed):
    import thrusterbot

    model = thrusterbot.ROBOT.planning_model
    rng = np.random.default_rng(0)
    x = rng.normal(size=(5, 4))
    u = rng.uniform(0, 1, size=(5, 4))
    w = rng.normal(size=(5, 2))
    dt = 0.1
    # Independent: the body force of the four thrusts written out, then the kinematics.
    a = (np.stack([u[:, 0] - u[:, 1], u[:, 2] - u[:, 3]], axis=1) + w) / 2.0
    exact = np.hstack([x[:, :2] + x[:, 2:] * dt + a * dt**2 / 2, x[:, 2:] + a * dt])
    # One RK4 step of a polynomial of degree 2 in t is exact: only rounding of numbers ~1.
    np.testing.assert_allclose(model.step(x, u, dt, None, disturbance=w), exact, atol=1e-14)
    _, A, B = model.step_jacobians(x[0], u[0], dt, None)
    A_exact = np.block([[np.eye(2), dt * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
    force = np.array([[1.0, -1, 0, 0], [0, 0, 1, -1]]) / 2.0
    np.testing.assert_allclose(A, A_exact, atol=1e-15)
    np.testing.assert_allclose(B, np.vstack([force * dt**2 / 2, force * dt]), atol=1e-15)


def test_list_and_show_name_it(installed, capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "thrusterbot-wind" in out and "thrusterbot-nominal" in out
    assert main(["show", "thrusterbot-wind"]) == 0
    out = capsys.readouterr().out
    assert "robot thrusterbot" in out and "east [N]" in out and "0 <= u_i <= 1" in out
    assert "mpc.horizon" not in out  # the point mass's MPC keys are not its keys


def test_run_flies_its_mjcf_as_its_model(installed, tmp_path, capsys):
    out = tmp_path / "run.json"
    assert main(["run", "thrusterbot-wind", "--no-record", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["robot"] == "thrusterbot" and data["plan"]["status"] == "no planner"
    # The MJCF is the planning model (the test above holds that to the exact kinematics):
    # every hold within the harness's rounding bound, and the PD ends near the goal.
    assert data["conformance"]["conforming"] is True
    assert data["model_residual"]["max"] < 1e-12
    assert data["final_position_error"] < 0.1
    assert data["bound_violation_steps"] == 0 and 0 <= data["max_control"] <= 1.0
    text = capsys.readouterr().out
    assert "has no planner" in text and "box [0, 1] N" in text


def test_check_model_passes_it_and_names_a_turned_thruster(installed, tmp_path, capsys):
    base = ["check-model", "--scenario", "thrusterbot-nominal", "--set", "sim.integrator=euler"]
    assert main(base) == 0
    assert "PASS" in capsys.readouterr().out
    # West pushing east: its column of B changes sign, the other three stay.
    turned = tmp_path / "turned.xml"
    text = (EXAMPLE / "thrusterbot" / "thrusterbot.xml").read_text()
    turned.write_text(text.replace('name="west" joint="x" gear="-1"',
                                   'name="west" joint="x" gear="1"'))
    assert main([*base, str(turned)]) == 1
    out = capsys.readouterr().out
    assert "actuator 'west'" in out
    assert not any(f"actuator '{name}'" in out for name in ("east", "north", "south"))


def test_bad_sizes_and_keys_are_one_line(installed, capsys):
    for argv, said in (
            (["run", "thrusterbot-wind", "--set", "task.x_goal=[0, 0]"],
             "task.x_goal has 2 numbers; robot thrusterbot has 4 states"),
            (["run", "thrusterbot-wind", "--set", "task.wind_covariance=[1, 1, 1]"],
             "task.wind_covariance must be one number, 2 numbers or a 2 x 2 matrix"),
            (["run", "thrusterbot-wind", "--set", "mpc.horizon=5"],
             "unknown key 'mpc.horizon' for robot thrusterbot"),
            (["run", "thrusterbot-wind", "--controller", "mpc"],
             "controller 'mpc' does not fit robot thrusterbot")):
        assert main([*argv, "--no-record"]) == 2
        err = capsys.readouterr().err
        assert said in err and err.count("\n") == 1 and "Traceback" not in err


def test_a_broken_entry_point_is_named_in_one_line(tmp_path, monkeypatch, capsys):
    _install(tmp_path, entry="thrusterbot:NO_SUCH_ROBOT")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(robots, "_plugins", None)
    assert main(["run", "thrusterbot-wind"]) == 2
    err = capsys.readouterr().err
    assert "robot entry point 'thrusterbot'" in err and "package thrusterbot" in err
    assert err.count("\n") == 1
    # list still lists the built-in scenarios, then says what is broken (exit 2).
    assert main(["list"]) == 2
    captured = capsys.readouterr()
    assert "mpc-wind" in captured.out and "ff-wind" in captured.out
    assert "robot entry point 'thrusterbot'" in captured.err and captured.err.count("\n") == 1
    monkeypatch.setattr(robots, "_plugins", None)
    sys.modules.pop("thrusterbot", None)


def test_validate_fails_an_idle_controller_on_it(installed):
    """The suite from Python, in this process: the PD passes, a controller that idles (its
    four thrusts at zero) FAILs the check that it reaches the goal."""
    import thrusterbot

    from harness.parallel import inline_executor
    from harness.validate import FAIL, PASS, load_suite, validate

    suite = load_suite(installed / "suite.toml")

    class Idle:
        def reset(self, task):
            pass

        def act(self, t, x):
            return np.zeros(4)

    executor = inline_executor()  # this process: Idle is a class of this test only
    report = validate(suite, controller=Idle, executor=executor, fixed=True, seeds=4)
    verdicts = {v.check.name: v.status for v in report.verdicts}
    assert verdicts["the PD reaches the goal"] == FAIL
    report = validate(suite, controller=thrusterbot.make_pd, executor=executor, fixed=True,
                      seeds=4)
    assert {v.status for v in report.verdicts} == {PASS}


def test_campaign_and_validate_from_the_command_line(tmp_path):
    """As a user runs them: in fresh processes, whose pool workers find the robot through the
    same entry point (each episode is built there from the scenario's name)."""
    where = _install(tmp_path)
    # One seed of each: two episodes, each built in a worker from its scenario's name, are
    # what the entry point must reach (the suite's seeds below run in the workers too).
    campaign = _subprocess(where, "campaign", "thrusterbot-wind", "thrusterbot-nominal",
                           "--seeds", "1", "--out", "out", "--no-record", "--quiet")
    assert campaign.returncode == 0, campaign.stderr
    assert "thrusterbot-wind" in campaign.stdout and "median fuel" in campaign.stdout
    summary = json.loads((where / "out" / "summary.json").read_text())
    assert summary
    validated = _subprocess(where, "validate", "suite.toml", "--seeds", "4",
                            "--fixed", "--quiet")
    assert validated.returncode == 0, validated.stderr
    assert "pd: 4 passed, 0 failed" in validated.stdout


def test_png_draws_its_path_and_every_thruster(installed, tmp_path):
    """run --png: the seed's two panels for any robot: its path, and each of its controls
    against the box's top (matplotlib's own Line2D objects read back, not the pixels)."""
    pytest.importorskip("matplotlib")
    from harness import plot
    from harness.experiment import run_scenario
    from harness.scenarios import resolve

    run = run_scenario(resolve("thrusterbot-wind", ["task.duration=1"]), seed=0)
    figures = []
    plt = plot.require_matplotlib()
    close = plt.close
    plt.close = lambda fig=None: figures.append(fig)  # keep the figure to read it back
    try:
        written = plot.write_figure(run, tmp_path / "bot.png")
    finally:
        plt.close = close
    assert written.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    world, control = figures[0].axes
    executed = next(line for line in world.lines if line.get_label().startswith("executed"))
    np.testing.assert_array_equal(executed.get_xydata(), run.episode.physics_states[:, :2])
    labels = [line.get_label() for line in control.lines]
    assert labels == ["east", "west", "north", "south", "box top"]
    close(figures[0])


def test_a_robot_whose_default_controller_is_none_of_its_own_is_refused_where_it_is_made():
    """validate runs a robot's default controller when none is named: "mpc" (the built-in
    robots') on a robot without one would fail at every check, so it fails where it is
    defined, naming the field."""
    import dataclasses

    from harness.robots import FREEFLYER

    with pytest.raises(ValueError, match="default_controller 'mpc'.*none of its controllers"):
        dataclasses.replace(FREEFLYER, name="other", controllers=("pd",))
    assert dataclasses.replace(FREEFLYER, name="other", default_controller="pkg:make")


@pytest.mark.parametrize("change, said", [
    ({"position": (0, 7)}, "position must be two different state indices (0 to 3)"),
    ({"position": (0, 0)}, "position must be two different state indices"),
    ({"controls": tuple(robots.Channel(n, "N") for n in ("x", "west", "north", "south"))},
     "'x' names two of its state and control channels"),
])
def test_a_robot_defined_wrong_is_refused_where_it_is_made(installed, change, said):
    import dataclasses

    import thrusterbot

    with pytest.raises(ValueError, match=re.escape(said)):
        dataclasses.replace(thrusterbot.ROBOT, **change)


@pytest.mark.parametrize("change, said", [
    ({"goal_error": lambda x, goal: float(np.linalg.norm(x - goal))},
     "goal_error(x, goal) must return the state's error, 4 numbers"),
    ({"goal_error": lambda x, goal: (x - goal)[:2]}, "got shape (2,)"),
    ({"control_set": robots.Box(0.0, "f_max")}, "give the limit as a number"),
    ({"build_controller": lambda name, scenario, plan: object.__new__(
        type("Made", (), {"act": lambda self, t, x: None, "reset": lambda self, task: None}))},
     "must return a function making a fresh controller"),
])
def test_what_a_robots_functions_return_is_checked_before_an_episode(installed, monkeypatch,
                                                                      capsys, change, said):
    """A goal error of the wrong shape would score the wrong number (a scalar, or the position
    alone as the state's error); a limit named as a field RobotTask lacks, or a controller
    where its factory belongs, would raise mid-command: each is one line before any episode."""
    import dataclasses

    import thrusterbot

    robots.names()  # the installed robots loaded, then this one's variant in its place
    monkeypatch.setitem(robots._plugins, "thrusterbot",
                        dataclasses.replace(thrusterbot.ROBOT, **change))
    assert main(["run", "thrusterbot-wind", "--no-record"]) == 2
    err = capsys.readouterr().err
    assert said in err and err.count("\n") == 1 and "Traceback" not in err, err


def test_a_check_on_a_metric_the_robot_does_not_report_is_refused(installed, tmp_path):
    """thrusterbot has no heading and no point-mass cost: a check judging either would see
    no value in any episode and end INCONCLUSIVE (exit 0) after running them all."""
    from harness.errors import SuiteError
    from harness.validate import load_suite

    for metric in ("final_heading_error", "realised_cost"):
        suite = tmp_path / f"{metric}.toml"
        suite.write_text(f'[[check]]\nname = "c"\nscenario = "thrusterbot-wind"\n'
                         f'metric = "{metric}"\nstatistic = "median"\ncomparator = "<="\n'
                         f'threshold = 1\nseeds = 5\n')
        with pytest.raises(SuiteError, match=f"unknown metric '{metric}'; known \\(runs of "
                                             f"robot thrusterbot report\\)"):
            load_suite(suite)


def test_check_model_blames_a_wrong_jacobian_not_the_mjcf(installed, monkeypatch, capsys):
    """The robot's Jacobian of east's thrust 10 % off its own f: check-model says the planning
    model is at odds with itself, naming east, rather than that the MJCF's east departs."""
    import dataclasses

    import thrusterbot

    def jacobians(x, u, task):
        A, B = thrusterbot.jacobians(x, u, task)
        B = B.copy()
        B[..., :, 0] *= 1.1
        return A, B

    wrong = robots.continuous_model(thrusterbot.f, jacobians, thrusterbot.disturbance_matrix)
    robots.names()
    monkeypatch.setitem(robots._plugins, "thrusterbot",
                        dataclasses.replace(thrusterbot.ROBOT, planning_model=wrong))
    assert main(["check-model", "--scenario", "thrusterbot-nominal"]) == 1
    out = capsys.readouterr().out
    assert "the planning model's B is not its own step's: the column of actuator 'east'" in out
    assert "its direction, position or gear" not in out  # the MJCF is not blamed
