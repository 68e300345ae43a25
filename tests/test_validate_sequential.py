"""Sequential validate (issue 22) and requirement checks in suites (issue 17): real campaigns on
the analytic plant, each stopping point or verdict held to an independent computation (scipy's
beta-binomial and binomial pmfs for the quantile confidence sequence, numpy on the episode's
physics states for a requirement's robustness, the fixed-n judge applied to rows run
separately)."""

import json
import math
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pytest
from scipy import stats as scipy_stats

from harness import scenarios
from harness.campaign import read_rows, run_campaign
from harness.cli import main
from harness.experiment import run_scenario
from harness.scenarios import configurations
from harness.validate import FAIL, INCONCLUSIVE, PASS, judge, load_suite
from harness.validate.stopping import seeds_hint

ALPHA = 0.05
PRIOR_WEIGHT = 5.0  # harness.sequential's Beta(5 p, 5 (1 - p)) mixture, for the oracle below


@pytest.fixture(autouse=True)
def in_a_scratch_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def median_cs_decision(values, looks, comparator, threshold):
    """The first look at which the median's confidence sequence (Howard & Ramdas 2022, the
    Beta(2.5, 2.5) mixture of binomial likelihood ratios at p = 1/2) read at `looks` is wholly
    on one side of the threshold: (look, "PASS" | "FAIL"), or None. From scipy's pmfs, not
    harness.sequential's closed form."""
    a = b = PRIOR_WEIGHT / 2
    low, high = -math.inf, math.inf
    for n in looks:
        s = np.arange(n + 1)
        ratio = scipy_stats.betabinom.pmf(s, n, a, b) / scipy_stats.binom.pmf(s, n, 0.5)
        accepted = s[ratio < 1 / ALPHA]
        ordered = np.sort(values[:n])
        lo = ordered[accepted.min() - 1] if accepted.min() >= 1 else -math.inf
        hi = ordered[accepted.max()] if accepted.max() + 1 <= n else math.inf
        low, high = max(low, lo), min(high, hi)
        good = [(x <= threshold) if comparator == "<=" else (x >= threshold)
                for x in (low, high)]
        if all(good):
            return n, PASS
        if not any(good):
            return n, FAIL
    return None


def mpc_wind_errors(seeds, controller="mpc"):
    (config,) = configurations(["mpc-wind"], sim="analytic", controller=controller)
    rows = run_campaign([config], range(seeds), workers=2).rows.sort_by("seed")
    return np.asarray(rows.column("final_position_error").to_pylist())


MEDIAN_SUITE = '''
[defaults]
sim = "analytic"

[[check]]
name = "the MPC holds on"
scenario = "mpc-wind"
metric = "final_position_error"
statistic = "median"
comparator = "<="
threshold = {threshold}
seeds = {seeds}
'''


def validate_json(tmp_path, text, *flags):
    path = tmp_path / "suite.toml"
    path.write_text(text)
    code = main(["validate", str(path), "--quiet", "--workers", "2", "--json", "v.json",
                 *flags])
    return code, json.loads(Path("v.json").read_text())


def test_rounds_stop_as_soon_as_the_sequence_decides(tmp_path):
    """The analytic MPC's median error (~1 m) against <= 2 with 60 seeds: the campaign stops at
    the first round end (10, 20, ...) where the oracle's CS clears 2, and no episode more is on
    disk than it ran."""
    values = mpc_wind_errors(60)
    expected = median_cs_decision(values, range(10, 61, 10), "<=", 2.0)
    assert expected is not None and expected[0] < 60
    code, data = validate_json(tmp_path, MEDIAN_SUITE.format(threshold=2.0, seeds=60),
                               "--out", "kept")
    (verdict,) = data["checks"]
    assert code == 0 and data["mode"] == "sequential"
    assert (verdict["episodes"], verdict["verdict"]) == expected
    assert verdict["stopped"] == "decided" and verdict["interval"] == "CS"
    assert data["episodes"] == expected[0] and data["fixed_episodes"] == 60
    rows = pa_rows(tmp_path / "kept")
    assert rows.num_rows == expected[0]
    assert sorted(rows.column("seed").to_pylist()) == list(range(expected[0]))
    # The CS at the stop contains the sample median (its ranks straddle n / 2).
    assert verdict["ci"][0] <= np.median(values[:expected[0]]) <= verdict["ci"][1] <= 2.0
    # Run again on the same --out: every episode is on disk, none runs.
    code, again = validate_json(tmp_path, MEDIAN_SUITE.format(threshold=2.0, seeds=60),
                                "--out", "kept")
    assert again["episodes"] == 0 and again["checks"][0]["verdict"] == PASS


