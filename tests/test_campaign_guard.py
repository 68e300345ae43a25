"""Nothing lost, nothing mixed: one writer per directory (two real processes racing), the code
version recorded and compared, duplicated or foreign part files, malformed manifests, a deleted
dataset, clashing outputs, and controllers whose rows do not replay."""

import concurrent.futures as cf
import contextlib
import json
import multiprocessing
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from harness.campaign import (
    CODE_COLUMN,
    REPLAYED,
    PartWriter,
    prepare_directory,
    read_rows,
    run_campaign,
    schedule,
    version,
)
from harness.campaign import rows as campaign_rows
from harness.campaign.dataset import sweep_types
from harness.cli import main
from harness.commands import campaign as campaign_command
from harness.errors import ParameterError, UsageError
from harness.parallel import CampaignExecutor
from harness.scenarios import configurations

ROOT = Path(__file__).resolve().parent.parent
QUICK = ["steps=20"]  # 20 intervals on the analytic plant: ~3 ms an episode


@contextlib.contextmanager
def threads(workers=None, dask=None, worker_timeout=None):
    """An executor without processes: these tests are about the directory, not the workers."""
    with cf.ThreadPoolExecutor(workers or 1) as pool:
        yield CampaignExecutor(pool, workers or 1, "threads")


def quick(name="lqr-wind", **kwargs):
    return configurations([name], sim="analytic", overrides=QUICK, **kwargs)


def run(directory, seeds, *, configs=None, **kwargs):
    with threads() as executor:
        return run_campaign(configs or quick(), seeds, directory=directory, executor=executor,
                            **kwargs)


def _contender(directory: str, seeds: int, barrier, results) -> None:
    campaign_command.open_executor = threads
    barrier.wait()
    try:
        code = campaign_command.command(names=["lqr-wind"], seeds=seeds, sim="analytic",
                                        overrides=QUICK, out=directory, resume=True,
                                        record=False, quiet=True)
    except (UsageError, ValueError) as error:
        code = str(error)
    except BaseException as error:  # noqa: BLE001 (said to the parent, which fails on it)
        code = f"unexpected {error!r}"
    results.put(code)


def test_two_campaigns_racing_on_one_directory_lose_and_mix_nothing(tmp_path, capsys):
    context = multiprocessing.get_context("fork")  # two real processes, started together
    outcomes = []
    for round_ in range(8):
        directory = tmp_path / f"race{round_}"
        if round_ % 2:  # half the rounds resume a campaign already on disk
            run(directory, range(3))
        barrier, results = context.Barrier(2), context.Queue()
        racers = [context.Process(target=_contender, args=(str(directory), 12, barrier,
                                                           results)) for _ in range(2)]
        for racer in racers:
            racer.start()
        for racer in racers:  # the timeouts bound a hang only: load slows, never stops them
            racer.join(timeout=600)
            assert racer.exitcode == 0
        codes = [results.get(timeout=60) for _ in racers]
        outcomes += codes
        for code in codes:
            assert code == 0 or "is in use by another campaign" in code, code
        table = read_rows(directory)  # refuses a (config_hash, seed) row written twice
        assert sorted(table.column("seed").to_pylist()) == list(range(12)), codes
        json.loads((directory / "campaign.json").read_text())
        assert not list(directory.rglob("*.partial"))
    assert outcomes.count(0) >= 8  # every round finished its campaign


