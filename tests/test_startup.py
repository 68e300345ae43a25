"""The CLI answers at once: importing harness.cli, parsing any command line, running `list`
or `show` and refusing a misspelt scenario or key load none of the heavy libraries; each
command imports its own when it runs.

Checked on sys.modules in a fresh interpreter (this one has imported everything already), never
on a clock: the machine is shared and timings are benchmarks/startup.py's.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("cvxpy", "mujoco", "numba", "openturns", "rtamt", "pyarrow", "rerun", "scipy", "dask",
         "distributed", "matplotlib", "clarabel", "optuna", "sqlalchemy")

# Prints the heavy packages loaded after each step, as JSON: {step: [package, ...]}.
PROBE = """
import contextlib, io, json, sys
HEAVY = {heavy!r}

def loaded():
    return sorted(name for name in HEAVY if name in sys.modules)

steps = {{}}
import harness.cli as cli
import harness.commands.arguments as arguments
steps["import harness.cli"] = loaded()
for argv in {argvs!r}:
    arguments.parser().parse_args(argv)
    steps["parse " + " ".join(argv)] = loaded()
for argv in (["list"], ["show", "mpc-wind"]):
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(argv) == 0, argv
    steps["run " + " ".join(argv)] = loaded()
for argv in {refused!r}:
    with contextlib.redirect_stderr(io.StringIO()):
        assert cli.main(argv) == 2, argv
    steps["refuse " + " ".join(argv)] = loaded()
print(json.dumps(steps))
"""
# A misspelt scenario or key, or a suite that is not there, is refused before the command
# imports the episode's code.
REFUSED = (["run", "nope"], ["run", "mpc-wind", "--set", "nope=1"], ["compare", "mpc-wind", "nope"],
           ["check-model", "--scenario", "nope"], ["check-model", "--set", "task.nope=1"],
           ["validate", "nope.toml"])

# One command line per subcommand, as parsing it reaches every option's type and default.
ARGVS = (["list"], ["show", "mpc-wind"], ["run", "mpc-wind", "--seed", "3"],
         ["compare", "lqr-wind", "mpc-wind"], ["campaign", "mpc-wind", "--seeds", "2"],
         ["validate"], ["check-model", "--tol", "1e-5"],
         ["falsify", "mpc-wind", "--fails", "final_position_error > 3"],
         ["estimate", "mpc-wind", "--fails", "final_position_error > 3"], ["view", "x"],
         ["tune", "mpc-wind", "--param", "task.Q=log[0.1,30]"])


def probe(code: str) -> dict[str, list[str]]:
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def test_import_parse_list_and_show_load_no_heavy_library():
    steps = probe(PROBE.format(heavy=HEAVY, argvs=ARGVS, refused=REFUSED))
    assert len(steps) == 1 + len(ARGVS) + 2 + len(REFUSED)
    heavy = {step: names for step, names in steps.items() if names}
    assert not heavy, f"heavy libraries loaded: {heavy}"


def test_the_probe_sees_a_heavy_import():
    """The check is not blind: what a command's module loads shows in the same probe."""
    steps = probe(PROBE.format(heavy=HEAVY, argvs=[["list"]], refused=[]).replace(
        "import harness.cli as cli", "import harness.cli as cli, harness.commands.run"))
    assert {"numba", "rerun"} <= set(steps["import harness.cli"])  # CVXPY: at its first plan


@pytest.mark.parametrize("argv", [["--help"], ["campaign", "--help"],
                                  ["check-model", "--help"]], ids=" ".join)
def test_help_loads_no_heavy_library(argv):
    code = ("import sys, contextlib, io\nimport harness.cli as cli\n"
            "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
            f"    cli.main({argv!r})\n"
            f"print(__import__('json').dumps({{'help': sorted(n for n in {HEAVY!r} "
            "if n in sys.modules)}))")
    assert probe(code) == {"help": []}
