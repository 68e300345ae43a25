"""Probability checks in suites (`statistic = "probability"`) against an exact answer: the
open-loop plan on the ideal plant ends at a final position linear in the wind's normals and
isotropic, so P(final_position_error > R) = exp(-R^2 / (2 sigma^2)), sigma computed here from
the kicks' levers (as tests/test_search.py does), not by the harness. R = 28 m: P = 1.08e-4.
A threshold 10x above P must PASS, 10x below FAIL, and P itself be INCONCLUSIVE with the
budget's hint; on 1 500 episodes of cross entropy (a few seconds on the analytic plant)."""

import json
import math
import xml.etree.ElementTree as ET

import pytest

from harness.cli import main
from harness.errors import SuiteError
from harness.parallel import open_executor
from harness.validate import FAIL, INCONCLUSIVE, PASS, load_suite, validate

DT = 0.1
# Kick m (m = 0..50) lands at the end of its interval and drifts 50 - m more: the final
# position is sum_m (50 - m) dt w_m, w_m ~ N(0, 0.1 I): sigma^2 = 0.1 dt^2 sum_{m=0..50} m^2.
SIGMA = math.sqrt(0.1 * DT**2 * sum(m * m for m in range(51)))
R = 28.0
EXACT = math.exp(-R**2 / (2 * SIGMA**2))
BUDGET = 1500
# Cross entropy's least budget on lqr-wind (4 gradients of 102 episodes within 30 %): a check
# that needs only cover P (no verdict straddling) runs on it.
LEAST = 1360

HEAD = """
[defaults]
scenario = "lqr-wind"      # the open loop in the seed's wind, as a fixed reference
controller = "open-loop"
sim = "analytic"
"""


def check(name, threshold, fails=f"final_position_error > {R:g}", extra="", budget=BUDGET):
    return f"""
[[check]]
name = "{name}"
statistic = "probability"
fails = "{fails}"
threshold = {threshold!r}
budget = {budget}
{extra}
"""


SUITE = (HEAD + check("ten times above P", 10 * EXACT) + check("ten times below P", EXACT / 10)
         + check("at P", EXACT) + """
[[check]]
name = "the plan reaches the goal without wind"
scenario = "lqr-nominal"
metric = "final_position_error"
statistic = "max"
comparator = "<="
threshold = 1e-6
seeds = 1
""")


def test_the_exact_probability():
    assert SIGMA == pytest.approx(6.5517, abs=1e-4)
    assert EXACT == pytest.approx(1.08e-4, rel=0.01)


@pytest.fixture(scope="module")
def executor():
    with open_executor(workers=2) as pool:
        yield pool


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """The command on the suite (sequential mode): exit code, stdout, the JSON and JUnit."""
    root = tmp_path_factory.mktemp("probability")
    (root / "suite.toml").write_text(SUITE)
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["validate", str(root / "suite.toml"), "--workers", "2",
                     "--json", str(root / "report.json"), "--junit", str(root / "report.xml")])
    return (code, out.getvalue(), json.loads((root / "report.json").read_text()),
            ET.parse(root / "report.xml").getroot())


def test_the_verdicts_against_the_exact_probability(cli_run):
    code, text, report, _ = cli_run
    checks = {c["name"]: c for c in report["checks"]}
    assert code == 1  # a FAIL is a finding
    assert [c["verdict"] for c in report["checks"]] == [PASS, FAIL, INCONCLUSIVE, PASS]
    for name in ("ten times above P", "ten times below P", "at P"):
        low, high = checks[name]["ci"]
        assert low <= EXACT <= high  # the one estimate all three share covers the truth
        assert checks[name]["estimate"]["reached"]
        assert checks[name]["value"] == pytest.approx(EXACT, rel=0.3)
        assert checks[name]["n"] <= BUDGET
    # One estimate (same configuration, fails, budget, method) serves the three checks.
    assert report["episodes"] == checks["at P"]["n"] + 1
    at = checks["at P"]
    assert "straddles the threshold" in at["reason"] and "larger budget" in at["reason"]
    assert at["estimate"]["budget_hint"] > BUDGET
    assert "lower end is" in checks["ten times below P"]["reason"]
    assert "P 0.000" in text and "budget" in text


