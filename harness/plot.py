"""PNG figures: the seed's (trajectory left, control sequence right) and a campaign's (ECDF, sweep).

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


def write_campaign_figures(directory: str | os.PathLike, result, *, radius: float) -> list[Path]:
    """campaign-ecdf.png: the empirical CDF of the final position error per configuration;
    with a sweep also campaign-sweep.png: success rate (95 % Wilson band) against the first
    swept value, one line per scenario and point of the other sweeps.

    Args:
      result: a harness.campaign.CampaignResult.
    """
    import pyarrow.compute as pc

    plt = require_matplotlib()
    directory = Path(directory)
    written = []
    fig, axis = plt.subplots(figsize=(7.5, 4.8), constrained_layout=True)
    for config in result.configurations:
        table = result.rows.filter(pc.equal(result.rows.column("config_hash"),
                                            config.config_hash))
        errors = np.sort(np.asarray(table.column("final_position_error").to_numpy(
            zero_copy_only=False), dtype=float))
        errors = errors[np.isfinite(errors)]
        if len(errors):
            axis.step(errors, np.arange(1, len(errors) + 1) / table.num_rows, where="post",
                      label=f"{config.label} ({len(errors)} episodes)")
    axis.axvline(radius, color="k", ls="--", lw=1, label=f"success radius {radius:g} m")
    axis.set(xscale="log", xlabel="final position error [m]",
             ylabel="fraction of episodes with error <= x", ylim=(0, 1),
             title=f"final position error, seeds {result.seeds.start}-{result.seeds.stop - 1}")
    axis.grid(alpha=0.3, which="both")
    axis.legend(loc="upper left", fontsize=8)
    written.append(_save(fig, directory / "campaign-ecdf.png"))
    plt.close(fig)
    summaries = {c["config_hash"]: c for c in result.summary["configs"]}
    sweep_keys = [key for key, _ in result.configurations[0].sweep]
    if sweep_keys:
        key = sweep_keys[0]
        lines: dict[str, list] = {}
        for config in result.configurations:
            rest = [f"{k}={v}" for k, v in config.sweep if k != key]
            lines.setdefault(" ".join([config.scenario.name, *rest]), []).append(config)
        fig, axis = plt.subplots(figsize=(7.5, 4.8), constrained_layout=True)
        for name, configs in lines.items():
            values = [dict(c.sweep)[key] for c in configs]
            numeric = all(isinstance(v, (int, float)) for v in values)
            x = np.asarray(values, dtype=float) if numeric else np.arange(len(values))
            rates = [summaries[c.config_hash]["success_rate"] for c in configs]
            y = np.array([r["value"] for r in rates])
            low, high = np.array([r["ci"] for r in rates]).T
            (line,) = axis.plot(x, y, "o-", label=name)
            axis.fill_between(x, low, high, color=line.get_color(), alpha=0.2)
            if not numeric:
                axis.set_xticks(x, [str(v) for v in values])
        axis.set(xlabel=key, ylabel=f"success rate (final error <= {radius:g} m)",
                 ylim=(0, 1), title=f"success rate with its 95 % interval against {key}")
        axis.grid(alpha=0.3)
        axis.legend(loc="best", fontsize=8)
        written.append(_save(fig, directory / "campaign-sweep.png"))
        plt.close(fig)
    return written


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path
