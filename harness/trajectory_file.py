"""`run --trajectory FILE.parquet`: the executed states and controls of one run, at the control
rate and at the physics rate, as one Parquet file a user's own tools read
(docs/reference/outputs.md holds the layout).

Built from the Episode's own arrays: the runner keeps the state after every physics step and
the control at the actuator during it for every episode already (the bound check and the
recordings read them), so asking for the file costs nothing but writing it, and campaigns pay
nothing. Columns are named by the robot's channels (harness.robots), units in each field's
metadata and in the file's `units`.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from harness import robots
from harness.files import json_ready, write_bytes
from harness.scenarios import config_hash

FORMAT = "1"  # schema metadata `harness_trajectory`: bumped when a column changes meaning
WIND_PREFIX = "w_"  # the kick columns: the point mass's wind channels share its state names
LABEL = "--trajectory"


def columns(robot: robots.Robot, *, gust: bool = False, air: bool = False) -> dict[str, str]:
    """{column: unit} of a run's file, in the file's order ("" for a label or an index)."""
    names = {"rate": "", "call": "", "physics_step": "", "time": "s"}
    names |= {c.name: c.unit for c in robot.states}
    names |= {c.name: c.unit for c in robot.controls}
    names |= {WIND_PREFIX + c.name: c.unit for c in robot.disturbances}
    if gust:
        names |= {"gust_x": "m/s^2", "gust_y": "m/s^2"}
    if air:
        names |= {"air_x": "m/s", "air_y": "m/s"}
    return names


def table(run, *, replay: str, weather: str | os.PathLike | None = None) -> pa.Table:
    """The file's rows as one table (see `tables`)."""
    return pa.concat_tables(tables(run, replay=replay, weather=weather))


def tables(run, *, replay: str,
           weather: str | os.PathLike | None = None) -> tuple[pa.Table, pa.Table]:
    """(control rows, physics rows) of the file, of one schema: n + 1 control-rate rows (a row
    per controller call, then the final state), and p + 1 physics-rate rows (the start, then
    the state after every physics step); the run's identity in the schema metadata.

    Args:
      run: a harness.experiment.Run.
      replay: the command line that replays the run (metadata `replay`).
      weather: the weather file the run flew in, or None (metadata `weather`).
    """
    scenario, episode = run.scenario, run.episode
    robot = robots.get(scenario.robot)
    gust, air = episode.weather.gust, episode.weather.air
    units = columns(robot, gust=gust is not None, air=air is not None)
    n, p = len(episode.controls), len(episode.physics_controls)
    every, per_interval = episode.replan_every, episode.steps_per_interval
    holds = per_interval // every
    kicks = np.asarray(episode.disturbances, dtype=float)

    calls = np.arange(n + 1)
    steps = np.arange(p + 1)
    control = {
        "rate": ["control"] * (n + 1),
        "call": calls,
        # The last state is where the physics stopped: p, not n * every, when it diverged.
        "physics_step": np.append(calls[:n] * every, p),
        "time": np.append(episode.times, episode.physics_times[-1]),
    }
    physics = {
        "rate": ["physics"] * (p + 1),
        "call": np.minimum(steps // every, n),  # the hold the step lies in
        "physics_step": steps,
        "time": episode.physics_times,
    }
    _channels(control, robot.states, episode.states)
    _channels(physics, robot.states, episode.physics_states)
    _channels(control, robot.controls, _last_null(episode.controls))
    _channels(physics, robot.controls, _last_null(episode.physics_controls))
    _channels(control, robot.disturbances, _last_null(kicks[calls[:n] // holds]),
              prefix=WIND_PREFIX)
    _channels(physics, robot.disturbances, _last_null(kicks[steps[:p] // per_interval]),
              prefix=WIND_PREFIX)
    for name, values in (("gust", gust), ("air", air)):
        if values is not None:  # per physics step, changing within a hold: no control value
            for axis, column in zip("xy", np.asarray(values, dtype=float)[:p].T, strict=True):
                control[f"{name}_{axis}"] = np.full(n + 1, np.nan)
                physics[f"{name}_{axis}"] = _last_null(column)

    fields = [pa.field(name, pa.string() if name == "rate" else
                       pa.int64() if name in ("call", "physics_step") else pa.float64(),
                       nullable=True, metadata={"unit": unit} if unit else None)
              for name, unit in units.items()]
    schema = pa.schema(fields, metadata=_metadata(run, robot, units, replay, weather))
    return tuple(pa.Table.from_pydict({name: _column(rows[name]) for name in units},
                                      schema=schema) for rows in (control, physics))


def _channels(rows: dict, channels, values: np.ndarray, *, prefix: str = "") -> None:
    values = np.asarray(values, dtype=float).reshape(len(values), len(channels))
    for j, channel in enumerate(channels):
        rows[prefix + channel.name] = values[:, j]


def _last_null(values: np.ndarray) -> np.ndarray:
    """`values` (k, ...) with a NaN row after it: the final state has no control after it."""
    values = np.asarray(values, dtype=float)
    return np.concatenate([values, np.full((1, *values.shape[1:]), np.nan)])


def _column(values):
    """A column for pyarrow: float NaN (the rows without a value) becomes null."""
    if isinstance(values, np.ndarray) and values.dtype.kind == "f":
        return pa.array(values, mask=np.isnan(values))
    return values


def _metadata(run, robot, units, replay, weather) -> dict[str, str]:
    scenario, episode = run.scenario, run.episode
    config, _ = json_ready(scenario.to_dict())
    data = {
        "harness_trajectory": FORMAT,
        "scenario": scenario.name,
        "robot": robot.name,
        "sim": scenario.sim.plant,
        "controller": scenario.controller,
        **({"seed": str(run.seed)} if run.seed is not None else {}),
        **({"weather": str(weather)} if weather is not None else {}),
        "config_hash": config_hash(scenario),
        "replay": replay,
        "dt": repr(float(scenario.task.dt)),
        "timestep": repr(float(scenario.sim.timestep)),
        "replan_every": str(episode.replan_every),
        "steps_per_interval": str(episode.steps_per_interval),
        "states": json.dumps([c.name for c in robot.states]),
        "controls": json.dumps([c.name for c in robot.controls]),
        "disturbances": json.dumps([WIND_PREFIX + c.name for c in robot.disturbances]),
        "units": json.dumps({name: unit for name, unit in units.items() if unit}),
        "config": json.dumps(config, sort_keys=True),
    }
    if episode.divergence is not None:
        where = episode.divergence
        data["diverged"] = json.dumps({"time": where.time, "physics_step": where.physics_step,
                                       "control_step": where.control_step,
                                       "reason": where.reason})
    return data


def write(path: str | os.PathLike, run, *, replay: str,
          weather: str | os.PathLike | None = None) -> Path:
    """Write the run's file at `path` whole (files.write_bytes: under a temporary name, read
    back, then renamed), each rate in row groups of its own: the control rows first.

    Raises:
      OutputError: the file cannot be written (the message names --trajectory and the path).
    """
    parts = tables(run, replay=replay, weather=weather)
    expected = sum(part.num_rows for part in parts)
    sink = io.BytesIO()
    with pq.ParquetWriter(sink, parts[0].schema) as writer:
        for part in parts:  # a write_table call never shares a row group with another
            writer.write_table(part)
    data = sink.getvalue()

    def verify(written: Path) -> None:
        rows = pq.read_metadata(written).num_rows
        if rows != expected:
            raise OSError(f"{rows} of {expected} rows read back")

    return write_bytes(path, data, label=LABEL, verify=verify)