def test_the_margins_are_signed_as_the_verdicts_and_log_normalised(cli_run):
    _, _, report, _ = cli_run
    checks = {c["name"]: c for c in report["checks"]}
    for name, threshold in (("ten times above P", 10 * EXACT), ("ten times below P", EXACT / 10),
                            ("at P", EXACT)):
        high = checks[name]["ci"][1]
        assert checks[name]["margin"] == pytest.approx(threshold - high)
        assert checks[name]["normalised_margin"] == pytest.approx(math.log(threshold / high))
    assert checks["ten times above P"]["normalised_margin"] > 0
    assert checks["ten times below P"]["normalised_margin"] < 0
    assert checks["at P"]["normalised_margin"] < 0  # not shown to hold
    assert report["least_margin"] == min(c["normalised_margin"] for c in report["checks"])


def test_junit_says_fail_as_a_failure_and_inconclusive_as_skipped(cli_run):
    _, _, report, root = cli_run
    cases = {case.get("name"): case for case in root.iter("testcase")}
    failure = cases["ten times below P"].find("failure")
    assert failure is not None
    assert failure.get("message") == next(c["reason"] for c in report["checks"]
                                          if c["name"] == "ten times below P")
    assert cases["at P"].find("skipped") is not None
    assert cases["ten times above P"].find("failure") is None
    assert cases["ten times above P"].find("skipped") is None
    assert root.get("failures") == "1" and root.get("skipped") == "1"


def test_the_python_api_and_fixed_mode_judge_the_same(tmp_path, executor):
    """validate() with fixed=True: the same estimate (seeded by first_seed), the same
    verdicts; the suite's other checks run their campaign as before."""
    path = tmp_path / "suite.toml"
    path.write_text(SUITE)
    report = validate(load_suite(path), executor=executor, fixed=True)
    assert [v.status for v in report.verdicts] == [PASS, FAIL, INCONCLUSIVE, PASS]
    assert report.fixed and report.verdicts[0].stopped == "budget"
    low, high = report.verdicts[0].ci
    assert low <= EXACT <= high
    # A tuner's objective counts it as an interval check: its log margin among the others'.
    from harness.tune.suite import least_interval_margin

    assert least_interval_margin(report) == pytest.approx(math.log(EXACT / 10 / report.verdicts[
        1].ci[1]))
    # The HTML report shows it (no figure of seeds: it judged estimate's points).
    from harness.html_report import write_validate_report

    page = write_validate_report(tmp_path / "html", report).read_text()
    assert "ten times below P" in page and f"P {report.verdicts[0].value:.3g}" in page


def test_a_requirement_failure_is_the_same_event(tmp_path, executor):
    """`fails = "requirement:NAME"`: robustness < 0. Within R of the goal at the episode's
    last sample (5.1 s) fails exactly when the final error exceeds R: the same exact P."""
    path = tmp_path / "suite.toml"
    path.write_text(HEAD + f"""
[[requirement]]
name = "near_end"
formula = "always[5.1,5.1] (dist <= {R:g})"
""" + check("ends near", 10 * EXACT, fails="requirement:near_end",
                                             budget=LEAST))
    (verdict,) = validate(load_suite(path), executor=executor).verdicts
    assert verdict.status == PASS
    assert verdict.ci[0] <= EXACT <= verdict.ci[1]
    assert verdict.check.metric == "requirement:near_end"


