"""What a campaign spends beyond its episodes: each pool worker starts with the compiled solves
loaded, the last chunks are short (the workers finish together), and about one episode in
REPLAY_EVERY is re-run on a fresh controller, not one a chunk."""

from test_campaign_guard import quick, run

from harness.campaign import MAX_CHUNK, REPLAYED
from harness.campaign.chunks import REPLAY_EVERY, chunk_sizes, replay_chunks
from harness.parallel import open_executor


def _compiled_solves_loaded() -> bool:
    from controllers.mpc import active_set

    kernels = (active_set._solve_from, active_set._solve_from_offset, active_set._solve)
    return all(kernel.signatures for kernel in kernels)


def test_a_pool_worker_starts_with_the_compiled_solves_loaded():
    """Loaded once by the fork server (harness.parallel.preload), not by each worker's first
    episode (~0.3 s a worker)."""
    with open_executor(workers=1) as executor:
        assert executor.submit(_compiled_solves_loaded).result()


def test_chunks_shrink_toward_the_end_so_that_the_workers_finish_together():
    sizes = chunk_sizes(600, 2)
    assert sum(sizes) == 600 and sizes[:16] == [MAX_CHUNK] * 16
    assert sizes == sorted(sizes, reverse=True) and sizes[-7:] == [1] * 7
    assert chunk_sizes(3, 4) == [1, 1, 1]


def test_about_one_chunk_in_replay_every_episodes_is_checked():
    # The chunks holding seed number 50, 150, ...: 6 checks in 600 seeds, not one a chunk.
    sizes = chunk_sizes(600, 2)
    checked = replay_chunks(sizes)
    assert len(checked) == 600 // REPLAY_EVERY and 0 not in checked
    assert max(checked) < len(sizes) - 10  # none among the last chunks
    # Fewer seeds than the stride: still one check, on the last chunk.
    assert replay_chunks([2, 2, 1, 1]) == {3}
    assert replay_chunks([1]) == {0}


def test_a_campaign_re_runs_one_seed_in_replay_every_spread_over_its_chunks(tmp_path):
    result = run(tmp_path / "c", range(400), configs=quick(controller="user_controllers:"
                                                                      "make_brake"))
    rows = result.rows.to_pylist()
    checked = sorted(r["seed"] for r in rows if r.get(REPLAYED) is not None)
    # One worker: chunks of 25 seeds, then shorter; the last seed of the chunks holding seed
    # 50, 150, 250 and 350 is re-run (the fourth of those chunks is 344-357).
    assert checked == [74, 174, 274, 357]
    assert len(checked) == 400 // REPLAY_EVERY
    assert all(r[REPLAYED] == 1.0 for r in rows if r["seed"] in checked)


def test_rounds_of_a_resumed_campaign_check_one_episode_in_replay_every_too(tmp_path):
    """validate's rounds resume a directory 5 seeds at a time: the first checks one seed (none
    there was checked), the rest only where the count passes episode 50, 150, ... (each round
    re-ran one seed before: 1 in 5)."""
    configs = quick(controller="user_controllers:make_brake")
    for n in range(5, 65, 5):
        result = run(tmp_path / "c", range(n), configs=configs, resume=True)
    rows = result.rows.to_pylist()
    # One worker: 5 new seeds are chunks of 2, 1, 1, 1; the first round's last (seed 4), and
    # the chunk holding episode 50 (seeds 50-51) re-run their last seed.
    assert sorted(r["seed"] for r in rows if r.get(REPLAYED) is not None) == [4, 51]
    assert replay_chunks([2, 1, 1, 1], start=5, ensure=False) == set()
    assert replay_chunks([2, 1, 1, 1], start=49, ensure=False) == {0}
    assert replay_chunks([2, 1, 1, 1], start=5) == {3}
