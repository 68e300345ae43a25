import mujoco
import numpy as np
import pytest

from harness.cli import main
from harness.conformance import DEFAULT_TOLERANCE, check_model, linearise_interval
from harness.plants.mujoco import MujocoPlant
from harness.scenarios import MODELS_DIR


def plant(name="point_mass.xml", integrator="rk4", timestep=0.001):
    return MujocoPlant(MODELS_DIR / name, dt=0.1, timestep=timestep, integrator=integrator)


def test_point_mass_is_the_planning_model(task):
    result = check_model(plant(), task)
    assert result.passed and not result.findings
    assert len(result.points) >= 4
    assert any(np.linalg.norm(p.u) == pytest.approx(task.a_max) for p in result.points)
    assert result.error < DEFAULT_TOLERANCE / 100


def test_damping_fails_and_matches_the_damped_zoh(task):
    result = check_model(plant("point_mass_damped.xml"), task)
    assert not result.passed
    assert "joint 'x' has damping=0.5" in result.findings
    # With damping b = 0.5 (mass 1) velocity decays as exp(-b dt) over an interval.
    np.testing.assert_allclose(result.points[0].A_plant[2, 2], np.exp(-0.5 * 0.1), atol=1e-8)


def test_euler_fails_by_its_first_order_error(task):
    result = check_model(plant(integrator="euler"), task)
    assert not result.passed and not result.findings
    # Semi-implicit Euler under a held acceleration puts B's position row at (h dt / 2) off.
    assert result.points[0].B_error == pytest.approx(0.001 * 0.1 / 2, rel=1e-5)


DEFAULT_AXIS_UNDER_GRAVITY = """<mujoco><worldbody><body><joint name="x" type="slide"/>
<joint name="y" type="slide" axis="0 1 0"/><geom size=".1" mass="1"/></body></worldbody>
<actuator><motor name="ax" joint="x"/><motor name="ay" joint="y"/></actuator></mujoco>"""


def test_a_constant_drift_fails_in_the_affine_part(task, tmp_path):
    """The issue's counter-example: a slide joint's axis defaults to z, along default gravity.
    Its Jacobians are the double integrator's exactly (gravity is constant), so only the
    state reached tells: -g dt = -0.981 m/s per interval on vx, named with the joint axis."""
    path = tmp_path / "z_axis.xml"
    path.write_text(DEFAULT_AXIS_UNDER_GRAVITY)
    p = MujocoPlant(path, dt=0.1, timestep=0.001)
    result = check_model(p, task)
    assert not result.passed
    point = result.points[0]
    assert max(point.A_error, point.B_error) < DEFAULT_TOLERANCE  # the derivatives are blind
    assert point.next_plant[2] - point.next_model[2] == pytest.approx(-9.81 * 0.1, rel=1e-9)
    assert any("joint 'x' slides along [0.0, 0.0, 1.0]" in f for f in result.findings)
    assert any("gravity" in f and "'x'" in f for f in result.findings)


@pytest.mark.parametrize("attribute, finding", [
    ('ctrllimited="true" ctrlrange="-1 1"', "ctrlrange"),
    ('forcelimited="true" forcerange="-1 1"', "forcerange")])
def test_actuator_limits_are_named_though_no_point_reaches_them(task, tmp_path, attribute,
                                                                 finding):
    text = (MODELS_DIR / "point_mass.xml").read_text().replace(
        'ctrllimited="false" forcelimited="false"', attribute, 1)
    path = tmp_path / "limited.xml"
    path.write_text(text)
    result = check_model(MujocoPlant(path, dt=0.1, timestep=0.001), task,
                         points=[(task.x_start, np.zeros(2))])
    assert result.error < DEFAULT_TOLERANCE  # at rest with zero control nothing shows...
    assert not result.passed  # ...but the limit is there
    assert any(finding in f and "'ax'" in f for f in result.findings)


