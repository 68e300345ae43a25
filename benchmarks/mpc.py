"""MPC per-step solve time four ways on the same states, then whole mpc-wind episodes.

    .venv/bin/python benchmarks/mpc.py [--seeds 4] [--rounds 15]

  (a) rebuild  the seed's way: a new CVXPY problem (quad_form, per-step constraint lists) built
               and solved with Clarabel at every step
  (b) dpp      the reference: one CVXPY problem with Parameters, DPP, re-solved
  (c) cold     the fast path from cold: the condensed conic program handed to Clarabel once,
               only q updated per step, then the certified KKT polish
  (d) warm     the harness's path: the certified active-set solve from the previous step's
               solution shifted by one interval, Clarabel (c) only where that cannot certify;
               run along each episode's states in order, as the warm start needs
The states are those MPC episodes on MuJoCo visit, in four sets of --seeds episodes each:
mpc-wind with seeds 0.., mpc-wind with seeds 100.., a far start (more saturated steps) and
a_max = 0.5 (most steps saturated). BLAS is held to one thread, as the CLI runs.

Then whole mpc-wind episodes on MuJoCo RK4 at 1 kHz, interleaved rounds: the MPC at
replan_every=1 (5 100 solves) and at the control rate, the zero controller at replan_every=1
(the harness's own per-call cost), and the bare physics of the same episode (mj_step(m, d,
5100) from reset), with the ratios to the bare physics taken in the same run. The load
average is printed: the machine is shared, and the figures move with it.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import cvxpy as cp
import mujoco
import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import interleaved  # noqa: E402

from controllers.mpc import (  # noqa: E402
    MPC,
    ClarabelSolver,
    CvxpySolver,
    MPCConfig,
    WarmStart,
    condense,
)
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


class WarmAlong:
    """The warm-started path as the MPC runs it at the control rate: each solve starts from the
    previous one's solution shifted by one interval, and cold at an episode's first state."""

    def __init__(self, solver: ClarabelSolver, goal: np.ndarray, starts: set[int]):
        self.solver, self.goal, self.starts = solver, goal, starts
        self.previous: WarmStart | None = None
        self.index = 0
        self.methods: list[str] = []
        self.active: list[int] = []

    def __call__(self, x: np.ndarray) -> None:
        warm = None if self.index in self.starts else self.previous.shifted(1)
        solution = self.solver.solve(x, self.goal, warm=warm)
        self.previous = WarmStart(solution.controls, solution.multipliers)
        self.methods.append(solution.method)
        self.active.append(np.count_nonzero(solution.multipliers))
        self.index += 1


def state_sets(seeds: int) -> dict[str, tuple[Task, list[np.ndarray]]]:
    """{name: (task, [(51, 4) states of one episode, ..])}: what MPC episodes visit."""
    task = Task()
    plant = MujocoPlant(MODELS_DIR / "point_mass.xml", dt=task.dt, timestep=0.001)
    sets = {f"mpc-wind seeds 0-{seeds - 1}": (task, range(seeds)),
            f"mpc-wind seeds 100-{99 + seeds}": (task, range(100, 100 + seeds)),
            "far start (-12, 9), seeds 0..": (dataclasses.replace(task, x_start=(-12.0, 9.0,
                                                                                 -1.0, 2.0)),
                                              range(seeds)),
            "a_max = 0.5, seeds 0..": (dataclasses.replace(task, a_max=0.5), range(seeds))}
    out = {}
    for name, (t, seed_range) in sets.items():
        out[name] = (t, [run_episode(MPC(), plant, t, GaussianWind(t.wind_covariance, s)
                                     .draws(t.K + 1)).states[:-1] for s in seed_range])
    return out


def per_step_set(name: str, task: Task, episodes: list[np.ndarray], config: MPCConfig) -> None:
    states = np.vstack(episodes)
    starts = set(np.cumsum([0] + [len(e) for e in episodes[:-1]]).tolist())
    problem = condense(task, config)
    fast = ClarabelSolver(problem)
    reference = CvxpySolver(task, config, problem)
    goal = task.x_goal

    # Warm up the DPP cache (the first solve canonicalises) and every code path.
    reference.solve(states[0], goal)
    fast.solve(states[0], goal)
    WarmAlong(ClarabelSolver(problem), goal, starts)(states[0])
    rebuild_and_solve(task, config, states[0])
    warm = WarmAlong(ClarabelSolver(problem), goal, starts)
    times = per_step({"(a) rebuild": lambda x: rebuild_and_solve(task, config, x),
                      "(b) dpp": lambda x: reference.solve(x, goal),
                      "(c) cold": lambda x: fast.solve(x, goal),
                      "(d) warm": warm}, states)
    a, b, c, d = (np.median(t) for t in times.values())
    certified = warm.methods.count("warm")
    print(f"{name}: {len(states)} states from {len(episodes)} episodes, "
          f"{np.mean(warm.active):.1f} bounds active on average, "
          f"{certified} of {len(states) - len(starts)} warm starts certified")
    print(f"  {'':<12} {'median':>10} {'p95':>10}")
    for path, t in times.items():
        print(f"  {path:<12} {np.median(t) * 1e6:8.1f} us {np.percentile(t, 95) * 1e6:8.1f} us")
    print(f"  a/d = {a / d:.0f}   b/d = {b / d:.0f}   a/c = {a / c:.0f}   b/c = {b / c:.1f}   "
          f"c/d = {c / d:.1f}   (ratios of medians, the four taking turns)")
    # The ratios want the paths side by side; the fast paths' own figures want them as the
    # harness runs them, back to back, without CVXPY flushing the caches between their solves.
    starts3 = {i + k * len(states) for k in range(3) for i in starts}
    alone = {}
    for path, solve in (("(c) cold", lambda x: fast.solve(x, goal)),
                        ("(d) warm", WarmAlong(ClarabelSolver(problem), goal, starts3))):
        t = alone[path] = per_step({path: solve}, np.vstack([states] * 3))[path]
        print(f"  {path} alone, 3 passes: median {np.median(t) * 1e6:.1f} us, "
              f"p95 {np.percentile(t, 95) * 1e6:.1f} us")
    d_alone = np.median(alone["(d) warm"])
    print(f"  against (d) alone: a/d = {a / d_alone:.0f}   b/d = {b / d_alone:.0f}")
    print()


class Zeros:
    """A controller that returns zeros: the harness's own per-call cost."""

    def reset(self, task: Task) -> None:
        pass

    def act(self, t: float, x: np.ndarray) -> np.ndarray:
        return np.zeros(2)


