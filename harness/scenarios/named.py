"""The named scenarios: the seed's figures, and the physics the planner lacks one effect at a
time, at values a ~1 kg free-flyer meets."""

from __future__ import annotations

import numpy as np

from controllers.freeflyer.config import FreeFlyerMPCConfig
from controllers.freeflyer.task import FreeFlyerTask
from controllers.task import Task
from harness.scenarios.configs import (
    Scenario,
    SensorConfig,
    SimConfig,
    TimingConfig,
    WindConfig,
)

_NO_WIND = np.zeros((4, 4))


def _lqr_nominal() -> Scenario:
    return Scenario(
        name="lqr-nominal",
        description="Seed Fig. 1: the trajectory plan executed open loop, no wind",
        task=Task(wind_covariance=_NO_WIND))


def _lqr_wind() -> Scenario:
    return Scenario(
        name="lqr-wind",
        description="Seed Fig. 2: the same plan, open loop, in the seed's wind (it drifts away)")


def _mpc_wind() -> Scenario:
    return Scenario(
        name="mpc-wind",
        description="Seed Fig. 3: receding-horizon MPC (N = 10) in the seed's wind",
        controller="mpc")


def _mpc_nominal() -> Scenario:
    return Scenario(
        name="mpc-nominal",
        description="The seed's MPC without wind",
        task=Task(wind_covariance=_NO_WIND),
        controller="mpc")


def _tvlqr_wind() -> Scenario:
    return Scenario(
        name="tvlqr-wind",
        description="The plan tracked by time-varying LQR feedback in the seed's wind",
        controller="tvlqr")


# The physics the planning model lacks, each on its own, at values a ~1 kg free-flyer meets.
# Kicks stay the seed's where the effect is not itself a wind.

def _mpc_air() -> Scenario:
    # A light breeze (Beaufort 2: 1.6-3.3 m/s) of 2.5 m/s with gusts of 1 m/s (turbulence
    # intensity 40 %, near the ground) over 2 s, on the 0.6 m body of point_mass_air.xml:
    # drag 1/2 rho A v^2 = 1.35 N steady, ~1.1 N per m/s of gust (see that file).
    return Scenario(
        name="mpc-air",
        description="MPC in a 2.5 m/s breeze with gusts, as air through MuJoCo's fluid model "
                    "(drag on the robot's own motion too)",
        task=Task(wind_covariance=_NO_WIND), controller="mpc",
        sim=SimConfig(model="point_mass_air.xml"),
        wind=WindConfig(gusts="air", mean=(2.0, 1.5), std=(1.0, 1.0), tau=2.0))


def _mpc_gusts() -> Scenario:
    # Correlated force: 0.8 m/s^2 (40 % of a_max, so a gust can be rejected) over 1 s.
    return Scenario(
        name="mpc-gusts",
        description="MPC in correlated gusts applied as force (Ornstein-Uhlenbeck, 0.8 m/s^2, "
                    "1 s), no drag",
        task=Task(wind_covariance=_NO_WIND), controller="mpc",
        wind=WindConfig(gusts="force", std=(0.8, 0.8), tau=1.0))


def _mpc_lag() -> Scenario:
    # Propeller or fan thrusters spin up in 30-100 ms (motor and ESC time constant).
    return Scenario(
        name="mpc-lag",
        description="MPC in the seed's wind with thrusters that lag (first order, 50 ms)",
        controller="mpc", sim=SimConfig(actuator_tau=0.05))


def _mpc_delay() -> Scenario:
    # A radio link plus a motor driver: 10-30 ms end to end.
    return Scenario(
        name="mpc-delay",
        description="MPC in the seed's wind with a 20 ms delay between command and actuator",
        controller="mpc", timing=TimingConfig(delay_steps=20))


def _mpc_latency() -> Scenario:
    # An embedded ARM core runs these small dense solves ~20x slower than this x86 core.
    return Scenario(
        name="mpc-latency",
        description="MPC in the seed's wind, each control applied after its own solve time "
                    "x 20 (a slow onboard computer)",
        controller="mpc", timing=TimingConfig(latency="measured", cpu_factor=20.0))


def _mpc_noise() -> Scenario:
    # Onboard visual localisation: ~2 cm in position, ~5 cm/s in velocity.
    return Scenario(
        name="mpc-noise",
        description="MPC in the seed's wind measuring its state with noise (2 cm, 5 cm/s)",
        controller="mpc", sensor=SensorConfig(noise_std=(0.02, 0.02, 0.05, 0.05)))


def _mpc_heavy() -> Scenario:
    # An unmodelled 300 g payload on the 1 kg robot.
    return Scenario(
        name="mpc-heavy",
        description="MPC in the seed's wind on a robot 30 % heavier than it plans for",
        controller="mpc", sim=SimConfig(mass_scale=1.3))


