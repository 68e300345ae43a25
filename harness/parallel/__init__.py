"""Running episodes in parallel, below every command that does: campaigns, searches, validate
and tune all run on these executors and workers.

  executors  CampaignExecutor (a process pool or Dask behind one concurrent.futures
             interface, or this process: inline_executor), open_executor, check_workers, the
             fork server and what it preloads
  workers    the pool's initializer: SIGINT left to the parent, killed with it, handed the
             plans the parent solved (a worker then needs no CVXPY for them)
  preload    what the fork server imports once, so every worker forks with it
  setups     a worker's cached Setup per configuration, and its one BLAS thread
"""

from harness.parallel.executors import (
    WORKER_TIMEOUT,
    CampaignExecutor,
    InlineExecutor,
    check_workers,
    inline_executor,
    open_executor,
    preloaded_context,
    start_fork_server,
    start_method,
)

__all__ = ["WORKER_TIMEOUT", "CampaignExecutor", "InlineExecutor", "check_workers",
           "inline_executor", "open_executor", "preloaded_context", "start_fork_server",
           "start_method"]
