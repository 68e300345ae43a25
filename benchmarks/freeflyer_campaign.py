"""A free-flyer campaign from the command line against its floors: what physics alone costs,
and what its episodes cost (physics, the MPC's solves and the episode's own residuals).

    .venv/bin/python benchmarks/freeflyer_campaign.py [--episodes 300] [--scenario ff-wind]

1. Physics floor: `--episodes` episodes of the free-flyer's MJCF alone, 200 control intervals
   of 100 RK4 mj_step calls (a held thrust), split over 2 processes.
2. The campaign: `python -m harness campaign SCENARIO --seeds N --workers 2 --no-record
   --quiet` into a scratch --out, the whole process (start-up, pool, rows, Parquet, summary).
3. Its episodes' floor: the sum of the rows' wall_s (each episode timed in its worker) over
   the 2 workers: what the episodes cost with nothing of the campaign around them.
Prints the campaign against each floor. The MPC's solves (200 a episode, ~0.9 ms each on
this machine: benchmarks/freeflyer_mpc.py) are of the episode, not of the campaign, so the
physics floor bounds what a campaign of a controller that costs nothing could reach, and the
episodes' floor what this one can.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from campaign import floor  # benchmarks/campaign.py (this script's directory is on sys.path)

ROOT = Path(__file__).resolve().parent.parent


def physics_floor(episodes: int) -> float:
    """benchmarks/campaign.py's floor on the free-flyer's MJCF: 200 intervals of a held thrust
    in [0, 1.5] N."""
    return floor(episodes, model="freeflyer.xml", intervals=200, low=0.0, high=1.5)


def campaign(scenario: str, episodes: int) -> tuple[float, float]:
    """(the command's wall seconds, its rows' summed wall_s / 2)."""
    import pyarrow.parquet as pq

    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "c"
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "harness", "campaign", scenario, "--seeds",
                        str(episodes), "--workers", "2", "--no-record", "--quiet", "--out",
                        str(out)], cwd=ROOT, check=True, capture_output=True)
        wall = time.perf_counter() - started
        rows = pq.read_table(out / "results.parquet", columns=["wall_s"]).column(0)
        return wall, float(sum(rows.to_pylist())) / 2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--scenario", default="ff-wind")
    args = parser.parse_args()
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on "
          f"{os.cpu_count()} cores", flush=True)
    before = physics_floor(args.episodes)
    wall, episodes = campaign(args.scenario, args.episodes)
    after = physics_floor(args.episodes)
    floor = (before + after) / 2
    print(f"physics floor: {floor:.1f} s ({before:.1f} s before, {after:.1f} s after)")
    print(f"campaign {args.scenario} --seeds {args.episodes} from the command line: {wall:.1f} s"
          f" = {wall / floor:.2f}x the physics floor")
    print(f"its episodes, summed over the 2 workers: {episodes:.1f} s: the campaign is "
          f"{wall / episodes:.2f}x its episodes' floor ({wall - episodes:.1f} s of start-up, "
          f"pool, rows and summary)")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