def pa_rows(root):
    import pyarrow as pa

    tables = [read_rows(d) for d in sorted(root.iterdir()) if d.is_dir()]
    return pa.concat_tables([t for t in tables if t is not None], promote_options="permissive")


def test_a_check_at_its_threshold_ends_inconclusive_at_its_ceiling(tmp_path):
    """The threshold set to the median of the very seeds judged: the CS always holds the
    sample median, so it can never be wholly on one side; it stops at max_seeds = 20 exactly,
    INCONCLUSIVE, and says the truth is near the threshold or how many seeds might decide."""
    values = mpc_wind_errors(20)
    threshold = float(np.median(values))
    assert median_cs_decision(values, range(10, 21, 10), "<=", threshold) is None
    code, data = validate_json(tmp_path, MEDIAN_SUITE.format(threshold=repr(threshold),
                                                             seeds=5))
    (verdict,) = data["checks"]
    assert code == 0 and verdict["verdict"] == INCONCLUSIVE
    assert (verdict["episodes"], verdict["stopped"], verdict["max_seeds"]) == (20, "ceiling", 20)
    assert data["episodes"] == 20
    assert "at the ceiling (max_seeds 20)" in verdict["reason"]
    assert ("near the threshold" in verdict["reason"]) == (verdict["seeds_hint"] is None)
    # --max-seeds moves the ceiling.
    code, data = validate_json(tmp_path, MEDIAN_SUITE.format(threshold=repr(threshold),
                                                             seeds=5), "--max-seeds", "10")
    assert (data["checks"][0]["episodes"], data["episodes"]) == (10, 10)


def test_episodes_in_flight_when_a_check_fails_land_and_count(tmp_path):
    """A hard check broken on every episode (user_controllers.make_once_over) FAILs on the
    first, but the round of 4 it was part of has all landed: 4 episodes run and judged."""
    suite = '''
[[check]]
name = "the bound holds"
scenario = "lqr-wind"
sim = "analytic"
controller = "user_controllers:make_once_over"
metric = "bound_violation_steps"
statistic = "max"
comparator = "<="
threshold = 0
seeds = 12
'''
    code, data = validate_json(tmp_path, suite, "--round", "4")
    (verdict,) = data["checks"]
    assert code == 1 and verdict["verdict"] == FAIL
    assert (verdict["episodes"], verdict["decided_at"], data["episodes"]) == (4, 1, 4)
    assert "4 of 4 episodes" in verdict["reason"]


def test_a_hard_check_passes_only_at_its_seeds(tmp_path):
    suite = MEDIAN_SUITE.format(threshold=2.0, seeds=1).replace(
        'statistic = "median"', 'statistic = "max"').replace("threshold = 2.0",
                                                             "threshold = 100.0")
    code, data = validate_json(tmp_path, suite.replace("seeds = 1", "seeds = 7"))
    (verdict,) = data["checks"]
    assert verdict["verdict"] == PASS and verdict["episodes"] == 7 == data["episodes"]


