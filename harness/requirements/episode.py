"""An episode's signals at physics rate, the requirements that ship with the scenarios, and
the run JSON's `requirements`.

The point mass's signals are its own (px, py, ux, unorm, a_max, ...: `signals`); every other
robot's are derived from its definition (harness.robots.Robot: `robot_signals`), named by its
state, control and disturbance channels."""

from __future__ import annotations

import math

import numpy as np

from harness.requirements.evaluate import robustness
from harness.requirements.formula import NAME, Compiled, RequirementError, compile_requirement


def _held(values: np.ndarray, n: int, p: int) -> np.ndarray:
    """(n, k): `values`' first p rows, each held over its physics step, the last repeated for
    the samples after them (the state after the final step has no control of its own)."""
    out = np.zeros((n, values.shape[1]))
    out[:p] = values[:p]
    if p:
        out[p:] = values[p - 1]
    return out


def signals(episode, task, *, mass: float) -> dict[str, np.ndarray]:
    """The named signals at physics rate, (p + 1,) each, from an Episode's arrays.

    Controls and forces are held over each physics step; the last sample repeats the last
    step's (the state after the final step has no control of its own).
    """
    states = episode.physics_states
    n = len(states)
    p = len(episode.physics_controls)

    def held(values: np.ndarray) -> np.ndarray:
        return _held(values, n, p)

    controls = held(episode.physics_controls)
    per_interval = episode.steps_per_interval
    kicks = episode.weather.kicks[:, 2:] / task.dt
    force = mass * np.repeat(kicks, per_interval, axis=0)[:p]
    if episode.weather.gust is not None:
        force = force + mass * episode.weather.gust[:p]
    force = held(force)
    air = held(episode.weather.air[:p]) if episode.weather.air is not None else np.zeros((n, 2))
    position = states[:, :2]
    return {
        "t": episode.physics_times, "px": states[:, 0], "py": states[:, 1],
        "vx": states[:, 2], "vy": states[:, 3],
        "dist": np.linalg.norm(position - task.x_goal[:2], axis=1),
        "speed": np.hypot(states[:, 2], states[:, 3]),
        "ux": controls[:, 0], "uy": controls[:, 1],
        "unorm": np.hypot(controls[:, 0], controls[:, 1]), "a_max": np.full(n, task.a_max),
        "wind_fx": force[:, 0], "wind_fy": force[:, 1], "air_vx": air[:, 0], "air_vy": air[:, 1],
    }


def _robot(scenario):
    """The scenario's robot definition, or None for the point mass (whose signals and shipped
    requirements are its own, held bit for bit)."""
    from harness import robots

    return None if scenario.robot == robots.DEFAULT else robots.get(scenario.robot)


def _velocity(robot) -> list[int]:
    """The state indices of the position's velocity: the state is the joints' qpos then their
    qvel (one each), so the qvel of position i is state len(joints) + i."""
    return [len(robot.joints) + i for i in robot.position]


def robot_signal_units(robot) -> tuple[tuple[str, str], ...]:
    """(name, unit) of every signal of a robot other than the point mass, in the order an
    unknown signal's message lists them.

    Raises:
      RequirementError: two signals of the robot would take one name (a channel named as a
        derived signal: `dist`, `fuel`, ...).
    """
    from harness.robots import Box

    position_unit = robot.states[robot.position[0]].unit
    control_unit = robot.controls[0].unit
    out = [("t", "s"), *((c.name, c.unit) for c in robot.states),
           *((c.name, c.unit) for c in robot.controls), ("dist", position_unit)]
    if robot.drawing.heading is not None:
        out.append(("heading_error", "rad"))
    out += [("speed", robot.states[_velocity(robot)[0]].unit), ("fuel", f"{control_unit} s"),
            ("u_max", control_unit), ("u_min", control_unit)]
    if isinstance(robot.control_set, Box):
        out += [("u_high", control_unit), ("u_low", control_unit)]
    else:
        out += [("unorm", control_unit), ("u_radius", control_unit)]
    out += [(f"wind_{c.name}", c.unit) for c in robot.disturbances]
    names = [name for name, _ in out]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise RequirementError(f"robot {robot.name}: two of its signals are named "
                               f"{repeated[0]!r} (a channel takes the name of another channel "
                               f"or of a derived signal); rename the channel")
    return tuple(out)


def signal_units(scenario) -> tuple[tuple[str, str], ...] | None:
    """(name, unit) of the scenario's robot's signals; None for the point mass's (SIGNALS)."""
    robot = _robot(scenario)
    return None if robot is None else robot_signal_units(robot)


def _wrap(angle: np.ndarray) -> np.ndarray:
    """An angle to (-pi, pi]."""
    return np.pi - np.remainder(np.pi - angle, 2 * np.pi)