def episodes(task: Task, config: MPCConfig, wind: np.ndarray, rounds: int) -> None:
    """mpc-wind at replan_every=1 (5 100 solves) against the bare physics of the same episode,
    the zero controller at replan_every=1 and the MPC at the control rate, interleaved."""
    plant = MujocoPlant(MODELS_DIR / "point_mass.xml", dt=task.dt, timestep=0.001)
    model, data = plant.model, plant.data
    n_steps = (task.K + 1) * plant.steps_per_interval
    mpc = MPC(config)

    def bare():
        plant.reset(task.x_start)
        mujoco.mj_step(model, data, n_steps)

    contenders = {
        f"bare physics: mj_step(m, d, {n_steps})": bare,
        "zero controller, replan_every=1": lambda: run_episode(Zeros(), plant, task, wind,
                                                               replan_every=1),
        "MPC, replan_every=1": lambda: run_episode(mpc, plant, task, wind, replan_every=1),
        "MPC, control rate (51 solves)": lambda: run_episode(mpc, plant, task, wind),
    }
    times = interleaved(contenders, rounds=rounds)
    floor = np.median(next(iter(times.values())))
    print(f"mpc-wind episodes, MuJoCo RK4 1 kHz, {n_steps} physics steps, {rounds} interleaved "
          f"rounds (controller reset included)")
    print(f"  {'':<38} {'median':>9} {'p95':>9} {'/ bare':>7}")
    for name, t in times.items():
        print(f"  {name:<38} {np.median(t) * 1e3:6.1f} ms {np.percentile(t, 95) * 1e3:6.1f} ms "
              f"{np.median(t) / floor:6.1f}x")
    run = run_episode(mpc, plant, task, wind, replan_every=1)
    methods = {m: run.solve_methods.count(m) for m in sorted(set(run.solve_methods))}
    print(f"  replan_every=1: solve_time median {np.median(run.solve_times) * 1e6:.1f} us, "
          f"p95 {np.percentile(run.solve_times, 95) * 1e6:.1f} us, act median "
          f"{np.median(run.act_times) * 1e6:.1f} us; paths {methods}, "
          f"{int(run.solver_failed.sum())} failed")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--rounds", type=int, default=15)
    args = parser.parse_args()
    task, config = Task(), MPCConfig()
    print(f"load average at start {_load()} (2 cores)\n")
    print("per-step solve, median and p95 over the states of each set")
    for name, (set_task, episode_states) in state_sets(args.seeds).items():
        per_step_set(name, set_task, episode_states, config)
    wind = GaussianWind(task.wind_covariance, 0).draws(task.K + 1)
    episodes(task, config, wind, args.rounds)
    print(f"\nload average at end {_load()}")


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


if __name__ == "__main__":
    with threadpool_limits(limits=1, user_api="blas"):
        main()