def test_fixed_runs_every_check_on_its_seeds_as_before(tmp_path):
    """--fixed: the verdicts are the fixed-n judge's on rows run separately for the suite's
    seeds, number for number, and the episodes are each configuration's most seeds."""
    code, data = validate_json(tmp_path, MEDIAN_SUITE.format(threshold=2.0, seeds=24),
                               "--fixed")
    (verdict,) = data["checks"]
    (check,) = load_suite(tmp_path / "suite.toml").checks
    (config,) = configurations(["mpc-wind"], sim="analytic")
    rows = run_campaign([config], range(24), workers=2).rows
    expected = judge(check, rows, config, range(24))
    assert data["mode"] == "fixed" and data["episodes"] == 24
    assert (verdict["verdict"], verdict["n"], verdict["stopped"]) == (expected.status, 24,
                                                                      "seeds")
    assert verdict["value"] == expected.value == pytest.approx(np.median(
        rows.column("final_position_error").to_pylist()), rel=1e-12)
    assert verdict["ci"] == list(expected.ci) and verdict["interval"] == "CI"


def test_a_mean_without_bounds_is_judged_fixed_n_and_with_bounds_sequentially(tmp_path):
    """What is judged how does not depend on n: 10 seeds, one round (the fixed-n judge runs
    exactly its seeds; the bounded mean's CS, 20 m wide against a ~1 m mean and a 2 m threshold,
    decides nothing before its ceiling of 4 x 10 seeds, where 30 seeds ran 120 episodes)."""
    base = MEDIAN_SUITE.format(threshold=2.0, seeds=10).replace('"median"', '"mean"')
    code, data = validate_json(tmp_path, base)
    (verdict,) = data["checks"]
    assert verdict["episodes"] == 10 and "fixed-n (no bounds" in verdict["reason"]
    code, data = validate_json(tmp_path, base + "bounds = [0.0, 20.0]\n")
    (verdict,) = data["checks"]
    assert verdict["interval"] == "CS" and verdict["stopped"] in ("decided", "ceiling")
    code, data = validate_json(tmp_path, base + "bounds = [0.0, 0.5]\n")
    (verdict,) = data["checks"]
    assert verdict["verdict"] == FAIL and "outside the declared bounds" in verdict["reason"]


def test_the_seeds_hint_follows_the_confidence_sequences_width():
    """Half-width 1 at n = 100 against a gap of 0.5: w_n ~ sqrt(log n / n) halves by n with
    log(n) / n = log(100) / 400, about n = 530 (solved here by bisection)."""
    hint = seeds_hint(100, 1.0, (0.0, 2.0), 1.5)
    target = math.log(100) / 100 / 4
    lo, hi = 100, 10**6
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if math.log(mid) / mid > target else (lo, mid)
    assert hi <= hint <= math.ceil(hi * 1.1) + 1
    assert seeds_hint(100, 1.0, (0.0, 2.0), 1.2) is None  # within a quarter of the width


REQUIREMENT_SUITE = '''
[defaults]
sim = "analytic"
scenario = "mpc-wind"
seeds = 30

[[requirement]]
name = "settles"
formula = "always[4.1,5.1] (dist <= 3)"
description = "within 3 m of the goal for the last second"

[[check]]
name = "the MPC settles"
metric = "requirement:settles"
statistic = "median"
comparator = ">="
threshold = 0.0

[[check]]
name = "open loop does not settle"
controller = "open-loop"
metric = "requirement:settles"
statistic = "rate"
comparator = ">="
threshold = 0.5

[[check]]
name = "the MPC keeps off the shipped wall"
metric = "requirement:wall"
statistic = "median"
comparator = ">="
threshold = 0.0
'''


def physics_robustness(controller, seed):
    """numpy on the episode's physics states: settles = min over t in [4.1, 5.1] of 3 - dist,
    wall = min over the episode of py + 1."""
    scenario = scenarios.with_overrides(scenarios.get("mpc-wind"),
                                        ["sim.plant=analytic", f"controller={controller}"])
    run = run_scenario(scenario, seed=seed)
    states = run.episode.physics_states
    h = scenario.sim.timestep
    t = np.arange(len(states)) * h
    goal = np.asarray(scenario.task.x_goal[:2])
    dist = np.linalg.norm(states[:, :2] - goal, axis=1)
    window = (t >= 4.1 - h / 2) & (t <= 5.1 + h / 2)
    return float(np.min(3 - dist[window])), float(np.min(states[:, 1] + 1))


