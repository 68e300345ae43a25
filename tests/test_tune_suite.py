"""A suite as the objective: a trial's value is the least normalised margin of its interval
checks (computed here from its episodes run one by one, and the bootstrap interval of their
median), a candidate that FAILs a check is infeasible and never the best, and a suite refuses
the options it decides itself."""

import dataclasses
import json

import numpy as np
import optuna
import pytest
from test_tune import episode_values

from harness import cli, stats
from harness.parallel import open_executor
from harness.tune import Study, best_trials, feasible, open_study, parse_param, run_study
from harness.tune.suite import LeastMargin, SuiteProblem
from harness.validate import load_suite

# No test here reads the study's PNGs (tests/conftest.py's no_tune_figures).
pytestmark = pytest.mark.usefixtures("no_tune_figures")


THRESHOLD = 1.5
SUITE = f"""
[defaults]
first_seed = 0
sim = "analytic"

[[check]]
name = "holds on in the wind"
scenario = "mpc-wind"
metric = "final_position_error"
statistic = "median"
comparator = "<="
threshold = {THRESHOLD}
seeds = 4

[[check]]
name = "no solver failure"
scenario = "mpc-wind"
metric = "solver_failures"
statistic = "max"
comparator = "<="
threshold = 0
seeds = 4
"""


@pytest.fixture(scope="module")
def suite_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("suite") / "small.toml"
    path.write_text(SUITE)
    return path


def test_a_trial_is_scored_by_its_interval_checks_margin_and_a_fail_is_infeasible(
        suite_path, tmp_path):
    problem = SuiteProblem(load_suite(suite_path))
    study = Study(problem=problem, params=(parse_param("task.R=log[0.1,1000]"),),
                  objectives=(LeastMargin("least margin"),), seeds=range(0, 4), trials=2,
                  pruner="none", seed=0, storage=f"sqlite:///{tmp_path / 'study.db'}")
    optuna_study = open_study(study)
    for r in (1.0, 1000.0):  # the seed's weight, and one that barely pushes (it drifts)
        optuna_study.enqueue_trial({"task.R": r})
    with open_executor(workers=2) as executor:
        done = run_study(study, executor=executor)
    good, bad = done.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    for trial in (good, bad):
        values = episode_values(trial.user_attrs["assignments"], range(0, 4))
        low, high = stats.median(values).ci
        # The hard check (worst 0 <= 0, margin 0) is a constraint, not the objective.
        assert trial.value == pytest.approx((THRESHOLD - high) / THRESHOLD, rel=1e-9)
    assert good.user_attrs["verdicts"][1] == "PASS" and feasible(good)
    assert bad.user_attrs["verdicts"][0] == "FAIL" and not feasible(bad)
    assert bad.constraints and all(v > 0 for v in bad.constraints.values())
    assert best_trials(done) == [good]
    # Were the FAILing candidate's margin the better one, it still would not be the best.
    assert best_trials(done)[0].number == 0


def test_a_suite_refuses_the_options_it_decides(suite_path, capsys, tmp_path):
    base = ["tune", str(suite_path), "--param", "task.Q=log[0.1,30]", "--out",
            str(tmp_path / "o")]
    for extra, flag in ((["--objective", "median realised_cost"], "--objective"),
                        (["--constraint", "requirement:bound"], "--constraint"),
                        (["--sim", "analytic"], "--sim")):
        assert cli.main([*base, *extra]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and f"{flag} with a suite" in err, err
    assert cli.main([*base[:3], "task.QQ=log[0.1,30]", *base[4:]]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'task.QQ'" in err and "(in check 'holds on in the wind')" in err
    assert cli.main([*base, "--sampler", "cmaes"]) == 2
    assert "cmaes takes no --constraint, nor a suite's" in capsys.readouterr().err


def test_the_suite_study_verifies_on_held_out_seeds_with_validate(suite_path, tmp_path,
                                                                  capsys):
    out = tmp_path / "o"
    argv = ["tune", str(suite_path), "--param", "task.Q=log[1,30]", "--trials", "2",
            "--seeds", "4", "--verify-seeds", "5", "--workers", "2", "--out", str(out),
            "--seed", "0", "--quiet"]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    assert "held out: seeds 4-8 (never seen by the study)" in printed
    assert "holds on in the wind" in printed  # the tuned candidate's verdict table
    data = json.loads((out / "tune.json").read_text())
    verification = data["verification"]
    assert verification["seeds"] == [4, 8] and "reports" not in verification
    best = data["best"][0]
    held = episode_values(best["assignments"], range(4, 9))
    high = stats.median(held).ci[1]
    assert verification["tuned"]["least_margin"] == pytest.approx(
        (THRESHOLD - high) / THRESHOLD, rel=1e-9)
    start = episode_values([], range(4, 9))
    assert verification["start"]["least_margin"] == pytest.approx(
        (THRESHOLD - stats.median(start).ci[1]) / THRESHOLD, rel=1e-9)
    assert np.isfinite(verification["tuned"]["least_margin"])
    assert dataclasses.is_dataclass(load_suite(suite_path))
