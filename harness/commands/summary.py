"""The text `run` prints (a summary of one episode) and the table `compare` prints."""

from __future__ import annotations

from harness import robots
from harness.experiment import Run
from harness.tables import text_table


def _vector(values) -> str:
    return "[" + ", ".join(f"{v:+.3f}" for v in values) + "]"


def _number(value, spec: str) -> str:
    return "diverged" if value is None else format(value, spec)


def _norm(value: float) -> str:
    """Four decimals, or four significant digits beyond 1e5 (1e+200, not 200 digits)."""
    return f"{value:.4g}" if abs(value) >= 1e5 else f"{value:.4f}"


def _ms(value) -> str:
    return "-" if value is None else f"{value:.2f} ms"


def summary_text(result: Run, data: dict) -> str:
    if "robot" in data:  # another robot than the point mass (harness.robot_metrics)
        return robot_summary_text(result, data)
    scenario, episode = result.scenario, result.episode
    sim = scenario.sim
    physics = (f"{sim.integrator.upper()} at {1 / sim.timestep:g} Hz" if sim.plant == "mujoco"
               else f"exact ZOH, sampled at {1 / sim.timestep:g} Hz")
    duration = episode.physics_times[-1]
    violation = ("none" if data["bound_violation_steps"] == 0 else
                 f"{data['bound_violation_steps']} physics steps over, by up to "
                 f"{data['control_bound_violation']:.3g}")
    twin = data.get("twin")
    plan = data["plan"]
    act = data["act_ms"]
    solve = data["solve_ms"]
    rows = [
        ("plan", f"{plan['status']}, objective {plan['objective']:.2f}, "
                 f"{plan['solve_ms']:.1f} ms" if plan["objective"] is not None else
         f"none: {plan['error']}; the controller runs without a reference plan"),
    ]
    if data["diverged"]:
        where = data["diverged"]
        rows.append(("DIVERGED", f"at t={where['time']:.3f} s (physics step "
                                 f"{where['physics_step']}, control step "
                                 f"{where['control_step']}): {where['reason']}; no final "
                                 f"state is scored"))
    else:
        rows += [
            ("final state", f"{_vector(data['final_state'])}  (goal "
                            f"{_vector(scenario.task.x_goal)})"),
            ("final position error", f"{data['final_position_error']:.4g} m"),
            ("final state error", f"{data['final_state_error']:.4g}"),
        ]
    rows.append(("max ||u||", f"{_norm(data['max_control_norm'])} (a_max {scenario.task.a_max:g});"
                              f" bound violations: {violation}"))
    if data["realised_cost"] is not None:
        rows.append(("realised cost", f"{data['realised_cost']:.2f} (eq. 8 on the executed "
                                      f"path)"))
    rows += [
        ("controller time per call", f"median {_ms(act['median'])}, p95 {_ms(act['p95'])}, "
                                     f"max {_ms(act['max'])}"),
        ("solve time per step", "no per-step solve reported" if solve["median"] is None else
         f"median {_ms(solve['median'])}, p95 {_ms(solve['p95'])}, max {_ms(solve['max'])}; "
         f"solver failures {data['solver_failures']}"
         + (f"; paths {', '.join(f'{k} {v}' for k, v in data['solve_methods'].items() if v)}"
            if any(data["solve_methods"].values()) else "")),
        ("model residual", "none: no hold completed before the divergence"
         if data["model_residual"]["max"] is None else
         f"max {data['model_residual']['max']:.3g}, rms {data['model_residual']['rms']:.3g} "
         f"(plant minus ZOH model, per step)"),
    ]
    rows.append(("conformance", conformance_text(data["conformance"])))
    if data["wait_steps"]["max"]:
        rows.append(("actuator wait", f"median {data['wait_steps']['median']:g}, max "
                                      f"{data['wait_steps']['max']} physics steps (delay and "
                                      f"latency)"))
    rows += _requirement_rows(data)
    if twin and twin["max_state_difference"] is None:
        rows.append(("twin (MuJoCo - analytic)", "none: a diverged state differs from anything"))
    elif twin:
        rows.append(("twin (MuJoCo - analytic)",
                     f"max {twin['max_state_difference']:.3g}, final "
                     f"{twin['final_state_difference']:.3g} (state difference norm)"))
    width = max(len(r[0]) for r in rows)
    wind = (f"seed {result.seed}" if data.get("weather") is None else
            f"weather {data['weather']}")
    head = (f"{scenario.name}: {scenario.controller} on {sim.plant} ({physics}), {wind}, "
            f"{data['steps']} control steps, {duration:.1f} s")
    return "\n".join([head] + [f"  {k:<{width}}  {v}" for k, v in rows])


