"""Physics steps per second inside an episode, and the wall time of one 5.1 s open-loop
episode at 1 kHz with every physics state captured.

    .venv/bin/python benchmarks/physics.py [--rounds 30]

Contenders, per integrator, for the 51 control intervals of 100 steps of lqr-wind:
  python loop   mj_step per physics step, state copied out in Python (the naive plant)
  mj_step nstep mj_step(m, d, 100) per interval, no per-step capture (MuJoCo's floor)
  harness plant MujocoPlant.advance: mujoco.rollout with ctrl and wind force in its control
                spec, every state captured in C
  episode       run_episode with the open-loop controller: plant + controller + bookkeeping
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import interleaved  # noqa: E402

from controllers.task import Task  # noqa: E402
from controllers.trajectory import OpenLoop, plan_trajectory  # noqa: E402
from harness.plants.mujoco import MujocoPlant  # noqa: E402
from harness.runner import run_episode  # noqa: E402
from harness.scenarios import MODELS_DIR  # noqa: E402
from harness.wind import GaussianWind  # noqa: E402


def contenders(integrator: str, task: Task, plan, w: np.ndarray) -> dict:
    n_intervals, per_interval = task.K + 1, 100
    plant = MujocoPlant(MODELS_DIR / "point_mass.xml", dt=task.dt, timestep=0.001,
                        integrator=integrator)
    model, data = plant.model, plant.data
    capture = np.empty((n_intervals * per_interval + 1, 4))

    def python_loop():
        mujoco.mj_resetData(model, data)
        for k in range(n_intervals):
            data.ctrl[:] = plan.controls[k]
            data.xfrc_applied[plant.robot.body, :2] = w[k, 2:] / task.dt
            for j in range(per_interval):
                mujoco.mj_step(model, data)
                i = k * per_interval + j + 1
                capture[i, :2], capture[i, 2:] = data.qpos, data.qvel

    def nstep():
        mujoco.mj_resetData(model, data)
        for k in range(n_intervals):
            data.ctrl[:] = plan.controls[k]
            data.xfrc_applied[plant.robot.body, :2] = w[k, 2:] / task.dt
            mujoco.mj_step(model, data, per_interval)

    def harness_plant():
        plant.reset(task.x_start)
        for k in range(n_intervals):
            plant.advance(plan.controls[k], w[k], per_interval)

    def episode():
        run_episode(OpenLoop(plan), plant, task, w)

    return {"python loop": python_loop, "mj_step nstep": nstep, "harness plant": harness_plant,
            "episode": episode}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=30)
    args = parser.parse_args()
    task = Task()
    plan = plan_trajectory(task)
    w = GaussianWind(task.wind_covariance, 0).draws(task.K + 1)
    n_steps = (task.K + 1) * 100
    print(f"{task.K + 1} intervals x 100 physics steps = {n_steps} steps per episode; "
          f"median (p95) over {args.rounds} interleaved rounds\n")
    print(f"{'integrator':<12} {'contender':<14} {'episode ms':>12} {'steps/s':>12}")
    for integrator in ("rk4", "euler"):
        times = interleaved(contenders(integrator, task, plan, w), rounds=args.rounds)
        for name, t in times.items():
            median, p95 = np.median(t), np.percentile(t, 95)
            print(f"{integrator:<12} {name:<14} {median * 1e3:7.2f} ({p95 * 1e3:5.1f})"
                  f" {n_steps / median:12,.0f}")
        ratio = np.median(times["episode"]) / np.median(times["mj_step nstep"])
        print(f"{integrator:<12} episode / mj_step nstep = {ratio:.2f}\n")


if __name__ == "__main__":
    main()
