"""How soon the CLI answers: whole `python -m harness` processes, several runs each.

    .venv/bin/python benchmarks/startup.py [--runs 7] [--against DIR] [--phases]
        [--scenario mpc-wind] [--only-phases]

1. list, show mpc-wind, --help and check-model --help (target <= 0.3 s each, the whole
   process).
2. A campaign's fixed cost: `campaign mpc-wind --seeds 2` (into a scratch --out), the whole
   process, and that minus its episodes (the longest row's wall_s: the two run side by side
   on the two workers), which leaves the imports, the fork server, the checks, the workers'
   set-up, the summary and the recording.
   The fork server preloads in its own process, beside the campaign's: its CPU by the time
   it is ready is shown too (on an idle machine the two run on two cores at once).
3. --large N: `campaign mpc-wind --seeds N --workers 2 --no-record` from the command line
   against the bare physics floor of benchmarks/campaign.py (measured before and after it),
   whose target is <= 1.3 x that floor with everything the command does included.
4. --phases: --runs campaigns timed from inside, seconds since the process started: the fork
   server started, the CLI imported, the campaign's code imported, the set-up checked, the
   fork server ready (the first chunk handed to a worker), the first episode started and done,
   the outputs written. --only-phases: these alone (not 1 and 2).

--scenario NAME: 2 and 4 campaign another scenario (ff-nominal: the free-flyer's MPC).

Median and spread (min-max) over --runs runs of each. --against DIR runs the same on another
checkout with this venv (e.g. `git archive <commit> | tar -x -C DIR`: `python -m harness`
imports the checkout it runs in), each run beside this one's, so that machine noise hits both
alike.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
QUICK = {"list": ["list"], "show": ["show", "mpc-wind"], "--help": ["--help"],
         "check-model --help": ["check-model", "--help"]}
CAMPAIGN = ["campaign", "mpc-wind", "--seeds", "2"]

# Run in the checkout (`python -c`): `python -m harness` (runpy: its __main__, which may start
# the fork server before it imports the CLI) with stamps at each phase of a campaign. The
# campaign's own functions are wrapped as harness.commands.campaign is imported (a finder ahead
# of the others), so that the order of imports is the command line's own.
PHASES = r"""
import concurrent.futures.process as cfp, json, os, runpy, sys, time
from importlib.machinery import PathFinder
from multiprocessing import forkserver

T0 = float(os.environ["STARTUP_T0"])
stamps = []

def stamp(what, cpu=None):
    stamps.append((what, time.time() - T0, time.process_time() if cpu is None else cpu))

def server_cpu():  # the fork server's CPU seconds so far (not a child this one waits for)
    from multiprocessing import forkserver
    pid = forkserver._forkserver._forkserver_pid
    fields = open(f"/proc/{pid}/stat").read().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

def wrapped(fn, what):
    def call(*args, **kwargs):
        stamp(what + " start")
        try:
            return fn(*args, **kwargs)
        finally:
            stamp(what + " end")
    return call

def patch(command):
    stamp("campaign code imported")
    for name in ("_prepare_all", "run_campaign", "_write_outputs"):
        setattr(command, name, wrapped(getattr(command, name), name))

class Hook:
    def find_spec(self, name, path, target=None):
        if name not in ("harness.cli", "harness.commands.campaign"):
            return None
        spec = PathFinder.find_spec(name, path)
        run = spec.loader.exec_module
        def exec_module(module):
            run(module)
            if name == "harness.cli":
                stamp("harness.cli imported")
            else:
                patch(module)
        spec.loader.exec_module = exec_module
        return spec

ensure_running = forkserver.ensure_running

def first_ensure_running():
    if forkserver._forkserver._forkserver_pid is None:
        stamp("fork server started")
    ensure_running()

forkserver.ensure_running = first_ensure_running

sys.meta_path.insert(0, Hook())
submit = cfp.ProcessPoolExecutor.submit

def first_submit(self, fn, /, *args, **kwargs):
    # Returns once a worker is forked: the first call waits for the fork server's preload.
    future = submit(self, fn, *args, **kwargs)
    if not any(s[0] == "fork server ready" for s in stamps):
        stamp("fork server ready")
        stamp("  the fork server's own CPU by then", server_cpu())
    if not first_chunk:
        first_chunk.append(future)
        def done(f):
            now = time.time() - T0
            episodes = sum(row["wall_s"] or 0 for row in f.result())
            stamps.extend([("first episode started", now - episodes, None),
                           ("first chunk done", now, None)])
        future.add_done_callback(done)
    return future

first_chunk = []
cfp.ProcessPoolExecutor.submit = first_submit
stamp("python up")
try:
    runpy.run_module("harness", run_name="__main__", alter_sys=True)
except SystemExit:
    pass
