"""falsify, estimate, run --weather and --require from the command line: exit codes, files,
JSON keys, a reported failure that replays, and bad input refused in one line before any
episode."""

import json
import shlex

import pytest

# The CLI tests' own: each test in a scratch directory (autouse), and main() with its output.
from test_cli import in_a_scratch_directory  # noqa: F401
from test_cli import run_cli as run
from test_search import SIGMA_IDEAL as SIGMA

from harness.commands import search as search_command


def test_falsify_reports_a_failure_that_replays(capsys, tmp_path):
    code, out, _ = run(capsys, "falsify", "lqr-wind", "--sim", "analytic", "--fails",
                       "final_position_error > 30", "--budget", "300", "--out", "found",
                       "--json", "found.json", "--quiet")
    assert code == 1, out
    data = json.loads((tmp_path / "found.json").read_text())
    assert set(data) == {"scenario", "fails", "found", "beta", "first_order_probability",
                         "metric", "episodes", "method", "weather", "replay", "elapsed_s",
                         "converged", "outcome", "gradient", "model_passes", "fd_fallbacks",
                         "model_difference", "first_failure_episode"}
    assert data["outcome"] == ("design point" if data["converged"] else "failing point")
    assert data["found"] and data["beta"] == pytest.approx(30 / SIGMA, rel=0.02)
    assert data["metric"]["final_position_error"] > 30 and data["episodes"] <= 300
    assert (tmp_path / "found" / "failure.rrd").is_file()
    # The printed replay command, run as printed, fails the same way.
    words = shlex.split(data["replay"])
    assert words[:4] == ["python", "-m", "harness", "run"]
    code, out, _ = run(capsys, *words[3:], "--no-record", "--json", "replay.json")
    replayed = json.loads((tmp_path / "replay.json").read_text())
    assert replayed["final_position_error"] == data["metric"]["final_position_error"]
    assert replayed["seed"] is None and replayed["weather"] == "found/weather.npz"
    assert "weather found/weather.npz" in out


def test_falsify_says_what_it_searched_when_nothing_fails(capsys):
    code, out, _ = run(capsys, "falsify", "lqr-wind", "--sim", "analytic", "--fails",
                       "max_control_norm > 3", "--budget", "120", "--quiet", "--out", "none")
    assert code == 0
    assert "none found within 120 episodes: the margin does not move" in out


def test_estimate_a_certain_failure(capsys, tmp_path):
    code, out, _ = run(capsys, "estimate", "lqr-wind", "--sim", "analytic", "--fails",
                       "final_position_error > -1", "--budget", "1400", "--level-size", "200",
                       "--json", "p.json", "--quiet", "--out", "est")
    assert code == 0
    data = json.loads((tmp_path / "p.json").read_text())
    assert set(data) >= {"scenario", "fails", "probability", "ci", "cov", "episodes",
                         "failures_seen", "method", "elapsed_s"}
    # The first level fails everywhere: the rest of the budget is plain Monte Carlo.
    assert data["probability"] == 1.0 and data["failures_seen"] == data["episodes"] == 1400
    assert "plain Monte Carlo" in data["method"]
    import pyarrow.parquet as pq

    rows = pq.read_table(tmp_path / "est" / "results.parquet")
    assert rows.num_rows == 1400 and all(rows.column("failed").to_pylist())


