"""`run --trajectory FILE.parquet`, read back with pyarrow alone and held to what the run must
have done: the ideal point mass's control-rate states to the exact ZOH double integrator of
the file's own controls (and wind), the physics-rate rows to the timestep and the held control,
the free-flyer's columns to its channels and its last state to the run JSON's, and bad paths to
one line, exit 2 and no file; a diverged run to its last valid state. Episodes are cut short
(steps=...)."""

import errno
import json
import os
import shlex
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from harness.cli import main

EPS = np.finfo(float).eps
POINT_MASS = {"states": ["px", "py", "vx", "vy"], "controls": ["ux", "uy"],
              "wind": ["w_px", "w_py", "w_vx", "w_vy"]}
FREEFLYER = {"states": ["x", "y", "theta", "vx", "vy", "omega"],
             "controls": [f"t{i}" for i in range(8)], "wind": ["w_Fx", "w_Fy", "w_torque"]}


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def fly(capsys, *argv, path="run.parquet"):
    """Run with --trajectory and --json; (the file's table, its schema metadata, the JSON)."""
    code, _, err = cli(capsys, "run", *argv, "--no-record", "--json", "run.json",
                       "--trajectory", path)
    assert code == 0, err
    table = pq.read_table(path)
    metadata = {k.decode(): v.decode() for k, v in pq.read_schema(path).metadata.items()}
    return table, metadata, json.loads(Path("run.json").read_text())


def rows(table, rate: str, names) -> np.ndarray:
    """(rows, len(names)) of one rate, float, nulls as NaN, in the file's row order."""
    rates = np.array(table.column("rate").to_pylist())
    out = np.column_stack([np.asarray(table.column(n).to_numpy(zero_copy_only=False),
                                      dtype=float) for n in names])
    return out[rates == rate]


@pytest.mark.parametrize("argv", [
    ("lqr-nominal", "--sim", "analytic", "--set", "steps=20"),
    ("mpc-wind", "--sim", "analytic", "--set", "steps=12", "--seed", "3"),
])
def test_the_ideal_point_mass_follows_the_exact_zoh_of_its_own_controls(capsys, argv):
    table, metadata, data = fly(capsys, *argv)
    dt = float(metadata["dt"])
    per_interval = int(metadata["steps_per_interval"])
    assert int(metadata["replan_every"]) == per_interval  # one call per interval
    x = rows(table, "control", POINT_MASS["states"])
    u = rows(table, "control", POINT_MASS["controls"])
    w = rows(table, "control", POINT_MASS["wind"])
    assert len(x) == data["steps"] + 1
    assert np.isnan(u[-1]).all() and np.isnan(w[-1]).all() and np.isfinite(u[:-1]).all()
    eye = np.eye(2)
    A = np.block([[eye, dt * eye], [np.zeros((2, 2)), eye]])
    B = np.vstack([dt**2 / 2 * eye, dt * eye])
    # x_{k+1} = A x_k + B u_k + w_k (the seed's kick lands at the interval's end; zero without
    # wind), each step from the file's own state.
    predicted = x[:-1] @ A.T + u[:-1] @ B.T + w[:-1]
    # Rounding only: the plant reaches k dt through per_interval products of the 1 ms
    # propagator (its powers' entries each carry up to ~per_interval roundings, relative), then
    # a 4-term product and the kick's addition (a few more). Entrywise that is at most
    # (per_interval + 8) eps times the magnitudes summed, |A| |x_k| + |B| |u_k| + |w_k|;
    # doubled for margin. ~1e-13 here, where a wrong column or a row off by one is > 1e-3.
    scale = np.abs(x[:-1]) @ np.abs(A).T + np.abs(u[:-1]) @ np.abs(B).T + np.abs(w[:-1])
    bound = 2 * (per_interval + 8) * EPS * scale
    assert np.all(np.abs(x[1:] - predicted) <= bound), np.abs(x[1:] - predicted).max()
    assert x[-1].tolist() == data["final_state"]
    if "mpc-wind" in argv:
        assert np.abs(w[:-1, 2:]).min() > 0 and np.all(w[:-1, :2] == 0)  # velocity kicks


