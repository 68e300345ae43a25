"""python -m harness: list, show, run and compare scenarios.

Errors in what the user typed are one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import stat
import sys
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from controllers.trajectory import TrajectoryError
from harness import budget, scenarios
from harness.campaign import command as campaign_command
from harness.conformance import DEFAULT_TOLERANCE, check_model
from harness.conformance import report_text as conformance_text
from harness.experiment import Run, build_plant, prepare, run_name, run_scenario, run_seed
from harness.files import OutputError, check_writable, json_ready, make_directory, write_text
from harness.metrics import report
from harness.plot import require_matplotlib, write_figure
from harness.record import show_live, write_recording
from harness.runner import ControllerError
from harness.validate import command as validate_command

PROG = "python -m harness"
RECORDINGS_DIR = "recordings"


class UsageError(Exception):
    """Bad input from the command line: printed as one line, exit code 2."""


class _Outputs:
    """The files a command means to write, so that an error or Ctrl-C can say which it wrote.

    A regular file counts as written when a new file is under its name (every write renames a
    new file into place, so the identity changes exactly then); a device or FIFO once its
    write returned.
    """

    def __init__(self):
        self._planned: dict[str, tuple | None] = {}
        self._through: set[str] = set()

    def plan(self, path: str | os.PathLike) -> None:
        self._planned.setdefault(str(path), _identity(path))

    def wrote(self, path: str | os.PathLike) -> None:
        self._through.add(str(path))

    def _written(self, path: str) -> bool:
        now = _identity(path)
        return path in self._through or (now is not None and now[0] and
                                         now != self._planned[path])

    def report(self) -> str:
        """'wrote A; not written: B', or '' when the command meant to write nothing."""
        written = [p for p in self._planned if self._written(p)]
        missing = [p for p in self._planned if p not in written]
        parts = [f"wrote {', '.join(written)}"] if written else []
        if missing:
            parts.append(f"not written: {', '.join(missing)}")
        return "; ".join(parts)


def _identity(path) -> tuple | None:
    """(is regular, device, inode, mtime, size), or None when there is nothing there."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return (stat.S_ISREG(st.st_mode), st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size)


