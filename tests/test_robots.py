"""Robots as data (harness.robots): each definition against its MJCF as MuJoCo compiles it,
the free-flyer's plant against a plain mj_step loop and hand-derived physics, its weather
against the seed's law drawn by hand, and the point mass unchanged (its config hashes)."""

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from controllers.freeflyer.task import FreeFlyerTask
from harness import robots, scenarios
from harness.disturbance import seed_normals
from harness.plants.mujoco import ModelError
from harness.plants.mujoco_robot import RobotPlant
from harness.wind import weather_from_normals

MODELS = Path(__file__).resolve().parent.parent / "models"
# The free-flyer's figures typed from the testbed's sources (controllers/freeflyer/robot.py
# cites them), not imported: an oracle for the MJCF and the definition alike.
MASS, INERTIA, F_MAX = 15.0, 0.1594, 1.5
# One RK4 step integrates a constant push exactly (the flow is a polynomial of degree 2 in t,
# within RK4's order 4), so 100 steps differ from the closed form by rounding: a few eps of
# the state's scale (~1) a step, 1e-12 leaves two decades.
EXACT = 1e-12


def model_of(robot):
    return mujoco.MjModel.from_xml_path(str(MODELS / robot.model))


@pytest.mark.parametrize("name", robots.names())
def test_every_robot_names_what_its_mjcf_has(name):
    robot = robots.get(name)
    model = model_of(robot)
    # state = qpos then qvel of one joint each: two states per joint, one dof per joint
    assert 2 * len(robot.joints) == robot.state_dim
    for joint in robot.joints:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        assert j >= 0 and int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_SLIDE),
                                                     int(mujoco.mjtJoint.mjJNT_HINGE))
    assert [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) >= 0
            for a in robot.actuators] == [True] * robot.control_dim
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.body) >= 0
    assert name in {s.robot for s in map(scenarios.get, scenarios.names())}


def test_the_freeflyer_box_is_the_mjcf_ctrlrange():
    robot = robots.get("freeflyer")
    model = model_of(robot)
    assert robot.control_set.low == 0.0 and robot.control_set.high(FreeFlyerTask()) == F_MAX
    assert np.array_equal(model.actuator_ctrlrange, [[0.0, F_MAX]] * 8)
    # by hand: 1.7 is 0.2 over the top, -0.1 is 0.1 under the bottom
    excess = robot.control_set.excess(np.array([[0.0] * 8, [1.7] + [0] * 7,
                                                [-0.1] + [1.5] * 7]), FreeFlyerTask())
    assert np.allclose(excess, [0.0, 0.2, 0.1], rtol=0, atol=1e-15)


def test_the_freeflyer_goal_error_wraps_the_heading():
    error = robots.get("freeflyer").goal_error
    goal = np.array([0, 0, np.pi - 0.1, 0, 0, 0])
    # -pi + 0.1 is 0.2 rad past pi - 0.1, not 2 pi - 0.2 short of it
    assert error(np.array([0, 0, -np.pi + 0.1, 0, 0, 0]), goal)[2] == pytest.approx(0.2)
    assert error(np.array([1, 2, goal[2] + 4 * np.pi, 0, 0, 0]), goal) == pytest.approx(
        [1, 2, 0, 0, 0, 0], abs=1e-12)


def plant(model="freeflyer.xml"):
    return RobotPlant(robots.get("freeflyer"), MODELS / model if "/" not in str(model)
                      else model, dt=0.1, timestep=0.001)


def test_a_kick_is_a_world_force_and_torque_held_over_the_interval():
    ff = plant()
    heading = 0.7  # turned: a force in the body frame would show as a rotated push
    ff.reset(np.array([0.3, -0.2, heading, 0, 0, 0]))
    force, torque, dt = np.array([0.3, -0.45]), 0.02, 0.1
    states = ff.advance(np.zeros(8), np.array([*force, torque]), 100)
    a, alpha = force / MASS, torque / INERTIA
    x, theta = states[-1, :2], states[-1, 2]
    assert np.abs(x - ([0.3, -0.2] + a * dt**2 / 2)).max() < EXACT
    assert np.abs(states[-1, 3:5] - a * dt).max() < EXACT
    assert abs(theta - (heading + alpha * dt**2 / 2)) < EXACT
    assert abs(states[-1, 5] - alpha * dt) < EXACT


