"""The disturbance as a vector: every random number an episode draws is a coordinate of one
standard-normal z, and a weather file is how a z travels (search writes it, `run --weather`
replays it, bit for bit).

seed -> Normals -> Weather (harness.wind) is pure; a search proposes z directly. `Layout` says
where each normal sits in z and which coordinates move nothing (the kicks' zero-variance
position rows, a gust axis or a sensor component of zero std): those are named and left out of
||z||, so ||z|| of the most likely failure is the reliability index beta.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.files import write_bytes
from harness.plants.analytic import steps_per_interval
from harness.scenarios import Scenario, config_hash
from harness.wind import Normals, covariance_root, draw_normals

WEATHER_FORMAT = 1
# What decides the weather a z makes (and its shapes): a file found for one of these values
# replays as another wind under any other, so replaying across them is refused.
# Compared as resolved: steps=null is task.K + 1 intervals (task.K decides nothing else here).
WEATHER_KEYS = ("steps", "task.dt", "task.wind_covariance", "sim.timestep", "wind.gusts",
                "wind.mean", "wind.std", "wind.tau", "sensor.noise_std", "replan_every")
# A robot's task gives its intervals by its duration (steps=null flies task.duration / dt).
ROBOT_WEATHER_KEYS = (*WEATHER_KEYS, "task.duration")
# The arrays a weather file holds besides its normals: what the normals make, each checked
# against them bit for bit when the file is fitted (an edited one is refused, not ignored).
DERIVED = ("kicks", "gust", "air", "sensor_noise")
NORMALS = ("kicks_normals", "gusts_normals", "sensor_normals")


class WeatherError(ValueError):
    """A weather file that cannot be read or does not fit the scenario: one line, naming it."""


@dataclass(frozen=True)
class Layout:
    """Where each normal of one episode sits in z, and which ones move something.

    Attributes:
      n_intervals: kicks rows; n_physics: gust rows (None: no gusts); n_calls: sensor rows
        (None: no sensor noise).
      kick_active: (4,) the kicks' columns with non-zero variance (the seed's: vx, vy).
      gust_active: (2,) the gust axes with std > 0; sensor_active: (4,) components with std > 0.
      kick_names: what each kicks' normal pushes, by name (a robot's: the disturbance channel
        its column of the covariance root lies along, e.g. the free-flyer's torque, Fx, Fy in
        the eigenvalues' order, or "normal j" where it mixes channels), None for the point
        mass's px, py, vx, vy.
    """

    n_intervals: int
    n_physics: int | None
    n_calls: int | None
    kick_active: tuple[bool, ...]
    gust_active: tuple[bool, ...] = (False, False)
    sensor_active: tuple[bool, ...] = (False, False, False, False)
    kick_names: tuple[str, ...] | None = None

    def blocks(self) -> list[tuple[str, tuple[int, int], tuple[bool, ...]]]:
        out = [("kicks", (self.n_intervals, len(self.kick_active)), self.kick_active)]
        if self.n_physics is not None:
            out.append(("gusts", (self.n_physics, 2), self.gust_active))
        if self.n_calls is not None:
            out.append(("sensor", (self.n_calls, 4), self.sensor_active))
        return out

    @property
    def size(self) -> int:
        return sum(rows * cols for _, (rows, cols), _ in self.blocks())

    @property
    def active(self) -> np.ndarray:
        """(size,) True where a coordinate of z moves the episode."""
        return np.concatenate([np.broadcast_to(np.array(mask), shape).ravel()
                               for _, shape, mask in self.blocks()])

    @property
    def n_active(self) -> int:
        return int(self.active.sum())

    def flatten(self, normals: Normals) -> np.ndarray:
        """z (size,): the blocks' normals row-major, kicks then gusts then sensor."""
        parts = []
        for name, shape, _ in self.blocks():
            block = getattr(normals, name)
            if block is None or block.shape != shape:
                raise ValueError(f"normals.{name} must be {shape}, got "
                                 f"{None if block is None else block.shape}")
            parts.append(np.asarray(block, dtype=float).ravel())
        return np.concatenate(parts)

    def unflatten(self, z: np.ndarray) -> Normals:
        z = np.asarray(z, dtype=float)
        if z.shape != (self.size,):
            raise ValueError(f"z must have {self.size} coordinates, got shape {z.shape}")
        blocks, start = {}, 0
        for name, (rows, cols), _ in self.blocks():
            blocks[name] = z[start:start + rows * cols].reshape(rows, cols)
            start += rows * cols
        return Normals(**blocks)

    def norm(self, z: np.ndarray) -> float:
        """||z|| over the coordinates that move something."""
        return float(np.linalg.norm(np.asarray(z)[self.active]))

    def inert(self) -> list[str]:
        """What moves nothing, in words (left out of ||z||)."""
        kicks = self.kick_names or (("px", "py", "vx", "vy") if len(self.kick_active) == 4
                                    else tuple(f"channel {i}"
                                               for i in range(len(self.kick_active))))
        names = {"kicks": kicks, "gusts": ("x", "y"), "sensor": ("px", "py", "vx", "vy")}
        return [f"{name} {label}" for name, _, mask in self.blocks()
                for label, on in zip(names[name], mask, strict=True) if not on]


