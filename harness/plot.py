"""The seed's figures as PNG files: the trajectory (left) and the control sequence (right).

matplotlib is an optional extra (`pip install -e '.[plot]'`); nothing else imports it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from harness.experiment import Run
from harness.files import atomic_path


def require_matplotlib():
    try:
        import matplotlib

        matplotlib.use("Agg")  # files only: no display needed
        import matplotlib.pyplot as plt
    except ImportError:
        raise ValueError("--png needs matplotlib: pip install -e '.[plot]'") from None
    return plt


def write_figure(run: Run, path: str | os.PathLike) -> Path:
    """Trajectory and control panels of one run, as in the seed's Figs. 1-3."""
    plt = require_matplotlib()
    episode, task = run.episode, run.scenario.task
    fig, (world, control) = plt.subplots(1, 2, figsize=(12, 4.8), constrained_layout=True)
    if run.plan is not None:
        world.plot(*run.plan.states[:, :2].T, color="0.6", lw=2, label="trajectory plan")
    world.plot(*episode.physics_states[:, :2].T, color="tab:blue", lw=1.5,
               label=f"executed ({run.scenario.sim.plant})")
    world.plot(*task.x_start[:2], "ko", label="start")
    world.plot(*task.x_goal[:2], "g*", ms=14, label="goal")
    world.set(xlabel="p_x [m]", ylabel="p_y [m]", aspect="equal",
              title=f"{run.scenario.name}: trajectory (seed {run.seed})")
    world.grid(alpha=0.3)
    world.legend(loc="best", fontsize=8)
    t = episode.physics_times[:-1]
    u = episode.physics_controls
    control.plot(t, u[:, 0], color="tab:red", lw=1.2, label="u_x")
    control.plot(t, u[:, 1], color="tab:blue", lw=1.2, label="u_y")
    control.plot(t, np.linalg.norm(u, axis=1), color="tab:green", lw=1.8, label="||u||")
    control.axhline(task.a_max, color="k", ls="--", lw=1, label="a_max")
    control.set(xlabel="time [s]", ylabel="acceleration [m/s^2]",
                title=f"{run.scenario.name}: control sequence ({run.scenario.controller})")
    control.grid(alpha=0.3)
    control.legend(loc="lower right", fontsize=8)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path
