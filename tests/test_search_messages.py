"""What falsify, estimate and a requirement's warning say must be true of the case at hand
(issue 32): no Phi(-beta) = 0.5 when the nominal weather already fails, no "raise --budget"
with the budget unspent, no "1 m counts as 1 m/s" for other units."""

import json

import pytest

import harness.search.estimate as estimate_module
from harness.cli import main
from harness.requirements import compile_requirement
from harness.search.estimate import FailureProbability


@pytest.fixture(autouse=True)
def in_a_scratch_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


@pytest.mark.parametrize("fails, requires", [
    ("final_position_error >= 0", []),
    ("final_position_error > -1", []),
    ("requirement:near", ["--require", "near=always (dist <= 1e-9)"]),
])
def test_falsify_gives_no_first_order_probability_when_the_nominal_weather_fails(
        capsys, fails, requires):
    code = main(["falsify", "lqr-wind", "--sim", "analytic", "--set", "steps=5", *requires,
                 "--fails", fails, "--budget", "14", "--workers", "1", "--no-record",
                 "--quiet", "--json", "f.json"])
    out = capsys.readouterr().out
    assert code == 1, out
    assert "Phi(-beta)" not in out and "nominal weather (z = 0) already fails" in out
    data = json.loads(open("f.json").read())
    assert data["first_order_probability"] is None and data["outcome"] == "nominal fails"


@pytest.mark.parametrize("episodes, says", [(250, "left unspent"), (1395, "raise --budget")])
def test_estimate_says_raise_the_budget_only_when_it_was_spent(capsys, monkeypatch, episodes,
                                                               says):
    def unreached(evaluator, **kwargs):
        return FailureProbability(probability=0.01, ci=(0.0, 0.01), cov=None, episodes=episodes,
                        failures_seen=3, method="stub", reached=False)

    monkeypatch.setattr(estimate_module, "estimate", unreached)
    assert main(["estimate", "lqr-wind", "--sim", "analytic", "--set", "steps=5", "--fails",
                 "final_position_error > 3", "--budget", "1400", "--workers", "1", "--quiet",
                 "--out", "e"]) == 0
    out = capsys.readouterr().out
    assert says in out and ("raise --budget" in out) == (says == "raise --budget"), out


@pytest.mark.parametrize("formula, units", [
    ("always (dist <= 1) and always (ux <= 1)", ("m", "m/s^2")),
    ("always (speed <= 1) or always (wind_fx <= 1)", ("N", "m/s")),
    ("always (t <= 1) and always (px <= 1)", ("m", "s")),
    ("always (dist <= 1) and always (speed <= 1)", ("m", "m/s")),
])
def test_the_units_warning_gives_its_example_in_the_formulas_units(formula, units):
    warning = compile_requirement("r", formula, timestep=0.001, n_samples=5101).warning
    assert f"(1 {units[0]} counts as 1 {units[1]})" in warning, warning


def test_a_search_stopped_by_its_budget_says_how_much_was_left(capsys):
    """A next step bigger than what is left stops the search: it said "the budget ran out"
    with 25 of 30 episodes unspent."""
    code = main(["falsify", "mpc-wind", "--sim", "analytic", "--fails",
                 "final_position_error > 1e9", "--budget", "30", "--workers", "1",
                 "--no-record", "--quiet"])
    out = capsys.readouterr().out
    assert code in (0, 1) and "the next step needed 102 episodes and 25 were left" in out, out
