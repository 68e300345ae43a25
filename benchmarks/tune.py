"""The seed's MPC tuned on mpc-wind, then held to 200 fresh seeds on MuJoCo (issue 30's figure).

    .venv/bin/python benchmarks/tune.py [--space scalar|channels] [--trials 150] [--seeds 20]
                                        [--verify-seeds 200] [--workers 2] [--out DIR]

Runs, as a user would, `python -m harness tune mpc-wind` (MuJoCo, the scenario's plant) over
task.Q, task.R, task.Q_terminal and mpc.horizon (`--space scalar`: each weight a number, times
I, the default; `channels`: Q and Q_terminal by their position and velocity channels, R on
both controls, over wider ranges), TPE with the median
pruner in rounds of a quarter of the seeds, then the held-out comparison the command makes:
the tuned weights and the seed's (Q = 3 I, R = I, Q_terminal = 5 I, N = 10) on the same fresh
seeds, paired. Prints the held-out median final error of both and their ratio (target
<= 0.6), the paired difference with its 95 % interval, the tuning figure beside the held-out
one (the over-fitting), wall time, episodes spent, and how many the pruner saved.

Heavy (~3 000 tuning episodes, up to 30-step horizons): run it with `nice`.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SPACES = {
    # The first space measured (0.651x): each weight a number times I.
    "scalar": ("task.Q=log[0.1,100]", "task.R=log[0.001,10]", "task.Q_terminal=log[0.1,1000]",
               "mpc.horizon=int[5,30]"),
    # Position and velocity weighed apart, and Q and R below the scalar space's floors (its
    # best sat on Q's), as hand-picked weights on the ideal plant suggested might matter.
    "channels": ("task.Q[px,py]=log[0.001,100]", "task.Q[vx,vy]=log[0.001,100]",
                 "task.R[ux,uy]=log[0.0001,10]", "task.Q_terminal[px,py]=log[0.1,1000]",
                 "task.Q_terminal[vx,vy]=log[0.1,1000]", "mpc.horizon=int[5,30]"),
}
TARGET_RATIO = 0.6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # scalar by default: the space the README's figure is of, and the better held out (0.651x
    # against channels' 0.808x, 2026-12-21: docs/how-to/tune.md, "Measured").
    parser.add_argument("--space", choices=tuple(SPACES), default="scalar")
    parser.add_argument("--trials", type=int, default=150)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--verify-seeds", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", help="the study's directory (default: a temporary one)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-tune-") as scratch:
        out = Path(args.out or scratch)
        words = [sys.executable, "-m", "harness", "tune", "mpc-wind", "--trials",
                 str(args.trials), "--seeds", str(args.seeds), "--verify-seeds",
                 str(args.verify_seeds), "--workers", str(args.workers), "--seed", "0",
                 "--out", str(out), "--quiet"]
        for param in SPACES[args.space]:
            words += ["--param", param]
        started = time.perf_counter()
        done = subprocess.run(words, cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - started
        if done.returncode != 0:
            print(done.stdout, done.stderr, file=sys.stderr)
            return done.returncode
        data = json.loads((out / "tune.json").read_text())
    print(done.stdout.split("\n\n", 1)[-1].strip())  # the command's summary, not the table
    entry = data["verification"]["objectives"][0]
    paired, episodes = entry["paired"], data["episodes"]
    best = data["best"][0]
    print(f"\nspace {args.space}: {' '.join(SPACES[args.space])}")
    print(f"best of {len(data['trials'])} trials: {' '.join(best['assignments'])}")
    print(f"held-out median final error ({args.verify_seeds} seeds, MuJoCo): tuned "
          f"{entry['tuned']:.3f} m, the seed's weights {entry['start']:.3f} m: ratio "
          f"{entry['ratio']:.3f} (target <= {TARGET_RATIO})")
    ci = paired["median_difference_ci"]
    print(f"paired median difference {paired['median_difference']:.3f} m [{ci[0]:.3f}, "
          f"{ci[1]:.3f}]; tuning figure {best['values'][0]:.3f} m (gap "
          f"{entry['tuned'] - best['values'][0]:+.3f} m)")
    print(f"wall time {wall:.0f} s; episodes: {episodes['tuning']} tuning + "
          f"{episodes['verification']} held out; {episodes['saved_by_pruning']} saved by "
          f"pruning (of {len(data['trials']) * args.seeds} without it)")
    return 0 if entry["ratio"] <= TARGET_RATIO else 1


if __name__ == "__main__":
    sys.exit(main())
