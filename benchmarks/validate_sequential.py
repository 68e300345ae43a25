"""Sequential against fixed-n validate: episodes and wall time of the shipped suite on the
shipped MPC and on tests/user_controllers.py's weak PD, and the episodes each check took.

    .venv/bin/python benchmarks/validate_sequential.py [--workers 2] [--round 10] [--repeats 1]

For each controller: `validate --fixed` and `validate` (sequential), interleaved when repeated
so machine noise hits both alike; the verdicts must agree check by check (the script exits 1
if not). Targets (issue 22): the MPC in <= 65 % of the fixed episodes, the weak PD in <= 40 %,
wall time in proportion.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CONTROLLERS = {"mpc": 0.65, "user_controllers:make_weak_pd": 0.40}


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--round", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT / "tests"))  # user_controllers
    from harness.validate import load_suite, validate

    suite = load_suite()
    agree = True
    for controller, target in CONTROLLERS.items():
        runs = {"fixed": [], "sequential": []}
        for _ in range(args.repeats):
            for mode in runs:
                runs[mode].append(validate(suite, controller=controller, workers=args.workers,
                                           fixed=mode == "fixed", round_size=args.round))
        fixed, sequential = runs["fixed"][-1], runs["sequential"][-1]
        wall = {m: float(np.median([r.elapsed_s for r in rs])) for m, rs in runs.items()}
        print(f"\n{controller}: fixed {fixed.episodes} episodes {wall['fixed']:.1f} s, "
              f"sequential {sequential.episodes} episodes {wall['sequential']:.1f} s: "
              f"{sequential.episodes / fixed.episodes:.0%} of the episodes (target <= "
              f"{target:.0%}), {wall['sequential'] / wall['fixed']:.0%} of the wall time")
        print(f"  counts fixed {fixed.counts()}, sequential {sequential.counts()}")
        for f, s in zip(fixed.verdicts, sequential.verdicts, strict=True):
            same = f.verdict == s.verdict
            agree &= same
            at = "" if s.decided_at is None else f", decided at {s.decided_at}"
            print(f"  {s.check.name[:52]:52s} {s.verdict:12s} {s.n:4d} episodes (fixed "
                  f"{f.n:3d}{'' if same else ', fixed says ' + f.verdict}) {s.stopped}{at}")
    return 0 if agree else 1


if __name__ == "__main__":
    sys.exit(main())