def _requirement_rows(data: dict) -> list[tuple[str, str]]:
    """One row per requirement of the run JSON: holds or BROKEN, its robustness, its formula."""
    rows = []
    for name, found in data.get("requirements", {}).items():
        verdict = (f"no robustness: the formula is {found['undefined']} on this episode"
                   if "undefined" in found else
                   "no robustness: the episode diverged" if found["robustness"] is None else
                   f"{'holds' if found['satisfied'] else 'BROKEN'}, robustness "
                   f"{found['robustness']:+.4g}")
        rows.append((f"requirement {name}", f"{verdict}  ({found['formula']})"))
    return rows


def conformance_text(found: dict) -> str:
    """One line: is the plant its planning model where the scenario says it is?"""
    if not found["expected"]:
        more = len(found["departures"]) - 1
        return (f"not judged, the scenario departs from the model: {found['departures'][0]}"
                + (f" (and {more} more)" if more else ""))
    if found["conforming"] is None:
        return "not judged: no hold completed"
    verdict = "the plant is its planning model" if found["conforming"] else (
        "NOT CONFORMING: the plant is not its planning model, so these figures are not the "
        "physics'")
    return (f"{verdict} (residual {found['residual_max']:.3g} "
            f"{'<=' if found['conforming'] else '>'} rounding bound {found['bound']:.3g})")


def comparison_table(runs: list[Run], reports: list[dict]) -> str:
    if "robot" in reports[0]:
        return robot_comparison_table(runs, reports)
    rows = [
        ("controller", lambda r: r["controller"]),
        ("plant", lambda r: r["sim"]),
        ("final position error [m]", lambda r: _number(r["final_position_error"], ".4g")),
        ("final state error", lambda r: _number(r["final_state_error"], ".4g")),
        ("max ||u||", lambda r: _norm(r["max_control_norm"])),
        ("bound violations", lambda r: str(r["bound_violation_steps"])),
        ("realised cost", lambda r: _number(r["realised_cost"], ".1f")),
        ("median solve [ms]", lambda r: _ms(r["solve_ms"]["median"]).removesuffix(" ms")),
        ("solver failures", lambda r: str(r["solver_failures"])),
        ("model residual max", lambda r: _number(r["model_residual"]["max"], ".3g")),
    ]
    rows += _requirement_cells(reports)
    header = [f"seed {runs[0].seed}"] + [r.scenario.name for r in runs]
    return text_table([header] + [[label] + [fn(r) for r in reports] for label, fn in rows])


def _requirement_cells(reports: list[dict]) -> list:
    names = dict.fromkeys(n for r in reports for n in r.get("requirements", {}))
    return [(f"requirement {name}", lambda r, name=name: _robustness(
        r.get("requirements", {}).get(name))) for name in names]


def _robustness(found: dict | None) -> str:
    """A requirement's cell of the comparison: its robustness and whether it holds."""
    if found is None:
        return "-"
    if found.get("robustness") is None:
        return "undefined"
    return f"{found['robustness']:+.4g} {'holds' if found['satisfied'] else 'BROKEN'}"



def _plan_text(plan: dict, robot) -> str:
    if plan["status"] == "no planner":
        return f"none: robot {robot.name} has no planner; the controller runs without a reference"
    if plan["status"] == "no feasible plan":
        return f"none: {plan['error']}; the controller runs without a reference plan"
    if plan["iterations"] is None:  # a planner that reports no convergence of its own
        return "planned" + ("" if plan["solve_ms"] is None else f", {plan['solve_ms']:.0f} ms")
    return (f"SCvx {plan['status']} in {plan['iterations']} iterations, final defect "
            f"{plan['defect']:.2g}, fuel {plan['fuel']:.3f} N s, {plan['solve_ms']:.0f} ms")


def _control_set(robot, task) -> str:
    limits = robot.control_set
    if isinstance(limits, robots.Box):
        return f"box [{limits.low:g}, {limits.high(task):g}] {robot.controls[0].unit}"
    return limits.describe(task)


