"""Campaigns: rows are a function of (configuration, seed) on any executor, survive a kill,
and their summary is what numpy and scipy compute from the rows read back."""

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import rerun.chunk as rrc
from scipy import stats as scipy_stats

from harness import campaign, stats
from harness.campaign import is_timing, prepare_directory, run_campaign, schedule
from harness.cli import main
from harness.metrics import flatten_metrics
from harness.parallel import executors, open_executor
from harness.scenarios import Configuration, configurations, parse_sweep

ROOT = Path(__file__).resolve().parent.parent
SEEDS = range(40)  # the killed campaign's 40 seeds are its reference rows


@pytest.fixture(scope="module")
def paired(tmp_path_factory):
    """lqr-wind and mpc-wind on the ideal model, 40 paired seeds, 2 worker processes."""
    configs = configurations(["lqr-wind", "mpc-wind"], sim="analytic")
    directory = tmp_path_factory.mktemp("campaign") / "paired"
    return run_campaign(configs, SEEDS, directory=directory, workers=2)


def rows_by_key(table, *, keep_timing=False) -> dict:
    """{(config_hash, seed): {column: value}} without the wall-clock columns and the path
    (the fixture's rows are read without it)."""
    out = {}
    for row in table.to_pylist():
        key = (row["config_hash"], row["seed"])
        assert key not in out, f"duplicate row {key}"
        out[key] = {k: v for k, v in row.items()
                    if (keep_timing or not is_timing(k)) and k not in campaign.PATH}
    return out


def test_mpc_beats_open_loop_on_paired_seeds(paired):
    comparison = paired.summary["paired"][0]
    assert (comparison["a"], comparison["b"]) == ("mpc-wind", "lqr-wind")
    # Measured on these 40 seeds (scipy's bootstrap of the paired differences, on its own):
    # median difference -7.60 m, interval [-9.26, -6.44] (~1.2 m on either side, the 60 seeds'
    # ~0.8 m times sqrt(60 / 40); -7.4 m [-8.0, -6.9] on 200). The margin asks the interval's
    # upper end below -3 m: the MPC's median advantage would have to shrink by more than half,
    # three half-widths, to fail this. Wilcoxon's p was 1.8e-12 (the MPC better on every seed).
    assert comparison["median_difference_ci"][1] < -3.0
    assert comparison["wilcoxon_p"] < 1e-6 and comparison["a_better_fraction"] > 0.9


def test_mujoco_and_the_ideal_model_agree_within_their_intervals(paired, tmp_path):
    """RK4 physics differs from the ZOH model only by the wind pushing during the interval
    (w dt / 2 in position), which the MPC corrects: measured per-seed differences of the final
    error have a median of 0.06 m, against 95 % intervals of the median about 0.3 m wide on
    20 seeds. Each median must lie in the other's interval."""
    seeds = range(20)
    mujoco = run_campaign(configurations(["mpc-wind"]), seeds, directory=tmp_path / "mj",
                          workers=2).summary["configs"][0]["final_position_error"]
    ideal = [r["final_position_error"] for r in paired.rows.sort_by("seed").to_pylist()
             if r["scenario"] == "mpc-wind" and r["seed"] in seeds]
    analytic = stats.median(ideal)
    assert analytic.ci[0] <= mujoco["median"] <= analytic.ci[1]
    assert mujoco["median_ci"][0] <= analytic.value <= mujoco["median_ci"][1]
    assert mujoco["median"] != analytic.value  # two plants, not one run twice


