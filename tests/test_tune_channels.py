"""A weight tuned by channel (`task.Q[px,py]=log[...]`): the parameters on one matrix make one
`--set` assignment of it, the entries no parameter names keep the starting matrix's (after
`--set`), each way of naming channels wrongly is one line and exit 2 before any episode, and a
study's best replays with `run --set`."""

import json
import shlex

import numpy as np
import pytest

from harness import cli, scenarios
from harness.experiment import prepare, run_seed
from harness.metrics import report
from harness.tune import check_space, parse_param
from harness.tune.channels import combine

# No test here reads the study's PNGs (tests/conftest.py's no_tune_figures).
pytestmark = pytest.mark.usefixtures("no_tune_figures")


BASE = ["tune", "mpc-wind", "--sim", "analytic", "--verify-seeds", "0", "--trials", "1",
        "--seeds", "2"]


def matrix_of(assignment: str, key: str) -> np.ndarray:
    name, _, text = assignment.partition("=")
    assert name == key
    return np.array(json.loads(text))


def test_params_on_one_matrix_make_one_assignment_of_it():
    texts = ["task.Q[px,py]=log[0.01,100]", "mpc.horizon=int[5,30]",
             "task.Q[vx,vy]=log[0.01,100]", "task.R[uy]=log[0.001,10]"]
    params = check_space([parse_param(t) for t in texts], scenarios.get("mpc-wind"))
    assert [p.name for p in params] == ["task.Q[px,py]", "mpc.horizon", "task.Q[vx,vy]",
                                        "task.R[uy]"]
    values = {"task.Q[px,py]": 0.25, "mpc.horizon": 17, "task.Q[vx,vy]": 4.5,
              "task.R[uy]": 0.125}
    q, horizon, r = combine(params, values)
    # Written out by hand: the point mass's state is (px, py, vx, vy), its control (ux, uy);
    # mpc-wind's R is I, so ux keeps 1.
    assert matrix_of(q, "task.Q").tolist() == [[0.25, 0, 0, 0], [0, 0.25, 0, 0],
                                               [0, 0, 4.5, 0], [0, 0, 0, 4.5]]
    assert horizon == "mpc.horizon=17"
    assert matrix_of(r, "task.R").tolist() == [[1, 0], [0, 0.125]]
    # The assignment is what `run --set` takes, and the sampled float replays exactly.
    tuned = scenarios.with_overrides(scenarios.get("mpc-wind"), [q, r])
    assert np.asarray(tuned.task.Q)[2, 2] == 4.5 and np.asarray(tuned.task.R)[1, 1] == 0.125
    exact = combine(params[:1], {"task.Q[px,py]": 0.1 + 0.2})[0]
    assert matrix_of(exact, "task.Q")[0, 0] == 0.1 + 0.2


def test_unnamed_entries_keep_the_start_after_set():
    start = ["task.Q=[[1,0,0,0],[0,2,0,0],[0,0,3,0],[0,0,0,4]]"]
    scenario = scenarios.with_overrides(scenarios.get("mpc-wind"), start)
    params = check_space([parse_param("task.Q[vy]=float[0,9]")], scenario, overrides=start)
    assert matrix_of(combine(params, {"task.Q[vy]": 7.0})[0], "task.Q").tolist() == [
        [1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 3, 0], [0, 0, 0, 7]]


