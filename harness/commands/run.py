"""`run` and `compare`: one episode per scenario on one wind seed, its recording, JSON, PNG."""

from __future__ import annotations

import dataclasses
import os
import shlex
import sys
from pathlib import Path

from harness import budget, requirements, scenarios
from harness.commands.preamble import distinct
from harness.commands.summary import comparison_table, conformance_text, summary_text
from harness.disturbance import fit_weather, read_weather
from harness.errors import PROG, UsageError
from harness.experiment import (
    Run,
    ideal_twin,
    prepare,
    run_name,
    run_normals,
    run_scenario,
    run_seed,
)
from harness.files import check_writable, json_text, make_directory, write_text
from harness.metrics import report
from harness.plot import require_matplotlib, write_figure
from harness.record import show_live, write_recording
from harness.scenarios import replay_words, resolve

RECORDINGS_DIR = "recordings"


def _resolve(name: str, args) -> scenarios.Scenario:
    return resolve(name, args.overrides, sim=args.sim, controller=args.controller,
                   requires=args.requires)


def _weather(args, scenario: scenarios.Scenario):
    """The normals of --weather FILE, checked to fit the scenario (None without it)."""
    if args.weather is None:
        return None
    if args.seed is not None:
        raise UsageError("--seed and --weather both name the wind; give one")
    return fit_weather(read_weather(args.weather), scenario, path=args.weather)


def _recording_target(args, default_name: str) -> Path | None:
    """The .rrd to write, checked writable now, before any episode runs."""
    if args.no_record:
        return None
    if args.record is not None:
        path = check_writable(args.record, label="--record")
    else:
        make_directory(RECORDINGS_DIR, label="the recordings directory")
        path = check_writable(Path(RECORDINGS_DIR) / default_name, label="the recording")
    args.outputs.plan(path)
    return path


def _write_recording(path: Path | None, runs: list[Run], args) -> None:
    spawn, outputs = args.spawn, args.outputs
    if spawn and not _have_display():
        print("--spawn: no display here to start a viewer on; open the file instead",
              file=sys.stderr)
        spawn = False
    if path is not None:
        write_recording(path, runs, label="--record" if args.record is not None else None)
        outputs.wrote(path)
        print(f"wrote {path}  (open it with: rerun {path})")
    if spawn:
        try:
            show_live(runs)
        except RuntimeError as error:
            print(f"--spawn: no live viewer: {' '.join(str(error).split())}", file=sys.stderr)


def _have_display() -> bool:
    return sys.platform in ("darwin", "win32") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def command_run(args) -> int:
    scenario = _resolve(args.scenario, args)
    normals = _weather(args, scenario)
    seed = None if normals is not None else (args.seed or 0)
    name = (run_name(scenario, seed) if normals is None else
            f"{scenario.name}-{scenario.sim.plant}-weather-{Path(args.weather).stem}")
    found = budget.check(scenario, twin=args.twin, record=not args.no_record)
    if args.json is not None:
        check_writable(args.json, label="--json")
        args.outputs.plan(args.json)
    if args.trajectory is not None:
        check_writable(args.trajectory, label="--trajectory")
        args.outputs.plan(args.trajectory)
    record_path = _recording_target(args, f"{name}.rrd")
    figure = None
    if args.png is not None:
        directory = make_directory(args.png, label="--png directory", parents=True)
        figure = check_writable(directory / f"{name}.png", label="--png")
        require_matplotlib()  # a missing matplotlib is reported now, not after the run
        args.outputs.plan(figure)
    distinct({"--json": args.json, "--trajectory": args.trajectory, "--record": record_path,
              "--png": figure})
    result = _run(scenario, seed, found, twin=args.twin, normals=normals)
    data = report(result)
    if normals is not None:
        data["weather"] = str(args.weather)
    print(summary_text(result, data))
    if args.json is not None:
        write_text(args.json, json_text(data, indent=2, number_rows=True), label="--json")
        args.outputs.wrote(args.json)
        print(f"wrote {args.json}")
    if args.trajectory is not None:
        _write_trajectory(args, result, seed)
    _write_recording(record_path, [result], args)
    if figure is not None:
        print(f"wrote {write_figure(result, figure)}")
        args.outputs.wrote(figure)
    if data["diverged"]:
        where = data["diverged"]
        print(f"{PROG}: the simulation diverged at t={where['time']:.3f} s (physics step "
              f"{where['physics_step']}): {where['reason']}", file=sys.stderr)
        return 1
    conforming = data["conformance"]["conforming"] is not False
    if args.strict and (data["solver_failures"] or data["bound_violation_steps"]
                        or not conforming):
        print(f"{PROG}: --strict: {data['solver_failures']} solver failures, "
              f"{data['bound_violation_steps']} physics steps over the norm bound"
              + ("" if conforming else ", and the plant is not its planning model"),
              file=sys.stderr)
        return 1
    return 0


