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
    assert result.passed
    assert max(result.A_error, result.B_error) < DEFAULT_TOLERANCE / 100


def test_damping_fails_and_matches_the_damped_zoh(task):
    result = check_model(plant("point_mass_damped.xml"), task)
    assert not result.passed
    # With damping b = 0.5 (mass 1) velocity decays as exp(-b dt) over an interval.
    np.testing.assert_allclose(result.A_plant[2, 2], np.exp(-0.5 * 0.1), atol=1e-8)


def test_euler_fails_by_its_first_order_error(task):
    result = check_model(plant(integrator="euler"), task)
    assert not result.passed
    assert result.B_error == pytest.approx(0.001 * 0.1 / 2, rel=1e-5)  # h dt / 2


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
    assert main(["check-model", "no-such-model.xml"]) == 2
    assert "no such MJCF file" in capsys.readouterr().err
