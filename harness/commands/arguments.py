"""The command line's grammar: every command's arguments, and the types that check them as
argparse reads them (a bad value is one line, exit 2). harness.cli parses with it and
dispatches; the reference pages are generated from it (docs/hooks/cli_reference.py).

Imports only what parsing needs: `--help` and `list` answer without CVXPY, MuJoCo, numba,
pyarrow or Rerun (tests/test_startup.py).
"""

from __future__ import annotations

import argparse

import numpy as np

from harness import scenarios
from harness.errors import PROG, UsageError
from harness.parallel import WORKER_TIMEOUT
from harness.plants import DEFAULT_TOLERANCE
from harness.seeds import seed_problem

# Said by every --json and --junit (harness.cli does it): `-` is standard output.
DASH = "; - writes it to standard output, and what the command prints then goes to stderr"


def _seed(text: str) -> int:
    """--seed, checked by harness.seeds before any planning."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
    problem = seed_problem(value)
    if problem is not None:
        raise argparse.ArgumentTypeError(problem)
    return value


def _tolerance(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _parquet(text: str) -> str:
    """--trajectory: a Parquet file's name (the directory is checked before the run)."""
    if not text.lower().endswith(".parquet") or text.endswith("/"):
        raise argparse.ArgumentTypeError(f"expected a file name ending in .parquet, got "
                                         f"{text!r}")
    return text


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse prints usage plus a line; we want one line
        raise UsageError(f"{message} (see {self.prog} --help)")


def _add_searches(commands) -> None:
    """falsify and estimate."""
    falsify = commands.add_parser("falsify", help="search for the most likely failing wind "
                                  "(least-norm disturbance z); exit 1 when one is found")
    _add_search(falsify, budget=1000)
    falsify.add_argument("--no-record", action="store_true",
                         help="write no recording of the failing episode")
    falsify.add_argument("--gradient", choices=("model", "fd"),
                         help="model (the point mass's): each gradient one pass through the "
                         "ideal model and the controller's du/dx (sensitivity()); fd: finite "
                         "differences, one episode a direction (default: model where the plant "
                         "is analytic and the controller gives du/dx, else fd, as on every "
                         "other robot)")
    estimate = commands.add_parser("estimate", help="the probability of a (rare) failure "
                                   "with its 95%% interval, by importance sampling, subset "
                                   "sampling or Monte Carlo")
    _add_search(estimate, budget=10_000)
    estimate.add_argument("--method", choices=("ce", "subset", "mc"), default="ce",
                          help="ce: cross-entropy importance sampling in the failure's "
                          "subspace (default); subset: subset sampling; mc: plain Monte Carlo")
    estimate.add_argument("--gradient", choices=("model", "fd"),
                          help="how --method ce finds the failure's subspace: model: "
                          "gradients from passes through the ideal model and the "
                          "controller's du/dx, no episode; fd: finite differences, one episode "
                          "a direction (default: model where the controller gives du/dx)")
    estimate.add_argument("--level-size", type=int, metavar="N",
                          help="episodes per level, from 100: ce's (default budget / 10, "
                          "and 300 where the budget holds 5 such levels) or subset sampling's "
                          "(default budget / 5)")


