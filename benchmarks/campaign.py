"""A campaign's wall time against the bare physics floor, and its peak memory.

    .venv/bin/python benchmarks/campaign.py [--episodes 1000] [--memory-episodes 10000]

1. Floor: `--episodes` episodes of 5 100 RK4 `mj_step` calls at 1 kHz (51 x mj_step(m, d, 100),
   a held control), split over 2 processes: what physics alone costs, measured before and after
   the campaign in the same run (the mean of the two is the floor).
2. The campaign: `--episodes` mpc-wind episodes on MuJoCo (RK4, 1 kHz) with 2 workers, as
   `python -m harness campaign mpc-wind --seeds N --workers 2 --no-record` runs them (pool
   start, per-worker set-up, Parquet parts and the summary included). Printed as a ratio to
   the floor (target <= 1.3).
3. Peak memory (max RSS of the parent and of the largest worker) of campaigns of 1/10 and all
   of `--memory-episodes` on the ideal model (MuJoCo would take ~6 min for 10 000 on 2 cores;
   the memory path, rows and parts, is the same): flat in the number of episodes, < 1 GB.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import functools
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def physics(episodes: int, model: str = "point_mass.xml", intervals: int = 51,
            low: float = -1.0, high: float = 1.0) -> float:
    """Run `episodes` bare RK4 episodes of models/MODEL in this process (`intervals` held
    controls drawn in [low, high], 100 mj_step each); return its wall time."""
    import mujoco
    import numpy as np

    model = mujoco.MjModel.from_xml_path(str(ROOT / "models" / model))
    model.opt.timestep = 0.001
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    data = mujoco.MjData(model)
    controls = np.random.default_rng(0).uniform(low, high, (intervals, model.nu))
    started = time.perf_counter()
    for _ in range(episodes):
        mujoco.mj_resetData(model, data)
        for u in controls:
            data.ctrl[:] = u
            mujoco.mj_step(model, data, 100)
    return time.perf_counter() - started


def floor(episodes: int, context=None, **robot) -> float:
    """`episodes` of physics(**robot) split over 2 processes: their wall seconds."""
    run = functools.partial(physics, **robot)
    with cf.ProcessPoolExecutor(2, mp_context=context) as pool:
        pool.submit(run, 1).result()  # the workers exist and have imported MuJoCo
        started = time.perf_counter()
        list(pool.map(run, [episodes // 2, episodes - episodes // 2]))
        return time.perf_counter() - started


def campaign_wall(episodes: int) -> tuple[float, float]:
    from harness.campaign import run_campaign
    from harness.scenarios import configurations

    with tempfile.TemporaryDirectory() as scratch:
        started = time.perf_counter()
        result = run_campaign(configurations(["mpc-wind"]), range(episodes),
                              directory=Path(scratch) / "c", workers=2)
        return time.perf_counter() - started, result.elapsed_s


MEMORY = """
import resource, sys, tempfile
from pathlib import Path
from harness.campaign import run_campaign
from harness.parallel import open_executor
from harness.scenarios import configurations
sys.path.insert(0, "benchmarks")
from campaign import worker_peak
if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as scratch, open_executor(workers=2) as executor:
        run_campaign(configurations(["mpc-wind"], sim="analytic"), range(int(sys.argv[1])),
                     directory=Path(scratch) / "c", executor=executor)
        # Pool workers are the fork server's children, not ours: each reports its own peak.
        futures = [executor.submit(worker_peak) for _ in range(2)]
        workers = max(f.result() for f in futures)
    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, workers)
"""


def worker_peak() -> int:
    """This process's peak RSS in kB (after a pause, so that two calls land on two workers)."""
    import resource

    time.sleep(0.5)
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def peak_memory(episodes: int) -> tuple[float, float, float]:
    """(parent MB, largest worker MB, seconds) of an analytic campaign in a fresh process."""
    started = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", MEMORY, str(episodes)], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.split()
    return int(out[0]) / 1024, int(out[1]) / 1024, time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--memory-episodes", type=int, default=10000)
    args = parser.parse_args()
    from harness.parallel import preloaded_context

    context = preloaded_context()
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} cores)")
    before = floor(args.episodes, context)
    wall, inner = campaign_wall(args.episodes)
    after = floor(args.episodes, context)
    physics_floor = (before + after) / 2
    print(f"floor: {args.episodes} x 5100 RK4 mj_step on 2 processes  {before:6.1f} s before, "
          f"{after:6.1f} s after, mean {physics_floor:.1f} s")
    print(f"campaign: {args.episodes} mpc-wind episodes, MuJoCo RK4 1 kHz, 2 workers  "
          f"{wall:6.1f} s ({inner:.1f} s inside run_campaign)")
    print(f"ratio campaign / floor: {wall / physics_floor:.2f} (target <= 1.3)")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for episodes in (args.memory_episodes // 10, args.memory_episodes):
        parent, worker, seconds = peak_memory(episodes)
        print(f"peak memory, {episodes} analytic mpc-wind episodes ({seconds:.0f} s): "
              f"parent {parent:.0f} MB, largest worker {worker:.0f} MB")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