def test_requirement_checks_pass_and_fail_on_the_controllers_that_must(tmp_path):
    code, data = validate_json(tmp_path, REQUIREMENT_SUITE, "--out", "kept")
    verdicts = {c["name"]: c for c in data["checks"]}
    assert verdicts["the MPC settles"]["verdict"] == PASS
    assert verdicts["open loop does not settle"]["verdict"] == FAIL
    # Its worst seed's replay command carries the requirement, so `run` reports it as judged.
    worst = verdicts["open loop does not settle"]["worst"][0]
    assert "--require 'settles=always[4.1,5.1] (dist <= 3)'" in worst["command"]
    assert verdicts["the MPC keeps off the shipped wall"]["verdict"] == PASS
    assert code == 1
    # The MPC's two requirement checks share one configuration: its rows carry both columns.
    rows = pa_rows(tmp_path / "kept")
    mpc = rows.filter(pc.equal(rows.column("controller"), "mpc")).sort_by("seed")
    columns = [n for n in mpc.column_names if "settles" in n or "wall" in n]
    assert any("settles" in n for n in columns) and any("wall" in n for n in columns)
    assert data["episodes"] == rows.num_rows
    # The robustness the verdicts judged is the episode's, computed independently.
    from harness.validate.verdicts import metric_values

    suite = load_suite(tmp_path / "suite.toml")
    settles, _, wall = suite.checks
    for seed in (0, 3):
        one = mpc.filter(pc.equal(mpc.column("seed"), seed))
        expected = physics_robustness("mpc", seed)
        assert metric_values(settles, one)[0] == pytest.approx(expected[0], abs=1e-9)
        assert metric_values(wall, one)[0] == pytest.approx(expected[1], abs=1e-9)


def test_a_requirement_rate_is_the_satisfied_share(tmp_path):
    """--fixed on 30 seeds: the open loop's rate is the share of its rows with robustness >= 0,
    Wilson's interval from scipy."""
    plain = '''
[[check]]
name = "open loop drifts"
controller = "open-loop"
scenario = "lqr-wind"
metric = "final_position_error"
statistic = "median"
comparator = ">="
threshold = 1.0
'''
    first = REQUIREMENT_SUITE.index("[[check]]")
    suite = REQUIREMENT_SUITE[:first] + plain.lstrip() + "\n" + REQUIREMENT_SUITE[first:]
    code, data = validate_json(tmp_path, suite, "--fixed", "--out", "kept")
    # Every check judged its 30 rows: configurations with different requirement columns run
    # as separate campaigns (a campaign's columns are fixed by its first row).
    assert [c["n"] for c in data["checks"]] == [30, 30, 30, 30]
    rate = {c["name"]: c for c in data["checks"]}["open loop does not settle"]
    rows = pa_rows(tmp_path / "kept")
    loop = rows.filter(pc.and_(pc.equal(rows.column("controller"), "open-loop"),
                               pc.equal(rows.column("scenario"), "mpc-wind")))
    (column,) = [n for n in loop.column_names if "settles" in n and "robustness" in n
                 or n == "req_settles"]
    satisfied = int(np.count_nonzero(np.asarray(loop.column(column).to_pylist()) >= 0))
    interval = scipy_stats.binomtest(satisfied, 30).proportion_ci(method="wilson")
    assert rate["value"] == satisfied / 30
    assert rate["ci"] == pytest.approx([interval.low, interval.high])


