"""What a campaign spends beyond its episodes: each pool worker starts with the compiled solves
loaded."""

from harness.campaign import open_executor


def _compiled_solves_loaded() -> bool:
    from controllers.mpc import active_set

    kernels = (active_set._solve_from, active_set._solve_from_offset, active_set._solve)
    return all(kernel.signatures for kernel in kernels)


def test_a_pool_worker_starts_with_the_compiled_solves_loaded():
    """Loaded once by the fork server (harness.campaign.preload), not by each worker's first
    episode (~0.3 s a worker)."""
    with open_executor(workers=1) as executor:
        assert executor.submit(_compiled_solves_loaded).result()