def parser() -> argparse.ArgumentParser:
    top = _Parser(prog=PROG, description="Physics-backed validation of the free-flyer's "
                     "trajectory optimiser and MPC.")
    commands = top.add_subparsers(dest="command", required=True, parser_class=_Parser)

    commands.add_parser("list", help="list the scenarios")
    show = commands.add_parser("show", help="print a scenario's resolved configuration")
    _scenario_options(show)

    run = commands.add_parser("run", help="run one scenario and print a summary")
    _scenario_options(run)
    run.add_argument("--seed", type=_seed, help="wind seed (default 0)")
    run.add_argument("--json", metavar="PATH", help="write the result as JSON" + DASH)
    run.add_argument("--trajectory", metavar="FILE.parquet", type=_parquet,
                     help="write the executed states, controls and wind at the control rate "
                     "and at the physics rate as Parquet (columns named by the robot's "
                     "channels; docs/reference/outputs.md)")
    _recording_options(run)
    run.add_argument("--png", metavar="DIR", help="also write the trajectory and control panels "
                     "as a PNG in DIR (needs matplotlib: pip install -e '.[plot]')")
    run.add_argument("--strict", action="store_true", help="exit 1 if any solver failed "
                     "(the fallback acted), the norm bound was broken during the episode, or "
                     "the plant was not its planning model where the scenario says it is")
    run.add_argument("--twin", action="store_true", help="also run the analytic model on the "
                     "same wind and controller, and report the MuJoCo-minus-analytic difference")
    run.add_argument("--weather", metavar="FILE.npz", help="run on the disturbance in a "
                     "weather file (written by falsify) instead of a seed's")

    compare = commands.add_parser("compare", help="run scenarios on the same wind seed and "
                                  "print them side by side")
    _scenario_options(compare, several=True)
    compare.add_argument("--seed", type=_seed, default=0, help="wind seed (default 0)")
    _recording_options(compare)

    campaign = commands.add_parser(
        "campaign", help="run scenarios (and sweeps of config keys) on many wind seeds in "
        "parallel; print medians, success rates and paired comparisons with 95%% intervals")
    _add_campaign(campaign)

    check_suite = commands.add_parser(
        "validate", help="run a suite of statistical checks on a controller and say PASS, FAIL "
        "or INCONCLUSIVE for each (exit 1 if any FAILs)")
    _add_validate(check_suite)

    check = commands.add_parser("check-model", help="is an MJCF plant the planning model? "
                                "Linearise one control interval and compare with (A_d, B_d)")
    _add_check_model(check)
    _add_searches(commands)
    _add_tune(commands.add_parser("tune", help="optimise config keys (Optuna) against a "
                                  "campaign statistic or a suite's margins, then verify the "
                                  "best on held-out seeds, paired"))
    view = commands.add_parser("view", help="serve a report directory or an .rrd on "
                               "127.0.0.1 with Rerun's web viewer (Ctrl-C stops)")
    view.add_argument("path", metavar="DIR|FILE.rrd")
    view.add_argument("--port", type=int, default=9090, metavar="P", help="the page's port; "
                      "the web viewer takes P+1 (default 9090; 0: any free pair)")
    return top


def _add_worker_timeout(p) -> None:
    p.add_argument("--worker-timeout", type=float, default=WORKER_TIMEOUT, metavar="S",
                   help=f"with --dask: give up when the scheduler has had no workers for S "
                   f"seconds (default {WORKER_TIMEOUT:g}); it says it is waiting meanwhile")


def _add_executor(p) -> None:
    """--workers, --dask, --worker-timeout, as campaign takes them: --workers with --dask local
    sizes the LocalCluster; with a scheduler's address it is refused (open_executor)."""
    p.add_argument("--workers", type=int, metavar="W",
                   help="worker processes, or with --dask local the LocalCluster's (default: "
                   "the number of cores)")
    p.add_argument("--dask", metavar="ADDRESS|local", help="run on Dask, as campaign does")
    _add_worker_timeout(p)


def _add_search(p, *, budget: int) -> None:
    _scenario_options(p)
    p.add_argument("--fails", required=True, metavar="EXPR",
                   help="what fails: \"METRIC OP VALUE\" (e.g. \"final_position_error > 3\") "
                   "or requirement:NAME (robustness < 0); a diverged episode always fails")
    p.add_argument("--budget", type=int, default=budget, metavar="N",
                   help=f"episodes at most (default {budget})")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the search's own random "
                   "choices (default 0): the same seed, the same result")
    _add_executor(p)
    p.add_argument("--out", metavar="DIR", help="where its files go (default "
                   "recordings/search/<command>-<scenario>)")
    p.add_argument("--json", metavar="PATH", help="also write the result as JSON" + DASH)
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _scenario_options(p, *, several=False, target="SCENARIO"):
    if several:
        p.add_argument("scenarios", nargs="+", metavar=target)
    else:
        p.add_argument("scenario", metavar=target)
    p.add_argument("--sim", choices=scenarios.PLANTS, help="plant (default: the scenario's)")
    p.add_argument("--controller", metavar="NAME|MODULE:FACTORY",
                   help="controller: a built-in name or your own factory by import path")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a config key, e.g. task.a_max=3, or a "
                   "weight's diagonal by channels, 'task.Q[px,py]=5' (repeatable; `show` lists "
                   "the keys)")
    p.add_argument("--require", dest="requires", action="append", default=[],
                   metavar="NAME=FORMULA|NAME", help="judge every episode by an STL "
                   "requirement, e.g. 'near=always[4,5.1] (dist <= 1)', or a shipped one: "
                   "bound, arrives, wall (repeatable)")


