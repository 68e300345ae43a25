"""Tuning: a controller's config keys optimised by Optuna against what the harness measures,
and the winner verified on seeds the study never saw.

    problem = Problem("mpc-wind", sim="analytic")
    study = Study(problem, params=(parse_param("task.Q=log[0.1,30]"),),
                  objectives=(parse_objective("median final_position_error"),),
                  seeds=range(0, 20), trials=30, round_size=5, storage="sqlite:///t.db")
    with open_executor(workers=2) as executor:
        optuna_study = run_study(study, executor=executor)
        best = best_trials(optuna_study)[0]
        held_out = verify(problem, best.user_attrs["assignments"], study.objectives,
                          verification_seeds(study.seeds, 100), executor=executor)

One idea a module, each importing only those above it:
  channels   a weight's diagonal by the robot's channel names (`task.Q[px,py]=...`), the
             parameters on one matrix combined into one assignment
  space      Param, parse_param, check_space: `--param KEY=KIND[...]`, checked up front (and
             channels bound to their starting matrix: pass Study the params it returns)
  objective  Measure, Constraint, parse_objective, parse_constraint: a statistic of a
             campaign column over a candidate's rows
  rounds     Problem (the scenario every candidate shares), evaluate: a candidate's seeds in
             rounds on the campaign executor, the running statistic reported for pruning
  study      Study, run_study: Optuna's RDB storage, sampler and pruner, resumable, shared
  verify     verification_seeds, best_trials, verify: the held-out paired comparison
  report     the table of trials, the summary's lines, Optuna's figures
  html       `--html DIR`: the study as a page (harness.html_report's machinery)
Optuna is imported where it is used, never at import time: `python -m harness --help` stays
fast (tests/test_startup.py).
"""

from harness.tune.objective import (
    STATISTICS,
    Constraint,
    Measure,
    parse_constraint,
    parse_objective,
)
from harness.tune.rounds import CandidateRefused, Problem, evaluate, round_sizes
from harness.tune.space import KINDS, Param, check_space, parse_param
from harness.tune.study import PRUNERS, SAMPLERS, Study, finished, open_study, run_study
from harness.tune.verify import best_trials, feasible, verification_seeds, verify

__all__ = ["KINDS", "PRUNERS", "SAMPLERS", "STATISTICS", "CandidateRefused", "Constraint",
           "Measure", "Param", "Problem", "Study", "best_trials", "check_space", "evaluate",
           "feasible", "finished", "open_study", "parse_constraint", "parse_objective",
           "parse_param", "round_sizes", "run_study", "verification_seeds", "verify"]