def layout(scenario: Scenario) -> Layout:
    """The layout of one episode of `scenario`."""
    task = scenario.task
    per_interval = steps_per_interval(task.dt, scenario.sim.timestep)
    n = scenario.n_intervals
    root = covariance_root(task.wind_covariance)
    # Column j of the root multiplies normal j: a zero column is a normal that moves nothing.
    kick_active = tuple(bool(v) for v in np.abs(root).max(axis=0) > 0)
    n_physics = None if scenario.wind.gusts == "none" else n * per_interval
    gust_active = tuple(s > 0 for s in scenario.wind.std)
    n_calls = None
    if scenario.sensor.noisy:
        n_calls = n * (per_interval // (scenario.replan_every or per_interval))
    names = None if scenario.robot == "point-mass" else _kick_names(scenario)
    return Layout(n_intervals=n, n_physics=n_physics, n_calls=n_calls, kick_active=kick_active,
                  gust_active=gust_active,
                  sensor_active=tuple(s > 0 for s in scenario.sensor.noise_std),
                  kick_names=names)


def _kick_names(scenario: Scenario) -> tuple[str, ...]:
    """What each kicks' normal of a robot pushes: normal j multiplies column j of the
    covariance root, the covariance's j-th eigenvector (eigenvalues ascending), named by the
    disturbance channel it lies along, or "normal j" where it mixes channels."""
    from harness import robots

    channels = [c.name for c in robots.get(scenario.robot).disturbances]
    vectors = np.linalg.eigh(np.asarray(scenario.task.wind_covariance, dtype=float))[1]
    names = []
    for j, vector in enumerate(vectors.T):
        along = int(np.argmax(np.abs(vector)))
        axis = abs(abs(vector[along]) - 1.0) <= 1e-12 and along < len(channels)
        names.append(channels[along] if axis else f"normal {j}")
    return tuple(names)


def seed_normals(scenario: Scenario, seed: int) -> Normals:
    """The normals `seed` draws for one episode of `scenario` (what a seeded run uses)."""
    shape = layout(scenario)
    return draw_normals(seed, n_intervals=shape.n_intervals, n_physics=shape.n_physics,
                        n_calls=shape.n_calls, n_kick=len(shape.kick_active))


# ---------------------------------------------------------------------------------------------
# Weather files


def _weather_config(config: dict, path: str | Path | None = None,
                    keys: tuple[str, ...] = WEATHER_KEYS) -> dict:
    """The keys of a resolved config (Scenario.to_dict) that decide the weather, steps as the
    intervals it resolves to (null: task.K + 1)."""
    out = {}
    for key in keys:
        head, _, leaf = key.rpartition(".")
        section = config.get(head, {}) if head else config
        if not isinstance(section, dict):
            raise WeatherError(f"--weather {path}: meta field 'config.{head}': expected a "
                               f"table, got {_short(section)}")
        out[key] = section.get(leaf)
    task = config.get("task")
    K = task.get("K") if isinstance(task, dict) else None
    if out["steps"] is None and isinstance(K, int) and not isinstance(K, bool):
        out["steps"] = K + 1
    return out


@dataclass(frozen=True, eq=False)
class WeatherFile:
    """A weather file's contents.

    Attributes:
      normals: the episode's standard normals (what replays).
      scenario: the scenario name it was made for; config: its resolved config (to_dict).
      config_hash: of that config; source: "seed N", "falsify", ...; beta: ||z|| (active).
    """

    normals: Normals
    scenario: str
    config: dict
    config_hash: str
    source: str
    beta: float
    derived: dict = field(default_factory=dict)  # DERIVED arrays as the file holds them


def weather_bytes(scenario: Scenario, normals: Normals, *, source: str) -> bytes:
    """The .npz bytes of a weather file for `scenario` (normals and the drawn arrays)."""
    from harness.wind import weather_from_normals

    shape = layout(scenario)
    z = shape.flatten(normals)
    weather = weather_from_normals(scenario.wind, scenario.task.wind_covariance, normals,
                                   timestep=scenario.sim.timestep)
    arrays = {"kicks_normals": normals.kicks, "kicks": weather.kicks}
    if normals.gusts is not None:
        arrays["gusts_normals"] = normals.gusts
        arrays["gust" if weather.gust is not None else "air"] = (
            weather.gust if weather.gust is not None else weather.air)
    if normals.sensor is not None:
        arrays["sensor_normals"] = normals.sensor
        arrays["sensor_noise"] = normals.sensor * np.asarray(scenario.sensor.noise_std)
    meta = {"format": WEATHER_FORMAT, "scenario": scenario.name, "config": scenario.to_dict(),
            "config_hash": config_hash(scenario), "source": source, "beta": shape.norm(z),
            "inert": shape.inert()}
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array(json.dumps(meta)), **arrays)
    return buffer.getvalue()