def _recording_options(p):
    where = p.add_mutually_exclusive_group()
    where.add_argument("--record", metavar="PATH", help="where to write the Rerun "
                       "recording (default recordings/<scenario>-<sim>-seed<N>.rrd)")
    where.add_argument("--no-record", action="store_true", help="write no recording")
    p.add_argument("--spawn", action="store_true", help="also stream to a live Rerun "
                   "viewer, when one can be started")


def _add_campaign(campaign) -> None:
    _scenario_options(campaign, several=True)
    campaign.add_argument("--seeds", type=int, required=True, metavar="N",
                          help="wind seeds per configuration: S .. S+N-1, the same for all")
    campaign.add_argument("--first-seed", type=int, default=0, metavar="S",
                          help="first wind seed (default 0)")
    campaign.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                          help="run every value of a config key (repeatable: the cartesian "
                          "product)")
    campaign.add_argument("--workers", type=int, metavar="W",
                          help="worker processes, or with --dask local the LocalCluster's "
                          "(default: the number of cores)")
    campaign.add_argument("--dask", metavar="ADDRESS|local", help="run on Dask: 'local' starts "
                          "a LocalCluster here, tcp://HOST:PORT uses a running scheduler "
                          "(needs pip install -e '.[dask]')")
    _add_worker_timeout(campaign)
    campaign.add_argument("--out", metavar="DIR", help="campaign directory (default "
                          "recordings/campaigns/<scenarios, sweeps and seeds>)")
    campaign.add_argument("--resume", action="store_true",
                          help="continue the campaign in DIR: skip the episodes already there")
    campaign.add_argument("--allow-version-mix", action="store_true",
                          help="with --resume: continue a DIR written by other code (refused "
                          "otherwise); column code_version says which code wrote each row")
    campaign.add_argument("--radius", type=float, metavar="R",
                          help="success radius around the goal, in the position's unit "
                          "(default: the robot's arrives radius: 0.5 m for the point mass, "
                          "5 cm for the free-flyer)")
    campaign.add_argument("--no-record", action="store_true",
                          help="write no campaign.rrd")
    campaign.add_argument("--png", action="store_true", help="also write the ECDF of the final "
                          "error and, for a sweep, success rate against the swept value")
    campaign.add_argument("--json", metavar="PATH", help="also write the summary here" + DASH)
    campaign.add_argument("--html", metavar="DIR", help="also write a report for a browser "
                          "(the table, figures, worst seeds replayed and recorded) in DIR")
    campaign.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _add_validate(check_suite) -> None:
    check_suite.add_argument("suite", nargs="?", metavar="SUITE.toml",
                             help="the checks (default: the shipped suite of the report's "
                             "claims and the physics scenarios)")
    check_suite.add_argument("--controller", metavar="NAME|MODULE:FACTORY",
                             help="the controller under test (default mpc)")
    check_suite.add_argument("--seeds", type=int, metavar="N",
                             help="every check's seeds instead of the suite's")
    check_suite.add_argument("--set", dest="overrides", action="append", default=[],
                             metavar="KEY=VALUE", help="override a config key of the "
                             "controller under test, after each check's own (repeatable; a "
                             "check's reference controller keeps the suite's values)")
    _add_executor(check_suite)
    check_suite.add_argument("--junit", metavar="PATH", help="also write a JUnit XML report "
                             "(one testcase per check) for CI" + DASH)
    check_suite.add_argument("--json", metavar="PATH",
                             help="also write the verdicts as JSON" + DASH)
    check_suite.add_argument("--html", metavar="DIR", help="also write a report for a browser "
                             "(verdicts, figures, failing seeds replayed and recorded) in DIR")
    check_suite.add_argument("--out", metavar="DIR", help="keep the campaigns here (resumed "
                             "when run again); default: a temporary directory")
    check_suite.add_argument("--quiet", action="store_true", help="no progress on stderr")
    check_suite.add_argument("--fixed", action="store_true", help="every check on its seeds "
                             "with fixed-n 95 %% intervals (default: sequential, each check "
                             "stopped as soon as its confidence sequence decides it)")
    check_suite.add_argument("--max-seeds", type=int, metavar="N", help="every sequential "
                             "check's ceiling (default: its max_seeds, or 4 x its seeds)")
    check_suite.add_argument("--round", dest="round_size", type=int, metavar="N",
                             help="episodes per configuration per round (default 5)")