@pytest.mark.parametrize("argv, words", [
    (["falsify", "lqr-wind", "--fails", "final_position_error >> 3"], "expected"),
    (["falsify", "lqr-wind", "--fails", "speed > 3"], "unknown metric 'speed'"),
    (["estimate", "lqr-wind", "--fails", "requirement:wall"], "no requirement 'wall'"),
    (["falsify", "lqr-wind", "--fails", "final_position_error > 3", "--budget", "0"],
     "--budget must be an integer >= 1"),
    (["estimate", "lqr-wind", "--fails", "final_position_error > 3", "--method", "cem"],
     "invalid choice"),
    (["estimate", "lqr-wind", "--fails", "final_position_error > 3", "--level-size", "1"],
     "--level-size must be an integer from 200"),
    (["estimate", "lqr-wind", "--fails", "final_position_error > 3", "--level-size", "200",
      "--method", "mc"], "--level-size is for --method ce and subset"),
    (["estimate", "lqr-wind", "--fails", "final_position_error > 3", "--budget", "1359",
      "--gradient", "fd"],
     "--budget 1359 is too small for a trustworthy interval by --method ce on lqr-wind: 1360 "
     "at least (4 gradients of g, 102 episodes each, within 30% of the budget)"),
    (["estimate", "lqr-wind", "--fails", "final_position_error > 3", "--budget", "1359"],
     "--budget 1359 is too small for a trustworthy interval by --method ce on lqr-wind: 1360 "
     "at least (with model gradients, the least budget whose intervals were measured to "
     "cover)"),
    (["estimate", "lqr-wind", "--fails", "final_position_error > 3", "--gradient", "model",
      "--method", "subset"], "--gradient is how --method ce finds its subspace"),
    (["estimate", "mpc-delay", "--fails", "final_position_error > 3", "--gradient", "model"],
     "--gradient model: "),
    (["estimate", "lqr-wind", "--fails", "final_position_error > 3", "--budget", "399",
      "--method", "subset"], "399 is too small for a trustworthy interval by --method subset"),
    (["estimate", "lqr-nominal", "--fails", "final_position_error > 3"],
     "no random number moves this scenario"),
    (["falsify", "mpc-nominal", "--fails", "final_position_error > 3"],
     "no random number moves this scenario"),
    (["falsify", "lqr-wind", "--fails", "final_position_error > 3", "--out", ""], "empty"),
    (["estimate", "lqr-wind", "--fails", "final_position_error > 3", "--worker-timeout", "0"],
     "--worker-timeout must be a number of seconds > 0"),
    (["run", "mpc-wind", "--require", "x=always (y <= 1)"], "unknown signal 'y'"),
    (["campaign", "mpc-wind", "--seeds", "2", "--require", "x=always[0,9] (dist <= 1)"],
     "beyond the episode"),
    (["run", "mpc-wind", "--require", "nosuch"], "shipped requirements"),
])
def test_bad_input_is_one_line_before_any_episode(capsys, monkeypatch, argv, words):
    monkeypatch.setattr(search_command, "Evaluator", lambda *a, **k: pytest.fail("searched"))
    code, _, err = run(capsys, *argv)
    assert code == 2 and words in err and err.count("\n") == 1


def test_a_weather_file_that_does_not_fit_is_refused(capsys, tmp_path):
    from harness import scenarios
    from harness.disturbance import layout, write_weather

    scenario = scenarios.get("lqr-wind")
    write_weather(tmp_path / "w.npz", scenario, layout(scenario).unflatten(
        [0.0] * layout(scenario).size), source="test")
    code, _, err = run(capsys, "run", "lqr-wind", "--weather", "w.npz", "--set", "steps=20",
                       "--no-record")
    assert code == 2 and "made for steps=51" in err and err.count("\n") == 1
    code, _, err = run(capsys, "run", "lqr-wind", "--weather", "w.npz", "--seed", "3")
    assert code == 2 and "--seed and --weather" in err
    code, _, err = run(capsys, "run", "lqr-wind", "--weather", "missing.npz")
    assert code == 2 and "no such file" in err


def test_a_mixed_units_requirement_warns_once(capsys, tmp_path):
    mixed = "m=always (dist <= 9) and always (speed <= 9)"
    code, out, err = run(capsys, "run", "mpc-wind", "--sim", "analytic", "--no-record",
                         "--require", mixed)
    assert code == 0 and err.count("combines margins in m, m/s") == 1
    assert "requirement m" in out and "holds, robustness" in out
    # A campaign of two configurations says it once too.
    code, out, err = run(capsys, "campaign", "mpc-wind", "--sim", "analytic", "--seeds", "2",
                         "--sweep", "mpc.horizon=10,15", "--no-record", "--quiet",
                         "--workers", "1", "--out", str(tmp_path / "c"), "--require", mixed)
    assert code == 0 and err.count("combines margins in m, m/s") == 1


def test_a_search_refuses_an_out_with_files_and_a_json_among_its_own(capsys, tmp_path):
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "weather.npz").write_bytes(b"earlier")
    code, _, err = run(capsys, "falsify", "lqr-wind", "--sim", "analytic", "--fails",
                       "final_position_error > 30", "--out", "used")
    assert code == 2 and "not empty" in err and (tmp_path / "used" / "weather.npz"
                                                 ).read_bytes() == b"earlier"
    code, _, err = run(capsys, "estimate", "lqr-wind", "--sim", "analytic", "--fails",
                       "final_position_error > 30", "--out", "fresh", "--json",
                       "fresh/results.parquet/part-00000.parquet")
    assert code == 2 and "inside --out" in err
    assert not (tmp_path / "fresh").exists()  # a refused search leaves no directory behind


