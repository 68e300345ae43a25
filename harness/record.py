"""Rerun recordings of runs: the only module that imports rerun.

Every run is logged to its own explicit RecordingStream (never the global one), whole series
at a time with send_columns, and saved with a blueprint built here so that the viewer opens on
the seed's figures: the path, the plan and the MPC's horizon in 2-D; the controls against
a_max, the wind, the distance to the goal, solve times and the model residual over time.

Timelines: `sim_time` (a duration; physics-rate and control-rate data) and `step` (the
controller call index; control-rate data only).
"""

from __future__ import annotations

import contextlib
import functools
import importlib.metadata
import json
import os
import signal
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import rerun.chunk as rrc

from harness import requirements
from harness.experiment import Run
from harness.files import OutputError, write_bytes

APPLICATION_ID = "freeflyer-harness"
# Arrow lengths in the 2-D view, chosen so that a_max and a typical gust (|w| / dt ~ 4 N) both
# draw about half a metre: 1 m per unit would hide the path under the arrows.
CONTROL_ARROW = 0.25  # m per m/s^2
WIND_ARROW = 0.1  # m per N
AIR_ARROW = 0.2  # m per m/s: a 2.5 m/s breeze draws half a metre
PUSH_ARROW = 0.4  # m per N: the offset-free MPC's estimate of mpc-air's ~1.3 N drag, half a metre
# Encoding an mpc-wind recording takes ~10 ms: a flush still busy after this long is stuck.
FLUSH_TIMEOUT = 30.0  # s
PACKAGES = ("freeflyer-harness", "mujoco", "numpy", "cvxpy", "clarabel", "rerun-sdk")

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