@pytest.mark.parametrize(("table", "named"), [
    (check("c", 1e-3, extra='method = "is"'), "field 'method': 'is' is not one of ce, subset, mc"),
    (check("c", 1.5), "field 'threshold': a probability check's threshold is a probability "
                      "strictly between 0 and 1"),
    (check("c", 0.0), "strictly between 0 and 1"),
    (check("c", 1.0), "strictly between 0 and 1"),
    (check("c", 1e-3, fails="final_position_error >> 3"), "field 'fails':"),
    (check("c", 1e-3, fails="final_position_error"), 'expected "METRIC OP VALUE"'),
    (check("c", 1e-3, fails="nothing > 3"), "unknown metric 'nothing'"),
    (check("c", 1e-3, fails="final_position_error > big"), "is not a finite number"),
    (check("c", 1e-3, fails="requirement:nowhere"), "field 'fails': unknown requirement"),
    (check("c", 1e-3, extra='comparator = "<="'), "field 'comparator': a probability check is "
                                                  "judged on estimate's 95 % interval"),
    (check("c", 1e-3, extra="radius = 3"), "it takes name, scenario, statistic, fails"),
    (check("c", 1e-3, extra="seeds = 30"), "field 'seeds'"),
    (check("c", 1e-3, extra='metric = "final_position_error"'), "field 'metric'"),
    (check("c", 1e-3, extra="max_seeds = 30"), "field 'max_seeds'"),
    (check("c", 1e-3).replace(f"budget = {BUDGET}", "budget = 100"),
     "field 'budget': 100 is too small for a trustworthy interval by method 'ce'"),
    (check("c", 1e-3).replace(f"budget = {BUDGET}", "budget = 0"),
     "field 'budget': expected an integer >= 1"),
    (check("c", 1e-3, fails="max_control_norm > 1", extra='scenario = "ff-wind"\nsim = "mujoco"'),
     "max_control_norm is the point mass's, and a run of robot freeflyer does not report it"),
    ("""
[[check]]
name = "c"
statistic = "median"
metric = "final_position_error"
comparator = "<="
threshold = 2
seeds = 10
fails = "final_position_error > 3"
""", "field 'fails': only statistic \"probability\" takes fails, budget, method"),
])
def test_bad_input_is_one_line_naming_the_check(table, named, tmp_path):
    path = tmp_path / "suite.toml"
    path.write_text(HEAD + table)
    with pytest.raises(SuiteError) as raised:
        load_suite(path)
    message = str(raised.value)
    assert "\n" not in message
    assert "check 'c'" in message and named in message


def test_defaults_apply_where_the_statistic_uses_them(tmp_path):
    """[defaults] seeds and comparator (for the quantile checks) are not a probability
    check's; [defaults] budget and method are not a quantile check's."""
    path = tmp_path / "suite.toml"
    path.write_text(HEAD.replace("[defaults]", '[defaults]\nseeds = 10\ncomparator = "<="\n'
                                 f'budget = {BUDGET}\nmethod = "subset"')
                    + check("p", 1e-3) + """
[[check]]
name = "m"
statistic = "median"
metric = "final_position_error"
threshold = 20
""")
    p, m = load_suite(path).checks
    assert (p.statistic, p.comparator, p.budget, p.method) == ("probability", "<", BUDGET, "subset")
    assert (m.seeds, m.comparator, m.budget, m.method) == (10, "<=", None, None)


def test_the_command_says_a_bad_probability_check_in_one_line(tmp_path, capsys):
    path = tmp_path / "suite.toml"
    path.write_text(HEAD + check("c", 1e-3, extra='method = "is"'))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "check 'c'" in err and "ce, subset, mc" in err


def test_a_suite_of_probability_checks_only_runs_no_campaign(tmp_path, executor):
    """Plain Monte Carlo on 150 episodes: at P = 1.08e-4 most likely no failure, so P is
    Wilson's upper end at most (z^2 / (n + z^2) = 0.025 for none, 0.037 for one), below 0.05;
    the HTML report still writes."""
    path = tmp_path / "suite.toml"
    path.write_text(HEAD + check("mc", 0.05, extra='method = "mc"').replace(
        f"budget = {BUDGET}", "budget = 150"))
    report = validate(load_suite(path), executor=executor)
    (verdict,) = report.verdicts
    assert verdict.status == PASS and report.episodes == 150 == verdict.n
    assert verdict.ci[1] < 0.05 and "plain Monte Carlo" in verdict.estimate["method"]
    from harness.html_report import write_validate_report

    assert write_validate_report(tmp_path / "html", report).exists()
