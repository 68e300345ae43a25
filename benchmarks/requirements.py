"""Monitoring cost: the harness's vectorised robustness against rtamt's interpreter on one
mpc-wind episode's signals (5 101 physics samples), and both against the episode itself.

    .venv/bin/python benchmarks/requirements.py [--rounds 15]

Each formula is evaluated by both (rtamt: a fresh specification per evaluation, as the harness
would need per episode) and the values compared; medians over interleaved rounds, the MuJoCo
episode timed in the same rounds. Target: monitoring <= 10 % of an episode (~2 ms).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import interleaved  # noqa: E402

from harness import requirements, scenarios  # noqa: E402
from harness.experiment import prepare, run_seed  # noqa: E402

FORMULAS = {
    "bound": "always (unorm <= 1.0000001 * a_max)",
    "arrives": "always[4.1,5.1] (dist <= 0.5)",
    "eventually": "eventually[4,5.1] (dist <= 3)",
    "nested": "always[0,4] eventually[0,1] (dist <= 4.5)",
    # rtamt's until is O(n x window) in Python: 0.1 s (100 samples) keeps it to seconds.
    "until": "(py >= -1) until[0,0.1] (dist <= 4.5)",
}


def rtamt_value(formula: str, signals: dict, timestep: float) -> float:
    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    for name in requirements.SIGNALS:
        spec.declare_var(name, "float")
    spec.set_sampling_period(int(round(timestep * 1000)), "ms", 0.1)
    spec.spec = formula
    spec.parse()
    data = {"time": signals["t"].tolist(), **{k: v.tolist() for k, v in signals.items()
                                               if k != "t"}}
    return float(spec.evaluate(data)[0][1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--rtamt-rounds", type=int, default=3)
    args = parser.parse_args()
    scenario = scenarios.get("mpc-wind")
    setup = prepare(scenario)
    run = run_seed(setup, 0)
    signals = requirements.signals(run.episode, scenario.task, mass=scenario.sim.mass)
    n = len(signals["t"])
    compiled = {name: requirements.compile_requirement(name, f, timestep=0.001, n_samples=n)
                for name, f in FORMULAS.items()}
    contenders = {"episode (MuJoCo RK4, MPC)": lambda: run_seed(setup, 0)}
    contenders |= {f"harness: {name}": (lambda c=c: requirements.robustness(c, signals))
                   for name, c in compiled.items()}
    contenders["harness: signals from the Episode"] = lambda: requirements.signals(
        run.episode, scenario.task, mass=scenario.sim.mass)
    times = interleaved(contenders, rounds=args.rounds)
    episode = np.median(times["episode (MuJoCo RK4, MPC)"])
    print(f"{n} samples; medians of {args.rounds} interleaved rounds")
    for name, values in times.items():
        median = np.median(values)
        print(f"  {name:40s} {median * 1e3:8.3f} ms  ({median / episode:6.1%} of the episode)")
    print("rtamt (fresh specification, parse + evaluate), and agreement:")
    for name, formula in FORMULAS.items():
        spent = []
        for _ in range(args.rtamt_rounds):
            started = time.perf_counter()
            reference = rtamt_value(formula, signals, 0.001)
            spent.append(time.perf_counter() - started)
        ours = requirements.robustness(compiled[name], signals)
        print(f"  rtamt: {name:33s} {np.median(spent) * 1e3:8.1f} ms  value {reference:+.9f}, "
              f"harness {ours:+.9f} (difference {abs(reference - ours):.1e})")


if __name__ == "__main__":
    main()
