"""Scenario (config) -> Task, Controller, Plant, Wind(seed) -> Episode: one run, end to end."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from controllers.base import Controller
from controllers.mpc import MPC, MPCConfig
from controllers.trajectory import OpenLoop, Plan, TrajectoryError
from controllers.tvlqr import TVLQR
from harness import robot_runs, robots
from harness.disturbance import seed_normals
from harness.plants import Plant
from harness.plants.analytic import AnalyticPlant
from harness.runner import ControllerError, Episode, Timing, run_episode
from harness.scenarios import Scenario
from harness.wind import Normals, weather_from_normals

# Controllers that execute or track the trajectory plan: without a feasible plan they cannot run.
NEEDS_PLAN = ("open-loop", "tvlqr")


@dataclass(frozen=True, eq=False)
class Run:
    """A scenario run with one wind seed.

    Attributes:
      scenario: the resolved config.
      seed: the wind seed, or None when the disturbance came from no seed (a weather file
        or a search's point).
      plan: the trajectory optimiser's plan for the task (the reference path in every view),
        or None when the task has no feasible plan and the controller does not need one.
      plan_error: why there is no plan (the optimiser's message), or None.
      episode: the run on scenario.sim.plant.
      departures: why the scenario's physics is not the planning model (model_departures),
        empty where it is: then the episode's conformance residual must be rounding.
      twin: with `twin=True`, the same controller (a fresh instance) and wind on the analytic
        plant, closing its own loop; None otherwise.
    """

    scenario: Scenario
    seed: int | None
    plan: Plan | None
    episode: Episode
    twin: Episode | None = None
    plan_error: str | None = None
    departures: tuple[str, ...] = ()

    @property
    def twin_difference(self) -> np.ndarray | None:
        """(n + 1, 4) MuJoCo minus analytic state at every controller call, or None.

        Compared at control steps, where both are defined the same way: inside an interval the
        analytic model has not yet received the kick it adds at the interval's end.
        """
        if self.twin is None:
            return None
        n = min(len(self.episode.states), len(self.twin.states))  # either may have diverged
        return self.episode.states[:n] - self.twin.states[:n]


def run_name(scenario: Scenario, seed: int) -> str:
    """<scenario>-<sim>-seed<N>: the stem of a run's recording and figure."""
    return f"{scenario.name}-{scenario.sim.plant}-seed{seed}"


def build_plant(scenario: Scenario) -> Plant:
    """The plant of scenario.sim, with the scenario's air when the wind is air."""
    sim, dt = scenario.sim, scenario.task.dt
    scenario.check()
    if scenario.robot != robots.DEFAULT:
        return robot_runs.build_plant(scenario)
    if sim.plant == "analytic":
        return AnalyticPlant(dt=dt, timestep=sim.timestep)
    # Imported here so that analytic-only use never loads MuJoCo.
    from harness.plants.mujoco import MujocoPlant

    air = scenario.wind.gusts == "air"
    plant = MujocoPlant(sim.model_path, dt=dt, timestep=sim.timestep, integrator=sim.integrator,
                        mass=sim.mass, mass_scale=sim.mass_scale, actuator_tau=sim.actuator_tau,
                        thrust_scale=sim.thrust_scale,
                        density=scenario.wind.density if air else None,
                        viscosity=scenario.wind.viscosity if air else None)
    # sim.mass means one thing, the file's mass: it scales thrust, kicks and gusts alike, so a
    # different value would be a payload on the thrust and a stronger wind at once.
    body = float(plant.model.body_subtreemass[plant.robot.body]) / sim.mass_scale
    if abs(body - sim.mass) > 1e-9 * body:
        raise ValueError(f"sim.mass={sim.mass:g} kg is not the mass of the robot in "
                         f"{sim.model_path.name} ({body:g} kg): sim.mass turns thrust, kicks and "
                         f"gusts into forces and must be the file's; for a payload the planner "
                         f"does not know, use sim.mass_scale")
    return plant


def model_departures(scenario: Scenario, plant: Plant) -> tuple[str, ...]:
    """Why the scenario's physics is not the planning model, each named; empty where it is.

    Where it is empty, every hold of an episode must reach the model's prediction to rounding
    (Episode.conformance_residual; harness.metrics.conformance judges it): a plant whose fast
    path loses an input, or a MuJoCo release that changes what the plant's calls do, shows
    there. What check-model decides for MuJoCo: its survey of the file and one operating point
    (the task's start at full thrust, where mass, gear, integrator and actuator dynamics all
    show; ~20 ms, where its five points take ~120 ms for every configuration built). Timing
    departs on any plant: the control reaches the actuator late.
    """
    if scenario.robot != robots.DEFAULT:
        return robot_runs.departures(scenario)
    task, timing = scenario.task, scenario.timing
    found = []
    if timing.delay_steps:
        found.append(f"timing.delay_steps={timing.delay_steps}: each control reaches the "
                     f"actuator late")
    if timing.latency != "none":
        found.append(f"timing.latency={timing.latency}: each control waits for its own solve")
    if scenario.sim.plant == "mujoco":
        # Imported here so that analytic-only use never loads MuJoCo.
        from harness.conformance import check_model, default_points

        if np.any(task.wind_covariance[:2]):
            found.append("task.wind_covariance kicks position, which a force on the body "
                         "cannot")
        checked = check_model(plant, task, points=default_points(task)[1:2])
        found += checked.findings
        if checked.error > checked.tolerance:
            found.append(f"check-model: one interval departs from the planning model by "
                         f"{checked.error:.3g} (tolerance {checked.tolerance:g})")
    return tuple(found)


def ideal_twin(scenario: Scenario) -> Scenario:
    """The scenario on the ideal model: the analytic plant with none of the plant's physics.

    Raises:
      ValueError: the scenario is not on MuJoCo, or the wind is air, which the ideal model
        cannot blow.
    """
    if scenario.robot != robots.DEFAULT:
        raise ValueError(f"--twin runs the analytic plant beside MuJoCo, which robot "
                         f"{scenario.robot} does not have yet (its conformance residual holds "
                         f"MuJoCo to its planning model instead)")
    if scenario.sim.plant != "mujoco":
        raise ValueError("--twin runs the analytic model beside MuJoCo; it needs --sim mujoco")
    if scenario.wind.gusts == "air":
        raise ValueError("--twin: the ideal model has no aerodynamics to blow wind.gusts=air "
                         "through; a twin run needs wind.gusts=none or force")
    sim = replace(scenario.sim, plant="analytic", mass=1.0, mass_scale=1.0, actuator_tau=0.0,
                  thrust_scale=1.0)
    return replace(scenario, sim=sim)


def controller_factory(scenario: Scenario, plan: Plan | None) -> Callable[[], Controller]:
    """A function returning a fresh controller instance (a twin run needs two)."""
    name = scenario.controller
    if scenario.robot != robots.DEFAULT:
        return robot_runs.controller_factory(scenario, plan) or load_factory(name)
    if name == "open-loop":
        return lambda: OpenLoop(plan)
    if name == "tvlqr":
        return lambda: TVLQR(plan)
    if name in ("mpc", "mpc-offset-free"):
        config = mpc_config(scenario)
        return lambda: MPC(config)
    return load_factory(name)


def mpc_config(scenario: Scenario) -> MPCConfig:
    """The MPC's options as the scenario runs it: "mpc-offset-free" is "mpc" with
    mpc.offset_free=true, and an offset-free filter whose mpc.measurement_std is null measures
    with the scenario's sensor.noise_std (the controller sees only the task and its options)."""
    config = scenario.mpc
    if scenario.controller == "mpc-offset-free":
        config = replace(config, offset_free=True)
    if config.offset_free and config.measurement_std is None:
        config = replace(config, measurement_std=scenario.sensor.noise_std)
    return config


# Controllers handed to harness.validate.validate as Python objects or as factories no worker
# can import by name (a lambda, a closure, a notebook's function): they exist in this process
# only, under a spec of the module LOCAL_MODULE that no import can find (register_local).
LOCAL_MODULE = "__this_process__"
_LOCAL: dict[str, Callable[[], Controller]] = {}


def register_local(factory: Callable[[], Controller], label: str) -> str:
    """The spec `LOCAL_MODULE:label_N` under which load_factory finds `factory` in this process
    (the same factory object: the same spec, so its configurations and their hashes repeat)."""
    for spec, known in _LOCAL.items():
        if known is factory:
            return spec
    name = "".join(c if c.isalnum() or c == "_" else "_" for c in label).lstrip("0123456789")
    spec = f"{LOCAL_MODULE}:{name or 'controller'}_{len(_LOCAL) + 1}"
    _LOCAL[spec] = factory
    return spec


def is_local(spec: str) -> bool:
    """Whether `spec` names a controller of this process only (register_local)."""
    return spec.partition(":")[0] == LOCAL_MODULE


def load_factory(spec: str) -> Callable[[], Controller]:
    """`package.module:factory` -> the factory, checked to make something with reset and act.

    Raises:
      ValueError: no such module or no such factory (a usage error).
      ControllerError: the module raised while being imported, the factory raised, or what it
        made is not a controller (the controller's own error).
    """
    module_name, _, attribute = spec.partition(":")
    if module_name == LOCAL_MODULE:
        if spec not in _LOCAL:
            raise ValueError(f"controller {spec!r} was handed to validate() in another process "
                             f"and exists only there; give a MODULE:FACTORY workers can import")
        factory = _LOCAL[spec]
        return _checked(spec, factory, getattr(factory, "__name__", attribute))
    # `:`, `.:x`, `a:` are no import path: said as bad input, not as an import that raised.
    if not (all(part.isidentifier() for part in module_name.split("."))
            and attribute.isidentifier()):
        raise ValueError(f"controller {spec!r}: expected a built-in controller or "
                         f"MODULE:FACTORY, dotted Python names on both sides (e.g. "
                         f"my_package.controllers:make_controller)")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name is not None and module_name.startswith(error.name):
            raise ValueError(f"controller {spec!r}: no module named {error.name!r} (is it on "
                             f"PYTHONPATH or installed?)") from None
        raise ControllerError(f"controller {spec!r}: importing {module_name} raised "
                              f"ModuleNotFoundError: {error}") from error
    except Exception as error:  # the user's module ran and failed: their error, not usage
        raise ControllerError(f"controller {spec!r}: importing {module_name} raised "
                              f"{type(error).__name__}: {error}") from error
    factory = getattr(module, attribute, None)
    if not callable(factory):
        raise ValueError(f"controller {spec!r}: {module_name} has no callable {attribute!r}")
    return _checked(spec, factory, attribute)


def _checked(spec: str, factory: Callable[[], object], attribute: str
             ) -> Callable[[], Controller]:
    """`factory` whose product is checked to have reset and act (ControllerError if not, or
    if the factory raises)."""

    def make() -> Controller:
        try:
            controller = factory()
        except Exception as error:
            raise ControllerError(f"controller {spec!r}: {attribute}() raised "
                                  f"{type(error).__name__}: {error}") from error
        missing = [m for m in ("reset(task)", "act(t, x)")
                   if not callable(getattr(controller, m.partition("(")[0], None))]
        if missing:
            raise ControllerError(f"controller {spec!r}: {attribute}() returned "
                                  f"{type(controller).__name__}, which has no "
                                  f"{' and no '.join(missing)}; a controller needs reset(task) "
                                  f"and act(t, x) -> u (controllers.Controller)")
        return controller

    return make


def probe_factory(spec: str, _probed: set[str] = set()) -> None:  # noqa: B006 - once a spec
    """One controller of `spec` made now, checked as an episode's is (validate's and tune's
    refusal before any episode; run, campaign and falsify build theirs before one anyway)."""
    if spec not in _probed:
        load_factory(spec)()
        _probed.add(spec)


@dataclass(frozen=True, eq=False)
class Setup:
    """What a configuration builds once and reuses over seeds: its plan, plant and controller.

    A campaign worker keeps one Setup per configuration; every episode from it is the episode
    `run_scenario` would give for the same seed (the plant and the controller are reset at the
    start of each episode, and nothing in them depends on the previous one).

    Attributes:
      scenario: the resolved config.
      plan: the trajectory plan of scenario.task, or None (see plan_error).
      plan_error: why the task has no plan, when the controller runs without one.
      plant: the plant of the scenario.
      departures: model_departures of the scenario and plant.
      make_controller: returns a fresh controller.
      controller: the instance reused over seeds.
    """

    scenario: Scenario
    plan: Plan | None
    plan_error: str | None
    plant: Plant
    make_controller: Callable[[], Controller]
    controller: Controller
    departures: tuple[str, ...] = ()


def prepare(scenario: Scenario) -> Setup:
    """Build the plant (first: a bad MJCF fails before any solve), plan, build the controller.

    The MPC has no goal constraint, so an infeasible trajectory program does not stop it: the
    run goes on without a reference plan and says why.

    Raises:
      TrajectoryError: no plan, for a controller that executes or tracks one.
    """
    plant = build_plant(scenario)
    departures = model_departures(scenario, plant)
    plan, plan_error = None, None
    try:
        plan = robot_runs.plan(scenario)
    except TrajectoryError as error:
        if scenario.controller in NEEDS_PLAN:
            raise
        plan_error = str(error)
    make_controller = controller_factory(scenario, plan)
    return Setup(scenario=scenario, plan=plan, plan_error=plan_error, plant=plant,
                 make_controller=make_controller, controller=make_controller(),
                 departures=departures)


def _episode(scenario: Scenario, plant: Plant, controller: Controller,
             normals: Normals) -> Episode:
    task = scenario.task
    weather = weather_from_normals(scenario.wind, task.wind_covariance, normals,
                                   timestep=scenario.sim.timestep)
    noise = None
    if scenario.sensor.noisy:
        noise = normals.sensor * scenario.sensor.noise_std
    timing = Timing(delay_steps=scenario.timing.delay_steps,
                    measured_latency=scenario.timing.latency == "measured",
                    cpu_factor=scenario.timing.cpu_factor)
    return run_episode(controller, plant, task, weather, replan_every=scenario.replan_every,
                       timing=timing, sensor_noise=noise, robot=robots.get(scenario.robot))


def run_seed(setup: Setup, seed: int, *, twin: bool = False) -> Run:
    """One episode of a prepared configuration with wind seed `seed`.

    With twin=True the ideal model runs beside the MuJoCo one: the analytic plant, a fresh
    controller from the same factory, the very same weather, timing and sensor noise.
    """
    return run_normals(setup, seed_normals(setup.scenario, seed), seed=seed, twin=twin)


def run_normals(setup: Setup, normals: Normals, *, seed: int | None = None,
                twin: bool = False) -> Run:
    """One episode of a prepared configuration on the disturbance `normals` (a point z of a
    search, or a weather file's): the same episode as run_seed for the normals that seed
    draws, bit for bit. `seed` only labels the run (None: the normals came from no seed)."""
    scenario = setup.scenario
    ideal = ideal_twin(scenario) if twin else None  # refuses before the episode runs
    try:
        episode = _episode(scenario, setup.plant, setup.controller, normals)
    except Exception:
        _replace_controller(setup)
        raise
    twin_episode = None
    if ideal is not None:
        twin_episode = _episode(ideal, build_plant(ideal), setup.make_controller(), normals)
    return Run(scenario=scenario, seed=seed, plan=setup.plan, episode=episode,
               twin=twin_episode, plan_error=setup.plan_error, departures=setup.departures)


def _replace_controller(setup: Setup) -> None:
    """After an episode that raised, the next one gets a fresh controller: one whose reset
    (or act) raised halfway may hold part of a build that its next reset takes as done, and
    would fly as another controller under this one's label. When no fresh one can be made,
    every later episode says so instead of reusing the old one."""
    try:
        fresh = setup.make_controller()
    except Exception as error:  # the factory's own failure, said at every later episode
        fresh = _Unbuildable(error)
    object.__setattr__(setup, "controller", fresh)  # Setup is frozen for its users, not here


class _Unbuildable:
    """Stands in for a controller its factory could not rebuild: its reset raises why."""

    def __init__(self, error: Exception):
        self.error = error

    def reset(self, task) -> None:
        raise ControllerError(f"no fresh controller after an episode that raised: the "
                              f"factory raised {type(self.error).__name__}: {self.error}")

    def act(self, t, x):  # never reached: reset raises first
        raise self.error


def run_scenario(scenario: Scenario, *, seed: int = 0, twin: bool = False) -> Run:
    """Plan, build the controller and plant, draw the weather for `seed`, run one episode."""
    if twin:
        ideal_twin(scenario)  # refuses before anything is built
    return run_seed(prepare(scenario), seed, twin=twin)
