"""Scenario (config) -> Task, Controller, Plant, Wind(seed) -> Episode: one run, end to end."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from controllers.base import Controller
from controllers.mpc import MPC
from controllers.trajectory import OpenLoop, Plan, plan_trajectory
from harness.plants import Plant
from harness.plants.analytic import AnalyticPlant
from harness.runner import Episode, run_episode
from harness.scenarios import Scenario, SimConfig
from harness.wind import GaussianWind


@dataclass(frozen=True, eq=False)
class Run:
    """A scenario run with one wind seed.

    Attributes:
      scenario: the resolved config.
      seed: the wind seed.
      plan: the trajectory optimiser's plan for the task (the reference path in every view).
      episode: the run on scenario.sim.plant.
      twin: with `twin=True`, the same controller (a fresh instance) and wind on the analytic
        plant, closing its own loop; None otherwise.
    """

    scenario: Scenario
    seed: int
    plan: Plan
    episode: Episode
    twin: Episode | None = None

    @property
    def twin_difference(self) -> np.ndarray | None:
        """(n + 1, 4) MuJoCo minus analytic state at every controller call, or None.

        Compared at control steps, where both are defined the same way: inside an interval the
        analytic model has not yet received the kick it adds at the interval's end.
        """
        if self.twin is None:
            return None
        return self.episode.states - self.twin.states


def run_name(scenario: Scenario, seed: int) -> str:
    """<scenario>-<sim>-seed<N>: the stem of a run's recording and figure."""
    return f"{scenario.name}-{scenario.sim.plant}-seed{seed}"


def build_plant(sim: SimConfig, dt: float) -> Plant:
    if sim.plant == "analytic":
        return AnalyticPlant(dt=dt, timestep=sim.timestep)
    # Imported here so that analytic-only use never loads MuJoCo.
    from harness.plants.mujoco import MujocoPlant

    return MujocoPlant(sim.model_path, dt=dt, timestep=sim.timestep, integrator=sim.integrator,
                       mass=sim.mass)


def controller_factory(scenario: Scenario, plan: Plan) -> Callable[[], Controller]:
    """A function returning a fresh controller instance (a twin run needs two)."""
    name = scenario.controller
    if name == "open-loop":
        return lambda: OpenLoop(plan)
    if name == "mpc":
        return lambda: MPC(scenario.mpc)
    return load_factory(name)


def load_factory(spec: str) -> Callable[[], Controller]:
    """`package.module:factory` -> the factory, checked to make something with reset and act."""
    module_name, _, attribute = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise ValueError(f"controller {spec!r}: cannot import {module_name!r} ({error})") from None
    factory = getattr(module, attribute, None)
    if not callable(factory):
        raise ValueError(f"controller {spec!r}: {module_name} has no callable {attribute!r}")

    def make() -> Controller:
        controller = factory()
        missing = [m for m in ("reset", "act") if not callable(getattr(controller, m, None))]
        if missing:
            raise ValueError(f"controller {spec!r}: factory returned {type(controller).__name__}"
                             f" without {' and '.join(missing)}(); see controllers.Controller")
        return controller

    return make


@dataclass(frozen=True, eq=False)
class Setup:
    """What a configuration builds once and reuses over seeds: its plan, plant and controller.

    A campaign worker keeps one Setup per configuration; every episode from it is the episode
    `run_scenario` would give for the same seed (the plant and the controller are reset at the
    start of each episode, and nothing in them depends on the previous one).

    Attributes:
      scenario: the resolved config.
      plan: the trajectory plan of scenario.task.
      plant: the plant of scenario.sim.
      make_controller: returns a fresh controller.
      controller: the instance reused over seeds.
    """

    scenario: Scenario
    plan: Plan
    plant: Plant
    make_controller: Callable[[], Controller]
    controller: Controller


def prepare(scenario: Scenario) -> Setup:
    """Build the plant (first: a bad MJCF fails before any solve), plan, build the controller."""
    plant = build_plant(scenario.sim, scenario.task.dt)
    plan = plan_trajectory(scenario.task)
    make_controller = controller_factory(scenario, plan)
    return Setup(scenario=scenario, plan=plan, plant=plant, make_controller=make_controller,
                 controller=make_controller())


def run_seed(setup: Setup, seed: int, *, twin: bool = False) -> Run:
    """One episode of a prepared configuration with wind seed `seed`.

    With twin=True the analytic plant runs beside the MuJoCo one: a fresh controller from the
    same factory, the very same wind draws.
    """
    scenario, task = setup.scenario, setup.scenario.task
    if twin and scenario.sim.plant != "mujoco":
        raise ValueError("--twin runs the analytic model beside MuJoCo; it needs --sim mujoco")
    disturbances = GaussianWind(task.wind_covariance, seed).draws(scenario.n_intervals)
    episode = run_episode(setup.controller, setup.plant, task, disturbances,
                          replan_every=scenario.replan_every)
    twin_episode = None
    if twin:
        analytic = build_plant(replace(scenario.sim, plant="analytic"), task.dt)
        twin_episode = run_episode(setup.make_controller(), analytic, task, disturbances,
                                   replan_every=scenario.replan_every)
    return Run(scenario=scenario, seed=seed, plan=setup.plan, episode=episode, twin=twin_episode)


def run_scenario(scenario: Scenario, *, seed: int = 0, twin: bool = False) -> Run:
    """Plan, build the controller and plant, draw the wind for `seed`, run one episode."""
    if twin and scenario.sim.plant != "mujoco":
        raise ValueError("--twin runs the analytic model beside MuJoCo; it needs --sim mujoco")
    return run_seed(prepare(scenario), seed, twin=twin)