stamp("exit")
print(json.dumps(stamps), file=sys.stderr)
"""


def run(tree: Path, argv: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of `python -m harness ARGV` in `tree`. CPU is user + system of the
    process and the children it waited for (not a campaign's fork server and workers): on a
    loaded machine, what the process would take on an idle core."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "harness", *argv], cwd=tree, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def campaign(tree: Path) -> tuple[float, float]:
    """(whole process, its longest episode) in seconds."""
    import pyarrow.parquet as pq

    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "c"
        wall, _ = run(tree, [*CAMPAIGN, "--out", str(out)])
        episodes = max(pq.read_table(out / "results.parquet", columns=["wall_s"])
                       .column("wall_s").to_pylist())
    return wall, episodes


def large(tree: Path, episodes: int) -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from campaign import floor  # benchmarks/campaign.py's physics floor

    from harness.parallel import preloaded_context

    context = preloaded_context()
    before = floor(episodes, context)
    with tempfile.TemporaryDirectory() as scratch:
        wall, _ = run(tree, ["campaign", "mpc-wind", "--seeds", str(episodes), "--workers", "2",
                             "--no-record", "--quiet", "--out", str(Path(scratch) / "c")])
    after = floor(episodes, context)
    mean = (before + after) / 2
    print(f"campaign mpc-wind --seeds {episodes} --workers 2 --no-record ({tree}): {wall:.1f} s; "
          f"floor {before:.1f} s before, {after:.1f} s after: ratio {wall / mean:.2f} "
          f"(target <= 1.3)")


def phases(tree: Path) -> list[tuple[str, float]]:
    with tempfile.TemporaryDirectory() as scratch:
        env = dict(os.environ, STARTUP_T0=repr(time.time()))
        done = subprocess.run([sys.executable, "-c", PHASES, *CAMPAIGN, "--out",
                               str(Path(scratch) / "c")], cwd=tree, env=env, check=True,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return sorted(json.loads(done.stderr.splitlines()[-1]), key=lambda s: s[1])


def cpu_text(cpu: float | None) -> str:
    return "" if cpu is None else f"cpu {cpu:6.3f} s"


def spread(values: list[float]) -> str:
    return (f"median {statistics.median(values):6.3f} s  (min {min(values):.3f}, "
            f"max {max(values):.3f})")


def print_phases(trees: dict[str, Path], runs: int) -> None:
    """--runs campaigns per checkout, alternating: each phase's median (min-max) and the
    median of the CPU seconds by then."""
    seen: dict[str, dict[str, list[tuple[float, float | None]]]] = {t: {} for t in trees}
    for _ in range(runs):
        for name, tree in trees.items():
            for what, at, cpu in phases(tree):
                seen[name].setdefault(what, []).append((at, cpu))
    for name, stamps in seen.items():
        print(f"phases of {runs} campaigns ({name}): seconds since the process started, median "
              f"(min-max), and the median of the campaign process's CPU seconds by then")
        for what, values in sorted(stamps.items(),
                                   key=lambda kv: statistics.median(v[0] for v in kv[1])):
            at = [v[0] for v in values]
            cpus = [v[1] for v in values if v[1] is not None]
            cpu = statistics.median(cpus) if cpus else None
            print(f"  {statistics.median(at):7.3f} ({min(at):.3f}-{max(at):.3f})  "
                  f"{cpu_text(cpu):<14} {what}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--campaign-runs", type=int, default=5)
    parser.add_argument("--against", type=Path, metavar="DIR",
                        help="another checkout, run beside this one")
    parser.add_argument("--large", type=int, metavar="N",
                        help="also an N-episode campaign from the CLI against the floor")
    parser.add_argument("--phases", action="store_true",
                        help="also --runs campaigns per checkout timed from inside")
    parser.add_argument("--only-phases", action="store_true",
                        help="--phases, and not the quick commands nor the whole campaigns")
    parser.add_argument("--scenario", default=CAMPAIGN[1],
                        help=f"the campaign's scenario (default {CAMPAIGN[1]})")
    args = parser.parse_args()
    CAMPAIGN[1] = args.scenario
    trees = {"this": ROOT} | ({"against": args.against.resolve()} if args.against else {})
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} cores)")
    for tree in trees.values():  # warm: numba's cache and the page cache
        run(tree, QUICK["list"])
        campaign(tree)
    if args.only_phases:
        print_phases(trees, args.runs)
        print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        return
    quick = {(t, c): [] for t in trees for c in QUICK}
    for _ in range(args.runs):
        for case, argv in QUICK.items():
            for name, tree in trees.items():
                quick[name, case].append(run(tree, argv))
    walls = {t: [] for t in trees}
    fixed = {t: [] for t in trees}
    for _ in range(args.campaign_runs):
        for name, tree in trees.items():
            wall, episodes = campaign(tree)
            walls[name].append(wall)
            fixed[name].append(wall - episodes)
    for case in QUICK:
        for name in trees:
            wall, cpu = zip(*quick[name, case], strict=True)
            print(f"{case:<20} {name:<8} wall {spread(list(wall))}   cpu median "
                  f"{statistics.median(cpu):.3f} s   (target <= 0.3 s)")
    for name in trees:
        print(f"{' '.join(CAMPAIGN):<31} {name:<8} {spread(walls[name])}")
        print(f"  minus its episodes: fixed cost {name:<8} {spread(fixed[name])}")
    if args.phases:
        print_phases(trees, args.runs)
    if args.large:
        for tree in trees.values():
            large(tree, args.large)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
