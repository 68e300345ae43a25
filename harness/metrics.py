"""What an episode scored: named numbers, computed from the Episode's arrays alone."""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.task import Task
from harness import requirements, robot_metrics, robots
from harness.runner import Episode

# A control counts as over the bound beyond this relative margin: solvers return points on the
# cone boundary to ~1e-9 relative, which is not a violation an actuator would notice.
BOUND_RTOL = 1e-7
# The scalar columns of a run's JSON as a campaign row flattens it, that a check judges and a
# failure is stated on (harness.validate, harness.search); tests hold it to a real run's.
SCALARS = (
    "final_position_error", "final_state_error", "max_control_norm",
    "control_bound_violation", "bound_violation_steps", "realised_cost", "solver_failures",
    "solve_ms_median", "solve_ms_p95", "solve_ms_max", "act_ms_median", "act_ms_p95",
    "act_ms_max", "model_residual_max", "model_residual_rms", "wait_steps_median",
    "wait_steps_max", "steps", "physics_steps", "disturbance_estimate_final_norm",
    "disturbance_estimate_max_norm", "disturbance_estimate_saturated_steps",
)
# The scalars a robot with a heading and thrusters adds (harness.robot_metrics): checks and
# searches may judge them too; a point-mass run has none of them.
ROBOT_SCALARS = ("final_heading_error", "fuel", "max_control")
# The point mass's own scalars, which a run of another robot does not report: the norm of its
# acceleration (a robot's thrusts have a box, max_control), its eq. (8) cost, the measured
# latency's waits and the offset-free MPC's push estimate.
POINT_MASS_SCALARS = (
    "max_control_norm", "realised_cost", "wait_steps_median", "wait_steps_max",
    "disturbance_estimate_final_norm", "disturbance_estimate_max_norm",
    "disturbance_estimate_saturated_steps",
)


def scalars_of(robot: str) -> tuple[str, ...]:
    """The scalars a run of `robot` reports (a failure, a check or an objective may be stated
    on them): SCALARS for the point mass; for any other robot the ones it shares with it, then
    ROBOT_SCALARS (harness.robot_metrics.summary)."""
    if robot == robots.DEFAULT:
        return SCALARS
    turns = robots.get(robot).drawing.heading is not None  # else no heading error is reported
    return tuple(n for n in SCALARS if n not in POINT_MASS_SCALARS) + tuple(
        n for n in ROBOT_SCALARS if turns or n != "final_heading_error")
# Where the physics is the planning model, a hold's conformance residual is rounding: each RK4
# step of a double integrator under a constant push is exact in arithmetic, and its four stages
# round position and velocity a few times (~4 eps of the state's scale a step), the ZOH
# prediction a few more, growing linearly over the hold's steps. Measured: <= 0.96 eps x steps
# x scale over the shipped conforming scenarios (wind, gusts, noise; whole-interval holds and
# one step a call). 8 leaves the reorderings of another BLAS or MuJoCo build room, and sits
# ten decades below the smallest real departure (a 50 ms lag: 1e-4 m in one interval).
CONFORMANCE_ULPS = 8
# The solver paths controllers.MPC reports in SolveInfo.method.
SOLVE_METHODS = ("warm", "cold", "cvxpy", "fallback")


def realised_cost(episode: Episode, task: Task) -> float:
    """Eq. (8) on the executed trajectory, on the dt grid: sum over intervals of the stage cost
    at x_k, u_k (u_k the control at the start of interval k) plus the terminal cost at the end."""
    x = episode.interval_states - task.x_goal
    u = episode.interval_controls
    stage = np.einsum("ki,ij,kj->", x[:-1], task.Q, x[:-1]) + np.einsum("ki,ij,kj->", u, task.R, u)
    return float(stage + x[-1] @ task.Q_terminal @ x[-1])


def control_norms(episode: Episode) -> np.ndarray:
    """(p,) ||u|| at every physics step."""
    return np.linalg.norm(episode.physics_controls, axis=1)


