"""A factory whose product is no controller (no reset or act) is refused before any episode,
in one line naming the spec, the factory, what it returned and what a controller needs: the
same check (harness.experiment's) for run, campaign, falsify, validate (CLI and API) and tune."""

import pytest
from test_validate_inputs import CHECK as SUITE  # one analytic check

from harness.campaign import schedule
from harness.cli import main
from harness.errors import ControllerError
from harness.validate import load_suite, validate

SAID = ("controller 'user_controllers:make_nothing': make_nothing() returned object, which has "
        "no reset(task) and no act(t, x)")


@pytest.fixture(autouse=True)
def no_episode(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(schedule, "run_chunk", lambda *a: pytest.fail("an episode ran"))
    (tmp_path / "s.toml").write_text(SUITE)


@pytest.mark.parametrize("argv", [
    ["validate", "s.toml", "--workers", "1"],
    ["validate", "s.toml", "--workers", "1", "--fixed"],
    ["run", "lqr-wind", "--sim", "analytic", "--no-record"],
    ["campaign", "lqr-wind", "--sim", "analytic", "--seeds", "2", "--workers", "1",
     "--no-record"],
    ["falsify", "lqr-wind", "--sim", "analytic", "--fails", "final_position_error > 3",
     "--workers", "1"],
    ["tune", "lqr-wind", "--sim", "analytic", "--param", "task.R=log[0.1,1]", "--trials", "1",
     "--seeds", "1", "--verify-seeds", "0", "--workers", "1"],
])
def test_a_factory_returning_no_controller_is_refused_before_any_episode(argv, capsys):
    code = main([*argv, "--controller", "user_controllers:make_nothing"])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and SAID in err, err
    assert "a controller needs" in err


def test_the_validate_api_refuses_a_factory_returning_no_controller(tmp_path):
    def make():
        return 42

    with pytest.raises(ControllerError, match=r"make\(\) returned int, which has no "
                                              r"reset\(task\) and no act\(t, x\)"):
        validate(load_suite(tmp_path / "s.toml"), controller=make, fixed=True)