def test_summary_is_what_numpy_and_scipy_compute_from_the_rows_read_back(paired):
    table = pq.read_table(paired.directory / "results.parquet")
    assert table.num_rows == 2 * len(SEEDS)
    rows = table.to_pylist()
    radius = paired.summary["radius"]
    errors = {}
    for config in paired.summary["configs"]:
        mine = [r for r in rows if r["config_hash"] == config["config_hash"]]
        final = np.array([r["final_position_error"] for r in sorted(mine, key=lambda r: r["seed"])])
        errors[config["config"]] = final
        assert config["n"] == len(mine) == len(SEEDS) and config["errors"] == 0
        block = config["final_position_error"]
        assert block["median"] == np.median(final) and block["mean"] == np.mean(final)
        assert block["p90"] == np.percentile(final, 90)
        expected = scipy_stats.bootstrap((final,), np.median, n_resamples=stats.RESAMPLES,
                                         rng=np.random.default_rng(stats.BOOTSTRAP_SEED))
        assert block["median_ci"] == list(expected.confidence_interval)
        # The interval must be about the statistic: a planted swap of the p90's and the
        # median's intervals, or an interval from other rows, would not contain it.
        assert block["median_ci"][0] < block["median"] < block["median_ci"][1]
        assert block["p90_ci"][0] < block["p90"] < block["p90_ci"][1]
        successes = int(np.sum(final <= radius))
        wilson = scipy_stats.binomtest(successes, len(SEEDS)).proportion_ci(method="wilson")
        assert config["success_rate"]["value"] == successes / len(SEEDS)
        assert config["success_rate"]["ci"] == [wilson.low, wilson.high]
        assert config["realised_cost"]["median"] == np.median([r["realised_cost"] for r in mine])
        assert config["max_control_norm"] == max(r["max_control_norm"] for r in mine)
        assert config["bound_violation_episodes"] == sum(r["bound_violation_steps"] > 0
                                                         for r in mine)
        assert config["solver_failures"] == sum(r["solver_failures"] for r in mine)
        solve = np.concatenate([r["step_solve_ms"] for r in mine])
        if len(solve):
            assert config["solve_ms"]["p99"] == np.percentile(solve, 99)
            assert config["solve_ms"]["median"] == np.median(solve)
        worst = config["worst"][0]
        assert worst["final_position_error"] == final.max()
    comparison = paired.summary["paired"][0]
    a, b = errors["mpc-wind"], errors["lqr-wind"]
    assert comparison["median_difference"] == np.median(a - b)
    assert comparison["wilcoxon_p"] == scipy_stats.wilcoxon(a, b).pvalue
    assert comparison["a_better_fraction"] == np.mean(a < b)


def test_a_replayed_worst_seed_reproduces_its_row_exactly(paired, tmp_path, monkeypatch,
                                                         capsys):
    monkeypatch.chdir(tmp_path)
    config = paired.summary["configs"][1]
    worst = config["worst"][0]
    words = shlex.split(worst["command"])
    assert words[:3] == ["python", "-m", "harness"]
    assert main(words[3:] + ["--no-record", "--json", "replay.json"]) == 0
    capsys.readouterr()
    replayed = flatten_metrics(json.loads((tmp_path / "replay.json").read_text()))
    row = rows_by_key(paired.rows)[(config["config_hash"], worst["seed"])]
    compared = [k for k in replayed if not is_timing(k)]
    assert len(compared) > 10
    assert {k: replayed[k] for k in compared} == {k: row[k] for k in compared}


def test_one_worker_gives_the_same_rows_as_two(paired, tmp_path):
    """Different chunking (chunks of 4 seeds down to 1 here, of 8 down to 1 in the fixture)
    and different reuse of each worker's Setup: the rows must not notice."""
    configs = paired.configurations
    one = run_campaign(configs, range(16), directory=tmp_path / "one", workers=1)
    reference = rows_by_key(paired.rows)
    for key, row in rows_by_key(one.rows).items():
        assert row == reference[key], key