def test_a_force_gust_pushes_mass_times_gust():
    ff = plant()
    ff.reset(np.zeros(6))
    gust = np.tile([0.01, -0.02], (100, 1))  # m/s^2, constant
    states = ff.advance(np.zeros(8), np.zeros(3), 100, gust=gust)
    assert np.abs(states[-1, 3:5] - gust[0] * 0.1).max() < EXACT


def test_the_plant_refuses_an_mjcf_without_the_robots_names(tmp_path):
    text = (MODELS / "freeflyer.xml").read_text().replace('name="yaw"', 'name="heading"')
    (tmp_path / "renamed.xml").write_text(text)
    with pytest.raises(ModelError, match="no joint named 'yaw'"):
        plant(tmp_path / "renamed.xml")


def test_the_freeflyers_kicks_are_the_seeds_law_on_its_channels():
    # Long enough that the sample covariance estimates the law: with n = 20 000 intervals a
    # variance's relative standard error is sqrt(2 / n) = 1 % and a correlation's 1 / sqrt(n)
    # = 0.7 %; 5 % is five of them.
    scenario = scenarios.with_overrides(scenarios.get("ff-wind"), ["steps=20000"])
    normals = seed_normals(scenario, 5)
    weather = weather_from_normals(scenario.wind, scenario.task.wind_covariance, normals,
                                   timestep=0.001)
    kicks = weather.kicks
    assert kicks.shape == (20000, 3) and weather.gust.shape == (20000 * 100, 2)
    variance = np.array([0.25, 0.25, 0.0004])  # N^2, N^2, (N m)^2, as ff-wind states them
    sample = np.cov(kicks.T)
    assert np.abs(np.diag(sample) / variance - 1).max() < 0.05
    correlation = sample / np.sqrt(np.outer(variance, variance))
    assert np.abs(correlation - np.diag(np.diag(correlation))).max() < 0.05
    # The kicks come from default_rng(seed) as the point mass's always did (its first
    # stream), the gusts from their own child stream.
    assert np.array_equal(normals.kicks,
                          np.random.default_rng(5).standard_normal((20000, 3)))


def test_the_point_mass_configs_keep_their_hashes():
    # Computed on main before robots existed: a point-mass config names no robot, so every
    # campaign row, resume and weather file keyed by these hashes still finds its own.
    assert scenarios.config_hash(scenarios.get("mpc-wind")) == "1f6378dc1c9cc028"
    assert "robot" not in scenarios.get("mpc-wind").to_dict()
    assert scenarios.get("ff-wind").to_dict()["robot"] == "freeflyer"


def test_a_freeflyer_scenario_refuses_what_fits_only_the_point_mass():
    ff = scenarios.get("ff-wind")
    for assignment, message in (("task.a_max=3", "unknown key 'task.a_max' for robot"),
                                ("controller=tvlqr", "does not fit robot freeflyer"),
                                ("sim.plant=analytic", "MuJoCo only"),
                                ("sim.mass=2", "unknown key 'sim.mass' for robot"),
                                ("wind.density=1", "unknown key 'wind.density' for robot"),
                                ("sensor.noise_std=0.01", "unknown key 'sensor.noise_std'")):
        with pytest.raises(ValueError, match=message):
            scenarios.with_overrides(ff, [assignment])
    # ... and not offered: the keys --set lists for the robot are the ones it takes, and
    # show's JSON holds no other.
    from harness.commands.scenarios import _shown

    shown = _shown(ff)
    assert "mass" not in shown["sim"] and "density" not in shown["wind"]
    assert "sensor" not in shown and shown["sim"]["timestep"] == ff.sim.timestep
    keys = scenarios.settable_keys(ff)
    assert not {"sim.mass", "sim.actuator_tau", "sensor.noise_std", "wind.density"} & set(keys)
    assert {"sim.timestep", "wind.gusts", "timing.delay_steps"} <= set(keys)
    # A robot's scenario defined with them (in code, not by --set) is refused by name too.
    for sim, message in ((dataclasses.replace(ff.sim, mass=2.0), "sim.mass=2 is a point-mass"),
                         (dataclasses.replace(ff.sim, actuator_tau=0.05), "actuator_tau")):
        with pytest.raises(ValueError, match=message):
            dataclasses.replace(ff, sim=sim).check()
    with pytest.raises(ValueError, match="measures its state exactly"):
        dataclasses.replace(ff, sensor=dataclasses.replace(ff.sensor, noise_std=0.01)).check()
    with pytest.raises(ValueError, match="pd"):
        dataclasses.replace(scenarios.get("mpc-wind"), controller="pd")