def robot_signals(episode, scenario, robot=None) -> dict[str, np.ndarray]:
    """The named signals of a robot other than the point mass at physics rate, (p + 1,) each,
    from an Episode's arrays and the robot's definition (robot_signal_units names them).

    Controls and the wind are held over each physics step as the runner applies them (the
    kick of interval k over its steps, a force gust at its step); the last sample repeats the
    last step's. fuel at sample i is the impulse spent before it, sum |u| h over steps < i
    (0 at t = 0, the run's `fuel` at the end).
    """
    from harness.robots import Box

    robot = robot or _robot(scenario)
    task = scenario.task
    states = episode.physics_states
    n = len(states)
    p = len(episode.physics_controls)
    h = (episode.physics_times[1] - episode.physics_times[0] if n > 1
         else scenario.sim.timestep)

    def held(values: np.ndarray) -> np.ndarray:
        return _held(values, n, p)

    controls = held(episode.physics_controls)
    error = robot.goal_error(states, task.x_goal)
    out = {"t": episode.physics_times}
    out.update({c.name: states[:, i] for i, c in enumerate(robot.states)})
    out.update({c.name: controls[:, i] for i, c in enumerate(robot.controls)})
    out["dist"] = np.linalg.norm(error[:, list(robot.position)], axis=1)
    if robot.drawing.heading is not None:
        # goal_error wraps its angles; wrapped here too, for a robot whose goal_error does not.
        out["heading_error"] = np.abs(_wrap(error[:, robot.drawing.heading]))
    out["speed"] = np.linalg.norm(states[:, _velocity(robot)], axis=1)
    out["fuel"] = np.concatenate([[0.0], np.cumsum(
        np.abs(episode.physics_controls).sum(axis=1)) * h])
    out["u_max"], out["u_min"] = controls.max(axis=1), controls.min(axis=1)
    limits = robot.control_set
    if isinstance(limits, Box):
        out["u_high"], out["u_low"] = np.full(n, limits.high(task)), np.full(n, limits.low)
    else:
        out["unorm"] = np.linalg.norm(controls, axis=1)
        out["u_radius"] = np.full(n, limits.radius(task))
    weather = episode.weather
    force = np.repeat(weather.kicks, episode.steps_per_interval, axis=0)[:p]
    if weather.gust is not None:
        # As the plant pushes it: mass * gust on the first two channels (F_x, F_y) at each step.
        from harness.plants.mujoco_robot import body_mass  # MuJoCo only where gusts are on

        force = force.copy()
        force[:, :2] += body_mass(str(scenario.sim.model_path), robot.body) * weather.gust[:p]
    force = held(force)
    out.update({f"wind_{c.name}": force[:, i] for i, c in enumerate(robot.disturbances)})
    return out


def run_signals(run) -> dict[str, np.ndarray]:
    """The signals of a Run's episode, of whichever robot it flew."""
    scenario = run.scenario
    if _robot(scenario) is None:
        return signals(run.episode, scenario.task, mass=scenario.sim.mass)
    return robot_signals(run.episode, scenario)


def shipped(scenario) -> dict[str, str]:
    """The named requirements that ship with the scenarios, for this one's duration.

    bound: the norm bound at every physics step, to the relative 1e-7 the harness allows a
    solver's point on the cone (metrics.BOUND_RTOL: bound_violation_steps counts the same);
    arrives: inside the 0.5 m ball around the goal for the episode's last second; wall: never
    below y = -1 m, a keep-out 1 m below the seed's plan (which never goes below y = 0): a
    controller that holds the plan keeps clear, one that drifts in the wind crosses it.
    """
    duration = scenario.n_intervals * scenario.task.dt
    start = max(0.0, duration - 1.0)
    robot = _robot(scenario)
    if robot is not None:
        return _robot_shipped(robot, start, duration)
    return {
        # 1 + metrics.BOUND_RTOL, written out (metrics imports this module; a test holds it).
        "bound": "always (unorm <= 1.0000001 * a_max)",
        "arrives": f"always[{_seconds(start)},{_seconds(duration)}] (dist <= 0.5)",
        "wall": "always (py >= -1)",
    }


