"""Sequential verdicts on synthetic draws (no episodes): false-verdict rates and stopping times.

    python benchmarks/sequential.py [--sims 4000] [--bootstrap-sims 300]

1. The guarantee: with the truth exactly at the threshold, the share of simulated checks ever
   called PASS or FAIL when read after every round up to the ceiling: harness.sequential's
   confidence sequences against today's fixed-n intervals (harness.stats: BCa bootstrap median,
   Wilson rate) recomputed after every round. Monte Carlo error: sd sqrt(r (1 - r) / sims).
2. Stopping times: episodes until decided (the ceiling when not), for effect sizes like the
   shipped suite's, with the fixed-n seeds for comparison.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from harness import sequential as sq
from harness import stats as hstats


def _wilson(s, n, z=1.959963984540054):
    centre = (s + z * z / 2) / (n + z * z)
    half = z * np.sqrt(s * (n - s) / n + z * z / 4) / (n + z * z)
    return centre - half, centre + half


def _rate(calls) -> float:
    return float(np.mean((calls != "").any(axis=-1)))


def _line(name, r, sims):
    sd = math.sqrt(max(r * (1 - r), 1e-12) / sims)
    return f"  {name:<44} {100 * r:5.1f} % +- {100 * sd:.1f} (n = {sims})"


def guarantee(sims: int, bootstrap_sims: int, rng) -> None:
    print("1. truth at the threshold: P(ever PASS or FAIL) over rounds up to the ceiling")
    for rounds, ceiling in ((10, 100), (10, 400), (30, 120), (50, 400)):
        looks = np.arange(rounds, ceiling + 1, rounds)
        x = 2.0 * rng.lognormal(0, 0.75, size=(sims, ceiling))
        low, high = sq.quantile_path(x, 0.5, looks=looks)
        print(f" median = 2 vs <= 2, rounds of {rounds}, ceiling {ceiling}:")
        print(_line("confidence sequence", _rate(sq.verdicts(low, high, "<=", 2.0)), sims))
        n_boot = bootstrap_sims
        decided = 0
        for row in x[:n_boot]:
            for t in looks:
                ci = hstats.median(row[:t]).ci
                if ci[1] <= 2.0 or ci[0] > 2.0:
                    decided += 1
                    break
        print(_line("BCa bootstrap recomputed each round", decided / n_boot, n_boot))
        hits = rng.random((sims, ceiling)) < 0.1
        low, high = sq.rate_path(hits, looks=looks, prior=sq._prior(0.1))
        s = np.cumsum(hits, axis=-1)[:, looks - 1]
        wl, wh = _wilson(s, looks)
        print(f" rate = 0.1 vs >= 0.1, rounds of {rounds}, ceiling {ceiling}:")
        print(_line("confidence sequence", _rate(sq.verdicts(low, high, ">=", 0.1)), sims))
        print(_line("Wilson recomputed each round", _rate(sq.verdicts(wl, wh, ">=", 0.1)),
                    sims))


def stopping(sims: int, rng) -> None:
    print("\n2. episodes to a verdict (rounds of 10): mean, median, p90; share decided / right")
    cases = [
        ("median 1.0 m (lognormal s 0.75) vs <= 2, ceiling 400 [fixed: 100]",
         lambda k: rng.lognormal(0, 0.75, size=(k, 400)), "median", "<=", 2.0, 400, {}),
        ("median 1.0 m vs <= 2, ceiling 240 [fixed: 60]",
         lambda k: rng.lognormal(0, 0.75, size=(k, 240)), "median", "<=", 2.0, 240, {}),
        ("median 9.6 m (lognormal s 0.4) vs >= 3, ceiling 120 [fixed: 30]",
         lambda k: rng.lognormal(math.log(9.6), 0.4, size=(k, 120)), "median", ">=", 3.0,
         120, {}),
        ("paired median -7.3 (normal sd 2) vs <= -3, ceiling 400 [fixed: 100]",
         lambda k: rng.normal(-7.3, 2.0, size=(k, 400)), "paired", "<=", -3.0, 400, {}),
        ("p90 0.12 ms (0.1 x lognormal s 0.15) vs <= 10, ceiling 400 [fixed: 100]",
         lambda k: 0.1 * rng.lognormal(0, 0.15, size=(k, 400)), "p90", "<=", 10.0, 400, {}),
        ("rate 0.2 vs >= 0.1, ceiling 400",
         lambda k: np.where(rng.random((k, 400)) < 0.2, 0.1, 1.0), "rate", ">=", 0.1, 400,
         {"radius": 0.5}),
        ("rate 0.05 vs >= 0.1, ceiling 400",
         lambda k: np.where(rng.random((k, 400)) < 0.05, 0.1, 1.0), "rate", ">=", 0.1, 400,
         {"radius": 0.5}),
        ("median 2.3 m vs <= 2 (FAIL), ceiling 400",
         lambda k: 2.3 * rng.lognormal(0, 0.75, size=(k, 400)), "median", "<=", 2.0, 400, {}),
    ]
    for name, draw, statistic, comparator, threshold, ceiling, extra in cases:
        x = draw(sims)
        looks = np.arange(10, ceiling + 1, 10)
        low, high = sq.path(statistic, x, looks=looks, threshold=threshold, **extra)
        calls = sq.verdicts(low, high, comparator, threshold)
        decided = (calls != "").any(axis=-1)
        first = np.where(decided, np.argmax(calls != "", axis=-1), len(looks) - 1)
        n = looks[first]
        final = calls[np.arange(sims), first]
        counts = {str(v) or "undecided": int(np.sum(final == v)) for v in np.unique(final)}
        print(f"  {name}\n    {n.mean():6.1f}  {np.median(n):5.0f}  {np.percentile(n, 90):5.0f}"
              f"   decided {100 * decided.mean():5.1f} %  {counts}")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sims", type=int, default=4000)
    parser.add_argument("--bootstrap-sims", type=int, default=300)
    args = parser.parse_args()
    rng = np.random.default_rng(20261215)
    started = time.perf_counter()
    guarantee(args.sims, args.bootstrap_sims, rng)
    stopping(args.sims // 4, rng)
    print(f"\n{time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