def _write_trajectory(args, result: Run, seed: int | None) -> None:
    from harness import trajectory_file  # local: pyarrow only when the file is asked for

    words = replay_words(args.scenario, args.overrides, sim=args.sim, controller=args.controller,
                         requires=args.requires, seed=seed)
    if args.weather is not None:
        words += ["--weather", str(args.weather)]
    trajectory_file.write(args.trajectory, result, replay=shlex.join(words),
                          weather=args.weather)
    args.outputs.wrote(args.trajectory)
    print(f"wrote {args.trajectory}")


def _run(scenario: scenarios.Scenario, seed: int | None, found: budget.Cost, *,
         twin: bool = False, normals=None) -> Run:
    """One episode on the seed's wind (or the given normals: a weather file's), saying first
    what a long run will cost and showing its progress."""
    for warning in requirements.warnings(scenario):
        print(f"{PROG}: warning: {warning}", file=sys.stderr)
    if found.total_seconds < budget.ANNOUNCE_AFTER:
        if normals is None:
            return run_scenario(scenario, seed=seed, twin=twin)
        if twin:
            ideal_twin(scenario)  # refuses before anything is built
        return run_normals(prepare(scenario), normals, twin=twin)
    print(f"{PROG}: {scenario.name}: {budget.describe(found)}", file=sys.stderr, flush=True)
    setup = prepare(scenario)
    with budget.EpisodeProgress(found.physics_steps) as progress:
        setup = dataclasses.replace(setup, plant=budget.ProgressPlant(setup.plant, progress))
        if normals is None:
            return run_seed(setup, seed, twin=twin)
        return run_normals(setup, normals, twin=twin)


def command_compare(args) -> int:
    if len(set(args.scenarios)) != len(args.scenarios):
        raise UsageError(f"compare needs distinct scenarios, got {' '.join(args.scenarios)}")
    resolved = [_resolve(name, args) for name in args.scenarios]
    robots = sorted({scenario.robot for scenario in resolved})
    if len(robots) > 1:
        raise UsageError(f"compare needs scenarios of one robot (their figures differ), got "
                         f"{' and '.join(robots)}")
    found = [budget.check(scenario, record=not args.no_record) for scenario in resolved]
    record_path = _recording_target(
        args, f"compare-{'-'.join(args.scenarios)}-seed{args.seed}.rrd")
    runs = [_run(scenario, args.seed, estimate)
            for scenario, estimate in zip(resolved, found, strict=True)]
    reports = [report(r) for r in runs]
    print(comparison_table(runs, reports))
    # A footnote, not a row: the table's cells are the README's, held cell by cell.
    wrong = [run.scenario.name for run, data in zip(runs, reports, strict=True)
             if data["conformance"]["conforming"] is False]
    for run, data in zip(runs, reports, strict=True):
        if run.scenario.name in wrong:
            print(f"  {run.scenario.name}: {conformance_text(data['conformance'])}")
    _write_recording(record_path, runs, args)
    if wrong:
        print(f"{PROG}: compare: {', '.join(wrong)} ran on a plant that is not its planning "
              f"model: the table's figures are not the physics'", file=sys.stderr)
        return 1
    return 0


