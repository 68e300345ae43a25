"""STL requirements on robots other than the point mass: their signals come from the robot's
definition (harness.requirements.episode.robot_signals), and each robustness is held here to
the same margin computed independently with numpy from the run's own arrays (the states and
thrusts MuJoCo flew, the wind the runner drew) and the free-flyer's own figures (its task's
mass and f_max, not the MJCF the harness reads).

The free-flyer's run is ff-open-loop-wind, seed 4: the plan flown open loop drifts in the wind
and turns past the goal heading by more than pi (its raw heading error reaches 3.51 rad), so
a heading signal that is not wrapped shows."""

from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np
import pytest
from test_own_robot import _install  # the example installed as a package

from harness import metrics, robots, scenarios
from harness.cli import main
from harness.experiment import run_scenario
from harness.requirements import RequirementError, compile_all, shipped
from harness.requirements.episode import robot_signals
from harness.robot_metrics import BOX_ATOL

SEED = 4
H = 1e-3  # s: the free-flyer's physics step (sim.timestep)
REQUIRES = [
    "theta_cap=always (theta <= 2)",
    "near=eventually (dist <= 0.5)",
    "turned=always (heading_error <= 3)",
    "slow=always (speed <= 10)",
    "spent=eventually[20,20] (fuel >= 0)",
    "spent_half=eventually[10,10] (fuel >= 0)",
    "x_at_10=eventually[10,10] (x >= -100)",
    "t2_at_5=eventually[5,5] (t2 >= -100)",
    "gust_at_5=eventually[5,5] (wind_Fx >= -100)",
    "gust_before_5=eventually[4.999,4.999] (wind_Fx >= -100)",
    "torque_at_5=eventually[5,5] (wind_torque >= -100)",
    "bound", "bound_low", "arrives",
]


@pytest.fixture(scope="module")
def flown():
    scenario = scenarios.resolve("ff-open-loop-wind", [], requires=REQUIRES)
    run = run_scenario(scenario, seed=SEED)
    return run, metrics.report(run, config=False)


def _rho(data, name):
    return data["requirements"][name]["robustness"]


def _wrapped(angle):
    return np.angle(np.exp(1j * angle))  # to (-pi, pi], another way than the harness's


def test_state_signals_are_the_physics_states(flown):
    run, data = flown
    states, goal = run.episode.physics_states, run.scenario.task.x_goal
    assert len(states) == 20001
    assert _rho(data, "theta_cap") == pytest.approx(2 - states[:, 2].max(), abs=1e-12)
    dist = np.hypot(states[:, 0] - goal[0], states[:, 1] - goal[1])
    assert _rho(data, "near") == pytest.approx(0.5 - dist.min(), abs=1e-12)
    assert _rho(data, "slow") == pytest.approx(10 - np.hypot(states[:, 3], states[:, 4]).max(),
                                               abs=1e-12)
    # Sample 10 000 is the state at t = 10 s, after 10 000 physics steps.
    assert _rho(data, "x_at_10") == pytest.approx(states[10000, 0] + 100, abs=1e-12)
    assert _rho(data, "x_at_10") != pytest.approx(states[9999, 0] + 100, abs=1e-9)


def test_the_heading_error_is_wrapped(flown):
    run, data = flown
    theta, goal = run.episode.physics_states[:, 2], run.scenario.task.x_goal[2]
    assert np.abs(theta - goal).max() > np.pi + 0.3  # it turned past the goal by more than pi
    expected = 3 - np.abs(_wrapped(theta - goal)).max()
    assert _rho(data, "turned") == pytest.approx(expected, abs=1e-9)
    assert _rho(data, "turned") > 3 - np.pi - 1e-9  # never more than pi away


def test_a_robot_whose_goal_error_does_not_wrap_still_gets_a_wrapped_heading(flown):
    run, _ = flown
    raw = dataclasses.replace(robots.FREEFLYER, goal_error=lambda x, goal: x - goal)
    values = robot_signals(run.episode, run.scenario, raw)
    theta, goal = run.episode.physics_states[:, 2], run.scenario.task.x_goal[2]
    np.testing.assert_allclose(values["heading_error"], np.abs(_wrapped(theta - goal)),
                               atol=1e-12)


