"""A plant that is not what it claims never prints a good table (MuJoCo 4.2 once applied
neither control nor wind through the plant's rollout path, and every command carried on).

The faults are planted in every process of the command, workers included, by a sitecustomize
module on PYTHONPATH: the plant's rollout path loses the control and the applied force, as
MuJoCo 4.2's rollout did when given no control array. With the plant's own path check left in
place the run is refused before any episode; with it removed (a fault the check cannot see),
the run's conformance residual betrays it on every command.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from harness.experiment import model_departures, prepare, run_seed
from harness.metrics import CONFORMANCE_ULPS, conformance, report
from harness.plants.mujoco import MujocoPlant, PathsDisagree
from harness.scenarios import resolve

# Applied when harness.plants.mujoco is first imported, in the command and in its workers
# (importing the harness from sitecustomize itself would start a process that runs it again).
HOOK = """
import importlib.abc
import importlib.machinery
import sys


class Planted(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name != "harness.plants.mujoco":
            return None
        sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        load = spec.loader.exec_module

        def exec_module(module):
            load(module)
            plant(module)

        spec.loader.exec_module = exec_module
        return spec


sys.meta_path.insert(0, Planted())
"""
LOST_INPUTS = """
def plant(module):
    import numpy as np

    rolled = module.MujocoPlant._rolled

    def lost(self, ctrl, force, n_steps):  # neither the control nor the wind reaches the robot
        return rolled(self, np.zeros_like(ctrl), np.zeros_like(force), n_steps)

    module.MujocoPlant._rolled = lost
"""
UNCHECKED = """
lose_inputs = plant


def plant(module):
    lose_inputs(module)
    module.MujocoPlant.check_paths = lambda self: None
"""


def harness_with(tmp_path, planted: str, *argv: str) -> subprocess.CompletedProcess:
    site = tmp_path / "site"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(planted + HOOK if planted else "")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(site)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    return subprocess.run([sys.executable, "-m", "harness", *argv], capture_output=True,
                          text=True, cwd=tmp_path, env=env, timeout=300)


def lose_inputs(monkeypatch) -> None:
    """LOST_INPUTS in this process: enough where the refusal comes before any worker runs."""
    rolled = MujocoPlant._rolled

    def lost(self, ctrl, force, n_steps):
        return rolled(self, np.zeros_like(ctrl), np.zeros_like(force), n_steps)

    monkeypatch.setattr(MujocoPlant, "_rolled", lost)


def test_a_fast_path_that_loses_inputs_is_refused_before_any_episode(tmp_path, monkeypatch,
                                                                      capsys):
    """In the command's own process (the refusal comes before any episode, so before any
    worker: a campaign's workers, which the fault would not reach, never start); the same
    refusal through `python -m harness` with the fault planted by sitecustomize is below."""
    import mujoco

    from harness.cli import main

    monkeypatch.chdir(tmp_path)
    lose_inputs(monkeypatch)
    out = tmp_path / "camp"
    for argv in (["run", "mpc-wind", "--sim", "mujoco", "--no-record"],
                 ["check-model"],
                 ["campaign", "mpc-wind", "--seeds", "2", "--workers", "1", "--out", str(out)]):
        assert main(argv) == 2, argv
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in lines[0], lines
        assert f"MuJoCo {mujoco.__version__}" in lines[0] and "disagree" in lines[0], lines
        assert "mj_step" in lines[0] and "reached" in lines[0], lines  # both results named
    assert not (out / "results.parquet").exists()


def test_the_command_refuses_it_with_the_fault_in_its_process(tmp_path):
    result = harness_with(tmp_path, LOST_INPUTS, "run", "mpc-wind", "--sim", "mujoco",
                          "--no-record")
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "disagree" in lines[0] and "Traceback" not in result.stderr


def test_the_path_check_sees_each_lost_input_alone(monkeypatch):
    """Losing only the control, or only the force, is refused too (the check does not lean
    on the two coinciding)."""
    scenario = resolve("mpc-wind", [], sim="mujoco")
    original = MujocoPlant._rolled
    for lose in ("ctrl", "force"):
        def rolled(self, ctrl, force, n_steps, lose=lose):
            if lose == "ctrl":
                ctrl = np.zeros_like(ctrl)
            else:
                force = np.zeros_like(force)
            return original(self, ctrl, force, n_steps)

        monkeypatch.setattr(MujocoPlant, "_rolled", rolled)
        with pytest.raises(PathsDisagree, match="rollout, one hold"):
            prepare(scenario)
    monkeypatch.setattr(MujocoPlant, "_rolled", original)
    prepare(scenario)  # and the healthy plant is not refused


def test_a_fault_the_path_check_misses_is_marked_by_run_and_compare(tmp_path, monkeypatch,
                                                                     capsys):
    """In the command's process (run and compare start no worker)."""
    from harness.cli import main

    monkeypatch.chdir(tmp_path)
    lose_inputs(monkeypatch)
    monkeypatch.setattr(MujocoPlant, "check_paths", lambda self: None)
    code = main(["run", "mpc-wind", "--sim", "mujoco", "--no-record", "--json", "run.json",
                 "--strict"])
    out, err = capsys.readouterr()
    assert "NOT CONFORMING" in out, out
    found = json.loads((tmp_path / "run.json").read_text())["conformance"]
    assert found["expected"] is True and found["conforming"] is False, found
    assert found["residual_max"] > 1e6 * found["bound"], found
    assert code == 1 and "not its planning model" in err, err

    assert main(["compare", "lqr-nominal", "mpc-wind", "--sim", "mujoco", "--no-record"]) == 1
    out, err = capsys.readouterr()
    assert "lqr-nominal: NOT CONFORMING" in out, out  # its plan is lost
    assert "mpc-wind: NOT CONFORMING" in out, out
    assert len(err.strip().splitlines()) == 1, err


def test_a_fault_the_path_check_misses_is_marked_by_campaign_and_validate(tmp_path):
    """Through `python -m harness`, the fault planted in the command and its workers. Five
    control intervals an episode (steps=5): the lost control and wind put the residual past
    1e6 x its bound from the first hold on (as in the departures' test below), so the whole
    episode's 51 add nothing to what is marked."""
    planted = LOST_INPUTS + UNCHECKED
    campaign = harness_with(tmp_path, planted, "campaign", "mpc-wind", "--seeds", "2",
                            "--workers", "1", "--set", "steps=5", "--out", "camp",
                            "--html", "page")
    assert "NOT CONFORMING: mpc-wind: 2 of 2 episodes" in campaign.stdout, campaign.stdout
    assert campaign.returncode == 1 and "not its planning model" in campaign.stderr
    summary = json.loads((tmp_path / "camp" / "summary.json").read_text())
    assert summary["configs"][0]["not_conforming"] == 2
    # ... and its page does not show the configuration as healthy.
    page = (tmp_path / "page" / "index.html").read_text()
    assert 'class="fail"' in page and 'class="pass"' not in page

    # A check that the broken plant still PASSes (the MPC's controls never leave its norm
    # ball, whatever the robot does, healthy plant or not) must not PASS on figures that are
    # not the physics'.
    (tmp_path / "suite.toml").write_text(textwrap.dedent("""
        [defaults]
        sim = "mujoco"
        [[check]]
        name = "the bound holds"
        scenario = "mpc-wind"
        metric = "max_control_norm"
        statistic = "max"
        comparator = "<="
        threshold = 2.001
        seeds = 2
        overrides = ["steps=5"]
    """))
    validate = harness_with(tmp_path, planted, "validate", "suite.toml", "--workers", "1",
                            "--json", "broken.json")
    verdict = json.loads((tmp_path / "broken.json").read_text())["checks"][0]
    assert verdict["verdict"] == "INCONCLUSIVE", verdict
    assert "not its planning model" in verdict["reason"], verdict
    assert "INCONCLUSIVE" in validate.stdout, validate.stdout


@pytest.mark.parametrize("name", ["mpc-wind", "mpc-gusts", "mpc-noise", "lqr-nominal"])
def test_conforming_scenarios_conform_on_both_plants(name):
    """Where nothing departs, the residual is rounding, on MuJoCo and on the ideal plant, at
    whole-interval holds and at one step a call (where rounding accumulates least and most
    differently from the model's powers)."""
    for sim in ("mujoco", "analytic"):
        for extra in ([], ["replan_every=1", "steps=5"]):
            scenario = resolve(name, extra, sim=sim)
            found = conformance(run_seed(prepare(scenario), 3))
            assert found["expected"] and found["conforming"], (name, sim, extra, found)


@pytest.mark.parametrize("name, departure", [
    ("mpc-air", "fluid forces"), ("mpc-heavy", "mass"), ("mpc-lag", "actuator"),
    ("mpc-delay", "timing.delay_steps"), ("mpc-latency", "timing.latency"),
])
def test_scenarios_that_depart_say_why_and_are_not_judged(name, departure):
    scenario = resolve(name, ["steps=5"], sim="mujoco")
    setup = prepare(scenario)
    assert any(departure in d for d in setup.departures), setup.departures
    found = report(run_seed(setup, 0))["conformance"]
    assert found["expected"] is False and found["conforming"] is None, found
    # ... and what departs is far beyond rounding: the residual does see physics.
    if "timing" not in departure:
        assert found["residual_max"] > 1e6 * found["bound"], found


def test_departures_of_the_integrator_and_of_position_kicks():
    euler = resolve("mpc-wind", ["sim.integrator=euler"], sim="mujoco")
    assert any("check-model" in d for d in prepare(euler).departures)
    scenario = resolve("mpc-wind", [], sim="mujoco")
    setup = prepare(scenario)
    covariance = scenario.task.wind_covariance.copy()
    covariance[0, 0] = 0.01
    kicked = dataclasses.replace(scenario, task=dataclasses.replace(
        scenario.task, wind_covariance=covariance))
    assert any("kicks position" in d for d in model_departures(kicked, setup.plant))


def test_the_bound_is_the_ulps_of_the_hold():
    """bound = CONFORMANCE_ULPS eps x physics steps per hold x the state's scale: a hold of
    one step has a hundredth of a whole interval's."""
    whole = conformance(run_seed(prepare(resolve("mpc-wind", ["steps=3"], sim="mujoco")), 0))
    one = conformance(run_seed(prepare(resolve("mpc-wind", ["steps=3", "replan_every=1"],
                                               sim="mujoco")), 0))
    eps = np.finfo(float).eps
    assert whole["bound"] / one["bound"] == pytest.approx(100, rel=0.05)
    assert one["bound"] >= CONFORMANCE_ULPS * eps