def test_a_search_that_stops_early_removes_the_empty_out_it_made(capsys, tmp_path,
                                                                   monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(search_command, "Evaluator", interrupted)
    with pytest.raises(KeyboardInterrupt):
        search_command.estimate_command(name="lqr-wind", fails="final_position_error > 30",
                                        sim="analytic", out=str(tmp_path / "a" / "b"),
                                        quiet=True)
    assert (tmp_path / "a").is_dir() and not (tmp_path / "a" / "b").exists()


def test_an_unconverged_search_says_beta_is_only_a_bound(capsys, tmp_path):
    """At 150 episodes the MPC's design point (beta 2.14, ~1 000 episodes) is not reached:
    the failing point found is reported as what it is."""
    code, out, _ = run(capsys, "falsify", "mpc-wind", "--sim", "analytic", "--fails",
                       "final_position_error > 3", "--budget", "150", "--quiet", "--out", "f",
                       "--json", "f.json", "--gradient", "fd")
    data = json.loads((tmp_path / "f.json").read_text())
    assert code == 1 and data["found"] and data["converged"] is False
    assert "NOT CONVERGED" in out and data["beta"] > 2.14


def test_a_margin_flat_at_the_start_is_probed_further_out(capsys, tmp_path):
    """The wall's robustness is held at +1 by py = 0 at t = 0 for every small wind, so the
    first gradient is zero; a failure exists (7 % of seeds cross y = -1) and is found."""
    code, out, _ = run(capsys, "falsify", "mpc-wind", "--sim", "analytic", "--require",
                       "wall", "--fails", "requirement:wall", "--budget", "400", "--quiet",
                       "--out", "w")
    assert code == 1, out
    assert "requirement:wall = -" in out


def test_an_interrupted_estimate_says_which_rows_it_wrote(capsys, tmp_path, monkeypatch):
    import numpy as np

    import harness.search.estimate as estimate_module

    def interrupted(evaluator, **kwargs):
        evaluator.margins(np.zeros((2, evaluator.space.size)))  # one batch's part written
        raise KeyboardInterrupt

    monkeypatch.setattr(estimate_module, "estimate", interrupted)
    code, _, err = run(capsys, "estimate", "lqr-wind", "--sim", "analytic", "--fails",
                       "final_position_error > 30", "--out", "o", "--workers", "1")
    assert code == 130 and err.splitlines()[-1].endswith("interrupted; wrote o/results.parquet")
    assert len(list((tmp_path / "o" / "results.parquet").glob("part-*.parquet"))) == 1


def test_openturns_refusing_its_levels_is_one_line_exit_1(capsys, tmp_path, monkeypatch):
    """OpenTURNS may refuse what the margins made of its levels (1.27 raises on ties: a
    negative variance estimate). The refusal is injected here, after the algorithm ran its
    episodes, so that no release can take the path away: one line, exit 1 (the estimator ran,
    it is not bad input), and the rows run so far are kept and named."""
    import openturns as ot

    ran = ot.SubsetSampling.run

    def refuses(self):
        ran(self)
        raise RuntimeError("InternalException : the variance estimate is negative (injected)")

    monkeypatch.setattr(ot.SubsetSampling, "run", refuses)
    code, _, err = run(capsys, "estimate", "lqr-wind", "--sim", "analytic", "--fails",
                       "final_position_error > 20", "--budget", "1000", "--seed", "1",
                       "--method", "subset", "--level-size", "200", "--out", "w", "--quiet")
    assert code == 1 and err.count("\n") == 1, err
    assert "estimate failed: subset sampling failed" in err and "wrote w/results.parquet" in err
    assert "variance estimate is negative (injected)" in err
    assert len(list((tmp_path / "w" / "results.parquet").glob("part-*.parquet"))) >= 1


def test_what_the_installed_openturns_does_with_tied_margins(capsys):
    """`wall`'s margin is held at 1.0 (its minimum at t = 0) in most episodes. OpenTURNS 1.27
    refused such levels at 119 episodes (a negative variance estimate: the one-line exit 1
    above) where 1.28 estimated through the ties; at the least level `estimate` now takes
    (MIN_LEVEL, 200) both estimate, the same. .ci/run runs both ends of the pins: what each
    release does is held here, so that the next one's change is seen by CI, not met by a
    user."""
    code, out, err = run(capsys, "estimate", "mpc-wind", "--sim", "analytic", "--require",
                         "wall", "--fails", "requirement:wall", "--budget", "1000", "--seed",
                         "1", "--method", "subset", "--level-size", "200", "--out", "w",
                         "--quiet")
    assert code == 0, err
    # Reached at the second level: 117 of the 400 episodes failed.
    assert "400 episodes, 117 failed" in out and "P = 0.07," in out, out