def write_weather(path: str | Path, scenario: Scenario, normals: Normals, *, source: str,
                  label: str | None = None) -> Path:
    """Write a weather file whole (harness.files: renamed into place when complete)."""
    return write_bytes(path, weather_bytes(scenario, normals, source=source), label=label)


def read_weather(path: str | Path) -> WeatherFile:
    """Read a weather file.

    Raises:
      WeatherError: missing, not a weather file, or malformed; the message names the file
        (and the field or array).
    """
    path = Path(path)
    not_one = f"--weather {path}: not a weather file (an .npz written by falsify)"
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):  # a plain .npy is one array
            raise WeatherError(f"{not_one}: a single {type(data).__name__} (.npy)")
        with data:
            arrays = {name: np.array(data[name]) for name in data.files}
    except FileNotFoundError:
        raise WeatherError(f"--weather {path}: no such file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        if isinstance(error, WeatherError):
            raise
        # (a text file reads as "pickled data" to numpy: say what it is not, not why)
        raise WeatherError(f"{not_one}: {type(error).__name__}") from None
    unknown = sorted(set(arrays) - {"meta", *NORMALS, *DERIVED})
    if unknown:
        raise WeatherError(f"--weather {path}: unknown array {unknown[0]!r}; a weather file "
                           f"holds meta, {', '.join(NORMALS)} and what they make "
                           f"({', '.join(DERIVED)})")
    meta = _meta(path, arrays)
    normals = Normals(kicks=_finite(path, arrays, "kicks_normals"),
                      gusts=_finite(path, arrays, "gusts_normals", optional=True),
                      sensor=_finite(path, arrays, "sensor_normals", optional=True))
    return WeatherFile(normals=normals, scenario=meta["scenario"], config=meta["config"],
                       config_hash=meta["config_hash"], source=meta["source"],
                       beta=float(meta["beta"]),
                       derived={name: arrays[name] for name in DERIVED if name in arrays})


_META = {"format": (int, "an integer"), "scenario": (str, "a string"),
         "config": (dict, "a table"), "config_hash": (str, "a string"),
         "source": (str, "a string"), "beta": ((int, float), "a number")}


def _meta(path: Path, arrays: dict) -> dict:
    """The meta array's fields, each checked: a message naming the file and the field."""
    if "meta" not in arrays:
        raise WeatherError(f"--weather {path}: not a weather file: no 'meta' array")
    raw = arrays["meta"]
    if raw.dtype.kind != "U" or raw.ndim != 0:
        raise WeatherError(f"--weather {path}: array 'meta' must be one JSON string, got "
                           f"{raw.dtype} {raw.shape}")
    try:
        meta = json.loads(str(raw))
    except json.JSONDecodeError as error:
        raise WeatherError(f"--weather {path}: array 'meta' is not JSON ({error})") from None
    if not isinstance(meta, dict):
        raise WeatherError(f"--weather {path}: array 'meta' must be a JSON object, got "
                           f"{_short(meta)}")
    for name, (types, kind) in _META.items():
        if name not in meta:
            raise WeatherError(f"--weather {path}: meta field {name!r} is missing")
        value = meta[name]
        if isinstance(value, bool) or not isinstance(value, types):
            raise WeatherError(f"--weather {path}: meta field {name!r}: expected {kind}, got "
                               f"{_short(value)}")
    if meta["format"] != WEATHER_FORMAT:
        raise WeatherError(f"--weather {path}: format {meta['format']!r}, this harness "
                           f"reads {WEATHER_FORMAT}")
    return meta


def _short(value) -> str:
    text = json.dumps(value) if not isinstance(value, np.ndarray) else repr(value)
    return text if len(text) <= 40 else f"{text[:20]}...({len(text)} characters)"


def _finite(path: Path, arrays: dict, name: str, *, optional: bool = False):
    if name not in arrays:
        if optional:
            return None
        raise WeatherError(f"--weather {path}: no {name!r} array")
    array = arrays[name]
    if array.dtype.kind != "f" or array.ndim != 2 or not np.all(np.isfinite(array)):
        raise WeatherError(f"--weather {path}: {name} must be a 2-D array of finite floats, got "
                           f"{array.dtype} {array.shape}")
    if array.dtype != np.float64:  # float32 rounds the normals: another wind, not a replay
        raise WeatherError(f"--weather {path}: {name} must be float64 (what falsify writes), "
                           f"got {array.dtype}: rounded normals would replay another wind")
    return array


def fit_weather(found: WeatherFile, scenario: Scenario, *, path: str | Path) -> Normals:
    """The file's normals for `scenario`, or WeatherError when they do not fit it: another
    weather-deciding key (steps, dt, gusts, ...) or other shapes. Controller, MPC options and
    requirements may differ: the same wind, flown another way."""
    # Through JSON, as the file stores it: tuples and lists compare as one.
    # The point mass's configs hold no robot key (their hashes predate robots).
    made_for = found.config.get("robot", "point-mass")
    if made_for != scenario.robot:
        raise WeatherError(f"--weather {path} was made for robot {made_for!r}, "
                           f"{scenario.name} flies robot {scenario.robot!r}: its normals "
                           f"are another robot's wind")
    keys = WEATHER_KEYS if scenario.robot == "point-mass" else ROBOT_WEATHER_KEYS
    mine = _weather_config(json.loads(json.dumps(scenario.to_dict())), keys=keys)
    theirs = _weather_config(found.config, path, keys=keys)
    for key in keys:
        if mine[key] != theirs[key]:
            raise WeatherError(f"--weather {path} was made for {key}={_text(theirs[key])}, the "
                               f"scenario has {key}={_text(mine[key])}; the same normals would "
                               f"be another wind: replay it with --set {key}="
                               f"{_text(theirs[key])}")
    shape = layout(scenario)
    try:
        shape.flatten(found.normals)
    except ValueError as error:
        raise WeatherError(f"--weather {path} does not fit {scenario.name}: {error}") from None
    _check_derived(found, scenario, path)
    return found.normals


def _check_derived(found: WeatherFile, scenario: Scenario, path) -> None:
    """Every array the normals make must be in the file as they make it, bit for bit: an
    edited or deleted `kicks` would otherwise be read as the wind and replay another."""
    with io.BytesIO(weather_bytes(scenario, found.normals, source="")) as buffer, \
            np.load(buffer, allow_pickle=False) as made:
        expected = {name: np.array(made[name]) for name in DERIVED if name in made.files}
    for name in sorted(set(expected) | set(found.derived)):
        if name not in found.derived:
            raise WeatherError(f"--weather {path}: no {name!r} array (the normals make one; a "
                               f"weather file holds it as written)")
        if name not in expected:
            raise WeatherError(f"--weather {path}: array {name!r} is no part of {scenario.name}'s "
                               f"weather (its normals make {', '.join(expected)})")
        held, made_here = found.derived[name], expected[name]
        if held.dtype != made_here.dtype or held.shape != made_here.shape \
                or not np.array_equal(held, made_here):
            raise WeatherError(f"--weather {path}: array {name!r} is not what its normals make "
                               f"(edited, or another file's): the normals are what replays, "
                               f"so a file that disagrees with them is refused")


def _text(value) -> str:
    return json.dumps(value, separators=(",", ":"))

