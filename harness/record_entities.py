"""What a run's recording holds, entity by entity: the 2-D world (path, plan, horizon, robot,
arrows for the control, the wind, the air and the offset-free MPC's push estimate,
requirements' balls and walls) and the time series (controls against a_max, wind, distance to
the goal, requirements' robustness, model residual, solve times). harness.record streams,
lays out and writes them.

Timelines: `sim_time` (a duration; physics-rate and control-rate data) and `step` (the
controller call index; control-rate data only).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import rerun as rr

from harness import requirements
from harness.experiment import Run

# Arrow lengths in the 2-D view, chosen so that a_max and a typical gust (|w| / dt ~ 4 N) both
# draw about half a metre: 1 m per unit would hide the path under the arrows.
CONTROL_ARROW = 0.25  # m per m/s^2
WIND_ARROW = 0.1  # m per N
AIR_ARROW = 0.2  # m per m/s: a 2.5 m/s breeze draws half a metre
PUSH_ARROW = 0.4  # m per N: the offset-free MPC's estimate of mpc-air's ~1.3 N drag, half a metre

EXECUTED = [70, 130, 230]
PLANNED = [150, 150, 150]
HORIZON = [240, 120, 30]
CONTROL = [220, 50, 50]
WIND = [40, 160, 90]
AIR = [90, 200, 230]
PUSH = [[180, 180, 180], [110, 110, 110]]  # x, y; the arrow takes the first
PUSH_ESTIMATE = [[230, 60, 230], [150, 70, 250]]
LIMIT = [230, 230, 230]
REQUIREMENT = [200, 60, 200]


def _root(prefix: str) -> str:
    """The entity root of a run: "" (the recording's root) or "/<prefix>"."""
    return f"/{prefix}" if prefix else ""


def world_view(name: str, base: str, bounds):
    """A run's 2-D world view: the path shows everything up to the time cursor (a trail); the
    robot, arrows and the MPC horizon show their latest value, so they move with the cursor."""
    import rerun.blueprint as rrb

    trail = rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.cursor_relative())
    return rrb.Spatial2DView(name=name, origin=base or "/", contents="$origin/world/**",
                             visual_bounds=bounds,
                             overrides={f"{base}/world/path": rrb.VisibleTimeRanges([trail])})


class _Times(NamedTuple):
    """The index columns a run's entities are sent on (each used by several families)."""

    physics: rr.TimeColumn  # sim_time at every physics step, the final state included
    held: rr.TimeColumn  # sim_time at every physics step that applies a control
    calls: list[rr.TimeColumn]  # sim_time and step at every controller call


def _times(run: Run) -> _Times:
    episode = run.episode
    return _Times(physics=rr.TimeColumn("sim_time", duration=episode.physics_times),
                  held=rr.TimeColumn("sim_time", duration=episode.physics_times[:-1]),
                  calls=[rr.TimeColumn("sim_time", duration=episode.times),
                         rr.TimeColumn("step", sequence=np.arange(len(episode.times)))])


def log_run(recording: rr.RecordingStream, run: Run, *, prefix: str = "") -> None:
    """Log one run's arrays under /<prefix> (the root when prefix is empty), one entity family
    at a time: the 2-D world first, then the time series."""
    root, times = _root(prefix), _times(run)
    _log_world_frame(recording, root)
    _log_references(recording, run, root)
    _log_path(recording, run, root, times)
    _log_robot_and_control(recording, run, root, times)
    _log_wind_arrows(recording, run, root)
    _log_air_arrows(recording, run, root, times)
    _log_pushes(recording, run, root, times)
    _log_horizons(recording, run, root, times)
    _log_control_series(recording, run, root, times)
    _log_wind_series(recording, run, root, times)
    _log_distance(recording, run, root, times)
    if run.scenario.requirements:
        _log_requirements(recording, run, root, times.physics)
    _log_residuals(recording, run, root, times)
    _log_solve_times(recording, run, root, times)


