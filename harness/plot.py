"""PNG figures: the seed's (trajectory left, control sequence right) and a campaign's (ECDF, sweep).

matplotlib is an optional extra (`pip install -e '.[plot]'`); nothing else imports it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from harness import robots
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
    """Trajectory and control panels of one run, as in the seed's Figs. 1-3 (another robot's:
    its path in the plane and every actuator's control against its limit)."""
    plt = require_matplotlib()
    episode, task = run.episode, run.scenario.task
    fig, (world, control) = plt.subplots(1, 2, figsize=(12, 4.8), constrained_layout=True)
    if run.scenario.robot != robots.DEFAULT:
        _robot_panels(run, world, control)
        return _closed(plt, fig, path)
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
    return _closed(plt, fig, path)


def _closed(plt, fig, path: str | os.PathLike) -> Path:
    path = _save(fig, Path(path))
    plt.close(fig)
    return path


def _robot_panels(run: Run, world, control) -> None:
    """A robot defined as data (harness.robots): the path of its position states, its plan
    when it has one, start and goal; each control channel over time against its set's limit."""
    episode, task = run.episode, run.scenario.task
    robot = robots.get(run.scenario.robot)
    position = list(robot.position)
    if run.plan is not None:
        world.plot(*run.plan.states[:, position].T, color="0.6", lw=2, label="plan")
    world.plot(*episode.physics_states[:, position].T, color="tab:blue", lw=1.5,
               label=f"executed ({run.scenario.sim.plant})")
    world.plot(*task.x_start[position], "ko", label="start")
    world.plot(*task.x_goal[position], "g*", ms=14, label="goal")
    x, y = (robot.states[i] for i in position)
    world.set(xlabel=str(x), ylabel=str(y), aspect="equal",
              title=f"{run.scenario.name}: path (seed {run.seed})")
    world.grid(alpha=0.3)
    world.legend(loc="best", fontsize=8)
    t = episode.physics_times[:-1]
    for j, channel in enumerate(robot.controls):
        control.plot(t, episode.physics_controls[:, j], lw=1.0, label=channel.name)
    limits = robot.control_set
    if isinstance(limits, robots.Box):
        control.axhline(limits.high(task), color="k", ls="--", lw=1, label="box top")
    else:
        control.plot(t, np.linalg.norm(episode.physics_controls, axis=1), color="k", lw=1.8,
                     label="||u||")
        control.axhline(limits.radius(task), color="k", ls="--", lw=1, label="radius")
    units = sorted({c.unit for c in robot.controls})
    control.set(xlabel="time [s]", ylabel=f"control [{', '.join(units)}]",
                title=f"{run.scenario.name}: controls ({run.scenario.controller})")
    control.grid(alpha=0.3)
    control.legend(loc="upper right", fontsize=7, ncol=2)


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


VERDICT_COLORS = {"PASS": "tab:green", "FAIL": "tab:red", "INCONCLUSIVE": "tab:orange"}


def write_verdict_figure(path: str | os.PathLike, verdict, values: np.ndarray) -> Path:
    """What a check judged: the ECDF of the metric over its episodes (for "paired", of the
    per-seed differences) with the threshold, the statistic and its 95 % interval marked, the
    side that breaks the claim shaded; for "rate", beside it, the rate's interval against the
    threshold. A hard check marks the worst episode instead of an interval.

    Args:
      verdict: a harness.validate.Verdict.
      values: the judged per-episode values (non-finite ones are left out).
    """
    plt = require_matplotlib()
    check = verdict.check
    values = np.sort(np.asarray(values, dtype=float))
    values = values[np.isfinite(values)]
    color = VERDICT_COLORS.get(verdict.status, "0.3")
    rate = check.statistic == "rate"
    fig, axes = plt.subplots(1, 2 if rate else 1, figsize=(9.6 if rate else 6.4, 3.4),
                             constrained_layout=True, squeeze=False)
    ecdf = axes[0, 0]
    label = (f"{check.metric}, {verdict.controller} - {check.against}"
             if check.statistic == "paired" else check.metric)
    if len(values):
        ecdf.step(np.concatenate([[values[0]], values]),
                  np.concatenate([[0.0], np.arange(1, len(values) + 1) / len(values)]),
                  where="post", color="tab:blue", lw=1.5, label=f"{len(values)} episodes")
    bad_above = check.comparator in ("<", "<=")
    limit = check.radius if rate else check.threshold
    ecdf.axvline(limit, color="k", ls="--", lw=1,
                 label=f"radius {limit:g}" if rate else f"threshold {check.comparator} {limit:g}")
    span = np.concatenate([values, [limit], [] if verdict.value is None else [verdict.value],
                           [] if verdict.ci is None else list(verdict.ci)])
    low, high = float(span.min()), float(span.max())
    margin = 0.08 * (high - low) or 0.5 * (abs(high) or 1.0)
    low, high = low - margin, high + margin
    if not rate:  # the side of the threshold that breaks the claim
        ecdf.axvspan(*((limit, high) if bad_above else (low, limit)), color="tab:red",
                     alpha=0.06)
        if verdict.value is not None:
            name = "worst" if check.is_hard else check.statistic
            ecdf.axvline(verdict.value, color=color, lw=2, label=f"{name} {verdict.value:.3g}")
        if verdict.ci is not None:
            ecdf.axvspan(*verdict.ci, color=color, alpha=0.25,
                         label=f"95 % CI [{verdict.ci[0]:.3g}, {verdict.ci[1]:.3g}]")
    ecdf.set(xlim=(low, high), ylim=(0, 1.02), xlabel=label,
             ylabel="fraction of episodes <= x")
    ecdf.grid(alpha=0.3)
    ecdf.legend(loc="lower right", fontsize=7)
    if rate:
        interval = axes[0, 1]
        interval.axvline(check.threshold, color="k", ls="--", lw=1,
                         label=f"threshold {check.comparator} {check.threshold:g}")
        if bad_above:
            interval.axvspan(check.threshold, 1, color="tab:red", alpha=0.06)
        else:
            interval.axvspan(0, check.threshold, color="tab:red", alpha=0.06)
        if verdict.value is not None and verdict.ci is not None:
            low_ci, high_ci = verdict.ci
            interval.errorbar([verdict.value], [0], xerr=[[verdict.value - low_ci],
                                                          [high_ci - verdict.value]],
                              fmt="o", color=color, capsize=6, lw=2,
                              label=f"rate {verdict.value:.3g} [{low_ci:.3g}, {high_ci:.3g}]")
        interval.set(xlim=(0, 1), ylim=(-1, 1), yticks=[],
                     xlabel=f"share of episodes with {check.metric} <= {check.radius:g}")
        interval.grid(alpha=0.3, axis="x")
        interval.legend(loc="upper right", fontsize=7)
    fig.suptitle(f"{check.name}: {verdict.status}", color=color, fontsize=10)
    saved = _save(fig, Path(path))
    plt.close(fig)
    return saved
