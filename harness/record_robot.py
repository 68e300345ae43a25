"""What a recording holds for a robot other than the point mass, drawn from its definition
(harness.robots: Drawing, control set, goal error): the 2-D world (the plan, the executed path,
the body turned by its heading, its thrusts as plumes at the thrusters, the MPC's predicted
horizon) and the time series (every thrust against its box, the position and heading errors,
the fuel spent, the wind's wrench, the model residual, solve times). harness.record lays them
out and writes them, as it does the point mass's (harness.record_entities)."""

from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from harness import robots
from harness.experiment import Run
from harness.record_entities import (
    EXECUTED,
    HORIZON,
    LIMIT,
    PLANNED,
    _horizons,
    _log_path,
    _log_requirements,
    _log_solve_times,
    _log_world_frame,
    _root,
    _times,
    world_view,
)

# A full thrust (1.5 N) draws a 0.3 m plume, twice the hull's half side: visible beside the
# body without hiding the path. Plumes (the exhaust, against the thrust) point away from the
# hull: a thrust arrow at a corner lies along the hull's edge and reads as a second outline.
THRUST_ARROW = 0.2  # m per N
THRUST = [240, 120, 30]
HEADING = [20, 20, 20]


def _body(run: Run, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2, 2) rotations body -> world at each state (identity without a heading) and
    (n, 2) positions."""
    drawing = robots.get(run.scenario.robot).drawing
    angle = (states[:, drawing.heading] if drawing.heading is not None
             else np.zeros(len(states)))
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    return rotation, states[:, :2]


def log_run(recording: rr.RecordingStream, run: Run, *, prefix: str = "") -> None:
    """Log one run's arrays under /<prefix>: the world first, then the series."""
    root, times = _root(prefix), _times(run)
    _log_world_frame(recording, root)
    _log_references(recording, run, root)
    _log_path(recording, run, root, times)
    _log_body_and_thrusts(recording, run, root, times)
    strips = _horizons(run)
    if strips is not None:
        recording.send_columns(f"{root}/world/horizon", indexes=times.calls,
                               columns=rr.LineStrips2D.columns(strips=np.stack(strips)))
        recording.log(f"{root}/world/horizon",
                      rr.LineStrips2D.from_fields(colors=HORIZON, radii=0.01), static=True)
    _log_series(recording, run, root, times)
    if run.scenario.requirements:
        _log_requirements(recording, run, root, times.physics)
    _log_solve_times(recording, run, root, times)


def _log_references(recording: rr.RecordingStream, run: Run, root: str) -> None:
    task = run.scenario.task
    if run.plan is not None:
        recording.log(f"{root}/world/plan",
                      rr.LineStrips2D(run.plan.states[None, :, :2], colors=PLANNED,
                                      radii=0.008, labels="plan"), static=True)
    turns = robots.get(run.scenario.robot).drawing.heading is not None
    for name, state, colour in (("start", task.x_start, [60, 60, 60]),
                                ("goal", task.x_goal, [20, 150, 20])):
        rotation, position = _body(run, state[None, :])
        recording.log(f"{root}/world/{name}", rr.Points2D(position, radii=0.03, colors=colour,
                                                           labels=name), static=True)
        if turns:  # a heading to reach: drawn as the body's x axis there
            recording.log(f"{root}/world/{name}_heading",
                          rr.Arrows2D(origins=position, vectors=0.25 * rotation[:, :, 0],
                                      colors=colour, radii=0.008), static=True)
    recording.log(f"{root}/world/executed",
                  rr.LineStrips2D(run.episode.physics_states[None, :, :2],
                                  colors=EXECUTED + [90], radii=0.005), static=True)


def _log_body_and_thrusts(recording: rr.RecordingStream, run: Run, root: str,
                          times) -> None:
    """The body's outline turned by its heading at each call, its heading as an arrow, and
    each thruster's thrust as a plume from the thruster, against its force, its length the
    thrust."""
    episode = run.episode
    drawing = robots.get(run.scenario.robot).drawing
    rotation, position = _body(run, episode.states[:-1])
    outline = np.array(drawing.outline + drawing.outline[:1])  # closed
    strips = position[:, None, :] + np.einsum("nij,kj->nki", rotation, outline)
    recording.send_columns(f"{root}/world/body", indexes=times.calls,
                           columns=rr.LineStrips2D.columns(strips=strips))
    recording.log(f"{root}/world/body", rr.LineStrips2D.from_fields(colors=EXECUTED,
                                                                    radii=0.008), static=True)
    if drawing.heading is not None:
        recording.send_columns(f"{root}/world/heading", indexes=times.calls,
                               columns=rr.Arrows2D.columns(origins=position,
                                                           vectors=0.25 * rotation[:, :, 0]))
        recording.log(f"{root}/world/heading", rr.Arrows2D.from_fields(colors=HEADING, radii=0.006),
                      static=True)
    if drawing.thruster_positions is None:
        return
    where = np.array(drawing.thruster_positions)
    along = np.array(drawing.thruster_directions)
    n, m = len(position), len(where)
    origins = position[:, None, :] + np.einsum("nij,kj->nki", rotation, where)
    vectors = (-THRUST_ARROW * episode.controls[:, :, None]
               * np.einsum("nij,kj->nki", rotation, along))
    recording.send_columns(f"{root}/world/thrust", indexes=times.calls,
                           columns=rr.Arrows2D.columns(
                               origins=origins.reshape(-1, 2),
                               vectors=vectors.reshape(-1, 2)).partition([m] * n))
    recording.log(f"{root}/world/thrust", rr.Arrows2D.from_fields(colors=THRUST, radii=0.006),
                  static=True)