def _log_world_frame(recording: rr.RecordingStream, root: str) -> None:
    """Rerun's 2-D views draw +y down (rerun-io/rerun#1387: no view coordinates for 2-D),
    which showed every path upside down against the report's figures. The world is drawn
    through a mirror in y instead, into the view's origin (the run's root): +y is up on screen,
    and the logged positions stay the physics' own."""
    recording.log(f"{root}/world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)


def _log_references(recording: rr.RecordingStream, run: Run, root: str) -> None:
    """The static references of the 2-D world: the plan, start and goal, the whole executed
    path (faint, under the trail)."""
    task = run.scenario.task
    if run.plan is not None:
        recording.log(f"{root}/world/plan",
                      rr.LineStrips2D(run.plan.states[None, :, :2], colors=PLANNED, radii=0.015,
                                      labels="trajectory plan"), static=True)
    start_label = "start" if run.plan is not None else "start (no feasible reference plan)"
    recording.log(f"{root}/world/start", rr.Points2D([task.x_start[:2]], radii=0.08,
                                                       colors=[60, 60, 60], labels=start_label),
                  static=True)
    recording.log(f"{root}/world/goal", rr.Points2D([task.x_goal[:2]], radii=0.08,
                                                      colors=[20, 150, 20], labels="goal"),
                  static=True)
    recording.log(f"{root}/world/executed",
                  rr.LineStrips2D(run.episode.physics_states[None, :, :2],
                                  colors=EXECUTED + [90], radii=0.01), static=True)


def _log_path(recording: rr.RecordingStream, run: Run, root: str, times: _Times) -> None:
    """The executed path at physics rate (the blueprint shows it as a trail to the cursor)."""
    recording.send_columns(f"{root}/world/path", indexes=[times.physics],
                           columns=rr.Points2D.columns(
                               positions=run.episode.physics_states[:, :2]))
    recording.log(f"{root}/world/path", rr.Points2D.from_fields(radii=0.02, colors=EXECUTED),
                  static=True)


def _log_robot_and_control(recording: rr.RecordingStream, run: Run, root: str,
                           times: _Times) -> None:
    """The robot at each controller call and its control as an arrow from it."""
    episode = run.episode
    robot = episode.states[:-1, :2]
    recording.send_columns(f"{root}/world/robot", indexes=times.calls,
                           columns=rr.Points2D.columns(positions=robot))
    recording.log(f"{root}/world/robot", rr.Points2D.from_fields(radii=0.1, colors=EXECUTED),
                  static=True)
    recording.send_columns(
        f"{root}/world/control", indexes=times.calls,
        columns=rr.Arrows2D.columns(origins=robot, vectors=CONTROL_ARROW * episode.controls))
    recording.log(f"{root}/world/control", rr.Arrows2D.from_fields(colors=CONTROL, radii=0.02),
                  static=True)


def _wind_force(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """(interval start times, (n, 2) force in N) of the kicks of the intervals flown: fewer
    than the kicks drawn when the episode diverged. mass * w_k[v] / dt pushes over interval k."""
    episode, task = run.episode, run.scenario.task
    starts = episode.physics_times[:-1:episode.steps_per_interval]
    force = run.scenario.sim.mass * episode.disturbances[:len(starts), 2:] / task.dt
    return starts, force


def _log_wind_arrows(recording: rr.RecordingStream, run: Run, root: str) -> None:
    """The wind force as an arrow at the start of each interval, from the robot there."""
    starts, force = _wind_force(run)
    recording.send_columns(
        f"{root}/world/wind", indexes=[rr.TimeColumn("sim_time", duration=starts)],
        columns=rr.Arrows2D.columns(origins=run.episode.interval_states[:len(starts), :2],
                                    vectors=WIND_ARROW * force))
    recording.log(f"{root}/world/wind", rr.Arrows2D.from_fields(colors=WIND, radii=0.02),
                  static=True)


def _log_air_arrows(recording: rr.RecordingStream, run: Run, root: str, times: _Times) -> None:
    """The air the robot meets at each controller call (the kicks are zero in air)."""
    episode = run.episode
    if episode.weather.air is None:
        return
    calls = np.arange(len(episode.times)) * episode.replan_every
    recording.send_columns(
        f"{root}/world/air", indexes=times.calls,
        columns=rr.Arrows2D.columns(origins=episode.states[:-1, :2],
                                    vectors=AIR_ARROW * episode.weather.air[calls]))
    recording.log(f"{root}/world/air", rr.Arrows2D.from_fields(colors=AIR, radii=0.02),
                  static=True)


def _log_pushes(recording: rr.RecordingStream, run: Run, root: str, times: _Times) -> None:
    """The offset-free MPC's estimated push beside the push the model lacked over each hold
    (from the true states), both as forces at PUSH_ARROW, so the observer's convergence shows
    in the view and in the series."""
    pushes = _pushes(run)
    if pushes is None:
        return
    estimated, true = pushes
    robot = run.episode.states[:-1, :2]
    for name, vectors, colors, label, width in (
            ("push_estimate", estimated, PUSH_ESTIMATE, "estimated push", 2.5),
            ("push", true, PUSH, "push over the hold", 1.0)):
        recording.send_columns(
            f"{root}/world/{name}", indexes=times.calls,
            columns=rr.Arrows2D.columns(origins=robot, vectors=PUSH_ARROW * vectors))
        recording.log(f"{root}/world/{name}", rr.Arrows2D.from_fields(colors=colors[0],
                                                                     radii=0.025),
                      static=True)
        recording.send_columns(f"{root}/disturbance/{name}", indexes=times.calls,
                               columns=rr.Scalars.columns(scalars=vectors))
        recording.log(f"{root}/disturbance/{name}",
                      rr.SeriesLines(names=[f"{label} F_x [N]", f"{label} F_y [N]"],
                                     colors=colors, widths=[width, width]), static=True)


def _log_horizons(recording: rr.RecordingStream, run: Run, root: str, times: _Times) -> None:
    """The MPC's predicted path at each controller call (it moves with the cursor)."""
    strips = _horizons(run)
    if strips is None:
        return
    if len({strip.shape for strip in strips}) == 1:
        strips = np.stack(strips)  # rerun converts one array whole, a list strip by strip
    recording.send_columns(f"{root}/world/horizon", indexes=times.calls,
                           columns=rr.LineStrips2D.columns(strips=strips))
    recording.log(f"{root}/world/horizon",
                  rr.LineStrips2D.from_fields(colors=HORIZON, radii=0.02), static=True)


def _log_control_series(recording: rr.RecordingStream, run: Run, root: str,
                        times: _Times) -> None:
    """u_x, u_y and ||u|| held at physics rate (the zero-order-hold staircase), and a_max as
    a limit line over the episode."""
    episode, a_max = run.episode, run.scenario.task.a_max
    controls = episode.physics_controls
    norms = np.linalg.norm(controls, axis=1)
    recording.send_columns(f"{root}/control/u", indexes=[times.held],
                           columns=rr.Scalars.columns(scalars=np.column_stack(
                               [controls, norms])))
    recording.log(f"{root}/control/u", rr.SeriesLines(names=["u_x", "u_y", "||u||"],
                                                      colors=[[200, 80, 60], [60, 80, 200],
                                                              [30, 160, 30]]), static=True)
    limit_times = rr.TimeColumn("sim_time", duration=episode.physics_times[[0, -1]])
    recording.send_columns(f"{root}/control/a_max", indexes=[limit_times],
                           columns=rr.Scalars.columns(scalars=[a_max, a_max]))
    recording.log(f"{root}/control/a_max", rr.SeriesLines(names="a_max", colors=LIMIT,
                                                          widths=1.5), static=True)


def _log_wind_series(recording: rr.RecordingStream, run: Run, root: str,
                     times: _Times) -> None:
    """The kicks' force (constant over each interval: two points per interval draw the
    staircase exactly), and the gust force and the air velocity at physics rate."""
    episode = run.episode
    starts, force = _wind_force(run)
    edges = episode.physics_times[::episode.steps_per_interval][:len(starts) + 1]
    recording.send_columns(
        f"{root}/wind/force",
        indexes=[rr.TimeColumn("sim_time", duration=np.column_stack(
            [edges[:-1], edges[1:] - 1e-9]).ravel())],
        columns=rr.Scalars.columns(scalars=np.repeat(force, 2, axis=0)))
    recording.log(f"{root}/wind/force", rr.SeriesLines(names=["F_x [N]", "F_y [N]"]),
                  static=True)
    weather = episode.weather
    p = len(episode.physics_controls)
    if weather.gust is not None:
        recording.send_columns(f"{root}/wind/gust", indexes=[times.held],
                               columns=rr.Scalars.columns(
                                   scalars=run.scenario.sim.mass * weather.gust[:p]))
        recording.log(f"{root}/wind/gust", rr.SeriesLines(names=["gust F_x [N]",
                                                                 "gust F_y [N]"]), static=True)
    if weather.air is not None:
        recording.send_columns(f"{root}/wind/air", indexes=[times.held],
                               columns=rr.Scalars.columns(scalars=weather.air[:p]))
        recording.log(f"{root}/wind/air", rr.SeriesLines(names=["air v_x [m/s]",
                                                                "air v_y [m/s]"]), static=True)


def _log_distance(recording: rr.RecordingStream, run: Run, root: str, times: _Times) -> None:
    """The distance to the goal at physics rate."""
    positions = run.episode.physics_states[:, :2]
    distance = np.linalg.norm(positions - run.scenario.task.x_goal[:2], axis=1)
    recording.send_columns(f"{root}/error/distance_to_goal", indexes=[times.physics],
                           columns=rr.Scalars.columns(scalars=distance))
    recording.log(f"{root}/error/distance_to_goal", rr.SeriesLines(names="distance to goal [m]"),
                  static=True)


def _log_residuals(recording: rr.RecordingStream, run: Run, root: str, times: _Times) -> None:
    """The one-step model residual at each call and, with a twin, ||MuJoCo - analytic||."""
    residual = np.linalg.norm(run.episode.model_residual, axis=1)
    recording.send_columns(f"{root}/residual/model", indexes=times.calls,
                           columns=rr.Scalars.columns(scalars=residual))
    recording.log(f"{root}/residual/model",
                  rr.SeriesLines(names="||plant - ZOH model|| per step"), static=True)
    if run.twin_difference is not None:
        recording.send_columns(f"{root}/residual/twin", indexes=times.calls,
                               columns=rr.Scalars.columns(scalars=np.linalg.norm(
                                   run.twin_difference[:-1], axis=1)))
        recording.log(f"{root}/residual/twin", rr.SeriesLines(names="||MuJoCo - analytic||"),
                      static=True)


def _log_solve_times(recording: rr.RecordingStream, run: Run, root: str,
                     times: _Times) -> None:
    """The wall time of every controller call, and the solve time of each call that reported
    one, in ms."""
    episode = run.episode
    recording.send_columns(f"{root}/solve/act_ms", indexes=times.calls,
                           columns=rr.Scalars.columns(scalars=episode.act_times * 1e3))
    recording.log(f"{root}/solve/act_ms", rr.SeriesLines(names="controller call [ms]"),
                  static=True)
    solved = np.isfinite(episode.solve_times)
    if not solved.any():
        return
    recording.send_columns(
        f"{root}/solve/time_ms",
        indexes=[rr.TimeColumn("sim_time", duration=episode.times[solved]),
                 rr.TimeColumn("step", sequence=np.flatnonzero(solved))],
        columns=rr.Scalars.columns(scalars=episode.solve_times[solved] * 1e3))
    recording.log(f"{root}/solve/time_ms", rr.SeriesLines(names="solve time [ms]"),
                  static=True)


def _log_requirements(recording: rr.RecordingStream, run: Run, root: str,
                      sim_time: rr.TimeColumn) -> None:
    """Each requirement's robustness over time (the formula evaluated from each t: where it
    crosses zero is when it breaks), the margin of an `always`/`eventually` body at each t, and
    what can be drawn in the 2-D view: goal balls (`dist <= r`) and walls (`px`/`py` against a
    number)."""
    episode, task = run.episode, run.scenario.task
    if episode.divergence is not None:
        return  # no robustness for a blown-up state (the JSON says null)
    values = requirements.run_signals(run)
    if run.scenario.robot == "point-mass":
        position, walls = [0, 1], ("px", "py")
    else:  # another robot: its position states, by their names
        from harness import robots

        robot = robots.get(run.scenario.robot)
        position = list(robot.position)
        walls = tuple(robot.states[i].name for i in position)
    plane = episode.physics_states[:, position]
    low, high = plane.min(axis=0), plane.max(axis=0)
    span = max(float(np.max(high - low)), 1.0)
    for compiled in requirements.compile_all(run.scenario):
        series = {"robustness": requirements.evaluate(compiled, values)}
        if isinstance(compiled.root, requirements.Temporal):
            series["margin"] = requirements.evaluate(
                requirements.Compiled(compiled.name, compiled.formula, compiled.root.arg,
                                      compiled.timestep, 0), values)
        for what, trace in series.items():
            # Windows cut at the end are +-inf there: drawn as a gap, not as a spike.
            trace = np.where(np.isfinite(trace), trace, np.nan)
            path = f"{root}/requirements/{compiled.name}/{what}"
            recording.send_columns(path, indexes=[sim_time],
                                   columns=rr.Scalars.columns(scalars=trace))
            label = (f"{compiled.name}: robustness of {compiled.formula}" if what == "robustness"
                     else f"{compiled.name}: margin of the body at t")
            recording.log(path, rr.SeriesLines(names=label), static=True)
        for i, (kind, value) in enumerate(requirements.drawable(compiled.root, walls)):
            path = f"{root}/world/requirements/{compiled.name}/{i}"
            if kind == "ball":
                circle = task.x_goal[position] + value * np.column_stack(
                    [np.cos(np.linspace(0, 2 * np.pi, 97)), np.sin(np.linspace(0, 2 * np.pi, 97))])
                recording.log(path, rr.LineStrips2D([circle], colors=REQUIREMENT, radii=0.015),
                              static=True)
            else:
                ends = np.array([low - span, high + span])
                line = ([[value, ends[0, 1]], [value, ends[1, 1]]] if kind == walls[0]
                        else [[ends[0, 0], value], [ends[1, 0], value]])
                recording.log(path, rr.LineStrips2D([line], colors=REQUIREMENT, radii=0.02,
                                                    labels=f"{compiled.name}"), static=True)


def _pushes(run: Run) -> tuple[np.ndarray, np.ndarray] | None:
    """((n, 2) estimated, (n, 2) true) push in N at each call, or None unless every call's
    Prediction carries an estimate. The true push is what moved the robot over the hold
    besides its control: sim.mass ((v_next - v) / tau - u), tau the hold (replan_every
    physics steps): the kick, gust or drag (and any actuation the planner did not expect)."""
    predictions = run.episode.predictions
    if not predictions or any(p is None or p.disturbance is None for p in predictions):
        return None
    episode, mass = run.episode, run.scenario.sim.mass
    n = len(episode.times)
    tau = episode.replan_every * run.scenario.sim.timestep
    velocities = episode.states[:, 2:]
    true = mass * ((velocities[1:n + 1] - velocities[:n]) / tau - episode.controls[:n])
    estimated = mass * np.array([p.disturbance for p in predictions], dtype=float)
    return estimated, true


def _horizons(run: Run) -> list[np.ndarray] | None:
    """The predicted path (N + 1, 2) of every controller call, or None unless every call
    made a prediction (a horizon missing at some steps would be a misleading picture)."""
    predictions = run.episode.predictions
    if any(p is None for p in predictions):
        return None
    return [p.states[:, :2] for p in predictions]