def test_continuous_model_integrates_and_differentiates_a_nonlinear_robot():
    """harness.robots.continuous_model from the free-flyer's f, Jacobians and G alone: its RK4
    step is the free-flyer's own (controllers/freeflyer/dynamics.step, written separately) to
    rounding, and its step Jacobians are those of its step by central differences, at states
    where the heading makes A depend on x (a stage's chain rule dropped would show)."""
    import numpy as np

    from controllers.freeflyer import dynamics
    from controllers.freeflyer.task import FreeFlyerTask
    from harness.robots import continuous_model

    task = FreeFlyerTask()
    model = continuous_model(lambda x, u, t: dynamics.f(x, u, t.robot),
                             lambda x, u, t: dynamics.jacobians(x, u, t.robot),
                             lambda t: dynamics.disturbance_matrix(t.robot))
    rng = np.random.default_rng(1)
    x = rng.normal(size=(4, 6)) * [1, 1, 2, 0.1, 0.1, 0.5]
    u = rng.uniform(0, task.robot.f_max, size=(4, 8))
    w = rng.normal(size=(4, 3)) * [0.5, 0.5, 0.02]
    dt = 0.1
    ours = model.step(x, u, dt, task, substeps=2, disturbance=w)
    theirs = dynamics.step(x, u, dt, task.robot, substeps=2, disturbance=w)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-14)  # same sums, other order
    eps = 1e-6  # central differences: truncation ~eps^2 |f'''| ~1e-12, rounding ~1e-16/eps
    for xi, ui in zip(x, u, strict=True):
        after, A, B = model.step_jacobians(xi, ui, dt, task)
        np.testing.assert_allclose(after, model.step(xi, ui, dt, task), atol=1e-15)
        A_fd = np.column_stack([(model.step(xi + eps * e, ui, dt, task)
                                 - model.step(xi - eps * e, ui, dt, task)) / (2 * eps)
                                for e in np.eye(6)])
        B_fd = np.column_stack([(model.step(xi, ui + eps * e, dt, task)
                                 - model.step(xi, ui - eps * e, dt, task)) / (2 * eps)
                                for e in np.eye(8)])
        np.testing.assert_allclose(A, A_fd, atol=1e-8)
        np.testing.assert_allclose(B, B_fd, atol=1e-8)


def test_a_robots_joints_in_another_order_than_the_mjcfs_give_the_same_physics():
    """RobotPlant reads qpos and qvel as views where the joints' addresses are consecutive
    (the usual MJCF) and by index otherwise: the free-flyer with its joints listed yaw, y, x
    steps the same physics, its states in that order."""
    import dataclasses

    import numpy as np

    from harness.plants.mujoco_robot import RobotPlant
    from harness.robots import FREEFLYER
    from harness.scenarios import MODELS_DIR

    order = [2, 1, 0]  # yaw, y, x
    states = [FREEFLYER.states[i] for i in order + [3 + i for i in order]]
    turned = dataclasses.replace(FREEFLYER, name="turned", joints=("yaw", "y", "x"),
                                 states=tuple(states), position=(2, 1))
    plants = [RobotPlant(r, MODELS_DIR / "freeflyer.xml", dt=0.1, timestep=0.001)
              for r in (FREEFLYER, turned)]
    assert plants[0]._contiguous and not plants[1]._contiguous
    x0 = np.array([-1.0, 0.5, 0.3, 0.1, -0.05, 0.2])
    permute = order + [3 + i for i in order]
    plants[0].reset(x0)
    plants[1].reset(x0[permute])
    gust = np.random.default_rng(0).normal(size=(100, 2)) * 0.01
    u, kick = np.linspace(0, 1.5, 8), np.array([0.2, -0.1, 0.01])
    ours, theirs = (p.advance(u, kick, 100, gust=gust) for p in plants)
    np.testing.assert_array_equal(ours[:, permute], theirs)