def test_the_code_version_is_recorded_compared_and_a_mix_is_marked(tmp_path, monkeypatch):
    copy = tmp_path / "checkout"
    for package in ("harness", "controllers"):
        shutil.copytree(ROOT / package, copy / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    assert version.source_hash(copy) == version.source_hash(ROOT)
    with (copy / "harness" / "metrics.py").open("a") as handle:
        handle.write("# an edit\n")
    edited = version.code_version(copy)
    assert edited["sources"] != version.source_hash(ROOT)

    directory = tmp_path / "versions"
    first = run(directory, range(4))
    assert set(first.rows.column(CODE_COLUMN).to_pylist()) == {
        version.version_text(version.current())}
    assert json.loads((directory / "campaign.json").read_text())["code"]["sources"] == \
        version.current()["sources"]
    part = next((directory / "results.parquet").glob("part-*.parquet"))
    assert b"harness_code" in pq.read_schema(part).metadata

    monkeypatch.setattr(version, "current", lambda: {k: edited[k] for k in ("package",
                                                                           "sources")})
    monkeypatch.setattr(version, "current_with_git", lambda: edited)
    monkeypatch.setattr(campaign_rows, "current", version.current)
    monkeypatch.setattr(schedule, "run_chunk", lambda *a: pytest.fail("an episode ran"))
    with pytest.raises(ParameterError, match=r"written by code 0\.1\.0\+src\w{12}.*this is "
                       rf"0\.1\.0\+src{edited['sources']}"):
        run(directory, range(8), resume=True)
    monkeypatch.undo()
    monkeypatch.setattr(version, "current_with_git", lambda: edited)
    monkeypatch.setattr(campaign_rows, "current", lambda: edited)
    # A key the new code adds to the run JSON becomes a column (null on the old rows).
    report = campaign_rows.report
    monkeypatch.setattr(campaign_rows, "report",
                        lambda r, **k: {**report(r, **k), "added_metric": 7.0})
    mixed = run(directory, range(8), resume=True, allow_version_mix=True)
    codes = mixed.rows.column(CODE_COLUMN).to_pylist()
    assert len(set(codes)) == 2 and len(mixed.summary["code_versions"]) == 2
    added = dict(zip(mixed.rows.column("seed").to_pylist(),
                     mixed.rows.column("added_metric").to_pylist(), strict=True))
    assert [added[s] for s in range(8)] == [None] * 4 + [7.0] * 4
    assert json.loads((directory / "campaign.json").read_text())["code"]["mixed"] is True


def test_a_cli_resume_by_other_code_is_one_line_naming_both(tmp_path, monkeypatch, capsys):
    directory = tmp_path / "cli"
    run(directory, range(2))
    manifest = json.loads((directory / "campaign.json").read_text())
    manifest["code"]["sources"] = "0123456789ab"
    (directory / "campaign.json").write_text(json.dumps(manifest))
    monkeypatch.setattr(schedule, "run_chunk", lambda *a: pytest.fail("an episode ran"))
    argv = ["campaign", "lqr-wind", "--sim", "analytic", "--set", *QUICK, "--seeds", "4",
            "--out", str(directory), "--resume", "--no-record"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "0.1.0+src0123456789ab" in err
    assert f"this is {version.version_text(version.current())}" in err
    assert "--allow-version-mix" in err


def test_a_copied_or_foreign_part_file_is_refused_naming_it(tmp_path):
    directory = tmp_path / "dupes"
    run(directory, range(6))
    results = directory / "results.parquet"
    (part,) = results.glob("part-*.parquet")
    shutil.copy(part, results / "part-00007.parquet")
    with pytest.raises(ParameterError, match="part-00000.parquet and part-00007.parquet twice"):
        read_rows(directory)
    with pytest.raises(ParameterError, match="twice"):
        prepare_directory(directory, quick(), resume=True)  # before any episode
    (results / "part-00007.parquet").rename(results / "part-abc.parquet")
    with pytest.raises(ParameterError, match=r"part-abc\.parquet: not a part file"):
        read_rows(directory)
    (results / "part-abc.parquet").unlink()
    (results / "part-00003.parquet").write_bytes(b"not parquet")
    with pytest.raises(ParameterError, match=r"part-00003\.parquet: not a readable Parquet"):
        read_rows(directory)


@pytest.mark.parametrize("text, field", [
    ('{"format": 1}', "field 'configs'"),
    ("[]", "expected a JSON object, got list"),
    ('{"format": 1, "configs": [1, 2], "sweep_keys": []}', "field 'configs[0]'"),
    ('{"format": 2, "configs": []}', "field 'format'"),
    ('{"format": 1, "configs": [{"config": "a", "config_hash": "b"}], "sweep_keys": 3}',
     "field 'sweep_keys'"),
    ('{"format": 1, "configs"', "not valid JSON"),
])
def test_a_malformed_manifest_is_one_line_naming_the_file_and_field(text, field, tmp_path,
                                                                    capsys, monkeypatch):
    directory = tmp_path / "bad"
    (directory / "results.parquet").mkdir(parents=True)
    (directory / "campaign.json").write_text(text)
    monkeypatch.setattr(schedule, "run_chunk", lambda *a: pytest.fail("an episode ran"))
    assert main(["campaign", "lqr-wind", "--sim", "analytic", "--seeds", "2", "--out",
                 str(directory), "--resume", "--no-record"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(directory / "campaign.json") in err and field in err
    assert (directory / "campaign.json").read_text() == text  # nothing rewritten


def test_a_deleted_dataset_is_found_before_any_episode_and_a_late_one_loses_nothing(
        tmp_path, monkeypatch):
    directory = tmp_path / "deleted"
    run(directory, range(3))
    shutil.rmtree(directory / "results.parquet")
    with monkeypatch.context() as patch:
        patch.setattr(schedule, "run_chunk", lambda *a: pytest.fail("an episode ran"))
        with pytest.raises(ParameterError, match="no results.parquet/: the rows were deleted"):
            run(directory, range(6), resume=True)
    # Removed while a campaign runs: the next part recreates it, the buffered rows are kept.
    configs = quick()
    manifest, _ = prepare_directory(tmp_path / "late", configs, resume=False)
    writer = PartWriter(tmp_path / "late", manifest, sweep_types(configs))
    writer.add(campaign_rows.run_chunk(configs[0], [0, 1]))
    shutil.rmtree(tmp_path / "late" / "results.parquet")
    writer.flush(final=True)
    assert read_rows(tmp_path / "late").num_rows == 2


@pytest.mark.parametrize("json_target", ["campaign.json", "summary.json",
                                         "results.parquet/part-99999.parquet", "campaign.rrd",
                                         "results.parquet"])
def test_campaign_json_clashing_with_the_campaigns_own_files_is_refused(
        json_target, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(schedule, "run_chunk", lambda *a: pytest.fail("an episode ran"))
    directory = tmp_path / "own"
    assert main(["campaign", "lqr-wind", "--sim", "analytic", "--seeds", "2", "--out",
                 str(directory), "--json", str(directory / json_target)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "one of the campaign's own files" in err
    assert not directory.exists()


def test_an_empty_out_is_refused(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["campaign", "lqr-wind", "--seeds", "2", "--out", ""]) == 2
    assert "--out is empty" in capsys.readouterr().err
    assert not Path("recordings").exists()


@pytest.mark.parametrize("controller, reproduces", [
    ("user_controllers:make_aging", False),  # state kept across reset
    ("user_controllers:make_jittery", False),  # unseeded randomness
    ("user_controllers:make_brake", True),
])
def test_rows_a_fresh_controller_does_not_reproduce_are_flagged(controller, reproduces,
                                                                tmp_path):
    result = run(tmp_path / "replay", range(8), configs=quick(controller=controller))
    checked = [r for r in result.rows.to_pylist() if r.get(REPLAYED) is not None]
    assert checked, "no row was re-run on a fresh controller"
    flagged = result.summary["not_reproduced"]
    if reproduces:
        assert flagged == [] and all(r[REPLAYED] == 1.0 for r in checked)
    else:
        assert flagged and flagged[0]["config"].startswith("lqr-wind")
        assert any(r[REPLAYED] == 0.0 for r in checked)
        assert "did not reproduce" in campaign_command.warnings(result.summary)[0]


def test_measured_latency_is_not_taken_for_a_non_deterministic_controller(tmp_path):
    """Its holds follow the wall clock (README: not reproducible): no row is re-run."""
    configs = configurations(["lqr-wind"], sim="analytic",
                             overrides=[*QUICK, "timing.latency=measured"])
    result = run(tmp_path / "measured", range(8), configs=configs)
    assert REPLAYED not in result.rows.column_names and result.summary["not_reproduced"] == []
