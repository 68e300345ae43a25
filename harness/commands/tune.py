"""`python -m harness tune`: the only module of harness.tune's that prints or names a flag."""

from __future__ import annotations

import math
import shlex
import sys
import time
from pathlib import Path

from harness import scenarios
from harness.errors import PROG, ParameterError, UsageError, flags_named
from harness.files import check_writable, json_text, make_directory, write_text
from harness.metrics import scalars_of
from harness.parallel import open_executor
from harness.requirements import shipped
from harness.seeds import seed_range
from harness.tune import (
    Problem,
    Study,
    best_trials,
    check_space,
    parse_constraint,
    parse_objective,
    parse_param,
    run_study,
    verification_seeds,
    verify,
)
from harness.tune.objective import requirements_needed
from harness.tune.report import (
    suite_lines,
    trial_record,
    trials_table,
    verification_lines,
    write_figures,
)
from harness.tune.study import check_options

TUNE_DIR = Path("recordings") / "tune"
DEFAULT_OBJECTIVE = "median final_position_error"
# The library's parameters as this command's flags (harness.errors.ParameterError).
FLAGS = {"param": "--param", "objective": "--objective", "constraint": "--constraint",
         "trials": "--trials", "seeds": "--seeds", "first_seed": "--first-seed",
         "verify_seeds": "--verify-seeds", "verify_first_seed": "--verify-first-seed",
         "sampler": "--sampler", "pruner": "--pruner", "round": "--round",
         "startup_trials": "--startup-trials", "storage": "--storage", "out": "--out",
         "overrides": "--set", "workers": "--workers", "dask": "--dask",
         "worker_timeout": "--worker-timeout", "study": "--study"}


def is_suite(target: str) -> bool:
    """`tune SUITE.toml`: a suite file rather than a scenario name."""
    return target.endswith(".toml") or Path(target).is_file()


def build(args) -> tuple[Study, range | None, Path]:
    """The study the arguments ask for, every part checked before any episode runs.

    Raises:
      UsageError: one line naming the flag, what was wrong and what is accepted.
    """
    with flags_named(FLAGS):
        params = tuple(parse_param(text) for text in args.params)
        seeds = seed_range(args.first_seed, args.seeds)
        held_out = (None if args.verify_seeds == 0 else
                    verification_seeds(seeds, args.verify_seeds, args.verify_first_seed))
        if is_suite(args.scenario):
            problem, objectives, constraints, params = _suite_problem(args, params)
        else:
            problem, objectives, constraints, params = _scenario_problem(args, params)
        name = Path(args.scenario).stem if is_suite(args.scenario) else args.scenario
        out = Path(args.out) if args.out else TUNE_DIR / name
        sampler = args.sampler or ("nsga2" if len(objectives) > 1 else "tpe")
        # Rounds only where something reads them: the pruner, on one campaign statistic.
        rounds = (args.pruner != "none" and len(objectives) == 1
                  and isinstance(problem, Problem))
        if args.round is not None and args.round < 1:  # 0 read as "the default" before
            raise ParameterError(f"`round` must be an integer >= 1, got {args.round}")
        round_size = args.round or (max(1, math.ceil(args.seeds / 4)) if rounds else None)
        study = Study(problem=problem, params=params, objectives=objectives, seeds=seeds,
                      trials=args.trials, constraints=constraints, round_size=round_size,
                      sampler=sampler, pruner=args.pruner, startup_trials=args.startup_trials,
                      seed=args.seed, storage=args.storage or f"sqlite:///{out / 'study.db'}",
                      name=args.study)
        check_options(study)
    controller = args.controller
    if isinstance(problem, Problem):
        controller = problem.configuration(()).scenario.controller
    if controller is not None and controller not in scenarios.BUILTIN_CONTROLLERS:
        from harness.experiment import probe_factory

        probe_factory(controller)  # no module, or no controller made: now, in one line
    return study, held_out, out


def _scenario_problem(args, params):
    objectives = tuple(parse_objective(t) for t in (args.objectives or [DEFAULT_OBJECTIVE]))
    constraints = tuple(parse_constraint(text) for text in args.constraints)
    if args.scenario not in scenarios.names():
        raise UsageError(f"unknown scenario {args.scenario!r}; scenarios: "
                         f"{', '.join(scenarios.names())}, or a suite file SUITE.toml")
    base = scenarios.get(args.scenario)
    known = scalars_of(base.robot)  # the columns its rows have: no other can be optimised
    absent = [m.metric for m in (*objectives, *(c.measure for c in constraints))
              if not m.metric.startswith("requirement:") and m.metric not in known]
    if absent:
        raise UsageError(f"{absent[0]} is not measured on the episodes of robot {base.robot}, "
                         f"which {args.scenario} flies; its metrics: {', '.join(known)}, or "
                         f"requirement:NAME")
    requires = _requires(args, base, [*objectives, *(c.measure for c in constraints)])
    problem = Problem(scenario=args.scenario, overrides=tuple(args.overrides), sim=args.sim,
                      controller=args.controller, requires=requires)
    params = check_space(params, problem.configuration(()).scenario, overrides=args.overrides)
    return problem, objectives, constraints, params


