"""What a campaign spends beyond its episodes: each pool worker starts with the compiled solves
loaded, and about one episode in REPLAY_EVERY is re-run on a fresh controller, not one a
chunk."""

from test_campaign_guard import quick, run

from harness.campaign import REPLAYED, open_executor, schedule
from harness.campaign.schedule import REPLAY_EVERY, replay_chunks


def _compiled_solves_loaded() -> bool:
    from controllers.mpc import active_set

    kernels = (active_set._solve_from, active_set._solve_from_offset, active_set._solve)
    return all(kernel.signatures for kernel in kernels)


def test_a_pool_worker_starts_with_the_compiled_solves_loaded():
    """Loaded once by the fork server (harness.campaign.preload), not by each worker's first
    episode (~0.3 s a worker)."""
    with open_executor(workers=1) as executor:
        assert executor.submit(_compiled_solves_loaded).result()


def test_about_one_chunk_in_replay_every_episodes_is_checked():
    assert replay_chunks(24, 25) == {2, 6, 10, 14, 18, 22}  # 600 seeds: 6 checks, not 22
    assert replay_chunks(40, 25) == set(range(2, 40, 4))
    # Too few chunks for the stride: still one check, on the last chunk.
    assert replay_chunks(4, 2) == {3}
    assert replay_chunks(1, 1) == {0}
    assert replay_chunks(8, 1) == {7}


def test_a_campaign_re_runs_one_seed_in_replay_every_spread_over_its_chunks(tmp_path):
    result = run(tmp_path / "c", range(400), configs=quick(controller="user_controllers:"
                                                                      "make_brake"))
    rows = result.rows.to_pylist()
    checked = sorted(r["seed"] for r in rows if r.get(REPLAYED) is not None)
    # One worker: chunks of 25 seeds; the last seed of chunks 2, 6, 10 and 14 is re-run.
    assert schedule.chunk_size(400, 1) == 25
    assert checked == [74, 174, 274, 374]
    assert len(checked) == 400 // REPLAY_EVERY
    assert all(r[REPLAYED] == 1.0 for r in rows if r["seed"] in checked)