def summary(episode: Episode, task: Task) -> dict:
    """The named metrics of one episode, JSON-ready.

    A diverged episode has no final state worth scoring: its final errors and realised cost
    are None (null in JSON), never the numbers of whatever state MuJoCo reset to, and
    `diverged` says where and why.
    """
    final = episode.physics_states[-1]
    norms = control_norms(episode)
    diverged = episode.divergence
    if diverged is not None:
        # The step that blew up had a control too (a command of 1e200 is what blows it up).
        norms = np.append(norms, np.hypot(*diverged.control))
    max_norm = float(norms.max()) if len(norms) else 0.0
    solve_ms = episode.solve_times[np.isfinite(episode.solve_times)] * 1e3
    residual = np.linalg.norm(episode.model_residual, axis=1)
    residual = residual[np.isfinite(residual)]
    methods = [m for m in episode.solve_methods if m]
    return {
        "final_state": None if diverged else final.tolist(),
        "final_position_error": None if diverged else
        float(np.linalg.norm(final[:2] - task.x_goal[:2])),
        "final_state_error": None if diverged else float(np.linalg.norm(final - task.x_goal)),
        "diverged": None if diverged is None else {
            "time": diverged.time, "physics_step": diverged.physics_step,
            "control_step": diverged.control_step, "reason": diverged.reason},
        "max_control_norm": max_norm,
        "control_bound_violation": max(0.0, max_norm - task.a_max),
        "bound_violation_steps": int(np.count_nonzero(norms > task.a_max * (1 + BOUND_RTOL))),
        "realised_cost": None if diverged else realised_cost(episode, task),
        "solve_ms": _stats(solve_ms),
        # Fixed keys, so every run has the same columns in a campaign: the MPC's paths, and
        # whatever else a user's controller names counted as "other".
        "solve_methods": {**{m: methods.count(m) for m in SOLVE_METHODS},
                          "other": sum(m not in SOLVE_METHODS for m in methods)},
        "act_ms": _stats(episode.act_times * 1e3),
        "solver_failures": int(episode.solver_failed.sum()),
        # Over the holds that completed; none completed (null) is not "exactly the model".
        "model_residual": {"max": float(residual.max()) if len(residual) else None,
                           "rms": float(np.sqrt(np.mean(residual**2))) if len(residual)
                           else None},
        "wait_steps": {"median": float(np.median(episode.wait_steps)),
                       "max": int(episode.wait_steps.max())},
        "steps": len(episode.times),
        "physics_steps": len(episode.physics_controls),
        "disturbance_estimate": disturbance_estimate(episode, task),
    }


def disturbance_estimate(episode: Episode, task: Task) -> dict:
    """The push the controller estimated (Prediction.disturbance, m/s^2), for the offset-free
    MPC: the last estimate, its largest norm, and the calls at which it exceeded a_max, where
    no control can cancel it and the controller planned for the most the bound allows. Fixed
    keys, null for a controller that estimates none, so a campaign's columns never depend on
    the controller."""
    estimates = [p.disturbance for p in episode.predictions
                 if p is not None and p.disturbance is not None]
    if not estimates:
        return {"final_x": None, "final_y": None, "final_norm": None, "max_norm": None,
                "saturated_steps": None}
    norms = np.linalg.norm(np.asarray(estimates, dtype=float), axis=1)
    return {"final_x": float(estimates[-1][0]), "final_y": float(estimates[-1][1]),
            "final_norm": float(norms[-1]),
            "max_norm": float(norms.max()),
            "saturated_steps": int(np.count_nonzero(norms > task.a_max))}


def conformance(run) -> dict:
    """Is the run's plant its planning model where the scenario says it is? JSON-ready.

    `expected` where the scenario names no departure (Run.departures: timing, check-model's
    findings); then `conforming` says whether every completed hold reached the model's
    prediction to rounding (residual_max <= bound, CONFORMANCE_ULPS eps per physics step of a
    hold, of the state's scale); null where a departure is expected, or no hold completed.
    A run that is expected to conform and does not is a plant that is not what it claims
    (a lost input, a MuJoCo release that changed a call): its figures are not the physics'.
    """
    episode = run.episode
    residual = np.abs(episode.conformance_residual)
    residual = residual[np.isfinite(residual).all(axis=1)]
    states = episode.states[np.isfinite(episode.states).all(axis=1)]
    scale = max(1.0, float(np.abs(states).max())) if len(states) else 1.0
    bound = float(CONFORMANCE_ULPS * np.finfo(float).eps * episode.replan_every * scale)
    worst = float(residual.max()) if len(residual) else None
    expected = not run.departures
    return {"expected": expected, "residual_max": worst, "bound": bound,
            "conforming": None if not expected or worst is None else bool(worst <= bound),
            "departures": list(run.departures)}