def test_campaigns_run_at_once_give_each_its_own_rows(paired, tmp_path):
    """run_campaigns (validate's rounds): two campaigns on one executor, their chunks mixed on
    the workers, each writes its own configuration's rows to its own directory, the rows
    the one fixture campaign gave; resumed with more seeds, each runs only its new ones."""
    from harness.campaign import Job, read_rows, run_campaigns

    lqr, mpc = paired.configurations
    reference = rows_by_key(paired.rows)
    jobs = [Job((lqr,), range(6), tmp_path / "lqr"), Job((mpc,), range(3), tmp_path / "mpc")]
    with open_executor(workers=2) as executor:
        first = run_campaigns(jobs, executor=executor)
        more = [job._replace(seeds=range(n)) for job, n in zip(jobs, (8, 7), strict=True)]
        second = run_campaigns(more, executor=executor, resume=True)
    assert [written for _, written, _, _ in first] == [6, 3]
    assert [written for _, written, _, _ in second] == [2, 4]
    for job, (rows, _, _, _) in zip(more, second, strict=True):
        assert rows.num_rows == len(job.seeds)
        on_disk = read_rows(job.directory)
        assert set(on_disk.column("config_hash").to_pylist()) == {job.configs[0].config_hash}
        for key, row in rows_by_key(rows).items():
            assert row == reference[key], key

@pytest.mark.dask
def test_a_dask_local_cluster_gives_the_same_rows(paired, tmp_path):
    with open_executor(dask="local", workers=2) as executor:
        assert "Dask" in executor.description
        on_dask = run_campaign(paired.configurations, range(10), directory=tmp_path / "dask",
                               executor=executor)
    reference = rows_by_key(paired.rows)
    rows = rows_by_key(on_dask.rows)
    assert len(rows) == 20
    for key, row in rows.items():
        assert row == reference[key], key


KILLED = """
import sys
from harness.campaign import run_campaign
from harness.scenarios import configurations
if __name__ == "__main__":
    configs = configurations(["lqr-wind", "mpc-wind"], sim="analytic")
    run_campaign(configs, range(40), directory=sys.argv[1], workers=1, flush_rows=6)
"""


def test_a_campaign_killed_mid_run_resumes_to_the_uninterrupted_dataset(paired, tmp_path):
    directory = tmp_path / "killed"
    process = subprocess.Popen([sys.executable, "-c", KILLED, str(directory)], cwd=ROOT,
                               start_new_session=True)
    try:
        # A condition, not a clock: the deadline only bounds a hang (a loaded machine takes
        # many times the idle few seconds to start the campaign and write two parts).
        deadline = time.monotonic() + 600
        while len(list((directory / "results.parquet").glob("part-*.parquet"))) < 2:
            assert process.poll() is None, "the campaign ended before it was killed"
            assert time.monotonic() < deadline
            time.sleep(0.01)
    finally:
        os.killpg(process.pid, signal.SIGKILL)  # the campaign and its worker, as kill -9 would
        process.wait(timeout=10)
    on_disk = pq.read_table(directory / "results.parquet")
    assert 0 < on_disk.num_rows < 80, "not killed mid-run"
    resumed = run_campaign(paired.configurations, range(40), directory=directory, workers=2,
                           resume=True)
    assert resumed.episodes_run == 80 - on_disk.num_rows
    final = pq.read_table(directory / "results.parquet")
    rows = rows_by_key(final)  # raises on a duplicate (config_hash, seed)
    reference = rows_by_key(paired.rows)
    assert set(rows) == {k for k in reference if k[1] < 40}
    for key, row in rows.items():
        assert row == reference[key], key
    assert not list(directory.rglob(".*.partial"))


def test_a_resume_with_another_config_or_a_busy_directory_is_refused(paired):
    changed = configurations(["lqr-wind", "mpc-wind"], sim="analytic",
                             overrides=["task.a_max=3"])
    with pytest.raises(ValueError, match="holds another campaign's configurations"):
        prepare_directory(paired.directory, changed, resume=True)
    with pytest.raises(ValueError, match="is not empty; add --resume"):
        prepare_directory(paired.directory, paired.configurations, resume=False)