def test_fuel_is_the_impulse_spent_before_each_sample(flown):
    run, data = flown
    thrusts = run.episode.physics_controls
    # The run's own fuel at the end, and half of it by hand at t = 10 s (steps 0 .. 9 999).
    assert _rho(data, "spent") == pytest.approx(data["fuel"], rel=1e-12)
    assert _rho(data, "spent_half") == pytest.approx(np.abs(thrusts[:10000]).sum() * H,
                                                     rel=1e-12)
    assert 0 < _rho(data, "spent_half") < _rho(data, "spent")


def test_thrusts_are_the_actuators_held_over_each_step(flown):
    run, data = flown
    thrusts = run.episode.physics_controls
    # At t = 5 s the thrust of step 5 000, where the plan switches t2 from 0.048 N to ~0.
    assert _rho(data, "t2_at_5") == pytest.approx(thrusts[5000, 2] + 100, abs=1e-12)
    assert abs(thrusts[5000, 2] - thrusts[4999, 2]) > 0.04
    f_max = run.scenario.task.robot.f_max
    assert _rho(data, "bound") == pytest.approx(f_max + BOX_ATOL - thrusts.max(), abs=1e-15)
    assert _rho(data, "bound_low") == pytest.approx(thrusts.min() + BOX_ATOL, abs=1e-15)
    assert data["requirements"]["bound"]["formula"] == "always (u_max <= u_high + 1e-09)"


def test_the_wind_is_the_kick_held_over_its_interval_plus_the_gust(flown):
    run, data = flown
    weather = run.episode.weather
    assert weather.gust is not None
    mass = run.scenario.task.robot.mass  # 15 kg: the robot's figures, not the MJCF's
    # t = 5 s: step 5 000, the first of control interval 50 (100 steps of 1 ms each); the
    # step before it is the last of interval 49, whose kick differs.
    force = weather.kicks[50, 0] + mass * weather.gust[5000, 0]
    assert _rho(data, "gust_at_5") == pytest.approx(force + 100, abs=1e-12)
    before = weather.kicks[49, 0] + mass * weather.gust[4999, 0]
    assert _rho(data, "gust_before_5") == pytest.approx(before + 100, abs=1e-12)
    assert abs(weather.kicks[50, 0] - weather.kicks[49, 0]) > 0.01
    assert _rho(data, "torque_at_5") == pytest.approx(weather.kicks[50, 2] + 100, abs=1e-12)


def test_arrives_is_the_last_second_and_its_radius(flown):
    run, data = flown
    states, goal = run.episode.physics_states, run.scenario.task.x_goal
    dist = np.hypot(states[:, 0] - goal[0], states[:, 1] - goal[1])
    assert data["requirements"]["arrives"]["formula"] == "always[19,20] (dist <= 0.05)"
    assert _rho(data, "arrives") == pytest.approx(0.05 - dist[19000:].max(), abs=1e-12)
    assert not data["requirements"]["arrives"]["satisfied"]  # open loop drifted 1.35 m


def test_the_point_mass_keeps_its_shipped_requirements():
    assert shipped(scenarios.get("mpc-wind")) == {
        "bound": "always (unorm <= 1.0000001 * a_max)",
        "arrives": "always[4.1,5.1] (dist <= 0.5)", "wall": "always (py >= -1)"}
    assert set(shipped(scenarios.get("ff-nominal"))) == {"bound", "bound_low", "arrives"}