def _suite_problem(args, params):
    """A suite is its own objective (the least normalised margin) and constraint (no FAIL);
    its checks name their scenarios, plants and requirements."""
    from harness.tune.suite import LeastMargin, SuiteProblem
    from harness.validate import load_suite

    for flag, given in (("--objective", args.objectives), ("--constraint", args.constraints),
                        ("--sim", args.sim), ("--require", args.requires)):
        if given:
            raise UsageError(f"{flag} with a suite ({args.scenario}): the suite is the "
                             f"objective (its least normalised margin) and the constraint (no "
                             f"check FAILs), and its checks name their plants and "
                             f"requirements; leave {flag} out")
    problem = SuiteProblem(load_suite(args.scenario), controller=args.controller,
                           overrides=tuple(args.overrides))
    params = problem.check(params)
    return problem, (LeastMargin(text=f"least margin {args.scenario}"),), (), params


def _requires(args, base, measures) -> tuple[str, ...]:
    """--require, plus the shipped requirements the objectives and constraints read."""
    given = {text.partition("=")[0].strip() for text in args.requires}
    known = shipped(base)
    out = list(args.requires)
    for name in requirements_needed(measures):
        if name in given:
            continue
        if name not in known:
            raise ParameterError(f"requirement:{name}: no such requirement; give --require "
                                 f"{name}=FORMULA, or a shipped one: {', '.join(known)}")
        out.append(name)
    return tuple(out)


def command(args) -> int:
    """Tune, verify on held-out seeds, print and write the result. 0 when done (a study whose
    candidates were all infeasible or refused is still a result: it says so, exit 1)."""
    started = time.monotonic()
    study, held_out, out = build(args)
    suite = _validation_suite(args, study)
    json_path = out / "tune.json"
    if args.html is not None:  # refused now, before any trial runs (and before --out is made)
        from harness.html_report import check_target

        storage = study.storage.removeprefix("sqlite:///")
        check_target(args.html, inside={"--json": args.json, "--out": str(out),
                                        "--storage": storage if storage != study.storage
                                        else None})
    make_directory(out, label="--out", parents=True)
    for path in (json_path, *([args.json] if args.json else [])):
        check_writable(path)
    keys = [p.name for p in study.params]
    labels = [m.label for m in study.objectives]

    def progress(_, trial):
        if not args.quiet:
            print(f"tune: trial {trial.number} {_trial_words(trial, labels)}", file=sys.stderr,
                  flush=True)

    try:
        with flags_named(FLAGS), open_executor(workers=args.workers, dask=args.dask,
                                               worker_timeout=args.worker_timeout) as executor:
            optuna_study = run_study(study, executor=executor, on_trial=progress)
            best = best_trials(optuna_study)
            verification = None
            if held_out is not None and best:
                verification = _verify(study, best[0].user_attrs["assignments"], held_out,
                                       executor)
            validated = (None if suite is None or not best else
                         _validate_tuned(suite, study.problem, best[0].user_attrs["assignments"],
                                         executor))
    except KeyboardInterrupt:
        print(f"{PROG}: the finished trials are in {study.storage}; the same command resumes "
              f"the study", file=sys.stderr)
        raise
    trials = optuna_study.get_trials(deepcopy=False)
    print(trials_table(trials, labels, keys))
    summary = _summary(study, trials, best, verification, held_out)
    print("\n".join(summary["lines"]))
    if validated is not None:
        from harness.validate.report import table_text

        print(f"\nvalidate {suite.path} with the tuned values (the controller under test):")
        print(table_text(validated))
        print("validate it: " + shlex.join(
            ["python", "-m", "harness", "validate", str(suite.path),
             *(["--controller", study.problem.controller] if study.problem.controller else []),
             *[w for a in (*study.problem.overrides, *best[0].user_attrs["assignments"])
               for w in ("--set", a)]]))
    figures = write_figures(optuna_study, out, labels=labels)
    data = {"spec": study.spec(), "storage": study.storage, "study": study.name,
            "trials": [trial_record(t) for t in trials], "best": summary["best"],
            "verification": None if verification is None else
            {k: v for k, v in verification.items() if k != "reports"}, "run": summary["run"],
            "figures": [str(p) for p in figures], "episodes": summary["episodes"],
            "validated": None if validated is None else validated.to_dict(),
            "elapsed_s": time.monotonic() - started}
    text = json_text(data)
    write_text(json_path, text)
    if args.json:
        write_text(args.json, text, label="--json")
    written = [json_path, *figures, *([args.json] if args.json else [])]
    if args.html is not None:
        from harness.tune.html import write_tune_report

        written.append(write_tune_report(args.html, study=study, trials=trials, best=best,
                                         verification=verification, held_out=held_out,
                                         data=data, lines=summary["lines"], figures=figures))
    print(f"wrote {', '.join(map(str, written))}")
    if args.html is not None:
        print(f"open {written[-1]} from disk, or: python -m harness view {args.html}")
    # Exit 1 as validate's own: nothing feasible found, or the tuned values FAIL the suite.
    return 0 if best and not (validated is not None and validated.failed) else 1