def test_an_episode_that_raises_is_an_error_row_and_the_campaign_goes_on(tmp_path):
    configs = configurations(["lqr-wind"], sim="analytic",
                             controller="user_controllers:make_unlucky")
    result = run_campaign(configs, range(12), directory=tmp_path / "unlucky", workers=1)
    errors = dict(zip(result.rows.column("seed").to_pylist(),
                      result.rows.column("error").to_pylist(), strict=True))
    assert sorted(s for s, e in errors.items() if e) == [0, 4, 6, 9]
    assert errors[4] == ("ControllerError: Unlucky.act() raised RuntimeError at t=2.000 s: "
                         "unlucky gust at y = 2.96 m")
    summary = result.summary["configs"][0]
    assert summary["n"] == 12 and summary["errors"] == 4
    assert summary["worst"][0]["why"].startswith("error: ControllerError")
    # An error row is not a success, and it has no final error to take a median of.
    good = [r["final_position_error"] for r in result.rows.to_pylist() if r["error"] is None]
    assert summary["final_position_error"]["median"] == np.median(good)


def test_a_worker_that_dies_is_re_run_once_and_then_recorded(tmp_path):
    configs = configurations(["lqr-wind"], sim="analytic",
                             controller="user_controllers:make_fatal")
    # Two workers, a seed a chunk: the pool that seed 4 breaks takes the others in flight
    # with it, and they must not be blamed for it.
    result = run_campaign(configs, range(3, 7), directory=tmp_path / "fatal", workers=2)
    errors = dict(zip(result.rows.column("seed").to_pylist(),
                      result.rows.column("error").to_pylist(), strict=True))
    assert errors[4].startswith("the worker process died twice")
    assert errors[3] is None and errors[5] is None and errors[6] is None
    assert result.worker_deaths >= 2  # seed 4's run and re-run, and any chunk beside them


def test_sweeps_make_the_cartesian_product_with_typed_columns():
    configs = configurations(["mpc-wind", "lqr-wind"], sweeps=[
        parse_sweep("steps=51,100"), parse_sweep("mpc.terminal=seed,dare")], sim="analytic")
    assert len(configs) == 8
    assert configs[1].label == "mpc-wind steps=51 mpc.terminal=dare"
    assert configs[1].sweep == (("steps", 51), ("mpc.terminal", "dare"))
    assert configs[1].scenario.steps == 51 and configs[1].scenario.mpc.terminal == "dare"
    assert len({c.config_hash for c in configs}) == 8
    assert parse_sweep("task.x_goal=[1,0,0,0],[2,0,0,0]").values == ("[1,0,0,0]", "[2,0,0,0]")
    assert isinstance(configurations(["mpc-wind"], sweeps=[parse_sweep("task.a_max=2,3.5")])[0]
                      .sweep[0][1], float)


