"""The pytest plugin (harness.pytest_plugin, entry point pytest11): the documented example
(docs/examples/) run by pytester on the shipped MPC passes; a controller that idles fails, with
the verdict table and the replay commands in the failure message."""

import shutil
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples"


@pytest.fixture
def example(pytester):
    for name in ("test_controller.py", "idle_controller.py", "quick_suite.toml"):
        shutil.copy(EXAMPLES / name, pytester.path / name)
    pytester.syspathinsert()  # idle_controller importable, as a user's package would be
    return pytester


def test_the_plugin_is_registered_by_the_entry_point(pytester):
    pytester.makepyfile("def test_it(harness_validate):\n    assert callable(harness_validate)\n")
    result = pytester.runpytest("-p", "no:cacheprovider")  # in-process: no pool, no pickling
    result.assert_outcomes(passed=1)


# Episodes run in worker processes: the inner pytest runs in a subprocess of its own (in-process,
# pytester's restored sys.modules would hand the pool re-imported, unpicklable functions). One
# inner session runs both files, as a user's suite would: each subprocess costs its imports and
# a fork server (~5 s of CPU), the episodes a fraction of a second.
def test_the_example_passes_on_the_shipped_mpc_and_an_idle_controller_fails_with_its_table(
        example):
    example.makepyfile(test_idle="""
        def test_idle(harness_validate):
            harness_validate("idle_controller:make_idle", suite="quick_suite.toml",
                             fixed=True, workers=1)
        """)
    result = example.runpytest_subprocess("test_controller.py", "test_idle.py", "-rA",
                                          "-p", "no:cacheprovider")
    result.assert_outcomes(passed=1, failed=1)
    out = result.stdout.str()
    # Which passed: the documented example (-rA lists each outcome by name).
    assert "PASSED test_controller.py::test_the_shipped_mpc_holds_on" in out
    assert "FAILED test_idle.py::test_idle" in out
    table = [
        "idle_controller:make_idle on suite quick_suite: 1 check(s) FAIL: "
        "'the controller holds on in the wind'",
        "check                                       statistic [95 % CI]       threshold  "
        "seeds  verdict",
        "------------------------------------------  ------------------------  ---------  "
        "-----  -------",
        "the controller holds on in the wind         median 13.1 [3.43, 23.6]  <= 2.5     "
        "5      FAIL",
        "the norm bound holds at every physics step  worst 0                   <= 0       "
        "5      PASS",
        "FAIL: the controller holds on in the wind: median 13.15 (95 % CI [3.43, 23.64]) "
        "against <= 2.5 over 5 seeds",
        "    seed 4 (final_position_error 23.64): python -m harness run mpc-wind --seed 4 "
        "--sim analytic --controller idle_controller:make_idle --set steps=51",
        "    seed 0 (final_position_error 19.76): python -m harness run mpc-wind --seed 0 ",
        "    seed 1 (final_position_error 13.15): python -m harness run mpc-wind --seed 1 ",
        "idle_controller:make_idle: 1 passed, 1 failed, 0 inconclusive (5 episodes run, ",
    ]
    lines = out.splitlines()
    start = lines.index(table[0])
    for offset, want in enumerate(table):
        assert lines[start + offset].startswith(want), (offset, lines[start + offset])
    # Once in the failure report: not chained to the plugin's own exception. (The short summary
    # repeats the message's first line, or all of it where pytest sees CI set and does not
    # truncate: only the FAILURES section is counted.)
    failures = out[out.index("= FAILURES ="):out.index("short test summary info")]
    assert failures.count(table[0]) == 1
    assert "Traceback" not in out and "pytest_plugin.py" not in out


def test_inconclusive_fails_only_under_strict(monkeypatch):
    """An INCONCLUSIVE check passes the test by default, as validate's exit code 0 does, and
    fails it with strict=True (on a canned report: the verdicts are validate's own tests')."""
    from types import SimpleNamespace

    import harness.validate
    from harness.pytest_plugin import ValidationFailed, validate_controller
    from harness.validate import INCONCLUSIVE, PASS

    verdicts = (SimpleNamespace(status=PASS, check=SimpleNamespace(name="a")),
                SimpleNamespace(status=INCONCLUSIVE, check=SimpleNamespace(name="b")))
    report = SimpleNamespace(verdicts=verdicts, controller="mpc")
    monkeypatch.setattr(harness.validate, "validate", lambda suite, **options: report)
    monkeypatch.setattr(harness.validate, "table_text", lambda report: "THE TABLE")
    assert validate_controller("mpc") is report
    with pytest.raises(ValidationFailed, match="1 check\\(s\\) FAIL/INCONCLUSIVE: 'b'\nTHE TABLE"):
        validate_controller("mpc", strict=True)