def _log_series(recording: rr.RecordingStream, run: Run, root: str, times) -> None:
    """Thrusts at physics rate against the box's top, errors, cumulative fuel, the wind's
    wrench per interval, and the model residual per call."""
    episode, task = run.episode, run.scenario.task
    robot = robots.get(run.scenario.robot)
    names = [c.name for c in robot.controls]
    recording.send_columns(f"{root}/control/thrust", indexes=[times.held],
                           columns=rr.Scalars.columns(scalars=episode.physics_controls))
    recording.log(f"{root}/control/thrust", rr.SeriesLines(names=names), static=True)
    ends = rr.TimeColumn("sim_time", duration=episode.physics_times[[0, -1]])
    high = robot.control_set.high(task)
    recording.send_columns(f"{root}/control/f_max", indexes=[ends],
                           columns=rr.Scalars.columns(scalars=[high, high]))
    recording.log(f"{root}/control/f_max", rr.SeriesLines(names="f_max", colors=LIMIT),
                  static=True)
    error = robot.goal_error(episode.physics_states, task.x_goal)
    series = {"error/position": (np.linalg.norm(error[:, list(robot.position)], axis=1),
                                 "position error [m]")}
    if robot.drawing.heading is not None:
        series["error/heading"] = (np.degrees(np.abs(error[:, robot.drawing.heading])),
                                   "heading error [deg]")
    h = run.scenario.sim.timestep
    fuel = np.concatenate([[0.0], np.cumsum(np.abs(episode.physics_controls).sum(axis=1) * h)])
    series["fuel/spent"] = (fuel, "fuel spent [N s]")
    for entity, (values, label) in series.items():
        recording.send_columns(f"{root}/{entity}", indexes=[times.physics],
                               columns=rr.Scalars.columns(scalars=values))
        recording.log(f"{root}/{entity}", rr.SeriesLines(names=label), static=True)
    kicks = episode.disturbances
    starts = np.arange(len(kicks)) * episode.steps_per_interval * h
    recording.send_columns(f"{root}/wind/kick", indexes=[rr.TimeColumn("sim_time",
                                                                       duration=starts)],
                           columns=rr.Scalars.columns(scalars=kicks))
    recording.log(f"{root}/wind/kick", rr.SeriesLines(
        names=[str(c) for c in robot.disturbances]), static=True)
    recording.send_columns(f"{root}/residual/model", indexes=times.calls,
                           columns=rr.Scalars.columns(
                               scalars=np.linalg.norm(episode.model_residual, axis=1)))
    recording.log(f"{root}/residual/model",
                  rr.SeriesLines(names="||physics - RK4 model|| per hold"), static=True)


def views(run: Run, prefix: str, bounds: rrb.VisualBounds2D, *, compact: bool) -> list:
    """The blueprint's views of one run: the world, the thrusts, and (not compact) the
    errors, fuel, wind, residual and solve times."""
    base = _root(prefix)
    title = f"{run.scenario.name} ({run.scenario.controller}, {run.scenario.robot})"
    shown = "path, " + ("" if run.plan is None else "plan, ") + "body, thrusts" + (
        "" if _horizons(run) is None else ", MPC horizon")
    world = world_view(f"{title}: {shown}", base, bounds)
    control = rrb.TimeSeriesView(name=f"{run.scenario.name}: thrusts [N] and f_max",
                                 origin=f"{base}/control")
    if compact:
        return [world, control]
    return [world, control,
            rrb.TimeSeriesView(name="position error [m]", origin=f"{base}/error/position"),
            *([] if robots.get(run.scenario.robot).drawing.heading is None else
              [rrb.TimeSeriesView(name="heading error [deg]", origin=f"{base}/error/heading")]),
            rrb.TimeSeriesView(name="fuel spent [N s]", origin=f"{base}/fuel"),
            rrb.TimeSeriesView(name="wind: kick force [N] and torque [N m]",
                               origin=f"{base}/wind"),
            rrb.TimeSeriesView(name="model residual per hold", origin=f"{base}/residual"),
            rrb.TimeSeriesView(name="controller call and solve time [ms]",
                               origin=f"{base}/solve")] + (
        [rrb.TimeSeriesView(name="requirements: robustness over time (< 0: broken)",
                            origin=f"{base}/requirements")] if run.scenario.requirements else [])