def _add_tune(parser) -> None:
    _scenario_options(parser, target="SCENARIO|SUITE.toml")
    parser.add_argument("--param", dest="params", action="append", default=[], required=True,
                        metavar="KEY=KIND[...]", help="a config key to tune: KEY=float[LO,HI], "
                        "log[LO,HI] (LO > 0), int[LO,HI] or choice[V1,V2,...] (repeatable; any "
                        "--set key); a weight's diagonal by the robot's channels: "
                        "'task.Q[px,py]=log[0.01,100]'")
    parser.add_argument("--objective", dest="objectives", action="append", default=[],
                        metavar="'[maximise] STAT METRIC'", help="what to minimise: STAT one of "
                        "median, mean, p90, p99, max, min of a campaign column or "
                        "requirement:NAME (default 'median final_position_error'); twice: "
                        "two objectives, NSGA-II, the Pareto front")
    parser.add_argument("--constraint", dest="constraints", action="append", default=[],
                        metavar="requirement:NAME|'STAT METRIC <= V'", help="a candidate is "
                        "infeasible unless every episode satisfies NAME, or the statistic is "
                        "within V (repeatable)")
    parser.add_argument("--trials", type=int, default=30, metavar="N",
                        help="finished trials the study reaches, resumed ones counted "
                        "(default 30)")
    parser.add_argument("--seeds", type=int, default=20, metavar="S",
                        help="tuning seeds per candidate, the same for all (default 20)")
    parser.add_argument("--first-seed", type=int, default=0, metavar="F",
                        help="first tuning seed (default 0)")
    parser.add_argument("--verify-seeds", type=int, default=100, metavar="V",
                        help="held-out seeds the best candidate and the start are re-run on, "
                        "paired (default 100; 0: no verification)")
    parser.add_argument("--verify-first-seed", type=int, metavar="F", help="first held-out "
                        "seed (default: right after the tuning seeds; never among them)")
    parser.add_argument("--sampler", choices=("tpe", "cmaes", "nsga2"), help="Optuna sampler "
                        "(default tpe; nsga2 with two objectives)")
    parser.add_argument("--pruner", choices=("median", "none"), default="median",
                        help="drop a candidate whose running statistic is worse than the "
                        "median of earlier ones' after a round (default median)")
    parser.add_argument("--round", type=int, metavar="N", help="seeds per round of a candidate "
                        "(default a quarter of --seeds)")
    parser.add_argument("--startup-trials", type=int, default=5, metavar="N",
                        help="trials before the pruner and TPE's model start (default 5)")
    parser.add_argument("--seed", type=int, help="the sampler's seed (default: random; give "
                        "each process sharing a storage its own)")
    parser.add_argument("--out", metavar="DIR", help="the study's directory (default "
                        "recordings/tune/<scenario>): study.db, tune.json, figures")
    parser.add_argument("--storage", metavar="URL", help="Optuna RDB storage (default "
                        "sqlite:///DIR/study.db; postgresql://... for several machines)")
    parser.add_argument("--study", default="tune", metavar="NAME",
                        help="the study's name in the storage (default tune)")
    parser.add_argument("--json", metavar="PATH", help="also write the result JSON here" + DASH)
    parser.add_argument("--html", metavar="DIR", help="also write a report for a browser "
                        "(index.html: the trials, the best or the Pareto front, the held-out "
                        "check, Optuna's figures; needs matplotlib; python -m harness view DIR)")
    parser.add_argument("--validate", nargs="?", const="", metavar="SUITE.toml",
                        help="after the held-out check, validate the tuned values as "
                        "overrides of the controller under test (default: the shipped suite "
                        "of the scenario's robot); a scenario tune only")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    _add_executor(parser)


def _add_check_model(check) -> None:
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