@pytest.mark.parametrize("extra, words", [
    (["--param", "task.Q[pz]=log[1,2]"], ["robot point-mass has no state 'pz'",
                                          "its states: px, py, vx, vy"]),
    (["--param", "task.R[px]=log[1,2]"], ["no control 'px'", "its controls: ux, uy"]),
    (["--param", "task.Q[px]=log[1,2]", "--param", "task.Q[px,py]=log[1,2]"],
     ["task.Q channel 'px' named by 'task.Q[px]=log[1,2]' and 'task.Q[px,py]=log[1,2]'"]),
    (["--param", "task.Q[px,px]=log[1,2]"], ["channel 'px' named twice in [px,px]"]),
    # A range's own error is said of the text as given, selector and all.
    (["--param", "task.Q[px,py]=log[0,1]"], ["'task.Q[px,py]=log[0,1]': log[LOW,HIGH] needs"]),
    (["--param", "task.Q[px,]=log[1,2]"], ["empty channel name", "KEY[NAME,NAME,...]"]),
    (["--param", "mpc.horizon[px]=int[5,30]"],
     ["channels select diagonal entries of task.Q, task.Q_terminal, task.R, not of "
      "mpc.horizon"]),
    (["--param", "task.Q=log[1,2]", "--param", "task.Q[px]=log[1,2]"],
     ["task.Q given both whole and by channels"]),
    (["--param", "task.Q[px]=log[1,2]", "--param", "task.Q=log[1,2]"],
     ["task.Q given both whole and by channels"]),
    (["--param", "task.Q[px]=log[1,2]", "--set",
      "task.Q=[[1,0.5,0,0],[0.5,1,0,0],[0,0,1,0],[0,0,0,1]]"],
     ["the starting task.Q is not diagonal", "tune it whole"]),
    (["--param", "task.Q[px]=choice[1,2]"], ["a diagonal entry is a number"]),
    (["--param", "task.R[ux]=float[0,2]"], ["refuses task.R=[[0.0,0.0],[0.0,1.0]]",
                                            "positive definite"]),
])
def test_channels_named_wrongly_are_one_line_and_exit_2(extra, words, capsys, tmp_path):
    assert cli.main([*BASE, "--out", str(tmp_path / "out"), *extra]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("python -m harness: error: "), err
    for word in words:
        assert word in err, (word, err)
    assert not (tmp_path / "out" / "study.db").exists()


def test_a_study_by_channels_replays_with_run_set(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["tune", "mpc-wind", "--sim", "analytic", "--param", "task.Q[px,py]=log[0.3,30]",
            "--param", "task.Q[vx,vy]=log[0.01,10]", "--param", "mpc.horizon=int[5,15]",
            "--trials", "3", "--seeds", "2", "--verify-seeds", "3", "--workers", "2",
            "--out", str(out), "--seed", "3", "--quiet", "--pruner", "none"]
    assert cli.main(argv) == 0
    data = json.loads((out / "tune.json").read_text())
    best = data["best"][0]
    trial = next(t for t in data["trials"] if t["number"] == best["number"])
    assert set(trial["params"]) == {"task.Q[px,py]", "task.Q[vx,vy]", "mpc.horizon"}
    p, v = trial["params"]["task.Q[px,py]"], trial["params"]["task.Q[vx,vy]"]
    assert best["assignments"][0] == (f"task.Q=[[{p!r},0.0,0.0,0.0],[0.0,{p!r},0.0,0.0],"
                                      f"[0.0,0.0,{v!r},0.0],[0.0,0.0,0.0,{v!r}]]")
    # The `use it:` line's --set values are the assignments, and flying them episode by
    # episode as `run` does gives the trial's objective (the median of the 2 tuning seeds).
    words = shlex.split(data["run"])
    sets = [words[i + 1] for i, w in enumerate(words) if w == "--set"]
    assert sets == best["assignments"]
    scenario = scenarios.with_overrides(scenarios.get("mpc-wind"), [*sets, "sim.plant=analytic"])
    setup = prepare(scenario)
    errors = [report(run_seed(setup, s), config=False)["final_position_error"] for s in (0, 1)]
    assert best["values"][0] == pytest.approx(np.median(errors), rel=1e-12)
    # The same command resumes (nothing runs, the same best); another grouping is refused.
    assert cli.main(argv) == 0
    assert json.loads((out / "tune.json").read_text())["best"] == data["best"]
    regrouped = [w.replace("task.Q[vx,vy]", "task.Q[vx]") for w in argv]
    assert cli.main(regrouped) == 2
    assert "was made for other params" in capsys.readouterr().err


def test_a_suite_refuses_channels_whose_matrix_starts_apart_in_two_checks(tmp_path):
    from harness.errors import ParameterError
    from harness.tune.suite import SuiteProblem
    from harness.validate import load_suite

    check = ('[[check]]\nname = "{name}"\nscenario = "mpc-wind"\nmetric = '
             '"final_position_error"\nstatistic = "median"\ncomparator = "<="\nthreshold = 2\n'
             'seeds = 2\n{extra}\n')
    path = tmp_path / "two.toml"
    path.write_text(check.format(name="as shipped", extra="")
                    + check.format(name="lighter Q", extra='overrides = ["task.Q=1"]'))
    problem = SuiteProblem(load_suite(path))
    with pytest.raises(ParameterError, match="starts as .* in check 'lighter Q' but .* in "
                                             "'as shipped'"):
        problem.check([parse_param("task.Q[px]=log[1,2]")])
    # The same matrix in both (the fixed --set gives it): accepted, bound to it.
    fixed = SuiteProblem(load_suite(path), overrides=("task.Q=2",))
    (param,) = fixed.check([parse_param("task.Q[px]=log[1,2]")])
    assert param.start == tuple(tuple(2.0 * (i == j) for j in range(4)) for i in range(4))
