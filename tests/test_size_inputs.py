"""Sizes, budgets and names as a hostile user gives them (issue 32): each is bad input, one
line and exit 2, before anything is sized by it or any episode runs."""

import pytest

from harness.campaign import MAX_EPISODES
from harness.cli import main
from harness.commands.arguments import parser
from harness.commands.search import LEAST_GUIDED
from harness.errors import SuiteError
from harness.scenarios import get, with_overrides
from harness.validate.suite import load_suite


@pytest.fixture(autouse=True)
def in_a_scratch_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def least_budget(scenario):
    from harness.search.falsify import least_budget as least

    return least(scenario)


def _one_line(capsys, argv, *words):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err
    return err


@pytest.mark.parametrize("flag", ["--max-seeds", "--seeds", "--round"])
@pytest.mark.parametrize("value", [MAX_EPISODES + 1, 99_999_999_999, 10**18])
def test_validate_refuses_a_count_over_the_campaign_limit(capsys, flag, value):
    _one_line(capsys, ["validate", flag, str(value)], flag, str(MAX_EPISODES))


SUITE = '''
[[check]]
name = "x"
scenario = "lqr-wind"
controller = "open-loop"
metric = "final_position_error"
statistic = "median"
comparator = "<="
threshold = 1.0
seeds = {seeds}
{extra}
'''


@pytest.mark.parametrize("max_seeds", [MAX_EPISODES + 1, 99_999_999_999])
def test_a_suites_max_seeds_over_the_limit_is_refused(tmp_path, max_seeds):
    path = tmp_path / "s.toml"
    path.write_text(SUITE.format(seeds=3, extra=f"max_seeds = {max_seeds}"))
    with pytest.raises(SuiteError, match=f"field 'max_seeds': {max_seeds} is over the limit"):
        load_suite(path)


@pytest.mark.parametrize("seeds", [MAX_EPISODES // 4 + 1, MAX_EPISODES])
def test_the_default_ceiling_stays_within_the_limit(tmp_path, seeds):
    path = tmp_path / "s.toml"
    path.write_text(SUITE.format(seeds=seeds, extra=""))
    (check,) = load_suite(path).checks
    assert seeds <= check.ceiling <= MAX_EPISODES


@pytest.mark.parametrize("scenario, overrides", [
    ("lqr-wind", ["steps=5"]), ("mpc-wind", []), ("lqr-wind", ["steps=20"]),
])
def test_falsify_refuses_a_budget_below_one_search_iteration(capsys, scenario, overrides):
    sets = [word for o in overrides for word in ("--set", o)]
    least = least_budget(with_overrides(get(scenario), ["sim.plant=analytic", *overrides]))
    for budget in (1, 2, least - 1):
        _one_line(capsys, ["falsify", scenario, "--sim", "analytic", *sets, "--fails",
                           "final_position_error > 3", "--budget", str(budget), "--workers",
                           "1", "--no-record", "--gradient", "fd"], f"--budget {budget}",
                  f"--budget {least}")


def test_falsify_refuses_a_budget_below_one_model_guided_iteration(capsys):
    for budget in (1, LEAST_GUIDED - 1):
        _one_line(capsys, ["falsify", "mpc-wind", "--sim", "analytic", "--fails",
                           "final_position_error > 3", "--budget", str(budget), "--workers",
                           "1", "--no-record"], f"--budget {budget}", "model-guided",
                  f"--budget {LEAST_GUIDED}")


def test_falsify_at_the_least_budget_searches(capsys):
    least = least_budget(with_overrides(get("lqr-wind"), ["sim.plant=analytic", "steps=5"]))
    assert main(["falsify", "lqr-wind", "--sim", "analytic", "--set", "steps=5", "--fails",
                 "final_position_error > 100", "--budget", str(least), "--workers", "1",
                 "--no-record", "--quiet", "--gradient", "fd"]) in (0, 1)
    assert f"{least} episodes (1 gradient iteration)" in capsys.readouterr().out


@pytest.mark.parametrize("spec", [":", "a:", ":b", ".:x", "os:", "a b:c", "x.:y", "1a:b",
                                  "a:b:c"])
@pytest.mark.parametrize("command", ["run", "validate"])
def test_a_controller_that_is_no_import_path_is_bad_input(capsys, spec, command):
    argv = (["run", "lqr-wind", "--sim", "analytic", "--no-record"] if command == "run"
            else ["validate"])
    _one_line(capsys, [*argv, "--controller", spec], repr(spec), "MODULE:FACTORY")


@pytest.mark.parametrize("command", [
    ["estimate", "lqr-wind", "--fails", "final_position_error > 3"],
    ["falsify", "lqr-wind", "--fails", "final_position_error > 3"],
    ["validate"], ["campaign", "lqr-wind", "--seeds", "2"],
])
def test_every_command_takes_workers_with_dask_local_as_campaign_does(command):
    args = parser().parse_args([*command, "--dask", "local", "--workers", "2"])
    assert (args.dask, args.workers) == ("local", 2)


@pytest.mark.parametrize("command", [
    ["estimate", "lqr-wind", "--sim", "analytic", "--fails", "final_position_error > 3",
     "--method", "mc", "--budget", "50", "--out", "e"],
    ["falsify", "lqr-wind", "--sim", "analytic", "--fails", "final_position_error > 3",
     "--out", "e"],
    ["validate", "--fixed", "--seeds", "2"],
])
def test_workers_with_a_schedulers_address_is_refused_as_campaign_does(capsys, tmp_path,
                                                                       command):
    _one_line(capsys, [*command, "--dask", "tcp://127.0.0.1:1", "--workers", "2"],
              "--workers 2", "leave --workers out")
    assert not (tmp_path / "e").exists()