@pytest.mark.parametrize("edit, message", [
    (('formula = "always[4.1,5.1] (dist <= 3)"', 'formula = "always[4.1,5.1] (dist <= )"'),
     "requirement 'settles': field 'formula': syntax error"),
    (('formula = "always[4.1,5.1] (dist <= 3)"', 'formula = "always (height <= 3)"'),
     "requirement 'settles': field 'formula': unknown signal 'height'"),
    (('formula = "always[4.1,5.1] (dist <= 3)"', 'formula = "always[4.1,9] (dist <= 3)"'),
     "requirement 'settles': field 'formula': its intervals reach"),
    (('formula = "always[4.1,5.1] (dist <= 3)"', ''), "requirement 'settles': field 'formula'"),
    (('name = "settles"', 'name = "2fast"'), "requirement '2fast': field 'name'"),
    (('description = "within', 'unit = "m"\ndescription = "within'),
     "requirement 'settles': unknown field 'unit'"),
    (('metric = "requirement:wall"', 'metric = "requirement:walls"'),
     "check 'the MPC keeps off the shipped wall': field 'metric': unknown requirement 'walls'"),
    (('threshold = 0.0\n', 'threshold = 0.0\nbounds = [1]\n'), "field 'bounds': expected"),
    (('threshold = 0.0\n', 'threshold = 0.0\nmax_seeds = 0\n'), "field 'max_seeds': expected"),
])
def test_a_malformed_requirement_or_unknown_name_is_one_line_and_exit_2(tmp_path, capsys, edit,
                                                                        message):
    path = tmp_path / "bad.toml"
    path.write_text(REQUIREMENT_SUITE.replace(*edit, 1))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and str(path) in err, err


def test_an_unused_requirement_is_checked_too(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(REQUIREMENT_SUITE.replace("[[check]]", '''[[requirement]]
name = "spare"
formula = "eventually (nope > 1)"

[[check]]''', 1))
    assert main(["validate", str(path)]) == 2
    assert "requirement 'spare': field 'formula': unknown signal 'nope'" in capsys.readouterr().err


@pytest.mark.parametrize("statistic, needed", [("median", 10), ("p90", 40), ("p99", 320)])
def test_a_ceiling_below_what_a_quantile_needs_to_pass_is_refused_before_any_episode(
        tmp_path, capsys, statistic, needed):
    """docs/sequential.md: the quantile CS's upper end is finite from 10 / 40 / 320 episodes
    (tests/test_sequential.py derives them from scipy). One below is refused in one line, exit
    2, before any episode (no campaign directory appears); at it, the check runs."""
    suite = MEDIAN_SUITE.format(threshold=2.0, seeds=1).replace('"median"', f'"{statistic}"')
    path = tmp_path / "suite.toml"
    path.write_text(suite + f"max_seeds = {needed - 1}\n")
    assert main(["validate", str(path), "--out", "kept"]) == 2
    err = capsys.readouterr().err
    assert f"its ceiling of {needed - 1} episodes is below" in err and err.count("\n") == 1
    assert not (tmp_path / "kept").exists()
    from harness.validate.rounds import ceiling_problem

    (check,) = load_suite(path).checks
    assert ceiling_problem(check, needed) is None


def test_a_verdict_says_when_its_rows_did_not_reproduce(tmp_path, monkeypatch):
    """A controller that keeps state across reset (tests/user_controllers.py:make_jittery):
    the campaign's re-run seeds do not reproduce, and the verdict's reason says so."""
    import sys

    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    # Imported afresh here, and the earlier module put back after: a later test holding
    # user_controllers' functions must find them in it (validate names a factory by its
    # module only when importing the module gives back that very function).
    monkeypatch.delitem(sys.modules, "user_controllers", raising=False)
    suite = tmp_path / "s.toml"
    suite.write_text("""
[[check]]
name = "holds on"
scenario = "mpc-wind"
sim = "analytic"
metric = "final_position_error"
statistic = "median"
comparator = "<="
threshold = 100.0
seeds = 20
""")
    from harness.validate import load_suite, validate

    report = validate(load_suite(suite), controller="user_controllers:make_jittery",
                      workers=1, fixed=True)
    assert "did not reproduce on a fresh controller" in report.verdicts[0].reason
    plain = validate(load_suite(suite), controller="mpc", workers=1, fixed=True)
    assert "did not reproduce" not in plain.verdicts[0].reason
