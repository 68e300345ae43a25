"""What an episode of a robot other than the point mass scored (harness.metrics.report calls
this for them): the goal error its definition gives (position, and the heading wrapped to
(-pi, pi] for the free-flyer), fuel, its control set's violations, solve times and the
departure of the physics from its planning model."""

from __future__ import annotations

import numpy as np

from harness import robots
from harness.runner import Episode

BOX_ATOL = robots.BOX_ATOL


def summary(episode: Episode, task, robot: robots.Robot, stats) -> dict:
    """The named metrics of one episode, JSON-ready; None (null) where a diverged episode has
    no final state to score. stats: values -> {median, p95, max} (harness.metrics')."""
    diverged = episode.divergence
    final = episode.physics_states[-1]
    error = robot.goal_error(final, task.x_goal)
    position = list(robot.position)
    heading = robot.drawing.heading
    h = episode.physics_times[1] - episode.physics_times[0] if len(episode.physics_times) > 1 \
        else 0.0
    controls = episode.physics_controls
    excess = robot.control_set.excess(controls, task)
    solve_ms = episode.solve_times[np.isfinite(episode.solve_times)] * 1e3
    residual = np.linalg.norm(episode.model_residual, axis=1)
    residual = residual[np.isfinite(residual)]
    return {
        "final_state": None if diverged else final.tolist(),
        "final_position_error": None if diverged else float(np.linalg.norm(error[position])),
        "final_heading_error": None if diverged or heading is None else
        float(np.degrees(abs(error[heading]))),
        "final_state_error": None if diverged else float(np.linalg.norm(error)),
        "diverged": None if diverged is None else {
            "time": diverged.time, "physics_step": diverged.physics_step,
            "control_step": diverged.control_step, "reason": diverged.reason},
        # sum |u| h over the physics steps: the impulse spent [N s], the propellant's measure.
        "fuel": float(np.abs(controls).sum() * h),
        "max_control": float(np.abs(controls).max()) if len(controls) else 0.0,
        "control_bound_violation": float(excess.max()) if len(excess) else 0.0,
        "bound_violation_steps": int(np.count_nonzero(excess > BOX_ATOL)),
        "solve_ms": stats(solve_ms),
        "act_ms": stats(episode.act_times * 1e3),
        "solver_failures": int(episode.solver_failed.sum()),
        "model_residual": {"max": float(residual.max()) if len(residual) else None,
                           "rms": float(np.sqrt(np.mean(residual**2))) if len(residual)
                           else None},
        "steps": len(episode.times),
        "physics_steps": len(episode.physics_controls),
    }


def plan_report(plan, error: str | None) -> dict:
    """The nominal plan: SCvx's convergence, iterations, final defect and fuel (what a robot's
    planner reports of them); status "no planner" for a robot without one."""
    if plan is None:
        if error is None:
            return {"status": "no planner", "objective": None, "solve_ms": None}
        return {"status": "no feasible plan", "objective": None, "solve_ms": None,
                "error": error}
    converged = getattr(plan, "converged", None)
    solve_time = getattr(plan, "solve_time", None)
    return {"status": "planned" if converged is None else
            "converged" if converged else "not converged",
            "objective": getattr(plan, "fuel", None),
            "iterations": getattr(plan, "iterations", None),
            "defect": getattr(plan, "defect", None), "fuel": getattr(plan, "fuel", None),
            "solve_ms": None if solve_time is None else solve_time * 1e3}