def _one_line_error(argv, capsys) -> str:
    assert main([*argv, "--no-record"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


def test_an_unknown_signal_names_the_robots_signals(capsys):
    err = _one_line_error(["run", "ff-nominal", "--require", "x=always (px <= 1)"], capsys)
    assert "unknown signal 'px'" in err
    assert ("robot freeflyer's signals: t, x, y, theta, vx, vy, omega, t0, t1, t2, t3, t4, t5, "
            "t6, t7, dist, heading_error, speed, fuel, u_max, u_min, u_high, u_low, wind_Fx, "
            "wind_Fy, wind_torque") in err
    err = _one_line_error(["run", "ff-nominal", "--require", "wall"], capsys)
    assert "shipped requirements: bound, bound_low, arrives" in err
    # The point mass's message is what it was.
    err = _one_line_error(["run", "mpc-wind", "--require", "x=always (theta <= 1)"], capsys)
    assert "unknown signal 'theta'" in err and "; signals: t, px, py, vx, vy, dist" in err


@pytest.fixture
def installed(tmp_path, monkeypatch):
    _install(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(robots, "_plugins", None)
    yield tmp_path
    sys.modules.pop("thrusterbot", None)


def test_a_robot_of_another_package_takes_requirements_through_run(installed, tmp_path,
                                                                   capsys):
    out = tmp_path / "run.json"
    assert main(["run", "thrusterbot-wind", "--no-record", "--json", str(out),
                 "--require", "bound", "--require", "arrives",
                 "--require", "ends=eventually[10,10] (dist <= 1)",
                 "--require", "spent=eventually[10,10] (fuel >= 0)",
                 "--require", "east_cap=always (east <= 2)"]) == 0
    data = json.loads(out.read_text())
    found = data["requirements"]
    # Identities with the run's own metrics (its thrusts are clipped to [0, 1] N).
    assert found["bound"]["robustness"] == pytest.approx(1 + BOX_ATOL - data["max_control"],
                                                         abs=1e-15)
    assert found["ends"]["robustness"] == pytest.approx(1 - data["final_position_error"],
                                                        abs=1e-12)
    assert found["spent"]["robustness"] == pytest.approx(data["fuel"], rel=1e-12)
    # (run --json writes an interval [9,10] inside a string as [9, 10]: json_text's number rows)
    assert found["arrives"]["formula"].replace(", ", ",") == "always[9,10] (dist <= 0.1)"
    assert found["arrives"]["robustness"] <= 0.1 - data["final_position_error"] + 1e-15
    assert found["east_cap"]["robustness"] >= 1.0  # no thrust above its 1 N
    text = capsys.readouterr().out
    assert "requirement arrives" in text and "requirement east_cap" in text
    err = _one_line_error(["run", "thrusterbot-wind", "--require", "x=always (theta <= 1)"],
                          capsys)
    assert ("robot thrusterbot's signals: t, x, y, vx, vy, east, west, north, south, dist, "
            "speed, fuel, u_max, u_min, u_high, u_low, wind_Fx, wind_Fy") in err


def test_compile_all_reads_the_scenarios_robot():
    scenario = scenarios.resolve("ff-nominal", ["steps=10"],
                                 requires=["up=always (abs(omega) <= 1)"])
    (compiled,) = compile_all(scenario)
    assert compiled.lookahead == 0 and compiled.warning is None
    # A min over margins in rad and N: the units come from the robot's channels.
    with_units = scenarios.resolve("ff-nominal", ["steps=10"],
                                   requires=["mix=always ((theta <= 1) and (t0 <= 1))"])
    assert "N, rad" in compile_all(with_units)[0].warning
    with pytest.raises(RequirementError, match="beyond the episode's 1 s"):
        scenarios.resolve("ff-nominal", ["steps=10"], requires=["late=eventually[2,2] (x <= 1)"])


def test_a_campaign_has_a_column_per_requirement_and_their_rates(tmp_path):
    from harness.campaign import run_campaign
    from harness.scenarios import configurations

    requires = ["bound", "arrives", "up=always (heading_error <= 1)"]
    configs = configurations(["ff-wind"], overrides=["steps=10"], requires=requires)
    result = run_campaign(configs, range(2), directory=tmp_path / "c", workers=1)
    rows = result.rows.to_pylist()
    run = run_scenario(scenarios.resolve("ff-wind", ["steps=10"], requires=requires), seed=1)
    again = metrics.report(run, config=False)["requirements"]
    (row,) = [r for r in rows if r["seed"] == 1]
    for name in ("bound", "arrives", "up"):
        assert row[f"req_{name}"] == again[name]["robustness"]
    found = result.summary["configs"][0]["requirements"]
    assert set(found) == {"bound", "arrives", "up"}
    assert found["bound"]["satisfied"]["value"] == 1.0  # both seeds in the box


SUITE = """
[defaults]
first_seed = 0

[[requirement]]
name = "upright"
formula = "always (heading_error <= 2)"
description = "never more than 2 rad off its heading in the first second"

[[requirement]]
name = "spare"
formula = "always (omega <= 10)"

[[check]]
name = "stays upright"
scenario = "ff-wind"
overrides = ["steps=10"]
metric = "requirement:upright"
statistic = "rate"
comparator = ">="
threshold = 0.5
seeds = 30

[[check]]
name = "thrusts under f_max"
scenario = "ff-wind"
overrides = ["steps=10"]
metric = "requirement:bound"
statistic = "median"
comparator = ">="
threshold = 0
seeds = 30
"""


def test_a_suite_judges_robot_requirements(tmp_path):
    from harness.validate import PASS, load_suite, validate

    path = tmp_path / "suite.toml"
    path.write_text(SUITE)
    suite = load_suite(path)  # `spare` is used by no check: checked on the free-flyer's
    report = validate(suite, workers=1, fixed=True, directory=tmp_path / "c")
    assert {v.check.name: v.status for v in report.verdicts} == {
        "stays upright": PASS, "thrusts under f_max": PASS}


def test_a_suite_requirement_with_an_unknown_signal_names_the_robots(tmp_path):
    from harness.validate import load_suite
    from harness.validate.suite import SuiteError

    path = tmp_path / "suite.toml"
    path.write_text(SUITE.replace("omega <= 10", "py <= 10"))
    with pytest.raises(SuiteError, match="requirement 'spare': field 'formula': unknown signal "
                                         "'py'.*robot freeflyer's signals: t, x, y, theta"):
        load_suite(path)
    path.write_text(SUITE.replace("heading_error <= 2", "unorm <= 2"))
    with pytest.raises(SuiteError, match="unknown signal 'unorm'.*on scenario 'ff-wind'"):
        load_suite(path)
    path.write_text(SUITE.replace('name = "spare"', 'name = "bound_low"'))
    with pytest.raises(SuiteError, match="'bound_low' is a shipped requirement's"):
        load_suite(path)


def test_the_recording_draws_a_robots_requirements(flown, tmp_path):
    """The robot's recording has the requirements panel: the robustness trace the evaluator
    computes from the run's signals, and a wall on its position state `x` in the 2-D view."""
    from test_record import column, read

    from harness.record import write_recording
    from harness.requirements import evaluate, run_signals

    run, _ = flown
    walled = dataclasses.replace(run, scenario=scenarios.with_requirements(
        run.scenario, ["left=always (x >= -1.2)"]))
    path = write_recording(tmp_path / "ff.rrd", [walled])
    entities = read(path)[0]
    logged = np.concatenate(column(entities["/requirements/theta_cap/robustness"],
                                   "Scalars:scalars"))
    (theta_cap,) = [c for c in compile_all(walled.scenario) if c.name == "theta_cap"]
    expected = evaluate(theta_cap, run_signals(walled))
    np.testing.assert_allclose(logged, expected, atol=1e-12)
    (static,) = [c.to_record_batch() for c in entities["/world/requirements/left/0"]
                 if not c.timeline_names]
    wall = np.asarray(static.column("LineStrips2D:strips").to_pylist()[0][0])
    np.testing.assert_allclose(wall[:, 0], -1.2, rtol=1e-7)  # at x = -1.2 (float32), along y
    assert "/world/requirements/arrives/0" in entities  # its 5 cm ball


def test_a_norm_ball_robot_has_its_norm_and_radius(flown):
    """A robot of another package may bound its controls by a norm ball: its signals are the
    norm and the radius in place of a box's limits, and its `bound` is the point mass's."""
    from harness.requirements.episode import _robot_shipped, robot_signal_units
    from harness.robots import NormBall

    run, _ = flown
    ball = dataclasses.replace(robots.FREEFLYER, control_set=NormBall("dt"))
    names = [name for name, _ in robot_signal_units(ball)]
    assert "unorm" in names and "u_radius" in names and "u_high" not in names
    values = robot_signals(run.episode, run.scenario, ball)
    thrusts = run.episode.physics_controls
    np.testing.assert_allclose(values["unorm"][:-1], np.linalg.norm(thrusts, axis=1),
                               rtol=1e-15)
    assert np.all(values["u_radius"] == run.scenario.task.dt)
    assert _robot_shipped(ball, 19.0, 20.0)["bound"] == "always (unorm <= 1.0000001 * u_radius)"
