"""The free-flyer through the harness: its episodes against a plain mj_step loop written in
the test folder (tests/freeflyer_loop.py), its metrics against the plan's own arrays and hand
formulas, its residuals against a variant MJCF that is not its model, and the commands (run,
compare, list, show) with their recordings and their one-line errors. Episodes are cut to a
few seconds (steps=...) but for the issue's one claim on the whole manoeuvre."""

import json
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rrc

from harness import scenarios
from harness.cli import main
from harness.experiment import run_scenario
from harness.metrics import report
from tests.freeflyer_loop import fly

MODELS = Path(__file__).resolve().parent.parent / "models"


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def short(name, steps=20, *more):
    return scenarios.with_overrides(scenarios.get(name), [f"steps={steps}", *more])


@pytest.fixture(scope="module")
def open_loop():
    return run_scenario(short("ff-open-loop"), seed=0)


def test_the_harness_flies_the_plan_as_a_plain_mj_step_loop_does(open_loop):
    from controllers.freeflyer.scvx import OpenLoopPlan

    states, controls, _ = fly(OpenLoopPlan(open_loop.plan), open_loop.scenario.task,
                              intervals=20)
    # The same arithmetic on the same inputs (ctrl set, mj_step 100 times an interval): equal
    # to the bit, so the plant adds and loses nothing on the way.
    assert np.array_equal(open_loop.episode.states, states)
    assert np.array_equal(open_loop.episode.controls, controls)


def test_fuel_and_heading_error_are_the_plans_and_the_final_states(open_loop):
    data = report(open_loop)
    plan = open_loop.plan
    # 2 s of the plan: its first 4 intervals of 0.5 s, each thrust held throughout. Summing
    # 2 000 rows of 8 instead of 4 rounds differently: ~1e-13 relative, 1e-11 is slack.
    assert data["fuel"] == pytest.approx(plan.controls[:4].sum() * 0.5, rel=1e-11)
    final, goal = np.array(data["final_state"]), open_loop.scenario.task.x_goal
    by_hand = np.degrees(abs((final[2] - goal[2] + np.pi) % (2 * np.pi) - np.pi))
    assert data["final_heading_error"] == pytest.approx(by_hand, rel=1e-12)
    assert data["final_position_error"] == pytest.approx(np.hypot(*final[:2]), rel=1e-12)
    assert data["bound_violation_steps"] == 0 and data["robot"] == "freeflyer"


def test_the_residuals_say_the_shipped_mjcf_is_the_model_and_a_turned_thruster_is_not(
        open_loop, tmp_path):
    # One RK4 step over a 0.1 s hold against 100 of 1 ms: RK4's local error, ~h^5 times the
    # fifth derivative of the flow (rates <= 0.05 rad/s, thrust accelerations <= 0.2 m/s^2
    # here): ~1e-9 (controllers/freeflyer/dynamics.py); 1e-8 is that with a decade to spare.
    assert np.abs(open_loop.episode.model_residual).max() < 1e-8
    assert report(open_loop)["conformance"]["conforming"] is True
    text = (MODELS / "freeflyer.xml").read_text().replace(
        '<site name="t0" pos="-0.12 0.12 0" zaxis="1 0 0"',
        '<site name="t0" pos="-0.12 0.12 0" zaxis="0.985 0.174 0"')  # turned by 10 degrees
    assert "0.985 0.174" in text
    variant = tmp_path / "turned.xml"
    variant.write_text(text)
    turned = run_scenario(short("ff-open-loop", 20, f"sim.model={variant}"), seed=0)
    found = report(turned)["conformance"]
    assert found["conforming"] is False and found["residual_max"] > 1e3 * found["bound"]


def test_the_mpc_ends_within_2_cm_and_1_degree_of_the_goal_pose():
    # The figure, on the whole 20 s manoeuvre on MuJoCo.
    data = report(run_scenario(scenarios.get("ff-nominal"), seed=0))
    assert data["plan"]["status"] == "converged"
    assert data["final_position_error"] < 0.02 and data["final_heading_error"] < 1.0
    assert data["solver_failures"] == 0 and data["bound_violation_steps"] == 0


def cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_run_prints_the_freeflyers_figures_and_records_its_thrusts(capsys, tmp_path):
    code, out, err = cli(capsys, "run", "ff-wind", "--set", "steps=10", "--json", "run.json",
                         "--record", "run.rrd")
    assert code == 0, err
    for line in ("final position error", "final heading error", "fuel", "model residual",
                 "conformance"):
        assert line in out
    data = json.loads(Path("run.json").read_text())
    assert data["steps"] == 10 and data["fuel"] > 0 and data["final_heading_error"] >= 0
    store = rrc.RrdReader("run.rrd").store()
    entities = {chunk.entity_path for chunk in store.stream().to_chunks()}
    for entity in ("/world/body", "/world/thrust", "/world/horizon", "/world/plan",
                   "/control/thrust", "/error/heading", "/fuel/spent"):
        assert entity in entities


def test_compare_puts_the_mpc_beside_the_pd_baseline(capsys):
    code, out, err = cli(capsys, "compare", "ff-wind", "ff-pd-wind", "--set", "steps=10",
                         "--no-record")
    assert code == 0, err
    assert "final heading error [deg]" in out and "fuel [N s]" in out and "pd" in out


