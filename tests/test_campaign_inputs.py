"""Campaign inputs that used to be a traceback, a hang or a misleading line: each is one line
naming the right thing, exit 2, before any episode (or, for a note, said and run)."""

import contextlib
import time
from pathlib import Path

import pytest
from test_campaign_guard import QUICK, run

from harness import scenarios, stats, summary_text
from harness.campaign import MAX_SEED, schedule
from harness.cli import main
from harness.errors import ParameterError
from harness.scenarios import configurations


@pytest.fixture
def no_episode(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(schedule, "run_chunk", lambda *a: pytest.fail("an episode ran"))
    monkeypatch.setattr("harness.commands.campaign.prepare",
                        lambda s: pytest.fail("a plan was built"))


@pytest.mark.parametrize("argv, named", [
    (["--set", "task.K=2000000"], "task.K=2000000"),
    (["--set", "steps=1000000000000"], "physics steps"),
    (["--sweep", "steps=100,1000000000000"], "mpc-wind steps=1000000000000"),
])
def test_a_configuration_over_the_memory_budget_is_refused_before_any_plan(
        argv, named, no_episode, capsys):
    assert main(["campaign", "mpc-wind", "--sim", "analytic", "--seeds", "2", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and named in err and "over the limit" in err, err
    assert not Path("recordings").exists()


def test_a_suite_over_the_budget_is_refused_naming_the_check(no_episode, tmp_path, capsys):
    path = tmp_path / "huge.toml"
    path.write_text('[[check]]\nname = "huge"\nscenario = "lqr-wind"\nsim = "analytic"\n'
                    'overrides = ["task.K=2000000"]\nmetric = "final_position_error"\n'
                    'statistic = "median"\ncomparator = "<="\nthreshold = 1.0\nseeds = 2\n')
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "check 'huge'" in err and "task.K=2000000" in err


def test_the_largest_seeds_a_campaign_stores_run_and_one_more_is_refused(tmp_path, capsys):
    result = run(tmp_path / "top", range(MAX_SEED - 2, MAX_SEED + 1))
    assert sorted(result.rows.column("seed").to_pylist()) == [MAX_SEED - 2, MAX_SEED - 1,
                                                              MAX_SEED]
    assert main(["campaign", "lqr-wind", "--sim", "analytic", "--seeds", "3", "--first-seed",
                 str(MAX_SEED - 1), "--out", str(tmp_path / "over")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--first-seed + --seeds - 1" in err


def test_resume_refusals_name_what_differs(tmp_path):
    directory = tmp_path / "resumed"
    goal = "task.x_goal=[1, 0, 0, 0]"
    run(directory, range(2), configs=configurations(["lqr-wind"], sim="analytic",
                                                    sweeps=[_sweep(goal)]))
    spelled = configurations(["lqr-wind"], sim="analytic", sweeps=[_sweep(goal.replace(" ",
                                                                                       ""))])
    with pytest.raises(ParameterError, match=r"holds 'lqr-wind task.x_goal=\[1, 0, 0, 0\]', "
                       r"asked 'lqr-wind task.x_goal=\[1,0,0,0\]': the same configuration "
                       r"spelled differently"):
        run(directory, range(2), configs=spelled, resume=True)
    other = tmp_path / "overrides"
    run(other, range(2))
    with pytest.raises(ParameterError, match=r"'lqr-wind' has overrides \['steps=20'\] there, "
                       r"\['steps=20', 'task.a_max=3'\] asked"):
        run(other, range(2), configs=configurations(["lqr-wind"], sim="analytic",
                                                    overrides=[*QUICK, "task.a_max=3"]),
            resume=True)


def _sweep(assignment):
    from harness.scenarios import parse_sweep

    key, _, value = assignment.partition("=")
    return parse_sweep(f"{key}={value},[2,0,0,0]")


def test_a_sweep_whose_points_are_one_configuration_is_refused(no_episode, capsys):
    assert main(["campaign", "lqr-wind", "--sim", "analytic", "--seeds", "2", "--sweep",
                 "task.a_max=2,2.0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "resolve to the same config" in err, err


@pytest.mark.parametrize("overrides, named", [
    (["wind.density=1.0", "wind.gusts=force"], "set wind.gusts=air too"),
    (["timing.delay_steps=600"], "timing.delay_steps=600 is not shorter than the episode"),
])
def test_a_key_that_cannot_act_says_what_it_needs(overrides, named):
    with pytest.raises(ValueError, match=named):
        scenarios.with_overrides(scenarios.get("lqr-nominal"), [*overrides, "steps=5"]).check()


def test_a_diverged_episode_is_listed_as_diverged_not_as_a_bound_violation():
    import numpy as np
    import pyarrow as pa

    (config,) = configurations(["lqr-wind"], sim="analytic")
    table = pa.table({"config_hash": [config.config_hash] * 2, "seed": [0, 1],
                      "error": [None, None], "final_position_error": [None, 0.1],
                      "bound_violation_steps": [40.0, 0.0], "solver_failures": [0.0, 0.0],
                      "diverged_time": [1.0, None], "max_control_norm": [1e200, 1.0],
                      "realised_cost": [None, 1.0]})
    summary = stats.summarize(table, [config], seeds=range(2), radius=0.5)
    assert summary["configs"][0]["worst"][0]["why"] == "diverged"
    text = summary_text.summary_table(summary)
    assert "1e+200" in text and "0" * 20 not in text, text
    assert np.isfinite(summary["configs"][0]["max_control_norm"])


def test_more_workers_than_cores_is_said(no_episode, capsys, monkeypatch):
    def stop(scenario):
        raise ValueError("stopped here")

    monkeypatch.setattr("os.cpu_count", lambda: 2)
    monkeypatch.setattr("harness.commands.campaign.prepare", stop)
    assert main(["campaign", "lqr-wind", "--sim", "analytic", "--seeds", "2", "--workers",
                 "12", "--out", "x", "--no-record", "--quiet"]) == 2
    assert "--workers 12 on 2 cores" in capsys.readouterr().err


def test_workers_with_a_schedulers_address_are_refused(no_episode, capsys):
    assert main(["campaign", "lqr-wind", "--sim", "analytic", "--seeds", "2", "--workers", "2",
                 "--dask", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--workers 2: the workers of --dask" in err


@pytest.mark.dask
@pytest.mark.parametrize("command", [
    ["campaign", "lqr-wind", "--sim", "analytic", "--set", *QUICK, "--seeds", "2",
     "--no-record"],
    ["validate", "--quiet"],
    ["estimate", "lqr-wind", "--sim", "analytic", "--fails", "final_position_error > 30"]])
def test_a_scheduler_without_workers_says_it_waits_then_gives_up(tmp_path, capsys, command,
                                                                  monkeypatch):
    distributed = pytest.importorskip("distributed")
    # Looks at the workers every 0.2 s instead of 2 s: the same path, in a tenth of the time.
    monkeypatch.setattr("harness.parallel.executors.WORKER_POLL", 0.2)
    monkeypatch.setattr("harness.campaign.schedule.WORKER_POLL", 0.2)
    with distributed.LocalCluster(n_workers=0, dashboard_address=None, scheduler_port=0,
                                  processes=False) as cluster:
        started = time.monotonic()
        assert main([*command, "--dask", cluster.scheduler_address, "--worker-timeout", "1",
                     "--out", str(tmp_path / "idle")]) == 2
        assert time.monotonic() - started < 30
    err = capsys.readouterr().err
    assert "waiting for workers" in err and "giving up after 1 s" in err
    # (a search adds which of its files it did not write)
    assert "or raise --worker-timeout" in err.strip().splitlines()[-1], err


@pytest.mark.dask
def test_dask_local_takes_workers_and_prints_no_port_warning():
    """Another scheduler's dashboard on 8787 made Dask warn in its own words; --workers sizes
    the LocalCluster (it was refused with --dask)."""
    import socket
    import warnings

    from harness.parallel import open_executor

    taken = socket.socket()
    with contextlib.suppress(OSError):
        taken.bind(("127.0.0.1", 8787))
        taken.listen()
    with taken, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with open_executor(dask="local", workers=1) as executor:
            assert executor.workers == 1 and "LocalCluster of 1" in executor.description
    assert not [w for w in caught if "Port" in str(w.message)], [str(w.message) for w in caught]
