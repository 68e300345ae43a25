"""Every path through MujocoPlant.advance does the same physics: the one-step paths (re-planning
every physics step, with and without a force gust), the rollout path, and the step-by-step air
path; mass_scale keeps the fluid model's box; a divergence is found at the step a plain
mj_step loop finds it. Oracles: the ideal plant (force gusts are exact for RK4 on it), a plain
mj_step loop on a model loaded here, the inertia-box formula, ZOHPropagator.propagate."""

import mujoco
import numpy as np
import pytest

from controllers.trajectory import OpenLoop
from harness.plants.analytic import AnalyticPlant, ZOHPropagator
from harness.plants.mujoco import MujocoPlant
from harness.runner import run_episode
from harness.scenarios import MODELS_DIR, WindConfig
from harness.wind import GaussianWind, draw_weather

H = 0.001
RHO, MU, SIDE = 1.204, 1.81e-5, 0.6  # air at 20 degC; point_mass_air.xml's 0.6 m cube
INSTABILITY = [mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
               mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL]


@pytest.fixture
def heavy_model(tmp_path):
    """The point mass at 2 kg: a mass the harness must multiply by, never assume is 1."""
    path = tmp_path / "two_kg.xml"
    path.write_text((MODELS_DIR / "point_mass.xml").read_text().replace('mass="1"', 'mass="2"'))
    return path


@pytest.mark.parametrize("replan_every", [1, 100])
def test_force_gusts_push_with_mass_times_g_on_every_path(task, plan, heavy_model,
                                                         replan_every):
    """On a 2 kg body with sim.mass = 2 the gust force is 2 g, so the motion is the ideal
    plant's (per unit mass) whether the hold is one physics step or a whole interval: RK4 is
    exact on the piecewise-cubic path, so they agree to rounding (1e-9 over 500 steps)."""
    weather = draw_weather(WindConfig(gusts="force", std=(0.8, 0.8), tau=0.05),
                           np.zeros((4, 4)), 4, n_intervals=5, steps_per_interval=100,
                           timestep=H)
    physics = run_episode(OpenLoop(plan), MujocoPlant(heavy_model, dt=task.dt, timestep=H,
                                                      mass=2.0), task, weather,
                          replan_every=replan_every)
    ideal = run_episode(OpenLoop(plan), AnalyticPlant(dt=task.dt, timestep=H), task, weather,
                        replan_every=replan_every)
    np.testing.assert_allclose(physics.physics_states, ideal.physics_states, rtol=0, atol=1e-9)
    assert np.abs(ideal.physics_states[-1, 2:] - physics.physics_states[-1, 2:]).max() < 1e-9
    # The gusts moved it (so the two are not merely at rest together): ~0.1 m/s in 0.5 s.
    no_gust = run_episode(OpenLoop(plan), AnalyticPlant(dt=task.dt, timestep=H), task,
                          np.zeros((5, 4)))
    assert np.abs(ideal.physics_states[-1, 2:] - no_gust.physics_states[-1, 2:]).max() > 0.01


def test_re_planning_every_step_pushes_the_kick_as_the_whole_interval_hold_does(task, plan,
                                                                                heavy_model):
    """The one-step path writes ctrl and the kick's force (mass w / dt) straight into MuJoCo's
    buffers; the interval hold passes them through rollout. The same controls and kicks give
    the same physics to rounding (1e-10), on a 2 kg body so that a dropped mass shows."""
    w = GaussianWind(task.wind_covariance, 6).draws(5)
    runs = [run_episode(OpenLoop(plan), MujocoPlant(heavy_model, dt=task.dt, timestep=H,
                                                    mass=2.0), task, w, replan_every=r)
            for r in (1, 100)]
    np.testing.assert_allclose(runs[0].physics_states, runs[1].physics_states, rtol=0,
                               atol=1e-10)
    # The kicks moved it: velocity changes by w[v] per interval, here ~0.3 m/s.
    assert np.abs(runs[0].physics_states[-1, 2:] - runs[0].physics_states[0, 2:]
                  - task.dt * plan.controls[:5].sum(axis=0)).max() > 0.05


def test_air_velocity_changes_every_physics_step_as_opt_wind(task):
    """A 100-step hold under air that changes every step equals a plain loop that sets
    opt.wind before each mj_step on a model loaded here (the same arithmetic: 1e-12)."""
    air = np.column_stack([2.0 + np.sin(np.arange(100) / 7.0), np.linspace(-1, 1.5, 100)])
    u = np.array([0.5, -0.3])
    x0 = np.array([0.0, 0.0, 0.4, -0.2])
    plant = MujocoPlant(MODELS_DIR / "point_mass_air.xml", dt=task.dt, timestep=H,
                        density=RHO, viscosity=MU)
    plant.reset(x0)
    held = plant.advance(u, np.zeros(4), 100, air=air)
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "point_mass_air.xml"))
    model.opt.density, model.opt.viscosity = RHO, MU
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = x0[:2], x0[2:]
    data.ctrl[:] = u
    expected = []
    for j in range(100):
        model.opt.wind[:2] = air[j]
        mujoco.mj_step(model, data)
        expected.append(np.concatenate([data.qpos, data.qvel]))
    np.testing.assert_allclose(held, expected, rtol=0, atol=1e-12)
    # A held air (air[0] throughout) would be ~1e-3 m/s away: far above the tolerance.
    plant.reset(x0)
    steady = plant.advance(u, np.zeros(4), 100, air=np.tile(air[0], (100, 1)))
    assert np.abs(steady - held).max() > 1e-4


