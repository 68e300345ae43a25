"""MuJoCo held to the analytic model: the regression tests of the physics plant."""

import mujoco
import numpy as np
import pytest

from controllers.trajectory import OpenLoop
from harness.plants.analytic import AnalyticPlant
from harness.plants.mujoco import ModelError, MujocoPlant
from harness.runner import run_episode
from harness.scenarios import MODELS_DIR
from harness.wind import GaussianWind

POINT_MASS = MODELS_DIR / "point_mass.xml"
# Double-precision rounding over ~5000 steps of states of size ~4: 5000 x 2.2e-16 x 4 ~ 4e-12;
# 1e-8 is the bound, far above that and far below any modelling difference.
ROUNDING = 1e-8


def twin(task, plan, w, *, integrator="rk4", timestep=0.001):
    mujoco_plant = MujocoPlant(POINT_MASS, dt=task.dt, timestep=timestep, integrator=integrator)
    analytic = AnalyticPlant(dt=task.dt, timestep=timestep)
    return (run_episode(OpenLoop(plan), mujoco_plant, task, w),
            run_episode(OpenLoop(plan), analytic, task, w))


def test_point_mass_is_a_pure_double_integrator():
    model = mujoco.MjModel.from_xml_path(str(POINT_MASS))
    assert (model.nq, model.nv, model.nu) == (2, 2, 2)
    np.testing.assert_array_equal(model.dof_damping, 0)
    np.testing.assert_array_equal(model.dof_armature, 0)
    np.testing.assert_array_equal(model.dof_frictionloss, 0)
    np.testing.assert_array_equal(model.jnt_stiffness, 0)
    np.testing.assert_array_equal(model.jnt_limited, 0)
    np.testing.assert_array_equal(model.actuator_ctrllimited, 0)
    np.testing.assert_array_equal(model.actuator_gear[:, 0], 1)
    np.testing.assert_array_equal(model.opt.gravity, 0)
    assert model.body_subtreemass[0] == 1.0
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.opt.timestep == 0.001


def test_rk4_without_wind_equals_the_analytic_model(task, plan):
    physics, ideal = twin(task, plan, np.zeros((task.K + 1, 4)))
    assert np.abs(physics.states - ideal.states).max() <= ROUNDING
    assert np.abs(physics.physics_states[-1] - task.x_goal).max() <= 1e-6


def test_inside_each_interval_physics_lies_on_the_zoh_curve(task, plan):
    physics, ideal = twin(task, plan, np.zeros((task.K + 1, 4)))
    assert np.abs(physics.physics_states - ideal.physics_states).max() <= ROUNDING


@pytest.mark.parametrize("integrator", ["euler", "implicitfast"])
@pytest.mark.parametrize("timestep", [0.001, 0.0005, 0.00025])
def test_semi_implicit_euler_error_matches_its_closed_form(task, plan, integrator, timestep):
    """Semi-implicit Euler under a constant acceleration a: v_j = v_0 + j h a exactly, and
    p_j = p_0 + j h v_0 + h^2 a j (j + 1) / 2, ahead of the exact p_0 + j h v_0 + a (j h)^2 / 2
    by a h (j h) / 2. Over an interval that is a h dt / 2; velocities stay exact, so the offsets
    add up: p_error(k) = (h dt / 2) sum_{i<k} u_i, first order in h."""
    physics, ideal = twin(task, plan, np.zeros((task.K + 1, 4)), integrator=integrator,
                          timestep=timestep)
    error = physics.interval_states - ideal.interval_states
    expected = timestep * task.dt / 2 * np.cumsum(physics.interval_controls, axis=0)
    np.testing.assert_allclose(error[1:, :2], expected, rtol=0, atol=ROUNDING)
    assert np.abs(error[:, 2:]).max() <= ROUNDING