def test_a_joint_range_is_named(task, tmp_path):
    text = (MODELS_DIR / "point_mass.xml").read_text().replace(
        'type="slide" axis="1 0 0" limited="false"',
        'type="slide" axis="1 0 0" limited="true" range="-10 10"')
    path = tmp_path / "walls.xml"
    path.write_text(text)
    result = check_model(MujocoPlant(path, dt=0.1, timestep=0.001), task)
    assert not result.passed
    assert any("joint 'x' has a range [-10.0, 10.0]" in f for f in result.findings)


def test_drag_fails_where_it_is_used_naming_the_entries(task):
    """Air through the fluid model: velocity-dependent, so it shows in the affine part and in
    A's velocity columns, by the amounts the inertia-box law gives (see test_physics)."""
    p = MujocoPlant(MODELS_DIR / "point_mass_air.xml", dt=0.1, timestep=0.001,
                    density=1.204, viscosity=1.81e-5)
    result = check_model(p, task, points=[(np.array([0, 0, 1.0, 0]), np.zeros(2))])
    assert not result.passed
    assert any("fluid forces" in f for f in result.findings)
    named = result.points[0].departures(DEFAULT_TOLERANCE)
    assert any(entry.startswith("A[2,2]") for entry in named)
    # Quadratic drag at 1 m/s: d(vx)/d(vx) over dt is about 1 - rho s^2 |v| dt / m = 0.978.
    assert result.points[0].A_plant[2, 2] == pytest.approx(1 - 1.204 * 0.36 * 0.1, abs=2e-3)


def test_lag_fails_for_its_states(task):
    p = MujocoPlant(MODELS_DIR / "point_mass.xml", dt=0.1, timestep=0.001, actuator_tau=0.05)
    result = check_model(p, task)
    assert not result.passed
    assert any("2 activation states" in f for f in result.findings)


@pytest.mark.parametrize("tolerance", [-1.0, 0.0, float("nan"), float("inf")])
def test_a_meaningless_tolerance_is_refused(task, tolerance):
    with pytest.raises(ValueError, match="--tol"):
        check_model(plant(), task, tolerance=tolerance)


@pytest.mark.parametrize("integrator", ["euler", "implicitfast"])
def test_interval_derivatives_agree_with_mujocos_transition_fd(task, integrator):
    """Our whole-interval differences against mjd_transitionFD composed over the steps (MuJoCo
    only offers it for these integrators, not RK4)."""
    p = plant(integrator=integrator, timestep=0.01)
    A, B = linearise_interval(p, task.x_start, np.zeros(2))
    model, data = p.model, p.data
    mujoco.mj_resetData(model, data)
    A_step, B_step = np.zeros((4, 4)), np.zeros((4, 2))
    A_fd, B_fd = np.eye(4), np.zeros((4, 2))
    for _ in range(p.steps_per_interval):
        mujoco.mjd_transitionFD(model, data, 1e-6, True, A_step, B_step, None, None)
        A_fd, B_fd = A_step @ A_fd, A_step @ B_fd + B_step
        mujoco.mj_step(model, data)
    # mjd_transitionFD at eps 1e-6 rounds by ~2e-16 / 1e-6 = 2e-10 per step, 10 steps here,
    # ours by less (eps 1e-4); 1e-7 is far above both and far below Euler's h dt / 2 = 5e-4.
    np.testing.assert_allclose(A, A_fd, atol=1e-7)
    np.testing.assert_allclose(B, B_fd, atol=1e-7)


def test_check_model_command_exit_codes(capsys):
    assert main(["check-model"]) == 0
    assert "PASS" in capsys.readouterr().out
    assert main(["check-model", str(MODELS_DIR / "point_mass_damped.xml")]) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out and "A[" in out
    assert main(["check-model", "--state", "[0, 0, 1, -1]", "--control", "[2, 0]"]) == 0
    assert "at x=[0, 0, 1, -1], u=[2, 0]" in capsys.readouterr().out
    assert main(["check-model", "--scenario", "mpc-air"]) == 1
    assert "fluid forces" in capsys.readouterr().out
    assert main(["check-model", "--state", "[1, 2]"]) == 2
    assert "--state expects a JSON list of 4" in capsys.readouterr().err
    assert main(["check-model", "no-such-model.xml"]) == 2
    assert "no such MJCF file" in capsys.readouterr().err