def _robot_shipped(robot, start: float, duration: float) -> dict[str, str]:
    """A robot's own: bound (its control set's limit at every physics step), for a Box
    bound_low too (its lower limit: a one-way thruster never pulls), and arrives (inside
    robot.arrives_radius of the goal position for the episode's last second).

    A Box's limits allow what bound_violation_steps allows: a thrust counts as outside its box
    beyond robots.BOX_ATOL (1e-9, absolute, in the control's units: the controllers
    clip to the box and MuJoCo clamps ctrl, so only rounding is left). So `bound` and
    `bound_low` both hold exactly when the episode has no box violation, and `bound`'s
    robustness is the headroom u_high + BOX_ATOL - max u (the lower limit is its own
    requirement: a thruster is idle at some step of nearly every episode, which would pin a
    joint robustness at BOX_ATOL). A relative 1e-7 like the norm ball's (metrics.BOUND_RTOL,
    for a solver's point on the cone) would pass 1.5e-7 N over the free-flyer's 1.5 N, which
    the metric counts. A NormBall takes the point mass's relative 1 + BOUND_RTOL.
    """
    from harness.robots import BOX_ATOL, Box

    if isinstance(robot.control_set, Box):
        tolerance = repr(BOX_ATOL)  # 1e-09: the shortest text of the same float
        limits = {"bound": f"always (u_max <= u_high + {tolerance})",
                  "bound_low": f"always (u_min >= u_low - {tolerance})"}
    else:
        limits = {"bound": "always (unorm <= 1.0000001 * u_radius)"}
    return {**limits,
            "arrives": f"always[{_seconds(start)},{_seconds(duration)}] "
                       f"(dist <= {robot.arrives_radius:g})"}


def _not_shipped(label: str, name: str, formula: str, scenario) -> None:
    """A user's requirement may not take a shipped one's name: it would replace it silently
    (a check or --fails naming `bound` would judge the user's formula). The shipped formula
    itself is that requirement (validate passes a check's as NAME=FORMULA)."""
    known = shipped(scenario)
    if name in known and formula != known[name]:
        raise RequirementError(f"{label}: {name!r} is the name of a shipped requirement "
                               f"({known[name]}); give yours another name, or the shipped "
                               f"name alone to use it")


def _seconds(value: float) -> str:
    """A time as the shortest decimal that is the same float (0.1 * 51 is 5.1, not 5.1000..1)."""
    return format(round(value, 9), "g")


METRIC = "requirement:"  # how a check or --fails names a requirement: requirement:NAME


def requirement_of(metric: str) -> str | None:
    """NAME of a `requirement:NAME` metric (a check's, --fails'), else None: the one place that
    reads the form."""
    text = metric.strip()
    return text[len(METRIC):].strip() if text.startswith(METRIC) else None


def column(name: str) -> str:
    """The campaign column of requirement NAME's robustness."""
    return f"req_{name}"


def parse_require(text: str, scenario) -> tuple[str, str]:
    """`--require NAME=FORMULA`, or a shipped NAME alone, as (name, formula).

    Raises:
      RequirementError: no name, or a bare name that is not a shipped one.
    """
    name, sep, formula = text.partition("=")
    name = name.strip()
    if not sep:
        known = shipped(scenario)
        if name not in known:
            raise RequirementError(f"--require {text!r}: give NAME=FORMULA, or one of the shipped "
                                   f"requirements: {', '.join(known)}")
        return name, known[name]
    if not name:
        raise RequirementError(f"--require {text!r}: no name before '='; give NAME=FORMULA")
    if not NAME.match(name) and any(c in name for c in "<>!()[ "):
        # The '=' found is a comparison's (`always (dist <= 1)`): the name is missing.
        raise RequirementError(f"--require {text!r}: give NAME=FORMULA, a name first (e.g. "
                               f"near={text.strip()})")
    _not_shipped(f"--require {text!r}", name, formula.strip(), scenario)
    return name, formula.strip()


def compile_all(scenario) -> tuple[Compiled, ...]:
    """Every requirement of the scenario, checked for its episode length and timestep."""
    from harness.plants.analytic import steps_per_interval

    n_samples = scenario.n_intervals * steps_per_interval(scenario.task.dt,
                                                         scenario.sim.timestep) + 1
    if not scenario.requirements:
        return ()
    units = signal_units(scenario)
    robot = None if units is None else scenario.robot
    return tuple(compile_requirement(name, formula, timestep=scenario.sim.timestep,
                                     n_samples=n_samples, signals=units, robot=robot)
                 for name, formula in scenario.requirements)


def warnings(scenario) -> list[str]:
    """The scenario's requirements' warnings (a min or max over margins in different units),
    for a command to print once before its episodes."""
    return [c.warning for c in compile_all(scenario) if c.warning]


def report(run) -> dict:
    """The run JSON's `requirements`: {NAME: {formula, robustness, satisfied}}. A diverged
    episode has no robustness (null) and is not satisfied: its signals end where physics did."""
    compiled = compile_all(run.scenario)
    if not compiled:
        return {}
    episode = run.episode
    if episode.divergence is not None:
        return {c.name: {"formula": c.formula, "robustness": None, "satisfied": False}
                for c in compiled}
    values = run_signals(run)
    out = {}
    for c in compiled:
        rho = robustness(c, values)
        out[c.name] = {"formula": c.formula, "robustness": rho if math.isfinite(rho) else None,
                       "satisfied": bool(rho >= 0) if math.isfinite(rho) else False}
        if not math.isfinite(rho):
            # sqrt of a negative, 0/0, a bound of 1e400: the formula has no margin to give.
            out[c.name]["undefined"] = str(rho)
    return out