def _seed(text: str) -> int:
    """--seed: numpy's SeedSequence takes integers >= 0 only; said here, before any planning."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {value}")
    return value


def _tolerance(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse prints usage plus a line; we want one line
        raise UsageError(f"{message} (see {self.prog} --help)")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Physics-backed validation of the free-flyer's "
                     "trajectory optimiser and MPC.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    commands.add_parser("list", help="list the scenarios")

    def scenario_options(p, *, several=False):
        if several:
            p.add_argument("scenarios", nargs="+", metavar="SCENARIO")
        else:
            p.add_argument("scenario", metavar="SCENARIO")
        p.add_argument("--sim", choices=scenarios.PLANTS, help="plant (default: the scenario's)")
        p.add_argument("--controller", metavar="NAME|MODULE:FACTORY",
                       help="controller: a built-in name or your own factory by import path")
        p.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="KEY=VALUE", help="override a config key, e.g. task.a_max=3 "
                       "(repeatable; `show` lists the keys)")

    def recording_options(p):
        where = p.add_mutually_exclusive_group()
        where.add_argument("--record", metavar="PATH", help="where to write the Rerun "
                           "recording (default recordings/<scenario>-<sim>-seed<N>.rrd)")
        where.add_argument("--no-record", action="store_true", help="write no recording")
        p.add_argument("--spawn", action="store_true", help="also stream to a live Rerun "
                       "viewer, when one can be started")

    show = commands.add_parser("show", help="print a scenario's resolved configuration")
    scenario_options(show)

    run = commands.add_parser("run", help="run one scenario and print a summary")
    scenario_options(run)
    run.add_argument("--seed", type=_seed, default=0, help="wind seed (default 0)")
    run.add_argument("--json", metavar="PATH", help="write the result as JSON")
    recording_options(run)
    run.add_argument("--png", metavar="DIR", help="also write the trajectory and control panels "
                     "as a PNG in DIR (needs matplotlib: pip install -e '.[plot]')")
    run.add_argument("--strict", action="store_true", help="exit 1 if any solver failed "
                     "(the fallback acted) or the norm bound was broken during the episode")
    run.add_argument("--twin", action="store_true", help="also run the analytic model on the "
                     "same wind and controller, and report the MuJoCo-minus-analytic difference")

    compare = commands.add_parser("compare", help="run scenarios on the same wind seed and "
                                  "print them side by side")
    scenario_options(compare, several=True)
    compare.add_argument("--seed", type=_seed, default=0, help="wind seed (default 0)")
    recording_options(compare)

    campaign = commands.add_parser(
        "campaign", help="run scenarios (and sweeps of config keys) on many wind seeds in "
        "parallel; print medians, success rates and paired comparisons with 95%% intervals")
    scenario_options(campaign, several=True)
    campaign.add_argument("--seeds", type=int, required=True, metavar="N",
                          help="wind seeds per configuration: S .. S+N-1, the same for all")
    campaign.add_argument("--first-seed", type=int, default=0, metavar="S",
                          help="first wind seed (default 0)")
    campaign.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                          help="run every value of a config key (repeatable: the cartesian "
                          "product)")
    where = campaign.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="W",
                       help="worker processes (default: the number of cores)")
    where.add_argument("--dask", metavar="ADDRESS|local", help="run on Dask: 'local' starts a "
                       "LocalCluster here, tcp://HOST:PORT uses a running scheduler (needs "
                       "pip install -e '.[dask]')")
    campaign.add_argument("--out", metavar="DIR", help="campaign directory (default "
                          "recordings/campaigns/<scenarios, sweeps and seeds>)")
    campaign.add_argument("--resume", action="store_true",
                          help="continue the campaign in DIR: skip the episodes already there")
    campaign.add_argument("--radius", type=float, default=0.5, metavar="R",
                          help="success radius around the goal in m (default 0.5)")
    campaign.add_argument("--no-record", action="store_true",
                          help="write no campaign.rrd")
    campaign.add_argument("--png", action="store_true", help="also write the ECDF of the final "
                          "error and, for a sweep, success rate against the swept value")
    campaign.add_argument("--json", metavar="PATH", help="also write the summary here")
    campaign.add_argument("--html", metavar="DIR", help="also write a report for a browser "
                          "(the table, figures, worst seeds replayed and recorded) in DIR")
    campaign.add_argument("--quiet", action="store_true", help="no progress on stderr")

    check_suite = commands.add_parser(
        "validate", help="run a suite of statistical checks on a controller and say PASS, FAIL "
        "or INCONCLUSIVE for each (exit 1 if any FAILs)")
    check_suite.add_argument("suite", nargs="?", metavar="SUITE.toml",
                             help="the checks (default: the shipped suite of the report's "
                             "claims and the physics scenarios)")
    check_suite.add_argument("--controller", metavar="NAME|MODULE:FACTORY",
                             help="the controller under test (default mpc)")
    check_suite.add_argument("--seeds", type=int, metavar="N",
                             help="every check's seeds instead of the suite's")
    where = check_suite.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="W",
                       help="worker processes (default: the number of cores)")
    where.add_argument("--dask", metavar="ADDRESS|local", help="run on Dask, as campaign does")
    check_suite.add_argument("--junit", metavar="PATH", help="also write a JUnit XML report "
                             "(one testcase per check) for CI")
    check_suite.add_argument("--json", metavar="PATH", help="also write the verdicts as JSON")
    check_suite.add_argument("--html", metavar="DIR", help="also write a report for a browser "
                             "(verdicts, figures, failing seeds replayed and recorded) in DIR")
    check_suite.add_argument("--out", metavar="DIR", help="keep the campaigns here (resumed "
                             "when run again); default: a temporary directory")
    check_suite.add_argument("--quiet", action="store_true", help="no progress on stderr")

    view = commands.add_parser("view", help="serve a report directory or an .rrd on "
                               "127.0.0.1 with Rerun's web viewer (Ctrl-C stops)")
    view.add_argument("path", metavar="DIR|FILE.rrd")
    view.add_argument("--port", type=int, default=9090, metavar="P", help="the page's port; "
                      "the web viewer takes P+1 (default 9090; 0: any free pair)")

    check = commands.add_parser("check-model", help="is an MJCF plant the planning model? "
                                "Linearise one control interval and compare with (A_d, B_d)")
    check.add_argument("mjcf", nargs="?", metavar="MJCF",
                       help="model file (default: the scenario's, models/point_mass.xml)")
    check.add_argument("--scenario", default="lqr-nominal",
                       help="config to take dt, timestep, integrator and mass from")
    check.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="KEY=VALUE", help="override a config key, e.g. sim.integrator=euler")
    check.add_argument("--tol", type=_tolerance, default=DEFAULT_TOLERANCE,
                       help=f"largest entry difference accepted (default {DEFAULT_TOLERANCE:g})")
    check.add_argument("--state", metavar="[PX,PY,VX,VY]", help="check at this state only "
                       "(default: several points, at rest and moving)")
    check.add_argument("--control", metavar="[UX,UY]", help="with --state: the held control "
                       "(default [0, 0])")
    return parser


def _resolve(name: str, args) -> scenarios.Scenario:
    scenario = scenarios.with_overrides(scenarios.get(name), args.overrides)
    if args.sim:
        scenario = scenarios.with_overrides(scenario, [f"sim.plant={args.sim}"])
    if args.controller:
        scenario = scenarios.with_overrides(scenario, [f"controller={args.controller}"])
    return scenario


_NUMBER_LIST = re.compile(r"\[\s*([-+0-9.eE]+(?:,\s*[-+0-9.eE]+)*)\s*\]")


def _json_text(data) -> str:
    """Indented JSON with each innermost list of numbers on one line (matrices read as rows).

    JSON has no Infinity or NaN: such a value is written as null and named, with what it was,
    under "non_finite" (e.g. {"realised_cost": "inf"}), so a reader can tell null from absent.
    """
    def one_line(match):
        return "[" + ", ".join(n.strip() for n in match.group(1).split(",")) + "]"

    data, replaced = json_ready(data)
    if replaced:
        data = {**data, "non_finite": replaced}
    return _NUMBER_LIST.sub(one_line, json.dumps(data, indent=2, allow_nan=False)) + "\n"


def _cmd_list(args) -> int:
    width = max(map(len, scenarios.names()))
    for name in scenarios.names():
        print(f"{name:<{width}}  {scenarios.get(name).description}")
    return 0


def _cmd_show(args) -> int:
    scenario = _resolve(args.scenario, args)
    print(_json_text(scenario.to_dict()), end="")
    print(f"# settable with --set: {', '.join(scenarios.settable_keys(scenario))}")
    return 0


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


def _distinct_outputs(**paths) -> None:
    """Two options naming one file would silently overwrite one result with the other."""
    seen: dict[str, str] = {}
    for option, path in paths.items():
        if path is None:
            continue
        key = os.path.realpath(path)
        if key in seen and not key.startswith("/dev/"):
            raise UsageError(f"{seen[key]} and {option} name the same file {path}; "
                             f"give each its own")
        seen[key] = option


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


def _cmd_run(args) -> int:
    scenario = _resolve(args.scenario, args)
    seed, name = args.seed, run_name(scenario, args.seed)
    found = budget.check(scenario, twin=args.twin, record=not args.no_record)
    if args.json is not None:
        check_writable(args.json, label="--json")
        args.outputs.plan(args.json)
    record_path = _recording_target(args, f"{name}.rrd")
    figure = None
    if args.png is not None:
        directory = make_directory(args.png, label="--png directory", parents=True)
        figure = check_writable(directory / f"{name}.png", label="--png")
        require_matplotlib()  # a missing matplotlib is reported now, not after the run
        args.outputs.plan(figure)
    _distinct_outputs(**{"--json": args.json, "--record": record_path, "--png": figure})
    result = _run(scenario, seed, found, twin=args.twin)
    data = report(result)
    print(_summary_text(result, data))
    if args.json is not None:
        write_text(args.json, _json_text(data), label="--json")
        args.outputs.wrote(args.json)
        print(f"wrote {args.json}")
    _write_recording(record_path, [result], args)
    if figure is not None:
        print(f"wrote {write_figure(result, figure)}")
        args.outputs.wrote(figure)
    if data["diverged"]:
        where = data["diverged"]
        print(f"{PROG}: the simulation diverged at t={where['time']:.3f} s (physics step "
              f"{where['physics_step']}): {where['reason']}", file=sys.stderr)
        return 1
    if args.strict and (data["solver_failures"] or data["bound_violation_steps"]):
        print(f"{PROG}: --strict: {data['solver_failures']} solver failures, "
              f"{data['bound_violation_steps']} physics steps over the norm bound",
              file=sys.stderr)
        return 1
    return 0


def _run(scenario: scenarios.Scenario, seed: int, found: budget.Estimate, *,
         twin: bool = False) -> Run:
    """run_scenario, saying first what a long run will cost and showing its progress."""
    if found.total_seconds < budget.ANNOUNCE_AFTER:
        return run_scenario(scenario, seed=seed, twin=twin)
    print(f"{PROG}: {scenario.name}: {budget.describe(found)}", file=sys.stderr, flush=True)
    setup = prepare(scenario)
    with budget.Progress(found.physics_steps) as progress:
        setup = dataclasses.replace(setup, plant=budget.ProgressPlant(setup.plant, progress))
        return run_seed(setup, seed, twin=twin)


def _cmd_compare(args) -> int:
    if len(set(args.scenarios)) != len(args.scenarios):
        raise UsageError(f"compare needs distinct scenarios, got {' '.join(args.scenarios)}")
    resolved = [_resolve(name, args) for name in args.scenarios]
    found = [budget.check(scenario, record=not args.no_record) for scenario in resolved]
    record_path = _recording_target(
        args, f"compare-{'-'.join(args.scenarios)}-seed{args.seed}.rrd")
    runs = [_run(scenario, args.seed, estimate)
            for scenario, estimate in zip(resolved, found, strict=True)]
    print(_comparison_table(runs, [report(r) for r in runs]))
    _write_recording(record_path, runs, args)
    return 0


def _cmd_campaign(args) -> int:
    return campaign_command(
        names=args.scenarios, seeds=args.seeds, first_seed=args.first_seed, sweeps=args.sweep,
        overrides=args.overrides, sim=args.sim, controller=args.controller,
        workers=args.workers, dask=args.dask, out=args.out, resume=args.resume,
        radius=args.radius, record=not args.no_record, png=args.png, json_path=args.json,
        quiet=args.quiet, html=args.html)


def _cmd_validate(args) -> int:
    return validate_command(suite=args.suite, controller=args.controller, seeds=args.seeds,
                            workers=args.workers, dask=args.dask, junit=args.junit,
                            json_path=args.json, out=args.out, quiet=args.quiet,
                            html=args.html)


def _cmd_view(args) -> int:
    from harness.view import command as view_command

    return view_command(path=args.path, port=args.port)


def _cmd_check_model(args) -> int:
    scenario = scenarios.with_overrides(scenarios.get(args.scenario), args.overrides)
    if args.mjcf:
        scenario = scenarios.with_overrides(scenario, [f"sim.model={args.mjcf}"])
    scenario = dataclasses.replace(scenario, sim=dataclasses.replace(scenario.sim,
                                                                     plant="mujoco"))
    sim, task = scenario.sim, scenario.task
    if args.control is not None and args.state is None:
        raise UsageError("--control needs --state: the operating point is both")
    points = None
    if args.state is not None:
        points = [(_json_vector("--state", args.state, 4),
                   np.zeros(2) if args.control is None else
                   _json_vector("--control", args.control, 2))]
    plant = build_plant(scenario)
    if scenario.wind.gusts == "air":  # the steady part of the air blows at every point
        plant.model.opt.wind[:2] = scenario.wind.mean
    result = check_model(plant, task, tolerance=args.tol, points=points)
    print(f"{sim.model_path}: {sim.integrator.upper()}, timestep {sim.timestep:g} s, "
          f"{plant.steps_per_interval} physics steps per dt = {task.dt:g} s, mass {sim.mass:g} kg")
    print(conformance_text(result))
    return 0 if result.passed else 1


def _json_vector(flag: str, text: str, n: int) -> np.ndarray:
    try:
        value = np.asarray(json.loads(text), dtype=float)
    except (json.JSONDecodeError, TypeError, ValueError):
        value = None
    if value is None or value.shape != (n,) or not np.all(np.isfinite(value)):
        raise UsageError(f"{flag} expects a JSON list of {n} finite numbers, got {text!r}")
    return value


def _vector(values) -> str:
    return "[" + ", ".join(f"{v:+.3f}" for v in values) + "]"


def _number(value, spec: str) -> str:
    return "diverged" if value is None else format(value, spec)


def _ms(value) -> str:
    return "-" if value is None else f"{value:.2f} ms"


def _summary_text(result: Run, data: dict) -> str:
    scenario, episode = result.scenario, result.episode
    sim = scenario.sim
    physics = (f"{sim.integrator.upper()} at {1 / sim.timestep:g} Hz" if sim.plant == "mujoco"
               else f"exact ZOH, sampled at {1 / sim.timestep:g} Hz")
    duration = episode.physics_times[-1]
    violation = ("none" if data["bound_violation_steps"] == 0 else
                 f"{data['bound_violation_steps']} physics steps over, by up to "
                 f"{data['control_bound_violation']:.3g}")
    twin = data.get("twin")
    plan = data["plan"]
    act = data["act_ms"]
    solve = data["solve_ms"]
    rows = [
        ("plan", f"{plan['status']}, objective {plan['objective']:.2f}, "
                 f"{plan['solve_ms']:.1f} ms" if plan["objective"] is not None else
         f"none: {plan['error']}; the controller runs without a reference plan"),
    ]
    if data["diverged"]:
        where = data["diverged"]
        rows.append(("DIVERGED", f"at t={where['time']:.3f} s (physics step "
                                 f"{where['physics_step']}, control step "
                                 f"{where['control_step']}): {where['reason']}; no final "
                                 f"state is scored"))
    else:
        rows += [
            ("final state", f"{_vector(data['final_state'])}  (goal "
                            f"{_vector(scenario.task.x_goal)})"),
            ("final position error", f"{data['final_position_error']:.4g} m"),
            ("final state error", f"{data['final_state_error']:.4g}"),
        ]
    rows.append(("max ||u||", f"{data['max_control_norm']:.4f} (a_max {scenario.task.a_max:g});"
                              f" bound violations: {violation}"))
    if data["realised_cost"] is not None:
        rows.append(("realised cost", f"{data['realised_cost']:.2f} (eq. 8 on the executed "
                                      f"path)"))
    rows += [
        ("controller time per call", f"median {_ms(act['median'])}, p95 {_ms(act['p95'])}, "
                                     f"max {_ms(act['max'])}"),
        ("solve time per step", "no per-step solve reported" if solve["median"] is None else
         f"median {_ms(solve['median'])}, p95 {_ms(solve['p95'])}, max {_ms(solve['max'])}; "
         f"solver failures {data['solver_failures']}"
         + (f"; paths {', '.join(f'{k} {v}' for k, v in data['solve_methods'].items() if v)}"
            if any(data["solve_methods"].values()) else "")),
        ("model residual", "none: no hold completed before the divergence"
         if data["model_residual"]["max"] is None else
         f"max {data['model_residual']['max']:.3g}, rms {data['model_residual']['rms']:.3g} "
         f"(plant minus ZOH model, per step)"),
    ]
    if data["wait_steps"]["max"]:
        rows.append(("actuator wait", f"median {data['wait_steps']['median']:g}, max "
                                      f"{data['wait_steps']['max']} physics steps (delay and "
                                      f"latency)"))
    if twin and twin["max_state_difference"] is None:
        rows.append(("twin (MuJoCo - analytic)", "none: a diverged state differs from anything"))
    elif twin:
        rows.append(("twin (MuJoCo - analytic)",
                     f"max {twin['max_state_difference']:.3g}, final "
                     f"{twin['final_state_difference']:.3g} (state difference norm)"))
    width = max(len(r[0]) for r in rows)
    head = (f"{scenario.name}: {scenario.controller} on {sim.plant} ({physics}), seed "
            f"{result.seed}, {data['steps']} control steps, {duration:.1f} s")
    return "\n".join([head] + [f"  {k:<{width}}  {v}" for k, v in rows])


def _comparison_table(runs: list[Run], reports: list[dict]) -> str:
    rows = [
        ("controller", lambda r: r["controller"]),
        ("plant", lambda r: r["sim"]),
        ("final position error [m]", lambda r: _number(r["final_position_error"], ".4g")),
        ("final state error", lambda r: _number(r["final_state_error"], ".4g")),
        ("max ||u||", lambda r: f"{r['max_control_norm']:.4f}"),
        ("bound violations", lambda r: str(r["bound_violation_steps"])),
        ("realised cost", lambda r: _number(r["realised_cost"], ".1f")),
        ("median solve [ms]", lambda r: _ms(r["solve_ms"]["median"]).removesuffix(" ms")),
        ("solver failures", lambda r: str(r["solver_failures"])),
        ("model residual max", lambda r: _number(r["model_residual"]["max"], ".3g")),
    ]
    header = [f"seed {runs[0].seed}"] + [r.scenario.name for r in runs]
    table = [header] + [[label] + [fn(r) for r in reports] for label, fn in rows]
    widths = [max(len(row[c]) for row in table) for c in range(len(header))]
    lines = ["  ".join(cell.ljust(w) if c == 0 else cell.rjust(w)
                       for c, (cell, w) in enumerate(zip(row, widths, strict=True)))
             for row in table]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


COMMANDS = {"list": _cmd_list, "show": _cmd_show, "run": _cmd_run, "compare": _cmd_compare,
            "campaign": _cmd_campaign, "validate": _cmd_validate,
            "check-model": _cmd_check_model, "view": _cmd_view}


def main(argv: list[str] | None = None) -> int:
    np.set_printoptions(precision=4, suppress=True)
    outputs = _Outputs()

    def fail(kind: str, error: BaseException | str, code: int) -> int:
        files = outputs.report()
        text = " ".join(str(error).split())  # one line, whatever the message held
        print(f"{PROG}: {kind}: {text}{f' ({files})' if files else ''}", file=sys.stderr)
        return code

    try:
        args = _parser().parse_args(argv)
        args.outputs = outputs
        # OpenBLAS threads on 20 x 20 MPC matrices spin the other core and double the solve
        # time (measured 300 vs 174 us); a run is one thread, campaigns add processes.
        with threadpool_limits(limits=1, user_api="blas"):
            return COMMANDS[args.command](args)
    except (UsageError, ValueError, FileNotFoundError, OutputError) as error:
        return fail("error", error, 2)
    except TrajectoryError as error:
        return fail("error", error, 2)
    except ControllerError as error:
        return fail("controller error", error, 1)
    except OSError as error:
        # The file system refused something no check foresaw: still one line, never a trace.
        where = f"{error.filename}: " if error.filename else ""
        return fail("error", f"{where}{error.strerror or error}", 2)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; {outputs.report() or 'no file was written'}",
              file=sys.stderr)
        return 130
