"""`tune`'s input is checked before any episode: one line on stderr naming what was wrong and
what is accepted, exit 2, never a traceback; the parsers' accepted forms parse to what they
say."""

import dataclasses
import math

import pytest

from harness import cli, scenarios
from harness.errors import ParameterError
from harness.tune import check_space, parse_constraint, parse_objective, parse_param
from harness.tune.objective import BROKEN_VIOLATION
from harness.tune.verify import verification_seeds

# No test here reads the study's PNGs (tests/conftest.py's no_tune_figures).
pytestmark = pytest.mark.usefixtures("no_tune_figures")


BASE = ["tune", "mpc-wind", "--sim", "analytic", "--verify-seeds", "0", "--trials", "1",
        "--seeds", "2"]


@pytest.mark.parametrize("extra, words", [
    (["--param", "task.Q=log[1,30]", "--round", "0"], ["--round must be an integer >= 1, got 0"]),
    (["--param", "task.Q=log[0,30]"], ["log[LOW,HIGH] needs LOW > 0"]),
    (["--param", "task.Q=log[-1,30]"], ["LOW > 0"]),
    (["--param", "task.Q=float[3,1]"], ["LOW must be below HIGH"]),
    (["--param", "task.Q=float[1,1]"], ["LOW must be below HIGH"]),
    (["--param", "task.Q=float[1,nan]"], ["'nan' is not a finite number"]),
    (["--param", "task.Q=float[1]"], ["takes 2 numbers, got 1"]),
    (["--param", "mpc.horizon=int[5.5,30]"], ["int[LOW,HIGH] takes integers", "'5.5'"]),
    (["--param", "mpc.horizon=int[5,3e1]"], ["takes integers"]),
    (["--param", "task.Q=gauss[1,2]"], ["unknown kind 'gauss'", "KEY=choice[V1,V2,...]"]),
    (["--param", "task.Q"], ["--param 'task.Q': expected KEY=float[LOW,HIGH]"]),
    (["--param", "task.QQ=float[1,2]"], ["unknown key 'task.QQ'", "settable: ", "task.Q,"]),
    (["--param", "task.Q=choice[1]"], ["a choice needs at least 2 values"]),
    (["--param", "task.Q=choice[1,1]"], ["repeated value"]),
    (["--param", "mpc.horizon=float[5,30]"], ["refuses mpc.horizon=5.0", "integer"]),
    (["--param", "mpc.terminal=choice[seed,lqr]"], ["refuses mpc.terminal=lqr"]),
    (["--param", "task.Q=float[1,2]", "--param", "task.Q=log[1,2]"], ["task.Q given twice"]),
    (["--param", "task.Q=float[1,2]", "--set", "task.Q=2"], ["also fixed by --set"]),
    (["--param", "task.R=float[0,2]"], ["refuses task.R=0.0", "positive definite"]),
    (["--param", "task.Q=float[1,2]", "--objective", "median nothing"],
     ["unknown metric 'nothing'"]),
    (["--param", "task.Q=float[1,2]", "--objective", "mode final_position_error"],
     ["unknown statistic 'mode'"]),
    (["--param", "task.Q=float[1,2]", "--objective", "median"], ["expected \"[minimise|"]),
    (["--param", "task.Q=float[1,2]", "--constraint", "requirement:nope"],
     ["requirement:nope: no such requirement", "bound, arrives, wall"]),
    (["--param", "task.Q=float[1,2]", "--constraint", "p90 solve_ms_max < 5"],
     ["expected requirement:NAME or"]),
    (["--param", "task.Q=float[1,2]", "--sampler", "cmaes", "--constraint",
      "requirement:bound"], ["cmaes takes no --constraint"]),
    (["--param", "task.Q=float[1,2]", "--objective", "median final_position_error",
      "--objective", "median realised_cost", "--sampler", "cmaes"],
     ["cmaes is single-objective"]),
    (["--param", "task.Q=float[1,2]", "--trials", "0"], ["--trials must be an integer >= 1"]),
    (["--param", "task.Q=float[1,2]", "--seeds", "0"], ["--seeds must be >= 1"]),
    (["--param", "task.Q=float[1,2]", "--verify-seeds", "5", "--verify-first-seed", "1"],
     ["--verify-first-seed 1: seeds 1-5 overlap the tuning seeds 0-1"]),
    (["--param", "task.Q=float[1,2]", "--verify-seeds", "1"], ["--verify-seeds must be"]),
    (["--param", "task.Q=float[1,2]", "--controller", "no_such_module:make"],
     ["no_such_module"]),
])
def test_bad_input_is_one_line_and_exit_2_before_any_episode(extra, words, capsys, tmp_path):
    argv = [*BASE, "--out", str(tmp_path / "out"), *extra]
    # --seeds and --trials given twice: argparse keeps the last, the case's own.
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("python -m harness: error: "), err
    for word in words:
        assert word in err, (word, err)
    assert not (tmp_path / "out" / "study.db").exists()  # no study was opened


def test_a_missing_param_is_a_usage_error(capsys):
    assert cli.main(["tune", "mpc-wind"]) == 2
    assert "--param" in capsys.readouterr().err


