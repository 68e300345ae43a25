"""Failure search against exact answers and plain Monte Carlo, and a search row's cost.

    .venv/bin/python benchmarks/failures.py [--part exact|mpc|rows|tail|all] [--mc 400000]

exact: the open-loop plan on the ideal model, R = 30 m, where P(||p|| > R) = exp(-R^2 /
  (2 sigma^2)) = 2.80e-5 and beta = R / sigma = 4.579 (sigma^2 = 0.1 dt^2 sum_{m<=50} m^2):
  `estimate` (cross entropy, then subset sampling, 10 000 episodes) over --repeats seeds, and
  `falsify` (300).
mpc: the seed's MPC in the seed's wind (ideal model: 4e5 MuJoCo episodes take ~2.5 h on two
  cores): one plain Monte Carlo campaign of --mc episodes, read at 5, 8 and 10 m of final
  error, against estimates (cross entropy, subset sampling) of 10 000 episodes each;
  falsify's design point at 8 m.
rows: what a campaign row costs beyond its episode (analytic, steps=1, in one process).
tail: deeper, in fewer episodes, the subspace from model gradients (no episode) against
  finite differences: the open loop beyond 40 m (P = 8.05e-9 on the ideal model; 1.40e-8 on
  MuJoCo, whose kicks push during their interval) in 4 000 episodes over --repeats seeds, and
  the seed's MPC beyond 10 m in 3 000 (ideal model) against the 400 000-episode Monte Carlo
  value of the mpc part.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

SIGMA = math.sqrt(0.1 * 0.1**2 * sum(m * m for m in range(51)))
# On MuJoCo a kick is a force over its interval: its lever is (50.5 - m) dt, not (50 - m) dt.
SIGMA_MUJOCO = math.sqrt(0.1 * 0.1**2 * sum((m + 0.5) ** 2 for m in range(51)))
# The mpc part's plain Monte Carlo at 10 m (400 000 episodes, ideal model, 2026-12-20).
MPC_10M = (9.2e-4, 8.3e-4, 1.02e-3)


def _evaluator(name, fails, executor, budget, sim="analytic", overrides=()):
    from harness.scenarios import configurations
    from harness.search.failure import parse_fails
    from harness.search.points import Evaluator

    (config,) = configurations([name], sim=sim, overrides=list(overrides))
    return Evaluator(config, parse_fails(fails), executor, budget=budget)


def exact(executor, repeats: int) -> None:
    from harness.search.estimate import estimate
    from harness.search.falsify import falsify

    truth = math.exp(-30**2 / (2 * SIGMA**2))
    print(f"open loop, ideal model, R = 30 m: P = {truth:.4g}, beta = {30 / SIGMA:.5g}")
    for method in ("ce", "subset"):
        errors, covered, seconds = [], 0, []
        for seed in range(repeats):
            started = time.perf_counter()
            found = estimate(_evaluator("lqr-wind", "final_position_error > 30", executor,
                                        10_000), seed=seed, method=method)
            seconds.append(time.perf_counter() - started)
            errors.append(found.probability / truth - 1 if found.reached else math.nan)
            covered += found.reached and found.ci[0] <= truth <= found.ci[1]
            print(f"  {method} seed {seed}: "
                  + (f"P = {found.probability:.4g} [{found.ci[0]:.3g}, {found.ci[1]:.3g}] "
                     f"({errors[-1]:+.0%}), cov {found.cov:.2f}" if found.reached else
                     f"not reached (P < {found.probability:.3g})")
                  + f", {found.episodes} episodes, {seconds[-1]:.1f} s", flush=True)
        errors = np.array(errors)
        print(f"  {method} over {repeats} seeds: relative error sd {np.nanstd(errors):.3f}, "
              f"mean {np.nanmean(errors):+.3f}, within +-30 % {np.mean(np.abs(errors) < 0.3):.0%}"
              f", covering {covered / repeats:.0%}, median {np.median(seconds):.1f} s; "
              f"{found.method}")
    started = time.perf_counter()
    found = falsify(_evaluator("lqr-wind", "final_position_error > 30", executor, 300))
    print(f"  falsify: beta = {found.beta:.5g} ({found.beta / (30 / SIGMA) - 1:+.2%}), "
          f"{found.episodes} episodes, {time.perf_counter() - started:.1f} s")


RADII = (5, 8, 10)  # m of final position error: P ~ 1e-2, 2.5e-3 and 7e-4


def mpc(executor, mc: int) -> None:
    from scipy.stats import binomtest

    from harness.search.estimate import estimate
    from harness.search.falsify import falsify

    print("the seed's MPC in the seed's wind, ideal model:")
    # One plain Monte Carlo campaign for every radius: its rows' final errors.
    errors: list[float] = []
    evaluator = _evaluator("mpc-wind", f"final_position_error > {RADII[0]}", executor, mc)
    evaluator.on_rows = lambda rows: errors.extend(r["final_position_error"] for r in rows)
    started = time.perf_counter()
    estimate(evaluator, method="mc", seed=1)
    print(f"  plain Monte Carlo: {mc} episodes, {time.perf_counter() - started:.0f} s")
    errors = np.array(errors)
    for radius in RADII:
        k = int(np.sum(errors > radius))
        wilson = binomtest(k, len(errors)).proportion_ci(method="wilson")
        print(f"  P(final error > {radius} m): Monte Carlo {k / len(errors):.3g} "
              f"[{wilson.low:.3g}, {wilson.high:.3g}] ({k} of {len(errors)})", flush=True)
        for method in ("ce", "subset"):
            started = time.perf_counter()
            found = estimate(_evaluator("mpc-wind", f"final_position_error > {radius}",
                                        executor, 10_000), method=method)
            inside = found.reached and found.ci[0] <= k / len(errors) <= found.ci[1]
            print(f"    {method}: {found.probability:.3g} [{found.ci[0]:.3g}, "
                  f"{found.ci[1]:.3g}]" + ("" if found.cov is None else f", cov {found.cov:.2f}")
                  + f", {found.episodes} episodes, {time.perf_counter() - started:.0f} s; "
                  f"Monte Carlo's value {'inside' if inside else 'OUTSIDE'} its interval; "
                  f"{found.method}", flush=True)
    started = time.perf_counter()
    found = falsify(_evaluator("mpc-wind", "final_position_error > 8", executor, 1500))
    print(f"  falsify final error > 8 m: beta = {found.beta}, Phi(-beta) = "
          f"{found.first_order_probability}, {found.episodes} episodes, "
          f"{time.perf_counter() - started:.0f} s")


def _tail_cell(label, name, fails, truth, budget, repeats, executor, *, sim, gradient,
               controller=None) -> None:
    from harness.search.estimate import estimate

    overrides = () if controller is None else (f"controller={controller}",)
    errors, covered, seconds, passes = [], 0, [], 0
    for seed in range(repeats):
        evaluator = _evaluator(name, fails, executor, budget, sim=sim, overrides=overrides)
        started = time.perf_counter()
        found = estimate(evaluator, seed=seed, gradient=gradient)
        seconds.append(time.perf_counter() - started)
        passes += evaluator.model_passes
        errors.append(found.probability / truth[0] - 1 if found.reached else math.nan)
        covered += found.reached and found.ci[0] <= truth[0] <= found.ci[1]
    errors = np.array(errors)
    within = int(np.sum(np.abs(errors) < 0.3))
    print(f"  {label}, {gradient}: {budget} episodes, within +-30 % on {within} of {repeats}, "
          f"covering on {covered}, relative error median {np.nanmedian(errors):+.2f} "
          f"(from {np.nanmin(errors):+.2f} to {np.nanmax(errors):+.2f}), {passes / repeats:.0f} "
          f"model passes and {np.median(seconds):.1f} s an estimate (median)", flush=True)


def tail(executor, repeats: int) -> None:
    ideal = math.exp(-40**2 / (2 * SIGMA**2))
    mujoco = math.exp(-40**2 / (2 * SIGMA_MUJOCO**2))
    print(f"open loop beyond 40 m: P = {ideal:.4g} (ideal), {mujoco:.4g} (MuJoCo)")
    for gradient in ("model", "fd"):
        _tail_cell("ideal", "lqr-wind", "final_position_error > 40", (ideal,), 4000, repeats,
                   executor, sim="analytic", gradient=gradient)
    _tail_cell("MuJoCo", "lqr-wind", "final_position_error > 40", (mujoco,), 4000,
               max(3, repeats // 3), executor, sim="mujoco", gradient="model")
    print(f"the seed's MPC beyond 10 m, ideal model: Monte Carlo {MPC_10M[0]:.3g} "
          f"[{MPC_10M[1]:.3g}, {MPC_10M[2]:.3g}]")
    for gradient in ("model", "fd"):
        _tail_cell("ideal", "mpc-wind", "final_position_error > 10", MPC_10M, 3000,
                   max(3, repeats // 3), executor, sim="analytic", gradient=gradient)


def rows() -> None:
    from harness.campaign.rows import episode_row, setup_for
    from harness.experiment import run_seed
    from harness.scenarios import configurations

    (config,) = configurations(["lqr-wind"], sim="analytic", overrides=["steps=1"])
    setup = setup_for(config)
    row, bare = [], []
    for _ in range(5):  # interleaved: the machine's noise hits both alike
        started = time.perf_counter()
        for seed in range(300):
            episode_row(config, setup, seed)
        row.append((time.perf_counter() - started) / 300)
        started = time.perf_counter()
        for seed in range(300):
            run_seed(setup, seed)
        bare.append((time.perf_counter() - started) / 300)
    row, bare = np.median(row), np.median(bare)
    print(f"a campaign row (analytic, steps=1): {row * 1e3:.3f} ms, its episode alone "
          f"{bare * 1e3:.3f} ms: {1e3 * (row - bare):.3f} ms of bookkeeping (target <= 0.5 ms)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("exact", "mpc", "rows", "tail", "all"),
                        default="all")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--mc", type=int, default=400_000)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    from threadpoolctl import threadpool_limits

    from harness.parallel import open_executor

    with threadpool_limits(1, user_api="blas"):
        if args.part in ("rows", "all"):
            rows()
        if args.part in ("exact", "mpc", "tail", "all"):
            with open_executor(workers=args.workers) as executor:
                if args.part in ("tail", "all"):
                    tail(executor, args.repeats)
                if args.part in ("exact", "all"):
                    exact(executor, args.repeats)
                if args.part in ("mpc", "all"):
                    mpc(executor, args.mc)


if __name__ == "__main__":
    main()