@pytest.mark.parametrize("integrator", ["euler", "implicitfast"])
def test_halving_the_timestep_halves_the_error(task, plan, integrator):
    w = np.zeros((task.K + 1, 4))
    errors = []
    for timestep in (0.002, 0.001, 0.0005):
        physics, ideal = twin(task, plan, w, integrator=integrator, timestep=timestep)
        errors.append(np.abs(physics.interval_states - ideal.interval_states).max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    np.testing.assert_allclose(ratios, 2.0, atol=0.2)


def test_same_wind_same_velocities_and_the_documented_position_offset(task, plan):
    """The wind force mass * w / dt changes velocity by exactly w per interval but moves the
    body by w dt / 2 within it, where the analytic model adds w at the end; open loop, the
    position offset after k intervals is (dt / 2) sum_{j<k} w_j[v], so |offset| <=
    (dt / 2) sum |w_j[v]|."""
    for seed in range(5):
        w = GaussianWind(task.wind_covariance, seed).draws(task.K + 1)
        physics, ideal = twin(task, plan, w)
        difference = physics.interval_states - ideal.interval_states
        assert np.abs(difference[:, 2:]).max() <= ROUNDING
        offset = task.dt / 2 * np.cumsum(w[:, 2:], axis=0)
        np.testing.assert_allclose(difference[1:, :2], offset, rtol=0, atol=ROUNDING)
        bound = task.dt / 2 * np.cumsum(np.linalg.norm(w[:, 2:], axis=1))
        assert np.all(np.linalg.norm(difference[1:, :2], axis=1) <= bound + ROUNDING)
        # The one-step residual is that same in-interval push, and nothing else.
        np.testing.assert_allclose(physics.model_residual[:, :2], task.dt / 2 * w[:, 2:],
                                   rtol=0, atol=ROUNDING)
        # Zero to the rounding of the runner's bulk prediction (see test_analytic_runner).
        np.testing.assert_allclose(ideal.model_residual, 0, rtol=0, atol=3e-15)


def test_mass_turns_accelerations_into_forces(task, plan, tmp_path):
    """A 2 kg robot driven with mass=2 is the same double integrator as the 1 kg one."""
    heavy = tmp_path / "heavy.xml"
    heavy.write_text(POINT_MASS.read_text().replace('mass="1"', 'mass="2"'))
    plant = MujocoPlant(heavy, dt=task.dt, timestep=0.001, mass=2.0)
    w = GaussianWind(task.wind_covariance, 0).draws(task.K + 1)
    light = MujocoPlant(POINT_MASS, dt=task.dt, timestep=0.001)
    np.testing.assert_allclose(run_episode(OpenLoop(plan), plant, task, w).physics_states,
                               run_episode(OpenLoop(plan), light, task, w).physics_states,
                               atol=ROUNDING)


def test_timestep_must_divide_dt(task):
    with pytest.raises(ValueError, match="integer multiple"):
        MujocoPlant(POINT_MASS, dt=task.dt, timestep=0.0007)


def _write(tmp_path, body, actuators):
    path = tmp_path / "model.xml"
    path.write_text(f"<mujoco><worldbody><body name='robot'>{body}<geom size='0.1' mass='1'/>"
                    f"</body></worldbody><actuator>{actuators}</actuator></mujoco>")
    return path


SLIDES = "<joint name='x' type='slide' axis='1 0 0'/><joint name='y' type='slide' axis='0 1 0'/>"
MOTORS = "<motor name='ax' joint='x'/><motor name='ay' joint='y'/>"


@pytest.mark.parametrize("body, actuators, message", [
    ("<joint name='x' type='slide' axis='1 0 0'/>", "<motor name='ax' joint='x'/>",
     "no joint named 'y'"),
    ("<joint name='x' type='slide' axis='1 0 0'/><joint name='y' type='hinge'/>", MOTORS,
     "joint 'y' is not a slide joint"),
    (SLIDES, "<motor name='ax' joint='x'/>", "no actuator named 'ay'"),
    (SLIDES, "<motor name='ax' joint='x'/><motor name='ay' joint='x'/>",
     "actuator 'ay' does not drive joint 'y'"),
])
def test_a_model_without_what_the_harness_needs_is_named(tmp_path, body, actuators, message):
    path = _write(tmp_path, body, actuators)
    with pytest.raises(ModelError, match=message) as info:
        MujocoPlant(path, dt=0.1, timestep=0.001)
    assert str(path) in str(info.value)


def test_missing_and_invalid_files_are_named(tmp_path):
    with pytest.raises(ModelError, match="no such MJCF file"):
        MujocoPlant(tmp_path / "absent.xml", dt=0.1, timestep=0.001)
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody>")
    with pytest.raises(ModelError, match="broken.xml: invalid MJCF"):
        MujocoPlant(broken, dt=0.1, timestep=0.001)