@functools.cache  # reading package metadata costs ~7 ms, a third of a recording
def versions() -> dict[str, str]:
    found = {}
    for name in PACKAGES:
        try:
            found[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def _root(prefix: str) -> str:
    """The entity root of a run: "" (the recording's root) or "/<prefix>"."""
    return f"/{prefix}" if prefix else ""


def log_run(recording: rr.RecordingStream, run: Run, *, prefix: str = "") -> None:
    """Log one run's arrays under /<prefix> (the root when prefix is empty)."""
    root = _root(prefix)
    episode, task = run.episode, run.scenario.task
    sim_time = rr.TimeColumn("sim_time", duration=episode.physics_times)
    call_time = rr.TimeColumn("sim_time", duration=episode.times)
    call_step = rr.TimeColumn("step", sequence=np.arange(len(episode.times)))
    positions = episode.physics_states[:, :2]

    # 2-D world: static references, the path at physics rate (shown as a trail up to the time
    # cursor), then what changes at each controller call: robot, arrows, MPC horizon.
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
    recording.log(f"{root}/world/executed", rr.LineStrips2D(positions[None], colors=EXECUTED + [90],
                                                              radii=0.01), static=True)
    recording.send_columns(f"{root}/world/path", indexes=[sim_time],
                           columns=rr.Points2D.columns(positions=positions))
    recording.log(f"{root}/world/path", rr.Points2D.from_fields(radii=0.02, colors=EXECUTED),
                  static=True)
    robot = episode.states[:-1, :2]
    recording.send_columns(f"{root}/world/robot", indexes=[call_time, call_step],
                           columns=rr.Points2D.columns(positions=robot))
    recording.log(f"{root}/world/robot", rr.Points2D.from_fields(radii=0.1, colors=EXECUTED),
                  static=True)
    recording.send_columns(
        f"{root}/world/control", indexes=[call_time, call_step],
        columns=rr.Arrows2D.columns(origins=robot, vectors=CONTROL_ARROW * episode.controls))
    recording.log(f"{root}/world/control", rr.Arrows2D.from_fields(colors=CONTROL, radii=0.02),
                  static=True)
    interval_starts = episode.physics_times[:-1:episode.steps_per_interval]
    shown = len(interval_starts)  # fewer than the kicks drawn when the episode diverged
    wind_force = run.scenario.sim.mass * episode.disturbances[:shown, 2:] / task.dt
    recording.send_columns(
        f"{root}/world/wind", indexes=[rr.TimeColumn("sim_time", duration=interval_starts)],
        columns=rr.Arrows2D.columns(origins=episode.interval_states[:shown, :2],
                                    vectors=WIND_ARROW * wind_force))
    recording.log(f"{root}/world/wind", rr.Arrows2D.from_fields(colors=WIND, radii=0.02),
                  static=True)
    if episode.weather.air is not None:
        # The air the robot meets at each controller call (the kicks above are zero in air).
        calls = np.arange(len(episode.times)) * episode.replan_every
        recording.send_columns(
            f"{root}/world/air", indexes=[call_time, call_step],
            columns=rr.Arrows2D.columns(origins=robot,
                                        vectors=AIR_ARROW * episode.weather.air[calls]))
        recording.log(f"{root}/world/air", rr.Arrows2D.from_fields(colors=AIR, radii=0.02),
                      static=True)
    pushes = _pushes(run)
    if pushes is not None:
        # The offset-free MPC's estimated push beside the push the model lacked over each hold
        # (from the true states), both as forces at PUSH_ARROW, so the observer's convergence
        # shows in the view and in the series below.
        estimated, true = pushes
        for name, vectors, colors, label, width in (
                ("push_estimate", estimated, PUSH_ESTIMATE, "estimated push", 2.5),
                ("push", true, PUSH, "push over the hold", 1.0)):
            recording.send_columns(
                f"{root}/world/{name}", indexes=[call_time, call_step],
                columns=rr.Arrows2D.columns(origins=robot, vectors=PUSH_ARROW * vectors))
            recording.log(f"{root}/world/{name}", rr.Arrows2D.from_fields(colors=colors[0],
                                                                         radii=0.025),
                          static=True)
            recording.send_columns(f"{root}/disturbance/{name}", indexes=[call_time, call_step],
                                   columns=rr.Scalars.columns(scalars=vectors))
            recording.log(f"{root}/disturbance/{name}",
                          rr.SeriesLines(names=[f"{label} F_x [N]", f"{label} F_y [N]"],
                                         colors=colors, widths=[width, width]), static=True)
    strips = _horizons(run)
    if strips is not None:
        if len({strip.shape for strip in strips}) == 1:
            strips = np.stack(strips)  # rerun converts one array whole, a list strip by strip
        recording.send_columns(f"{root}/world/horizon", indexes=[call_time, call_step],
                               columns=rr.LineStrips2D.columns(strips=strips))
        recording.log(f"{root}/world/horizon",
                      rr.LineStrips2D.from_fields(colors=HORIZON, radii=0.02), static=True)

    # Time series. The held controls at physics rate draw the zero-order-hold staircase.
    controls = episode.physics_controls
    norms = np.linalg.norm(controls, axis=1)
    held_times = rr.TimeColumn("sim_time", duration=episode.physics_times[:-1])
    recording.send_columns(f"{root}/control/u", indexes=[held_times],
                           columns=rr.Scalars.columns(scalars=np.column_stack(
                               [controls, norms])))
    recording.log(f"{root}/control/u", rr.SeriesLines(names=["u_x", "u_y", "||u||"],
                                                      colors=[[200, 80, 60], [60, 80, 200],
                                                              [30, 160, 30]]), static=True)
    limit_times = rr.TimeColumn("sim_time", duration=episode.physics_times[[0, -1]])
    recording.send_columns(f"{root}/control/a_max", indexes=[limit_times],
                           columns=rr.Scalars.columns(scalars=[task.a_max, task.a_max]))
    recording.log(f"{root}/control/a_max", rr.SeriesLines(names="a_max", colors=LIMIT,
                                                          widths=1.5), static=True)
    # Constant over each interval: two points per interval draw the staircase exactly.
    edges = episode.physics_times[::episode.steps_per_interval][:shown + 1]
    recording.send_columns(
        f"{root}/wind/force",
        indexes=[rr.TimeColumn("sim_time", duration=np.column_stack(
            [edges[:-1], edges[1:] - 1e-9]).ravel())],
        columns=rr.Scalars.columns(scalars=np.repeat(wind_force, 2, axis=0)))
    recording.log(f"{root}/wind/force", rr.SeriesLines(names=["F_x [N]", "F_y [N]"]),
                  static=True)
    weather = episode.weather
    p = len(episode.physics_controls)
    if weather.gust is not None:
        recording.send_columns(f"{root}/wind/gust", indexes=[held_times],
                               columns=rr.Scalars.columns(
                                   scalars=run.scenario.sim.mass * weather.gust[:p]))
        recording.log(f"{root}/wind/gust", rr.SeriesLines(names=["gust F_x [N]",
                                                                 "gust F_y [N]"]), static=True)
    if weather.air is not None:
        recording.send_columns(f"{root}/wind/air", indexes=[held_times],
                               columns=rr.Scalars.columns(scalars=weather.air[:p]))
        recording.log(f"{root}/wind/air", rr.SeriesLines(names=["air v_x [m/s]",
                                                                "air v_y [m/s]"]), static=True)
    distance = np.linalg.norm(positions - task.x_goal[:2], axis=1)
    recording.send_columns(f"{root}/error/distance_to_goal", indexes=[sim_time],
                           columns=rr.Scalars.columns(scalars=distance))
    recording.log(f"{root}/error/distance_to_goal", rr.SeriesLines(names="distance to goal [m]"),
                  static=True)
    if run.scenario.requirements:
        _log_requirements(recording, run, root, sim_time)
    residual = np.linalg.norm(episode.model_residual, axis=1)
    recording.send_columns(f"{root}/residual/model", indexes=[call_time, call_step],
                           columns=rr.Scalars.columns(scalars=residual))
    recording.log(f"{root}/residual/model",
                  rr.SeriesLines(names="||plant - ZOH model|| per step"), static=True)
    if run.twin_difference is not None:
        recording.send_columns(f"{root}/residual/twin", indexes=[call_time, call_step],
                               columns=rr.Scalars.columns(scalars=np.linalg.norm(
                                   run.twin_difference[:-1], axis=1)))
        recording.log(f"{root}/residual/twin", rr.SeriesLines(names="||MuJoCo - analytic||"),
                      static=True)
    recording.send_columns(f"{root}/solve/act_ms", indexes=[call_time, call_step],
                           columns=rr.Scalars.columns(scalars=episode.act_times * 1e3))
    recording.log(f"{root}/solve/act_ms", rr.SeriesLines(names="controller call [ms]"),
                  static=True)
    solved = np.isfinite(episode.solve_times)
    if solved.any():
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
    values = requirements.signals(episode, task, mass=run.scenario.sim.mass)
    low, high = episode.physics_states[:, :2].min(axis=0), episode.physics_states[:, :2].max(
        axis=0)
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
        for i, (kind, value) in enumerate(requirements.drawable(compiled.root)):
            path = f"{root}/world/requirements/{compiled.name}/{i}"
            if kind == "ball":
                circle = task.x_goal[:2] + value * np.column_stack(
                    [np.cos(np.linspace(0, 2 * np.pi, 97)), np.sin(np.linspace(0, 2 * np.pi, 97))])
                recording.log(path, rr.LineStrips2D([circle], colors=REQUIREMENT, radii=0.015),
                              static=True)
            else:
                ends = np.array([low - span, high + span])
                line = ([[value, ends[0, 1]], [value, ends[1, 1]]] if kind == "px"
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


def _bounds(runs: list[Run]) -> rrb.VisualBounds2D:
    """One frame for every 2-D view, on everything there is to see, with a margin: compared
    runs are drawn at the same scale."""
    points = np.vstack([np.vstack([run.episode.physics_states[:, :2],
                                   run.episode.physics_states[:1, :2] if run.plan is None
                                   else run.plan.states[:, :2],
                                   run.scenario.task.x_goal[None, :2]]) for run in runs])
    low, high = points.min(axis=0), points.max(axis=0)
    margin = 0.1 * max(high - low) + 0.5
    return rrb.VisualBounds2D(x_range=[low[0] - margin, high[0] + margin],
                              y_range=[low[1] - margin, high[1] + margin])


def _run_views(run: Run, prefix: str, bounds: rrb.VisualBounds2D, *, compact: bool) -> list:
    base = _root(prefix)
    title = f"{run.scenario.name} ({run.scenario.controller}, {run.scenario.sim.plant})"
    shown = "path and plan" if _horizons(run) is None else "path, plan, MPC horizon"
    if _pushes(run) is not None:
        shown += ", estimated push (magenta) beside the push over each hold (grey)"
    if run.plan is None:
        shown = shown.replace("plan", "no feasible plan", 1)
    if run.episode.divergence is not None:
        shown += f", DIVERGED at t={run.episode.divergence.time:.3f} s"
    # The path entity shows everything up to the time cursor (a trail); the robot, arrows and
    # the MPC horizon show their latest value, so they move with the cursor.
    trail = rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.cursor_relative())
    world = rrb.Spatial2DView(
        name=f"{title}: {shown}", origin=f"{base}/world", visual_bounds=bounds,
        overrides={f"{base}/world/path": rrb.VisibleTimeRanges([trail])})
    control = rrb.TimeSeriesView(name=f"{run.scenario.name}: u_x, u_y, ||u|| and a_max",
                                 origin=f"{base}/control")
    if compact:
        return [world, control]
    pushes = [] if _pushes(run) is None else [
        rrb.TimeSeriesView(name="push the model lacks [N]: estimated and over each hold",
                           origin=f"{base}/disturbance")]
    return [world, control,
            rrb.TimeSeriesView(name="wind: force [N], air [m/s]", origin=f"{base}/wind"),
            *pushes,
            rrb.TimeSeriesView(name="distance to goal [m]", origin=f"{base}/error"),
            rrb.TimeSeriesView(name="one-step model residual (and twin difference)",
                               origin=f"{base}/residual"),
            rrb.TimeSeriesView(name="controller call and solve time [ms]",
                               origin=f"{base}/solve")] + (
        [rrb.TimeSeriesView(name="requirements: robustness over time (< 0: broken)",
                            origin=f"{base}/requirements")] if run.scenario.requirements else [])


def blueprint(runs: list[Run], prefixes: list[str]) -> rrb.Blueprint:
    bounds = _bounds(runs)
    if len(runs) == 1:
        world, control, *series = _run_views(runs[0], prefixes[0], bounds, compact=False)
        layout = rrb.Horizontal(world, rrb.Vertical(control, *series), column_shares=[3, 2])
    else:
        layout = rrb.Horizontal(*[rrb.Vertical(*_run_views(run, prefix, bounds, compact=True),
                                               row_shares=[3, 2])
                                  for run, prefix in zip(runs, prefixes, strict=True)])
    return rrb.Blueprint(layout, rrb.TimePanel(state="collapsed"), collapse_panels=True)


def write_recording(path: str | os.PathLike, runs: list[Run], *,
                    prefixes: list[str] | None = None, spawn: bool = False,
                    label: str | None = None) -> Path:
    """Write the runs to `path`, whole or not at all.

    The recording is encoded in memory (a bounded flush: never a hang), written with Python's
    own file I/O (a full disk is an OSError, not a log line from rerun's writer thread), read
    back to check that it is a complete .rrd, and only then renamed into place.

    Args:
      runs: one run, or several for a side-by-side comparison (each under /<prefix>).
      prefixes: entity roots; default "" for one run, the scenario names for several.
      spawn: afterwards, also stream the runs to a live viewer (see `show_live`).
      label: how the user named the file (e.g. "--record"), for messages.

    Raises:
      OutputError: the file cannot be written or is incomplete; nothing is left under `path`.
      RuntimeError: with spawn, no viewer could be started (the file is written by then).
    """
    prefixes = _prefixes(runs, prefixes)
    data = encode(runs, prefixes=prefixes, label=label or str(path))
    target = write_bytes(path, data, label=label, verify=check_complete)
    if spawn:
        show_live(runs, prefixes=prefixes)
    return target


def _prefixes(runs: list[Run], prefixes: list[str] | None) -> list[str]:
    if prefixes is not None:
        return prefixes
    return [""] if len(runs) == 1 else [run.scenario.name for run in runs]


def _recording_id(runs: list[Run]) -> str:
    first = runs[0]
    return f"{'+'.join(r.scenario.name for r in runs)}-{first.scenario.sim.plant}" \
           f"-seed{first.seed}"


def _log_all(stream: rr.RecordingStream, runs: list[Run], prefixes: list[str]) -> None:
    first = runs[0]
    stream.send_recording_name(_recording_id(runs))
    stream.send_property("harness", rr.AnyValues(
        scenarios=[r.scenario.name for r in runs], seed=first.seed,
        controllers=[r.scenario.controller for r in runs],
        config=json.dumps([r.scenario.to_dict() for r in runs]),
        versions=json.dumps(versions())))
    for run, prefix in zip(runs, prefixes, strict=True):
        stream.set_time("sim_time", duration=0.0)
        log_run(stream, run, prefix=prefix)


def encode(runs: list[Run], *, prefixes: list[str] | None = None,
           label: str = "the recording") -> bytes:
    """The .rrd bytes of the runs, with the blueprint.

    Raises:
      OutputError: rerun did not finish encoding within FLUSH_TIMEOUT seconds.
    """
    prefixes = _prefixes(runs, prefixes)
    stream = rr.RecordingStream(APPLICATION_ID, recording_id=_recording_id(runs))
    try:
        sink = stream.binary_stream()
        stream.set_sinks(sink, default_blueprint=blueprint(runs, prefixes))
        _log_all(stream, runs, prefixes)
        try:
            data = sink.read(flush=True, flush_timeout_sec=FLUSH_TIMEOUT)
        except RuntimeError as error:
            raise OutputError(f"cannot write {label}: rerun did not finish encoding within "
                              f"{FLUSH_TIMEOUT:g} s ({' '.join(str(error).split())})") from None
    finally:
        # Ctrl-C held back while rerun tears the stream down: a KeyboardInterrupt inside
        # disconnect() or the stream's __del__ would be printed as "Exception ignored" and lost.
        with interrupts_deferred():
            stream.disconnect()
            del stream
    if not data:
        raise OutputError(f"cannot write {label}: rerun encoded no data")
    return data


def check_complete(path: str | os.PathLike) -> None:
    """Raise unless `path` reads back as a complete recording (a footer and a manifest are
    written last, so a truncated file has neither)."""
    with warnings.catch_warnings():
        # A file without a footer is read as "legacy" with a warning: here it is an error.
        warnings.simplefilter("error")
        try:
            reader = rrc.RrdReader(path)
            if not reader.recordings():
                raise OutputError(f"{path}: no recording in the written file")
            reader.store()  # reads the manifest, which is the footer's
        except (RuntimeError, ValueError, Warning) as error:
            raise OutputError(f"the written file is not a complete recording: "
                              f"{' '.join(str(error).split())}") from None


def show_live(runs: list[Run], *, prefixes: list[str] | None = None) -> None:
    """Stream the runs to a newly spawned Rerun viewer, on a stream of its own: a viewer that
    is slow or never connects costs at most FLUSH_TIMEOUT and never touches the file.

    Raises:
      RuntimeError: no viewer could be started or it did not take the data in time.
    """
    prefixes = _prefixes(runs, prefixes)
    stream = rr.RecordingStream(APPLICATION_ID, recording_id=_recording_id(runs))
    try:
        stream.spawn(connect=False)
        stream.set_sinks(rr.GrpcSink(), default_blueprint=blueprint(runs, prefixes))
        _log_all(stream, runs, prefixes)
        stream.flush(timeout_sec=FLUSH_TIMEOUT)
    finally:
        # Ctrl-C held back while rerun tears the stream down: a KeyboardInterrupt inside
        # disconnect() or the stream's __del__ would be printed as "Exception ignored" and lost.
        with interrupts_deferred():
            stream.disconnect()
            del stream


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold SIGINT for the block and raise KeyboardInterrupt after it if one came."""
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread receives signals
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def with_active_blueprint(path: str | os.PathLike) -> bytes:
    """The .rrd at `path` re-encoded so that its blueprint is made active, for the web viewer.

    A recording carries its blueprint as the default one (`make_default`, not `make_active`),
    after the recording's first messages. The native viewer reads the whole file before it lays
    out anything; the web viewer fetches it in pieces, may draw a frame in between, and then
    keeps the default grid it made for the recording. Sent again as the active blueprint
    (`make_active=True`) it wins whatever arrived first. The chunks themselves are copied
    unchanged: the same recording id, entities, times and properties.

    Raises:
      OutputError: not a readable recording.
    """
    from rerun.recording_stream import RecordingStream

    try:
        reader = rrc.RrdReader(path)
        recordings, blueprints = reader.recordings(), reader.blueprints()
    except (RuntimeError, ValueError, OSError) as error:
        raise OutputError(f"{path}: not a readable recording: "
                          f"{' '.join(str(error).split())}") from None
    if not recordings:
        raise OutputError(f"{path}: no recording in the file")
    first = recordings[0]
    stream = rr.RecordingStream(first.application_id, recording_id=first.recording_id)
    try:
        sink = stream.binary_stream()
        if blueprints:
            # As rerun.blueprint.api.create_in_memory_blueprint builds one, from the file's
            # blueprint chunks instead of a Blueprint object.
            import rerun_bindings

            layout = RecordingStream._from_native(rerun_bindings.new_blueprint(
                application_id=first.application_id, make_default=False,
                make_thread_default=False, default_enabled=True))
            rr.send_chunks(reader.stream(store=blueprints[-1]), recording=layout)
            rerun_bindings.send_blueprint(layout.memory_recording().storage, make_active=True,
                                          make_default=True, recording=stream.to_native())
        for recording in recordings:
            rr.send_chunks(reader.stream(store=recording), recording=stream)
        data = sink.read(flush=True, flush_timeout_sec=FLUSH_TIMEOUT)
    finally:
        with interrupts_deferred():
            stream.disconnect()
            del stream
    return data