def robot_summary_text(result: Run, data: dict) -> str:
    """`run`'s summary of an episode of a robot other than the point mass (the free-flyer):
    the goal error as its definition gives it, fuel, the thrust box, and the physics against
    its planning model."""
    scenario, episode = result.scenario, result.episode
    sim = scenario.sim
    act, solve = data["act_ms"], data["solve_ms"]
    robot = robots.get(scenario.robot)
    rows = [("plan", _plan_text(data["plan"], robot))]
    if data["diverged"]:
        where = data["diverged"]
        rows.append(("DIVERGED", f"at t={where['time']:.3f} s (physics step "
                                 f"{where['physics_step']}): {where['reason']}"))
    else:
        rows += [
            ("final state", f"{_vector(data['final_state'])}  (goal "
                            f"{_vector(scenario.task.x_goal)})"),
            ("final position error", f"{data['final_position_error']:.4g} m"),
        ]
        if data["final_heading_error"] is not None:
            rows.append(("final heading error", f"{data['final_heading_error']:.4g} deg"))
    unit = robot.controls[0].unit
    unit = robot.controls[0].unit
    violation = ("none" if data["bound_violation_steps"] == 0 else
                 f"{data['bound_violation_steps']} physics steps outside, by up to "
                 f"{data['control_bound_violation']:.3g}")
    rows += [
        ("fuel", f"{data['fuel']:.4g} {unit} s (sum |u| dt at physics rate)"),
        ("max thrust", f"{data['max_control']:.4g} {unit} ({_control_set(robot, scenario.task)});"
                       f" box violations: {violation}"),
        ("controller time per call", f"median {_ms(act['median'])}, p95 {_ms(act['p95'])}, "
                                     f"max {_ms(act['max'])}"),
        ("solve time per step", "no per-step solve reported" if solve["median"] is None else
         f"median {_ms(solve['median'])}, p95 {_ms(solve['p95'])}; solver failures "
         f"{data['solver_failures']}"),
        ("model residual", "none: no hold completed" if data["model_residual"]["max"] is None
         else f"max {data['model_residual']['max']:.3g}, rms {data['model_residual']['rms']:.3g}"
              f" (physics minus the planning model's RK4 step over each hold)"),
        ("conformance", conformance_text(data["conformance"])),
        *_requirement_rows(data),
    ]
    width = max(len(r[0]) for r in rows)
    head = (f"{scenario.name}: {scenario.controller} on {scenario.robot} ({sim.plant}, "
            f"{sim.integrator.upper()} at {1 / sim.timestep:g} Hz), seed {result.seed}, "
            f"{data['steps']} control steps, {episode.physics_times[-1]:.1f} s")
    return "\n".join([head] + [f"  {k:<{width}}  {v}" for k, v in rows])


def robot_comparison_table(runs: list[Run], reports: list[dict]) -> str:
    """`compare`'s table for runs of one robot other than the point mass (its heading row only
    where it has a heading; units its channels')."""
    robot = robots.get(runs[0].scenario.robot)
    position = robot.states[robot.position[0]].unit
    unit = robot.controls[0].unit
    heading = [("final heading error [deg]",
                lambda r: _number(r["final_heading_error"], ".4g"))] \
        if robot.drawing.heading is not None else []
    rows = [
        ("controller", lambda r: r["controller"]),
        ("plant", lambda r: r["sim"]),
        (f"final position error [{position}]",
         lambda r: _number(r["final_position_error"], ".4g")),
        *heading,
        (f"fuel [{unit} s]", lambda r: f"{r['fuel']:.4g}"),
        (f"max control [{unit}]", lambda r: f"{r['max_control']:.4g}"),
        ("box violations", lambda r: str(r["bound_violation_steps"])),
        ("median solve [ms]", lambda r: _ms(r["solve_ms"]["median"]).removesuffix(" ms")),
        ("solver failures", lambda r: str(r["solver_failures"])),
        ("model residual max", lambda r: _number(r["model_residual"]["max"], ".3g")),
        *_requirement_cells(reports),
    ]
    header = [f"seed {runs[0].seed}"] + [r.scenario.name for r in runs]
    return text_table([header] + [[label] + [fn(r) for r in reports] for label, fn in rows])