# The free-flyer (harness.robots.freeflyer): the manoeuvre, (-1, 0.5, 0) to (0, 0, pi/2)
# in 20 s, planned by SCvx. Its wind is the seed's law on its own channels: white kicks, one a
# control interval, held as a world force and torque (task.wind_covariance, N^2 and (N m)^2),
# and the correlated force gusts of mpc-gusts (wind.std in m/s^2, times the 15 kg). Sized to
# what its thrusters can answer: 0.5 N of kick per axis is a sixth of the 3 N two thrusters
# give along a body axis, 0.02 N m a thirtieth of the 0.72 N m four give about yaw, and the
# 0.01 m/s^2 gusts (0.15 N over 2 s) are the slow push an air-bearing table's tilt and hose
# drag make. Open loop, this drifts the robot by decimetres over the manoeuvre.
_FF_WIND = FreeFlyerTask(wind_covariance=[0.25, 0.25, 0.0004])
_FF_GUSTS = WindConfig(gusts="force", std=(0.01, 0.01), tau=2.0)
_FF_SIM = SimConfig(model="freeflyer.xml")
# The MPC's program laid out once as Clarabel data: the same optimum as the CVXPY form to the
# solver's tolerance, at a median 0.89 ms a call against 4.05 ms (ff-nominal, 2026-12-21 on
# this shared 2-core machine; benchmarks/freeflyer_mpc.py compares the two).
_FF_MPC = FreeFlyerMPCConfig(backend="clarabel")


def _ff(name: str, description: str, controller: str, *, windy: bool) -> Scenario:
    return Scenario(name=name, description=description, robot="freeflyer",
                    task=_FF_WIND if windy else FreeFlyerTask(), controller=controller,
                    mpc=_FF_MPC, sim=_FF_SIM,
                    wind=_FF_GUSTS if windy else WindConfig())


def _ff_nominal() -> Scenario:
    return _ff("ff-nominal", "Free-flyer: LTV MPC tracking the SCvx manoeuvre (-1, 0.5, 0) -> "
                             "(0, 0, pi/2) in 20 s, no wind", "mpc", windy=False)


def _ff_open_loop() -> Scenario:
    return _ff("ff-open-loop", "Free-flyer: the SCvx manoeuvre's thrusts flown open loop, no "
                               "wind", "open-loop", windy=False)


def _ff_wind() -> Scenario:
    return _ff("ff-wind", "Free-flyer: the MPC in kicks (force and torque) and force gusts",
               "mpc", windy=True)


def _ff_pd_wind() -> Scenario:
    return _ff("ff-pd-wind", "Free-flyer: the lab's PD baseline with least-fuel allocation in "
                             "the same wind", "pd", windy=True)


def _ff_open_loop_wind() -> Scenario:
    return _ff("ff-open-loop-wind", "Free-flyer: the SCvx plan flown open loop in the same wind "
                                    "(it drifts away)", "open-loop", windy=True)


_REGISTRY = {
    "lqr-nominal": _lqr_nominal,
    "lqr-wind": _lqr_wind,
    "mpc-wind": _mpc_wind,
    "mpc-nominal": _mpc_nominal,
    "tvlqr-wind": _tvlqr_wind,
    "mpc-air": _mpc_air,
    "mpc-gusts": _mpc_gusts,
    "mpc-lag": _mpc_lag,
    "mpc-delay": _mpc_delay,
    "mpc-latency": _mpc_latency,
    "mpc-noise": _mpc_noise,
    "mpc-heavy": _mpc_heavy,
    "ff-nominal": _ff_nominal,
    "ff-open-loop": _ff_open_loop,
    "ff-wind": _ff_wind,
    "ff-pd-wind": _ff_pd_wind,
    "ff-open-loop-wind": _ff_open_loop_wind,
}


def _all() -> dict:
    """The built-in scenarios, then those the installed robots bring (harness.robots)."""
    from harness import robots

    found = dict(_REGISTRY)
    for name, (robot, make) in robots.plugin_scenarios().items():
        if name in found:
            raise robots.PluginError(f"robot {robot.name}: its scenario {name!r} is taken by "
                                     f"another; give it another name")
        found[name] = make
    return found


def names() -> list[str]:
    return list(_all())


def builtin_names() -> list[str]:
    """The scenarios of the built-in robots alone (what `list` still shows when an installed
    robot's entry point is broken)."""
    return list(_REGISTRY)


def get(name: str) -> Scenario:
    """A fresh default config of the named scenario.

    Raises:
      ValueError: no scenario of that name, or an installed robot's scenario is no Scenario
        of that robot.
    """
    if name in _REGISTRY:  # the common case imports no robot of another package
        return _REGISTRY[name]()
    known = _all()
    if name not in known:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(known)}")
    scenario = known[name]()
    if not isinstance(scenario, Scenario) or scenario.name != name:
        raise ValueError(f"scenario {name!r} of an installed robot made "
                         f"{type(scenario).__name__} {getattr(scenario, 'name', '')!r}: it "
                         f"must return a harness.scenarios.Scenario named {name!r}")
    return scenario
