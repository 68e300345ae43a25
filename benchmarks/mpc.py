"""MPC per-step solve time three ways on the same states, then whole mpc-wind episodes.

    .venv/bin/python benchmarks/mpc.py [--seeds 4] [--rounds 15]

  (a) rebuild  the seed's way: a new CVXPY problem (quad_form, per-step constraint lists) built
               and solved with Clarabel at every step
  (b) dpp      the reference: one CVXPY problem with Parameters, DPP, re-solved
  (c) fast     the harness's path: the condensed conic program handed to Clarabel once, only q
               updated per step, then the certified KKT polish
The states are those an mpc-wind episode on MuJoCo visits, for --seeds wind seeds. BLAS is
held to one thread, as the CLI runs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cvxpy as cp
import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import interleaved  # noqa: E402

from controllers.mpc import MPC, ClarabelSolver, CvxpySolver, MPCConfig, condense  # noqa: E402
from controllers.task import Task  # noqa: E402
from harness.plants.mujoco import MujocoPlant  # noqa: E402
from harness.runner import run_episode  # noqa: E402
from harness.scenarios import MODELS_DIR  # noqa: E402
from harness.wind import GaussianWind  # noqa: E402


def rebuild_and_solve(task: Task, config: MPCConfig, x0: np.ndarray) -> np.ndarray:
    """What tutorial MPC scripts do: the problem written out again at every step."""
    A, B = task.discrete_model()
    N = config.horizon
    x = cp.Variable((4, N + 1))
    u = cp.Variable((2, N))
    cost = 0
    constraints = [x[:, 0] == x0]
    for t in range(N):
        cost += config.discount**t * (cp.quad_form(x[:, t] - task.x_goal, task.Q)
                                      + cp.quad_form(u[:, t], task.R))
        constraints += [x[:, t + 1] == A @ x[:, t] + B @ u[:, t],
                        cp.norm(u[:, t], 2) <= task.a_max]
    cost += cp.quad_form(x[:, N] - task.x_goal, task.Q_terminal)
    cp.Problem(cp.Minimize(cost), constraints).solve(solver=cp.CLARABEL)
    return u.value[:, 0]


def per_step(paths: dict, states: np.ndarray) -> dict[str, np.ndarray]:
    """Seconds per solve of each path, {name: (len(states),)}, the paths taking turns on each
    state so that machine noise falls on all of them alike."""
    times = {name: np.empty(len(states)) for name in paths}
    for i, x in enumerate(states):
        for name, solve in paths.items():
            started = time.perf_counter()
            solve(x)
            times[name][i] = time.perf_counter() - started
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--rounds", type=int, default=15)
    args = parser.parse_args()
    task, config = Task(), MPCConfig()
    plant = MujocoPlant(MODELS_DIR / "point_mass.xml", dt=task.dt, timestep=0.001)
    winds = [GaussianWind(task.wind_covariance, s).draws(task.K + 1) for s in range(args.seeds)]
    states = np.vstack([run_episode(MPC(config), plant, task, w).states[:-1] for w in winds])
    problem = condense(task, config)
    fast = ClarabelSolver(problem)
    reference = CvxpySolver(task, config, problem)
    goal = task.x_goal

    # Warm up the DPP cache (the first solve canonicalises) and every code path.
    reference.solve(states[0], goal)
    fast.solve(states[0], goal)
    rebuild_and_solve(task, config, states[0])
    times = per_step({"(a) rebuild": lambda x: rebuild_and_solve(task, config, x),
                      "(b) dpp": lambda x: reference.solve(x, goal),
                      "(c) fast": lambda x: fast.solve(x, goal)}, states)
    a, b, c = (np.median(t) for t in times.values())

    print(f"per-step solve on {len(states)} states from {args.seeds} mpc-wind episodes")
    print(f"{'':<10} {'median':>10} {'p95':>10}")
    for name, t in times.items():
        print(f"{name:<10} {np.median(t) * 1e6:8.0f} us {np.percentile(t, 95) * 1e6:8.0f} us")
    print(f"a/c = {a / c:.0f}   b/c = {b / c:.1f}   (ratios of medians, the three taking turns)")
    # The ratios want the paths side by side; the fast path's own figure wants it as the
    # harness runs it, back to back, without CVXPY flushing the caches between its solves.
    alone = per_step({"(c) fast": lambda x: fast.solve(x, goal)}, np.vstack([states] * 3))
    t = alone["(c) fast"]
    print(f"(c) fast alone, 3 passes: median {np.median(t) * 1e6:.0f} us, "
          f"p95 {np.percentile(t, 95) * 1e6:.0f} us\n")

    episodes = {}
    for integrator in ("rk4", "euler"):
        p = MujocoPlant(MODELS_DIR / "point_mass.xml", dt=task.dt, timestep=0.001,
                        integrator=integrator)
        episodes[f"mpc-wind, MuJoCo {integrator.upper()} 1 kHz"] = (
            lambda p=p: run_episode(MPC(config), p, task, winds[0]))
    times = interleaved(episodes, rounds=args.rounds)
    print(f"whole 51-step episodes (controller reset included), {args.rounds} rounds")
    for name, t in times.items():
        print(f"{name:<30} median {np.median(t) * 1e3:6.1f} ms   p95 "
              f"{np.percentile(t, 95) * 1e3:6.1f} ms")


if __name__ == "__main__":
    with threadpool_limits(limits=1, user_api="blas"):
        main()