def _stats(values: np.ndarray) -> dict:
    if len(values) == 0:
        return {"median": None, "p95": None, "max": None}
    return {"median": float(np.median(values)), "p95": float(np.percentile(values, 95)),
            "max": float(values.max())}


def report(run, *, config: bool = True) -> dict:
    """The JSON of one run (`run --json`). Later issues add keys; none is ever renamed.

    Args:
      run: a harness.experiment.Run.
      config: include the resolved config (a campaign row, which is keyed by its hash, leaves
        it out: turning it into a dict is a third of a short episode's bookkeeping).
    """
    scenario = run.scenario
    if scenario.robot != "point-mass":
        return _robot_report(run, config=config)
    plan = run.plan
    extra = {}
    if run.twin is not None:
        gap = np.linalg.norm(run.twin_difference, axis=1)
        # A blown-up state differs from anything: no difference is reported for it.
        blown = run.episode.divergence is not None or run.twin.divergence is not None
        extra["twin"] = {"max_state_difference": None if blown else float(gap.max()),
                         "final_state_difference": None if blown else float(gap[-1])}
    return {
        "scenario": scenario.name,
        "sim": scenario.sim.plant,
        "seed": run.seed,
        "controller": scenario.controller,
        **({"config": scenario.to_dict()} if config else {}),
        "plan": ({"objective": plan.objective, "status": plan.status,
                  "solve_ms": plan.solve_time * 1e3} if plan is not None else
                 {"objective": None, "status": "no feasible plan", "solve_ms": None,
                  "error": run.plan_error}),
        **summary(run.episode, scenario.task),
        "conformance": conformance(run),
        **extra,
        **({"requirements": requirements.report(run)} if scenario.requirements else {}),
    }


def _robot_report(run, *, config: bool) -> dict:
    """The JSON of a run of another robot than the point mass: the point mass's keys where they
    mean the same, with final_heading_error [deg] and fuel [N s] beside them
    (harness.robot_metrics)."""
    scenario = run.scenario
    robot = robots.get(scenario.robot)
    return {
        "scenario": scenario.name,
        "robot": robot.name,
        "sim": scenario.sim.plant,
        "seed": run.seed,
        "controller": scenario.controller,
        **({"config": scenario.to_dict()} if config else {}),
        "plan": robot_metrics.plan_report(run.plan, run.plan_error),
        **robot_metrics.summary(run.episode, scenario.task, robot, _stats),
        "conformance": conformance(run),
        **({"requirements": requirements.report(run)} if scenario.requirements else {}),
    }


def flatten_metrics(data: dict) -> dict[str, float | None]:
    """The numeric scalars of a run JSON, nested keys joined by "_" (`solve_ms_median`), as
    floats. Strings and lists are labels and arrays, not metrics; `config` and `seed` are the
    row's identity. Keys added to the run JSON later become columns without a change here."""
    out: dict[str, float | None] = {}

    def visit(name: str, value: Any) -> None:
        if isinstance(value, dict):
            for key, inner in value.items():
                visit(f"{name}_{key}", inner)
        elif value is None or isinstance(value, (bool, int, float)):
            out[name] = None if value is None else float(value)

    for key, value in data.items():
        if key not in ("config", "seed", "requirements"):
            visit(key, value)
    # A requirement is one column, its robustness (satisfied is robustness >= 0; null for a
    # diverged episode, which satisfies none).
    for name, found in data.get("requirements", {}).items():
        out[requirements.column(name)] = found["robustness"]
    # `diverged` is null in a healthy run and a dict in a diverged one: left alone it would give
    # columns only to the diverged rows, and the metric columns are fixed by the first row that
    # reaches disk, so they would be dropped. Its columns are named in every row.
    if out.pop("diverged", None) is None:
        for name in DIVERGED_COLUMNS:
            out.setdefault(name, None)
    return out


DIVERGED_COLUMNS = ("diverged_time", "diverged_physics_step", "diverged_control_step")