def test_mass_scale_keeps_the_fluid_models_box():
    """Mass and inertia scale together, so the inertia box keeps its 0.6 m sides and the drag
    at rest in air U is 1/2 rho s^2 |U| U + 3 pi mu s U per axis (1e-12), whatever the mass."""
    plant = MujocoPlant(MODELS_DIR / "point_mass_air.xml", dt=0.1, timestep=H, density=RHO,
                        viscosity=MU, mass_scale=2.5)
    plant.reset(np.zeros(4))
    air = np.array([3.0, -1.5])
    plant.model.opt.wind[:2] = air
    mujoco.mj_forward(plant.model, plant.data)
    expected = 0.5 * RHO * SIDE**2 * np.abs(air) * air + 3 * np.pi * MU * SIDE * air
    np.testing.assert_allclose(plant.data.qfrc_fluid[plant.robot.qvel], expected, rtol=1e-12)
    assert plant.model.body_mass[plant.robot.body] == pytest.approx(2.5)


STIFF = (MODELS_DIR / "point_mass.xml").read_text().replace('stiffness="0"', 'stiffness="1e7"')


@pytest.mark.parametrize("replan_every", [1, 100])
def test_a_divergence_is_found_at_the_step_a_plain_mj_step_loop_finds_it(task, tmp_path,
                                                                         replan_every):
    """k = 1e7 N/m under semi-implicit Euler at 1 kHz grows ~8x per step (test_failures): a
    plain loop on a model loaded here steps from x_start until MuJoCo raises an instability
    warning. The episode keeps exactly the states before that step, bit for bit, and says it
    diverged there, whether the hold is one step or the interval (which is replayed)."""
    path = tmp_path / "stiff.xml"
    path.write_text(STIFF)
    model = mujoco.MjModel.from_xml_path(str(path))
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = task.x_start[:2], task.x_start[2:]
    valid = []
    while not any(data.warning[w].number for w in INSTABILITY):
        valid.append(np.concatenate([data.qpos, data.qvel]))
        mujoco.mj_step(model, data)
    valid = np.array(valid)  # valid[0] is x_start; the step after valid[-1] warned
    assert 2 < len(valid) < 100
    plant = MujocoPlant(path, dt=task.dt, timestep=H, integrator="euler")

    class Coast:
        def reset(self, task):
            pass

        def act(self, t, x):
            return np.zeros(2)

    episode = run_episode(Coast(), plant, task, np.zeros((3, 4)), replan_every=replan_every)
    assert episode.divergence is not None
    assert episode.divergence.physics_step == len(valid) - 1
    np.testing.assert_array_equal(episode.physics_states, valid)
    np.testing.assert_array_equal(episode.states[-1], valid[-1])


def test_final_is_the_last_state_of_propagate_with_gusts():
    """final() (one einsum over the impulse responses) against propagate() (the convolution
    of gust_response), with a kick at the interval's end, to rounding (1e-12)."""
    model = ZOHPropagator(H, 0.1)
    rng = np.random.default_rng(3)
    x, u, kick = rng.normal(size=4), rng.normal(size=2), rng.normal(size=4)
    gust = rng.normal(size=(60, 2))
    for ends in (True, False):
        np.testing.assert_allclose(model.final(x, u, kick, 60, ends, gust),
                                   model.propagate(x, u, kick, 60, ends, gust)[-1], rtol=0,
                                   atol=1e-12)
    no_gust = model.final(x, u, kick, 60, True)
    assert np.abs(model.final(x, u, kick, 60, True, gust) - no_gust).max() > 1e-4


def test_a_held_force_written_once_steps_as_the_control_array_does_to_the_bit():
    """A hold with no gust writes its control and kick force into MuJoCo's inputs once and
    rolls out without a control array; the control-array path (which a gust takes) sets the
    same inputs before every step: the same states, bit for bit, hold after hold."""
    rng = np.random.default_rng(7)
    plants = [MujocoPlant(MODELS_DIR / "point_mass.xml", dt=0.1, timestep=H) for _ in range(2)]
    plants[1]._lean = False  # the control-array path
    for plant in plants:
        plant.reset(np.array([0.0, 0.0, 0.5, -0.5]))
    for _ in range(5):
        u, kick = rng.uniform(-1, 1, 2), rng.normal(0.0, 0.3, 4)
        held, arrayed = (plant.advance(u, kick, 100) for plant in plants)
        assert held.tobytes() == arrayed.tobytes()
    assert plants[0].state().tobytes() == plants[1].state().tobytes()
