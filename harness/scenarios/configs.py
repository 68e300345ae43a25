"""The config sections (sim, wind, timing, sensor) and the Scenario that holds them: frozen
values, each field checked where it is set, the cross-section checks in Scenario.check."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.mpc import MPCConfig
from controllers.mpc.config import STD_MAX
from controllers.task import Task

MODELS_DIR = Path(__file__).resolve().parent.parent.parent / "models"
PLANTS = ("mujoco", "analytic")
INTEGRATORS = ("rk4", "euler", "implicit", "implicitfast")
BUILTIN_CONTROLLERS = ("open-loop", "tvlqr", "mpc", "mpc-offset-free")
GUSTS = ("none", "force", "air")
LATENCIES = ("none", "measured")
MAX_CPU_FACTOR = 1e6
# Air at 20 degC and sea level: what wind.gusts="air" blows through unless told otherwise.
AIR_DENSITY = 1.204  # kg/m^3
AIR_VISCOSITY = 1.81e-5  # Pa s


def _number(key: str, value: Any, *, low: float = 0.0, strict: bool = True) -> float:
    """A finite number > low (>= low when not strict), as float; the message names the key."""
    ok = (isinstance(value, (int, float)) and not isinstance(value, bool)
          and np.isfinite(value) and (value > low if strict else value >= low))
    if not ok:
        raise ValueError(f"{key} must be a finite number {'>' if strict else '>='} {low:g}, "
                         f"got {value!r}")
    return float(value)


def _pair(key: str, value: Any, *, non_negative: bool = False) -> tuple[float, float]:
    """A number (both axes) or two numbers, finite, as a tuple of floats."""
    array = np.asarray(value, dtype=object)
    if array.ndim == 0:
        array = np.array([value, value], dtype=object)
    if array.shape != (2,) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                      and np.isfinite(v) for v in array):
        raise ValueError(f"{key} must be a number or a list of 2 finite numbers, got {value!r}")
    if non_negative and min(array) < 0:
        raise ValueError(f"{key} must be >= 0, got {value!r}")
    return float(array[0]), float(array[1])


@dataclass(frozen=True)
class SimConfig:
    """The plant.

    Attributes:
      plant: "mujoco" (physics) or "analytic" (the ideal ZOH model).
      model: MJCF file; a bare name is looked up in the project's models/ directory.
      integrator: MuJoCo integrator, one of INTEGRATORS (RK4 reproduces the ZOH model exactly).
      timestep: physics timestep in seconds; must divide the task's dt.
      mass: kg of the MJCF's robot body, as the planner knows it: the harness turns every
        acceleration into a force with it (thrust ctrl = mass * u, kicks mass * w / dt, force
        gusts mass * g), so it must be the file's mass (refused otherwise; a payload the
        planner does not know is mass_scale). MuJoCo only: the analytic plant refuses any
        value but 1.
      mass_scale: the body's true mass (and inertia) is mass_scale times the file's: a payload
        the planner does not know about. MuJoCo only.
      actuator_tau: time constant [s] of a first-order lag between command and thrust, made by
        MuJoCo's own actuator dynamics (dyntype="filter"); 0 is no lag. MuJoCo only.
      thrust_scale: the thrust is thrust_scale times the commanded force (a gain error).
        MuJoCo only.
    """

    plant: str = "mujoco"
    model: str = "point_mass.xml"
    integrator: str = "rk4"
    timestep: float = 0.001
    mass: float = 1.0
    mass_scale: float = 1.0
    actuator_tau: float = 0.0
    thrust_scale: float = 1.0

    def __post_init__(self):
        if self.plant not in PLANTS:
            raise ValueError(f"sim.plant must be one of {', '.join(PLANTS)}, got {self.plant!r}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"sim.integrator must be one of {', '.join(INTEGRATORS)}, "
                             f"got {self.integrator!r}")
        for name in ("timestep", "mass", "mass_scale", "thrust_scale"):
            _number(f"sim.{name}", getattr(self, name))
        _number("sim.actuator_tau", self.actuator_tau, strict=False)

    def plant_physics(self) -> list[str]:
        """The keys set to physics the planning model lacks (what the analytic plant refuses)."""
        return [f"sim.{name}={getattr(self, name):g}" for name, ideal in
                (("mass_scale", 1.0), ("actuator_tau", 0.0), ("thrust_scale", 1.0))
                if getattr(self, name) != ideal]

    @property
    def model_path(self) -> Path:
        path = Path(self.model)
        if path.exists() or path.is_absolute() or len(path.parts) > 1:
            return path
        return MODELS_DIR / path


@dataclass(frozen=True)
class WindConfig:
    """Correlated wind, beside the seed's white kicks (task.wind_covariance, which stay).

    The wind is an Ornstein-Uhlenbeck process per axis, mean + gusts with standard deviation
    `std` and correlation time `tau`, sampled exactly at every physics step (harness.wind).

    Attributes:
      gusts: "none" (default); "force": the process is an acceleration [m/s^2] applied as the
        force sim.mass * g on the body (both plants); "air": the process is the air velocity
        [m/s], and MuJoCo's fluid model (opt.wind, opt.density, opt.viscosity) turns the
        velocity of the body relative to the air into drag, so the robot's own motion meets
        drag too (MuJoCo only).
      mean: steady part, a number or [x, y] (m/s^2 for force, m/s for air).
      std: gust standard deviation per axis, a number or [x, y], >= 0.
      tau: correlation time [s] > 0. As tau -> 0 with std^2 tau fixed, force gusts become
        white: the velocity they add over an interval dt has variance 2 std^2 tau dt, the
        seed's kicks of variance s^2 when std^2 tau = s^2 / (2 dt) (0.5 for the seed's).
      density, viscosity: of the medium for "air" (default air at 20 degC).
    """

    gusts: str = "none"
    mean: Any = (0.0, 0.0)
    std: Any = (0.0, 0.0)
    tau: float = 1.0
    density: float = AIR_DENSITY
    viscosity: float = AIR_VISCOSITY

    def __post_init__(self):
        if self.gusts not in GUSTS:
            raise ValueError(f"wind.gusts must be one of {', '.join(GUSTS)}, got {self.gusts!r}")
        object.__setattr__(self, "mean", _pair("wind.mean", self.mean))
        object.__setattr__(self, "std", _pair("wind.std", self.std, non_negative=True))
        _number("wind.tau", self.tau)
        _number("wind.density", self.density, strict=False)
        _number("wind.viscosity", self.viscosity, strict=False)


@dataclass(frozen=True)
class TimingConfig:
    """When the controller's output reaches the actuator (the runner owns time).

    Attributes:
      delay_steps: a pure delay of n physics steps between the controller's output and the
        actuator (communication, driver); the actuator holds zero until the first one arrives.
      latency: "none", or "measured": each control is applied only after the controller's own
        wall time for it (times cpu_factor, rounded up to physics steps), the previous control
        held meanwhile. Measured latency makes a run depend on the machine: not reproducible.
      cpu_factor: how much slower the onboard computer is than this one (latency="measured").
    """

    delay_steps: int = 0
    latency: str = "none"
    cpu_factor: float = 1.0

    def __post_init__(self):
        if isinstance(self.delay_steps, bool) or not isinstance(self.delay_steps, int) \
                or self.delay_steps < 0:
            raise ValueError(f"timing.delay_steps must be an integer >= 0, "
                             f"got {self.delay_steps!r}")
        if self.latency not in LATENCIES:
            raise ValueError(f"timing.latency must be one of {', '.join(LATENCIES)}, "
                             f"got {self.latency!r}")
        _number("timing.cpu_factor", self.cpu_factor)
        if self.cpu_factor > MAX_CPU_FACTOR:
            raise ValueError(f"timing.cpu_factor must be <= {MAX_CPU_FACTOR:g} (a computer a "
                             f"million times slower holds each control for hours), got "
                             f"{self.cpu_factor!r}")


@dataclass(frozen=True)
class SensorConfig:
    """What the controller measures (the runner owns it).

    Attributes:
      noise_std: standard deviation of independent Gaussian noise on each measured component
        [px, py, vx, vy] (a number for all four, or 4 numbers); 0 is a perfect measurement.
        Drawn from its own stream of the seed, so it never changes the wind.
    """

    noise_std: Any = 0.0

    def __post_init__(self):
        array = np.asarray(self.noise_std, dtype=object)
        values = [self.noise_std] * 4 if array.ndim == 0 else list(array.reshape(-1))
        if (array.ndim > 1 or len(values) != 4
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           and np.isfinite(v) and v >= 0 for v in values)):
            raise ValueError(f"sensor.noise_std must be a number or 4 numbers >= 0 "
                             f"([px, py, vx, vy]), got {self.noise_std!r}")
        object.__setattr__(self, "noise_std", tuple(float(v) for v in values))

    @property
    def noisy(self) -> bool:
        return any(self.noise_std)


@dataclass(frozen=True)
class Scenario:
    """Everything one run needs but the wind seed.

    Attributes:
      name, description: shown by `list` and `show`.
      task: the problem (start, goal, bounds, weights, dt, wind covariance).
      controller: "open-loop" (execute the trajectory plan), "tvlqr" (track the plan with
        time-varying LQR feedback), "mpc" (the seed's MPC, options in `mpc`),
        "mpc-offset-free" (the same with mpc.offset_free=true), or "module:factory" for a
        user's controller, `factory()` returning an object with reset(task) and act(t, x).
      mpc: options of the "mpc" and "mpc-offset-free" controllers; mpc.measurement_std=null
        (the default) is the sensor's noise_std (harness.experiment.mpc_config).
      sim: the plant.
      wind: correlated wind (gusts as force, or air through MuJoCo's fluid model).
      timing: delay and compute latency between the controller and the actuator.
      sensor: noise on what the controller measures.
      steps: control intervals to run; None means K + 1, the length of the plan.
      replan_every: physics steps between controller calls; None means once per dt. The
        controller still plans on the dt model; the harness holds its control in between.
      requirements: (name, STL formula) pairs judged on every episode (harness.requirements;
        `--require`), in order; none by default.
      robot: the robot's name (harness.robots): "point-mass" (the seed's, the default) or
        "freeflyer", whose task is a controllers.freeflyer.FreeFlyerTask, its mpc options a
        FreeFlyerMPCConfig, and controller one of the robot's (open-loop, mpc, pd).
    """

    name: str
    description: str
    task: Task = field(default_factory=Task)
    controller: str = "open-loop"
    mpc: MPCConfig = field(default_factory=MPCConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    steps: int | None = None
    replan_every: int | None = None
    requirements: tuple[tuple[str, str], ...] = ()
    robot: str = "point-mass"

    def __post_init__(self):
        from harness.scenarios.robot_checks import check_controller, on_robot_channels

        check_controller(self)
        object.__setattr__(self, "task", on_robot_channels(self))
        for name in ("steps", "replan_every"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                      or value < 1):
                raise ValueError(f"{name} must be an integer >= 1 or null, got {value!r}")
        pairs = tuple(tuple(pair) for pair in self.requirements)
        if not all(len(p) == 2 and all(isinstance(v, str) for v in p) for p in pairs):
            raise ValueError(f"requirements must be (name, formula) pairs of text, got "
                             f"{self.requirements!r}")
        names = [name for name, _ in pairs]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"requirement {repeated[0]!r} is given twice; give each name once")
        object.__setattr__(self, "requirements", pairs)

    def check(self) -> Scenario:
        """Checks across sections (done once all overrides are in, not per key).

        Raises:
          ValueError: the analytic plant asked for physics it does not have.
        """
        idle = []  # keys set away from their default where nothing reads them
        if self.wind.gusts == "none":
            idle += [f"wind.{name}" for name in ("mean", "std", "tau")
                     if getattr(self.wind, name) != getattr(WindConfig(), name)]
        if self.wind.gusts != "air":
            idle += [f"wind.{name}" for name in ("density", "viscosity")
                     if getattr(self.wind, name) != getattr(WindConfig(), name)]
        if self.timing.latency == "none" and self.timing.cpu_factor != 1.0:
            idle.append("timing.cpu_factor")
        if self.robot != "point-mass":
            from harness.scenarios.robot_checks import check_robot

            check_robot(self)
        else:
            self._check_estimator()
        if idle:
            # What each idle key needs: the medium only matters to air; the gust process to
            # either kind of gust; the CPU factor to measured latency.
            needs = dict.fromkeys("wind.gusts=air" if k in ("wind.density", "wind.viscosity")
                                  else "wind.gusts=force or air" if k.startswith("wind.")
                                  else "timing.latency=measured" for k in idle)
            raise ValueError(f"{', '.join(idle)} would have no effect as configured (wind.gusts="
                             f"{self.wind.gusts}, timing.latency={self.timing.latency}): "
                             f"set {' and '.join(needs)} too")
        if self.sim.timestep > self.task.dt:  # round() below would make it 0 steps a hold
            raise ValueError(f"sim.timestep={self.sim.timestep} is longer than the control "
                             f"interval task.dt={self.task.dt}: it must divide it")
        physics_steps = self.n_intervals * round(self.task.dt / self.sim.timestep)
        if self.timing.delay_steps >= physics_steps:
            raise ValueError(f"timing.delay_steps={self.timing.delay_steps} is not shorter than "
                             f"the episode ({physics_steps} physics steps): no command would "
                             f"ever reach the plant")
        tau, h = self.sim.actuator_tau, self.sim.timestep
        if 0 < tau < h:
            raise ValueError(f"sim.actuator_tau={tau:g} is shorter than a physics step "
                             f"(sim.timestep={h:g}): the lag is not resolved and RK4 is "
                             f"unstable below ~0.36 timestep; use 0 (no lag) or >= {h:g}")
        if self.sim.plant == "analytic" and self.sim.mass != 1.0:
            raise ValueError(f"sim.mass={self.sim.mass:g} does nothing on the analytic plant "
                             f"(it moves per unit mass, as the planner plans); leave it at 1, or "
                             f"use sim.plant=mujoco with a body of that mass")
        if self.sim.plant == "analytic":
            wanted = self.sim.plant_physics()
            if self.wind.gusts == "air":
                wanted.insert(0, "wind.gusts=air (aerodynamics)")
            if wanted:
                raise ValueError(f"sim.plant=analytic is the ideal planning model and cannot do "
                                 f"{', '.join(wanted)}; use sim.plant=mujoco")
        if self.requirements:  # parsed and checked against this episode's length and rate
            from harness.requirements import compile_all

            compile_all(self)
        return self

    def _check_estimator(self) -> None:
        """The offset-free MPC's keys act only on it: set elsewhere, they would do nothing."""
        offset_free = self.controller == "mpc-offset-free" or (
            self.controller == "mpc" and self.mpc.offset_free)
        if self.mpc.offset_free and self.controller != "mpc":
            if self.controller != "mpc-offset-free":
                raise ValueError(f"mpc.offset_free=true would have no effect with controller="
                                 f"{self.controller}: it is an option of the mpc controller")
        defaults = MPCConfig()
        idle = [f"mpc.{name}" for name in ("disturbance_std", "kick_std", "measurement_std")
                if getattr(self.mpc, name) != getattr(defaults, name)]
        if idle and not offset_free:
            raise ValueError(f"{', '.join(idle)} would have no effect without the offset-free "
                             f"estimator: set mpc.offset_free=true (or --controller "
                             f"mpc-offset-free) too")
        if offset_free and self.mpc.measurement_std is None \
                and max(self.sensor.noise_std) > STD_MAX:
            raise ValueError(f"sensor.noise_std={list(self.sensor.noise_std)} is the offset-free "
                             f"estimator's measurement_std (mpc.measurement_std=null), which "
                             f"must be <= {STD_MAX:g}: set mpc.measurement_std or a smaller "
                             f"noise")

    @property
    def n_intervals(self) -> int:
        if self.steps is not None:
            return self.steps
        # The point mass's plan has K + 1 controls; the free-flyer's manoeuvre task.steps.
        return self.task.K + 1 if self.robot == "point-mass" else self.task.steps

    def to_dict(self) -> dict[str, Any]:
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "requirements":
                # Only when there are some: every config without any keeps its hash.
                if value:
                    out[f.name] = [list(pair) for pair in value]
                continue
            if f.name == "robot":
                # Only another robot's: every point-mass config keeps its hash.
                if value != "point-mass":
                    out[f.name] = value
                continue
            if isinstance(value, Task) or hasattr(value, "to_dict"):
                value = value.to_dict()
            elif dataclasses.is_dataclass(value):
                value = dataclasses.asdict(value)
            out[f.name] = value
        if self.controller == "mpc-offset-free":
            # The config records what runs: that controller is mpc with the estimator on.
            out["mpc"]["offset_free"] = True
        return out