def _validation_suite(args, study: Study):
    """--validate's suite, loaded and checked against the start before any trial runs: the
    fixed overrides must resolve in every check (the tuned keys are the space's, which
    check_space resolved on the scenario)."""
    if args.validate is None:
        return None
    if not isinstance(study.problem, Problem):
        raise UsageError(f"--validate with a suite ({args.scenario}): a suite tune validates "
                         f"every candidate already; leave --validate out")
    from harness.validate import load_suite
    from harness.validate.run import plan
    from harness.validate.suite import shipped_suite_of

    scenario = study.problem.configuration(()).scenario
    suite = load_suite(args.validate or shipped_suite_of(scenario.robot))
    try:
        plan(suite, _under_test(study.problem), study.problem.overrides)
    except ValueError as error:
        raise UsageError(f"--validate {suite.path}: {' '.join(str(error).split())}") from None
    return suite


def _under_test(problem: Problem) -> str:
    """The controller the study tuned: --controller, else the scenario's."""
    return problem.controller or problem.configuration(()).scenario.controller


def _validate_tuned(suite, problem: Problem, assignments, executor):
    """validate() of the suite with the tuned values (after the fixed --set) as overrides of
    the controller under test, on the suite's own seeds and rules."""
    from harness.validate import validate

    return validate(suite, controller=_under_test(problem),
                    overrides=(*problem.overrides, *assignments), executor=executor)


def _verify(study: Study, assignments, held_out: range, executor) -> dict:
    if isinstance(study.problem, Problem):
        return verify(study.problem, assignments, study.objectives, held_out,
                      executor=executor)
    from harness.tune.suite import verify_suite

    return verify_suite(study.problem, assignments, held_out, executor=executor)


def _trial_words(trial, labels) -> str:
    attrs = trial.user_attrs
    values = " ".join(attrs.get("assignments", []))
    if trial.state.name == "COMPLETE":
        scored = ", ".join(f"{label} {v:.4g}" for label, v in zip(labels, trial.values,
                                                                   strict=True))
        infeasible = "" if all(v <= 0 for v in attrs.get("constraints", ())) else " (infeasible)"
        broken = f"; {attrs['broken']}" if attrs.get("broken") else ""
        return f"{values}: {scored}{infeasible} ({attrs.get('episodes', 0)} episodes{broken})"
    if trial.state.name == "PRUNED":
        return f"{values}: pruned after {attrs.get('episodes', 0)} seeds"
    return f"{values}: {attrs.get('refused') or trial.state.name.lower()}"


def _summary(study: Study, trials, best, verification, held_out) -> dict:
    spent = sum(t.user_attrs.get("episodes", 0) for t in trials)
    saved = sum(len(study.seeds) - t.user_attrs.get("episodes", 0) for t in trials
                if t.state.name == "PRUNED")
    episodes = {"tuning": spent, "saved_by_pruning": saved,
                "verification": verification["episodes"] if verification else 0}
    lines = [f"\n{len(trials)} trials, {spent} tuning episodes on seeds {study.seeds.start}-"
             f"{study.seeds.stop - 1} ({saved} saved by pruning)"]
    if not best:
        lines.append("no feasible candidate: every trial was pruned, refused, broke a "
                     "--constraint, or had episodes that raised or diverged (an infinite "
                     "objective; their rows say why: run the trial's --set values)")
        return {"lines": lines, "best": [], "run": None, "episodes": episodes}
    if len(study.objectives) > 1:
        lines.append(f"Pareto front ({len(best)} candidate{'s' if len(best) > 1 else ''}):")
        lines += [f"  trial {t.number}: {' '.join(t.user_attrs['assignments'])} -> "
                  + ", ".join(f"{m.label} {v:.4g}" for m, v in
                              zip(study.objectives, t.values, strict=True)) for t in best]
        lines.append(f"verified: trial {best[0].number} (the front's best on "
                     f"{study.objectives[0].label})")
    else:
        lines.append(f"best: trial {best[0].number}: {' '.join(best[0].user_attrs['assignments'])}")
    scored = {tuple(t.values) for t in trials if t.state.name == "COMPLETE"}
    if len(scored) == 1 and sum(t.state.name == "COMPLETE" for t in trials) > 1:
        lines.append("warning: every complete trial scored the same: the parameters may not "
                     "reach the controller (a user's controller reads only what its "
                     "reset(task) takes; mpc.* are the built-in MPC's)")
    if verification is not None and "reports" in verification:
        lines += suite_lines(verification, best[0].values[0])
    elif verification is not None:
        lines += verification_lines(verification, best[0].values)
    first = held_out.start if held_out is not None else study.seeds.stop
    run = study.problem.run_line(best[0].user_attrs["assignments"], first)
    lines.append(f"use it: {run}")
    return {"lines": lines, "run": run, "episodes": episodes,
            "best": [{"number": t.number, "assignments": t.user_attrs["assignments"],
                      "values": t.values} for t in best]}
