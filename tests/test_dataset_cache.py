"""read_rows reads a part file once while it stays the same file (harness.campaign.dataset's
cache), and again when it changes: a sequential validate resumes every directory each round,
and re-read all of its parts twice a round."""

import concurrent.futures as cf

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from harness.campaign import dataset, read_rows, run_campaign
from harness.parallel import CampaignExecutor
from harness.scenarios import configurations


def campaign(directory, seeds):
    """An analytic campaign of 20 intervals (~3 ms an episode) in threads: one part a run."""
    with cf.ThreadPoolExecutor(1) as pool:
        run_campaign(configurations(["lqr-wind"], sim="analytic", overrides=["steps=20"]),
                     seeds, directory=directory, executor=CampaignExecutor(pool, 1, "threads"),
                     resume=True)


@pytest.fixture
def opened(monkeypatch):
    """The part files pyarrow opens, in order."""
    paths = []
    real = pq.ParquetFile

    def counting(path, *args, **kwargs):
        paths.append(path.name)
        return real(path, *args, **kwargs)

    monkeypatch.setattr(dataset.pq, "ParquetFile", counting)
    return paths


def test_a_resumed_directory_reads_only_its_new_part(tmp_path, opened):
    campaign(tmp_path / "c", range(3))
    first = read_rows(tmp_path / "c")
    campaign(tmp_path / "c", range(5))  # a round more: resume reads part 0, writes part 1
    assert read_rows(tmp_path / "c").num_rows == 5
    assert sorted(read_rows(tmp_path / "c", columns=["seed"]).column("seed").to_pylist()) == [
        0, 1, 2, 3, 4]  # rows in the order their chunks finished
    assert first.num_rows == 3
    # Each part opened once, whichever columns were asked; the path arrays only on request.
    assert sorted(opened) == ["part-00000.parquet", "part-00001.parquet"]
    assert "path_x" not in read_rows(tmp_path / "c").column_names
    assert read_rows(tmp_path / "c", arrays=True).column("path_x").length() == 5


def test_a_part_replaced_under_its_name_is_read_again(tmp_path, opened):
    campaign(tmp_path / "c", range(3))
    part = tmp_path / "c" / "results.parquet" / "part-00000.parquet"
    seeds = read_rows(tmp_path / "c", columns=["seed"]).column("seed").to_pylist()
    assert sorted(seeds) == [0, 1, 2]  # in the order their chunks finished
    # Another file under the same name (a copy put back, an edit): its rows, not the cache's.
    table = pq.read_table(part)
    seeds = pa.array([s + 10 for s in seeds], type=table.schema.field("seed").type)
    pq.write_table(table.set_column(table.schema.get_field_index("seed"), "seed", seeds),
                   tmp_path / "new.parquet")
    (tmp_path / "new.parquet").replace(part)
    assert sorted(read_rows(tmp_path / "c", columns=["seed"]).column("seed").to_pylist()) == [
        10, 11, 12]


def test_the_cache_holds_at_most_its_rows(tmp_path, monkeypatch):
    monkeypatch.setattr(dataset, "CACHE_ROWS", 4)
    campaign(tmp_path / "a", range(3))
    campaign(tmp_path / "b", range(3))
    read_rows(tmp_path / "a")
    read_rows(tmp_path / "b")  # 6 rows: a's part, the least recently read, goes
    held = {path.parent.parent.name for path in dataset._CACHE}
    assert held == {"b"} and dataset._cached_rows == 3
