"""What a Rerun recording adds to an mpc-wind run, and how big it is.

    .venv/bin/python benchmarks/record.py [--rounds 15]

Interleaved rounds of: the episode alone (run_scenario: plan + 51 MPC steps on MuJoCo RK4 at
1 kHz), and writing its recording (write_recording, to a new file each time, as a first run
does). BLAS on one thread, as the CLI runs.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from harness import scenarios
from harness.experiment import run_scenario
from harness.record import versions, write_recording


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15)
    args = parser.parse_args()
    scenario = scenarios.get("mpc-wind")
    directory = Path(tempfile.mkdtemp())
    versions()  # cached for the process, as in a CLI run after its first recording
    run = run_scenario(scenario, seed=0)
    write_recording(directory / "warmup.rrd", [run])
    episode, record = np.empty(args.rounds), np.empty(args.rounds)
    for i in range(args.rounds):
        started = time.perf_counter()
        run = run_scenario(scenario, seed=0)
        episode[i] = time.perf_counter() - started
        started = time.perf_counter()
        path = write_recording(directory / f"{i}.rrd", [run])
        record[i] = time.perf_counter() - started
    size = path.stat().st_size
    print(f"mpc-wind, {args.rounds} interleaved rounds, medians")
    print(f"  run (plan + episode)   {np.median(episode) * 1e3:6.1f} ms")
    print(f"  write recording        {np.median(record) * 1e3:6.1f} ms "
          f"(+{np.median(record) / np.median(episode):.0%} of the run)")
    print(f"  recording size         {size / 1e6:6.2f} MB")
    sys.stdout.flush()


if __name__ == "__main__":
    with threadpool_limits(limits=1, user_api="blas"):
        main()