def test_the_accepted_forms_parse_to_what_they_say():
    spaced = parse_param(" task.Q = log[ 0.1 , 30 ] ")
    assert dataclasses.replace(spaced, text="task.Q=log[0.1,30]") == parse_param(
        "task.Q=log[0.1,30]")
    q = parse_param("task.Q=log[0.1,30]")
    assert (q.key, q.kind, q.low, q.high) == ("task.Q", "log", 0.1, 30.0)
    h = parse_param("mpc.horizon=int[5,30]")
    assert (h.kind, h.low, h.high) == ("int", 5, 30) and isinstance(h.low, int)
    c = parse_param("task.x_goal=choice[[0,0,0,0],[1,0,0,0]]")
    assert c.choices == ("[0,0,0,0]", "[1,0,0,0]")
    assert h.assignment(12.0) == "mpc.horizon=12"
    assert float(q.assignment(0.1 + 0.2).partition("=")[2]) == 0.1 + 0.2  # repr: exact
    start = scenarios.get("mpc-wind")
    check_space([q, h, c], start)  # accepted: no exception
    with pytest.raises(ParameterError, match="`param`: give at least one"):
        check_space([], start)


def test_objectives_and_constraints_read_their_direction_and_bound():
    assert parse_objective("median final_position_error").direction == "minimize"
    assert parse_objective("maximise mean realised_cost").direction == "maximize"
    assert parse_objective("median requirement:arrives").direction == "maximize"
    bound = parse_constraint("requirement:bound")
    assert (bound.comparator, bound.bound, bound.measure.statistic) == (">=", 0.0, "min")
    assert bound.measure.column == "req_bound"
    fast = parse_constraint("p90 solve_ms_max <= 5")
    assert (fast.comparator, fast.bound, fast.measure.metric) == ("<=", 5.0, "solve_ms_max")
    assert BROKEN_VIOLATION > 0 and math.isfinite(BROKEN_VIOLATION)


def test_held_out_seeds_are_disjoint_from_the_tuning_seeds():
    tuning = range(10, 30)
    default = verification_seeds(tuning, 50)
    assert set(default).isdisjoint(tuning) and len(default) == 50
    assert verification_seeds(tuning, 10, 0) == range(0, 10)  # below them: fine
    for first in (1, 10, 29, 25):
        with pytest.raises(ParameterError, match="overlap the tuning seeds 10-29"):
            verification_seeds(tuning, 10, first)


def test_a_study_whose_every_trial_broke_has_no_best_and_says_why(capsys, tmp_path):
    """Every episode of every candidate raises (a physics timestep that does not divide the
    control interval, found only when the plant is built): each trial's line names the
    error, no candidate is the best (an infinite objective is none), and the command ends
    with exit 1 and its JSON, not a traceback in the held-out check."""
    import json

    out = tmp_path / "o"
    code = cli.main(["tune", "mpc-wind", "--sim", "analytic", "--set", "steps=5", "--trials",
                     "2", "--seeds", "2", "--verify-seeds", "2", "--out", str(out), "--param",
                     "sim.timestep=choice[0.003,0.007]", "--seed", "1"])
    captured = capsys.readouterr()
    assert code == 1 and "Traceback" not in captured.err
    assert "episodes raised: ValueError: task.dt=0.1 must be an integer multiple" in captured.err
    assert "no feasible candidate" in captured.out
    data = json.loads((out / "tune.json").read_text())
    assert data["best"] == [] and data["verification"] is None


def test_a_resumed_study_with_the_same_seed_draws_new_candidates(capsys, tmp_path):
    """The same command with more --trials resumes the study: its sampler, seeded again with
    --seed, drew the first trials' values again (trial 3 was trial 0). Its seed is moved on by
    the trials the storage holds."""
    import optuna

    words = ["tune", "mpc-wind", "--sim", "analytic", "--set", "steps=5", "--seeds", "2",
             "--verify-seeds", "0", "--pruner", "none", "--seed", "0", "--out",
             str(tmp_path / "o"), "--param", "task.Q=log[0.1,30]", "--quiet"]
    assert cli.main([*words, "--trials", "2"]) == 0
    assert cli.main([*words, "--trials", "4"]) == 0
    capsys.readouterr()
    trials = optuna.load_study(study_name="tune",
                               storage=f"sqlite:///{tmp_path / 'o' / 'study.db'}").trials
    values = [t.params["task.Q"] for t in trials]
    assert len(trials) == 4 and len(set(values)) == 4, values



def test_a_free_flyer_metric_is_an_objective_of_the_free_flyer_only(capsys, tmp_path):
    """fuel and final_heading_error are columns of the free-flyer's rows: objectives there
    (error against fuel, issue 30's front), refused in one line on the point mass; and the
    point mass's own (realised_cost) refused on the free-flyer, whose rows have none."""
    assert parse_objective("median fuel").metric == "fuel"
    assert parse_objective("p90 final_heading_error").direction == "minimize"
    for scenario, metric, param in (("mpc-wind", "fuel", "task.Q=log[0.1,30]"),
                                    ("ff-wind", "realised_cost",
                                     "mpc.fuel_weight=log[0.01,100]")):
        code = cli.main(["tune", scenario, "--objective", f"median {metric}", "--param", param,
                         "--out", str(tmp_path / scenario)])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert f"{metric} is not measured on the episodes of robot" in err, err


def test_a_resumed_seed_does_not_meet_another_processes_seed():
    """Two processes share a storage with --seed 11 and 12; the first opens it after one
    trial, the second before any. Adding the trials held to the seed gave both 12 (the same
    candidates: seen as a duplicate in the two-process storage test)."""
    import optuna

    from harness.tune.study import Study, _sampler

    def first_draw(seed, offset):
        study = Study(problem=None, params=(), objectives=(), seeds=range(2), trials=1,
                      seed=seed, startup_trials=5)
        sampler = _sampler(study, offset=offset)
        trial = optuna.create_study(sampler=sampler).ask()
        return trial.suggest_float("x", 0.0, 1.0)

    assert first_draw(11, 1) != first_draw(12, 0)
    assert first_draw(11, 3) == first_draw(11, 3)  # still reproducible