@pytest.mark.parametrize("argv, message", [
    (("run", "ff-wind", "--set", "task.a_max=3"), "unknown key 'task.a_max' for robot"),
    (("run", "ff-wind", "--controller", "tvlqr"), "does not fit robot freeflyer"),
    (("run", "mpc-wind", "--controller", "pd"), "got 'pd'"),
    (("compare", "ff-wind", "mpc-wind"), "one robot"),
    (("campaign", "ff-wind", "mpc-wind", "--seeds", "2"), "different robots"),
    (("run", "ff-wind", "--twin"), "does not have yet"),
    (("run", "ff-wind", "--set", "task.duration=15"), "intervals must divide"),
    (("run", "ff-wind", "--set", "mpc.position_weight=-1000"), "position_weight must be a "
     "finite number >= 0, got -1000.0"),
    (("run", "ff-wind", "--set", "mpc.fuel_weight=-1"), "fuel_weight must be"),
    (("run", "ff-wind", "--set", "mpc.horizon=0"), "horizon must be an integer >= 1, got 0"),
    # Longer than the control interval: it said "timing.delay_steps=0 is not shorter than the
    # episode (0 physics steps)", naming neither key (the point mass's too).
    (("run", "ff-wind", "--set", "sim.timestep=0.3"), "sim.timestep=0.3 is longer than the "
     "control interval task.dt=0.1"),
    (("run", "mpc-wind", "--set", "sim.timestep=0.2"), "sim.timestep=0.2 is longer"),
    # falsify and estimate search it (tests/test_search_robot.py) by finite differences, on
    # the metrics its runs report.
    (("falsify", "ff-wind", "--fails", "final_position_error > 0.05", "--gradient", "model"),
     "robot freeflyer has neither; use --gradient fd"),
    (("estimate", "ff-wind", "--fails", "realised_cost > 5", "--method", "mc",
      "--budget", "10"), "realised_cost is the point mass's"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, message):
    code, out, err = cli(capsys, *argv, *(() if argv[0] in ("campaign", "estimate") else
                                          ("--no-record",)))
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_list_shows_the_robot_and_show_describes_it(capsys):
    code, out, _ = cli(capsys, "list")
    row = next(line for line in out.splitlines() if line.startswith("ff-nominal"))
    assert code == 0 and row.split()[1] == "freeflyer"
    assert next(line for line in out.splitlines()
                if line.startswith("mpc-wind")).split()[1] == "point-mass"
    code, out, _ = cli(capsys, "show", "ff-wind")
    config = json.loads(out[:out.index("# settable")])
    assert config["robot"] == "freeflyer" and "# robot freeflyer" in out
    assert "0 <= u_i <= task.robot.f_max = 1.5" in out


def test_the_recording_draws_the_body_and_its_thrusters_where_physics_has_them(tmp_path):
    import mujoco

    from harness.record import write_recording
    from tests.test_record import column, read

    run = run_scenario(short("ff-wind", 10), seed=1)
    path = tmp_path / "ff.rrd"
    write_recording(path, [run])
    batches, _ = read(path)
    model = mujoco.MjModel.from_xml_path(str(MODELS / "freeflyer.xml"))
    half = model.geom_size[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "hull"), 0]
    k = 7  # a call where the body has turned and thrusters fire
    x, u = run.episode.states[k], run.episode.controls[k]
    c, s = np.cos(x[2]), np.sin(x[2])
    R = np.array([[c, -s], [s, c]])
    corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half],
                        [-half, -half]])
    strips = column(batches["/world/body"], "LineStrips2D:strips")
    # Rerun stores float32: 6e-8 relative of ~1 m, so 1e-6 is rounding.
    np.testing.assert_allclose(np.array(strips[k][0]), x[:2] + corners @ R.T, atol=1e-6)
    # Each thruster at its site as MuJoCo places it, its plume against its thrust axis (the
    # site's z axis in the world, from MuJoCo's own kinematics at this state).
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = x[:3], x[3:]
    mujoco.mj_forward(model, data)
    origins = np.array(column(batches["/world/thrust"], "Arrows2D:origins")[k])
    vectors = np.array(column(batches["/world/thrust"], "Arrows2D:vectors")[k])
    sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"t{i}") for i in range(8)]
    axes = np.array([data.site_xmat[i].reshape(3, 3)[:2, 2] for i in sites])
    np.testing.assert_allclose(origins, data.site_xpos[sites, :2], atol=1e-6)
    from harness.record_robot import THRUST_ARROW

    np.testing.assert_allclose(vectors, -THRUST_ARROW * u[:, None] * axes, atol=1e-6)
    assert u.max() > 0.1  # some thruster fires, so the arrows are checked, not zeros
    horizon = column(batches["/world/horizon"], "LineStrips2D:strips")
    assert len(horizon) == len(run.episode.times)
    np.testing.assert_allclose(np.array(horizon[k][0]),
                               run.episode.predictions[k].states[:, :2], atol=1e-6)


def test_a_point_mass_weather_file_is_refused_by_robot_not_by_key(capsys, tmp_path):
    """A weather file made for the point mass names the robot it was made for: key by key
    (steps, then a 4 x 4 wind covariance no free-flyer can take) it sent the user to --set
    values that could never fit."""
    from harness.disturbance import layout, write_weather

    made_for = scenarios.get("lqr-wind")
    shape = layout(made_for)
    path = write_weather(tmp_path / "w.npz", made_for,
                         shape.unflatten(np.zeros(shape.size)), source="test")
    code = main(["run", "ff-wind", "--no-record", "--weather", str(path)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "made for robot 'point-mass', ff-wind flies robot 'freeflyer'" in err
