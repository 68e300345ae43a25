"""Ctrl-C during `validate --out DIR` says what is true: the finished rounds' rows are kept in
DIR and the same command resumes from them; no report was written."""

import pytest
from test_validate_inputs import CHECK as VALIDATE_CHECK

from harness.cli import main
from harness.validate import rounds
from harness.validate import run as validate_run

# test_validate_inputs' one analytic check, on the open loop.
CHECK = VALIDATE_CHECK.replace('sim = "analytic"', 'sim = "analytic"\ncontroller = "open-loop"')


@pytest.fixture(autouse=True)
def in_a_scratch_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(CHECK)


def interrupt_after(monkeypatch, module, calls: int):
    """`module.run_campaigns` runs `calls` times, then Ctrl-C (after the last one's rows)."""
    original, done = module.run_campaigns, []

    def run_then_ctrl_c(*args, **kwargs):
        if len(done) == calls:
            raise KeyboardInterrupt
        done.append(original(*args, **kwargs))
        if module is validate_run:
            raise KeyboardInterrupt
        return done[-1]

    monkeypatch.setattr(module, "run_campaigns", run_then_ctrl_c)


@pytest.mark.parametrize("fixed, module, what", [
    (False, rounds, "the finished rounds"),
    (True, validate_run, "the finished episodes"),
])
def test_ctrl_c_says_the_finished_rounds_are_kept_in_out(fixed, module, what, capsys,
                                                          monkeypatch, tmp_path):
    interrupt_after(monkeypatch, module, 1)
    argv = ["validate", "s.toml", "--workers", "1", "--quiet", "--out", "kept", "--json",
            "r.json", *(["--fixed"] if fixed else [])]
    assert main(argv) == 130
    err = capsys.readouterr().err
    assert err.splitlines()[-1] == (f"python -m harness: interrupted; {what} are kept in kept "
                                    f"(run the same command to resume); no report was "
                                    f"written"), err
    assert list((tmp_path / "kept").glob("*/results.parquet/part-*"))
    assert not (tmp_path / "r.json").exists()


def test_ctrl_c_before_any_round_finished_says_nothing_is_kept(capsys, monkeypatch):
    interrupt_after(monkeypatch, rounds, 0)
    assert main(["validate", "s.toml", "--workers", "1", "--quiet", "--out", "kept"]) == 130
    err = capsys.readouterr().err
    assert err.splitlines()[-1] == ("python -m harness: interrupted before any round finished; "
                                    "no report was written"), err