def test_the_replay_command_in_the_metadata_writes_the_same_rows(capsys):
    table, metadata, _ = fly(capsys, "lqr-nominal", "--sim", "analytic", "--set", "steps=8")
    assert metadata["scenario"] == "lqr-nominal" and metadata["robot"] == "point-mass"
    assert metadata["seed"] == "0" and metadata["sim"] == "analytic"
    assert len(metadata["config_hash"]) == 16
    assert json.loads(metadata["config"])["steps"] == 8
    words = shlex.split(metadata["replay"])
    assert words[:4] == ["python", "-m", "harness", "run"]
    code, _, err = cli(capsys, *words[3:], "--no-record", "--trajectory", "again.parquet")
    assert code == 0, err
    assert pq.read_table("again.parquet").equals(table)


def test_physics_rows_are_every_timestep_with_the_control_held_over_its_interval(capsys):
    # MuJoCo (the scenario's plant), the point mass without delay: the actuator holds each
    # call's control for its whole interval.
    table, metadata, data = fly(capsys, "mpc-wind", "--set", "steps=4")
    h, per_interval = float(metadata["timestep"]), int(metadata["steps_per_interval"])
    n = data["steps"]
    assert data["physics_steps"] == n * per_interval
    names = ["time", "physics_step", "call", *POINT_MASS["states"], *POINT_MASS["controls"],
             *POINT_MASS["wind"]]
    physics, control = rows(table, "physics", names), rows(table, "control", names)
    # The rates in this order, each its own row groups: the control rows first.
    assert table.column("rate").to_pylist() == ["control"] * (n + 1) + ["physics"] * (
        n * per_interval + 1)
    first = pq.ParquetFile("run.parquet").read_row_group(0)
    assert set(first.column("rate").to_pylist()) == {"control"}
    assert len(physics) == n * per_interval + 1  # the start, then one row per physics step
    time, step, call = physics[:, 0], physics[:, 1], physics[:, 2]
    assert np.array_equal(step, np.arange(len(physics)))
    # time is step * h: each difference is h to the rounding of the larger time.
    assert np.all(np.abs(np.diff(time) - h) <= 4 * EPS * time[-1]) and time[0] == 0
    assert np.array_equal(call, np.minimum(step // per_interval, n))
    held = physics[:-1, 3 + 4:3 + 6].reshape(n, per_interval, 2)
    assert np.all(held == held[:, :1])  # constant within each interval...
    assert np.array_equal(held[:, 0], control[:-1, 3 + 4:3 + 6])  # ... the call's control
    assert np.isnan(physics[-1, 3 + 4:]).all()  # nothing is held after the last state
    wind = physics[:-1, 3 + 6:].reshape(n, per_interval, 4)
    assert np.all(wind == wind[:, :1]) and np.array_equal(wind[:, 0], control[:-1, 3 + 6:])
    # The control rows are the physics rows at the calls, to the bit.
    at_calls = physics[control[:, 1].astype(int)]
    assert np.array_equal(at_calls[:, :3 + 4], control[:, :3 + 4])
    units = json.loads(metadata["units"])
    assert units == {"time": "s", "px": "m", "py": "m", "vx": "m/s", "vy": "m/s",
                     "ux": "m/s^2", "uy": "m/s^2", "w_px": "m", "w_py": "m", "w_vx": "m/s",
                     "w_vy": "m/s"}
    schema = pq.read_schema("run.parquet")
    assert schema.field("vx").metadata == {b"unit": b"m/s"}


def test_the_freeflyers_columns_are_its_channels_and_its_last_state_the_jsons(capsys):
    table, metadata, data = fly(capsys, "ff-nominal", "--set", "steps=10")
    assert table.column_names == ["rate", "call", "physics_step", "time",
                                  *FREEFLYER["states"], *FREEFLYER["controls"],
                                  *FREEFLYER["wind"]]
    assert metadata["robot"] == "freeflyer" and metadata["scenario"] == "ff-nominal"
    assert json.loads(metadata["states"]) == FREEFLYER["states"]
    assert json.loads(metadata["controls"]) == FREEFLYER["controls"]
    units = json.loads(metadata["units"])
    assert [units[c] for c in FREEFLYER["states"]] == ["m", "m", "rad", "m/s", "m/s", "rad/s"]
    assert {units[c] for c in FREEFLYER["controls"]} == {"N"}
    states = rows(table, "control", FREEFLYER["states"])
    assert len(states) == data["steps"] + 1
    assert states[-1].tolist() == data["final_state"]
    assert rows(table, "physics", FREEFLYER["states"])[-1].tolist() == data["final_state"]
    f_max = data["config"]["task"]["robot"]["f_max"]
    for rate in ("control", "physics"):
        thrust = rows(table, rate, FREEFLYER["controls"])[:-1]
        assert np.isfinite(thrust).all() and thrust.min() >= 0 and thrust.max() <= f_max
    assert rows(table, "control", FREEFLYER["controls"])[:-1].max() > 0  # it did thrust


@pytest.mark.parametrize("path, message", [
    ("/nonexistent-dir/run.parquet", "cannot write --trajectory /nonexistent-dir/run.parquet: "
     "directory /nonexistent-dir does not exist"),
    ("run.csv", "argument --trajectory: expected a file name ending in .parquet, got "
     "'run.csv'"),
    ("run", "expected a file name ending in .parquet"),
    ("out/.parquet/", "expected a file name ending in .parquet"),
])
def test_a_bad_path_is_one_line_exit_2_and_no_file(capsys, tmp_path, path, message):
    code, out, err = cli(capsys, "run", "lqr-nominal", "--sim", "analytic", "--no-record",
                         "--trajectory", path)
    assert code == 2
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert out == ""  # refused before the episode ran
    assert list(tmp_path.iterdir()) == []
    assert not Path(path).exists()


def test_a_full_disk_leaves_the_old_file_and_no_partial_one(capsys, tmp_path, monkeypatch):
    Path("run.parquet").write_bytes(b"old")

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    code, _, err = cli(capsys, "run", "lqr-nominal", "--sim", "analytic", "--no-record",
                       "--set", "steps=5", "--trajectory", "run.parquet")
    assert code == 2
    assert err == ("python -m harness: error: cannot write --trajectory run.parquet: No space "
                   "left on device (not written: run.parquet)\n")
    assert Path("run.parquet").read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["run.parquet"]


def test_a_diverged_run_is_written_to_its_last_valid_state(capsys, tmp_path):
    # k = 1e7 N/m under semi-implicit Euler at 1 kHz (tests/test_failures.py): it blows up
    # within the first interval.
    stiff = (Path(__file__).resolve().parent.parent / "models" / "point_mass.xml").read_text()
    (tmp_path / "stiff.xml").write_text(stiff.replace('stiffness="0"', 'stiffness="1e7"'))
    code, _, err = cli(capsys, "run", "lqr-wind", "--no-record", "--json", "run.json",
                       "--trajectory", "run.parquet", "--set",
                       f"sim.model={tmp_path / 'stiff.xml'}", "--set", "sim.integrator=euler")
    assert code == 1, err
    data = json.loads(Path("run.json").read_text())
    table = pq.read_table("run.parquet")
    metadata = pq.read_schema("run.parquet").metadata
    diverged = json.loads(metadata[b"diverged"])
    p = data["physics_steps"]
    assert diverged["physics_step"] == data["diverged"]["physics_step"] == p
    names = ["physics_step", *POINT_MASS["states"]]
    control, physics = rows(table, "control", names), rows(table, "physics", names)
    assert len(physics) == p + 1 and len(control) == data["steps"] + 1
    assert control[-1, 0] == p and np.array_equal(control[-1], physics[-1])
    assert np.isfinite(physics).all()


def test_the_trajectory_and_the_json_may_not_name_one_file(capsys):
    code, _, err = cli(capsys, "run", "lqr-nominal", "--sim", "analytic", "--no-record",
                       "--json", "run.parquet", "--trajectory", "run.parquet")
    assert code == 2 and err.count("\n") == 1
    assert "--json and --trajectory name the same file run.parquet" in err
    assert not Path("run.parquet").exists()