def test_cli_campaign_writes_every_output_and_prints_the_table(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = ["campaign", "mpc-wind", "--seeds", "6", "--sim", "analytic", "--workers", "1",
            "--sweep", "task.a_max=2,4", "--png", "--json", "s.json"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    directory = Path("recordings/campaigns/mpc-wind-a_max2_4-analytic-seeds0-5")
    summary = json.loads((directory / "summary.json").read_text())
    assert summary == json.loads(Path("s.json").read_text())
    assert set(summary) >= {"configs", "paired", "seeds", "episodes", "elapsed_s",
                            "episodes_per_s"}
    assert summary["seeds"] == [0, 5] and summary["episodes"] == 12
    # Each sweep point runs its own config: with a_max = 4 the MPC uses more than 2 (measured
    # 4.0, on the bound), which a worker reusing the a_max = 2 set-up could not.
    assert [c["max_control_norm"] > 3 for c in summary["configs"]] == [False, True]
    for name in ("campaign.rrd", "campaign-ecdf.png", "campaign-sweep.png"):
        assert (directory / name).stat().st_size > 0
    assert "mpc-wind task.a_max=4" in out and "median final error" in out
    assert "python -m harness run mpc-wind --seed" in out
    # stderr is not a terminal here: plain lines, no carriage returns.
    assert "campaign: 12 episodes on 1 worker process" in err and "\r" not in err
    assert "12/12 episodes" in err
    # The same command again is refused; with --resume it runs nothing and says so, quietly.
    assert main(argv) == 2
    assert "is not empty; add --resume" in capsys.readouterr().err
    assert main(argv + ["--resume", "--quiet", "--no-record"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and "0 run now" in out


def test_the_recording_draws_every_episode_of_every_configuration(paired, tmp_path,
                                                                   blueprint_active_first):
    from harness.campaign.recording import entity, write_campaign_recording

    path = write_campaign_recording(tmp_path / "c.rrd", paired, radius=0.5)
    blueprint_active_first(path)  # laid out by it in the web viewer too (harness.commands.view)
    reader = rrc.RrdReader(path)
    batches = defaultdict(list)
    for chunk in reader.store().stream().to_chunks():
        batches[chunk.entity_path].append(chunk.to_record_batch())
    assert reader.blueprints()
    table = paired.rows.to_pylist()
    for config in paired.configurations:
        root = entity(config.label)
        strips = batches[f"{root}/world/paths"][0].column("LineStrips2D:strips").to_pylist()[0]
        assert len(strips) == len(SEEDS)
        finals = np.array(batches[f"{root}/world/final"][0].column(
            "Points2D:positions").to_pylist()[0])
        expected = [r["final_position_error"] for r in table
                    if r["config_hash"] == config.config_hash]
        # Rerun stores positions as float32: 1e-6 relative is rounding.
        np.testing.assert_allclose(np.sort(np.linalg.norm(finals, axis=1)), np.sort(expected),
                                   rtol=1e-6)
        histogram = batches[f"{root}/final_error"][0]
        counts = histogram.column("BarChart:values").to_pylist()[0][0]["buffer"]
        assert sum(counts) == len(SEEDS)


@pytest.mark.parametrize("argv, message", [
    (["campaign", "mpc-wind", "--seeds", "0"], "--seeds must be >= 1"),
    (["campaign", "mpc-wind", "--seeds", "5", "--sweep", "task.nope=1,2"],
     "unknown key 'task.nope'"),
    (["campaign", "mpc-wind", "--seeds", "5", "--sweep", "task.a_max=2,-1"],
     "a_max must be a finite number > 0"),
    (["campaign", "lqr-wind", "--seeds", "5", "--sim", "analytic", "--sweep",
      "task.a_max=0.05,2"], "lqr-wind task.a_max=0.05: trajectory program infeasible"),
    (["campaign", "mpc-wind", "--seeds", "5", "--out", "/etc/hostname/x"], "cannot create"),
    (["campaign", "mpc-wind", "--seeds", "5", "--workers", "0"], "--workers must be >= 1"),
    (["campaign", "mpc-wind", "--seeds", "5", "--dask", "nonsense"], "--dask"),
])
def test_bad_campaign_input_is_one_line_and_exit_2_before_any_episode(
        argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(schedule, "run_chunk", lambda *a: pytest.fail("an episode ran"))
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not list(Path("recordings").rglob("part-*"))


@pytest.mark.dask
def test_an_unreachable_scheduler_is_one_line(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(executors, "DASK_CONNECT_TIMEOUT", "0.3s")
    assert main(["campaign", "mpc-wind", "--seeds", "2", "--sim", "analytic",
                 "--dask", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert "cannot reach the scheduler" in err and err.count("\n") == 1
    assert not Path("recordings/campaigns").exists() or not any(
        Path("recordings/campaigns").iterdir())


def test_configurations_pickle_and_hash_by_what_decides_an_episode():
    import pickle

    config = configurations(["mpc-wind"], overrides=["task.a_max=3"])[0]
    assert isinstance(pickle.loads(pickle.dumps(config)), Configuration)
    again = configurations(["mpc-wind"], overrides=["task.a_max=3.0"])[0]
    assert again.config_hash == config.config_hash
    assert configurations(["mpc-wind"])[0].config_hash != config.config_hash
