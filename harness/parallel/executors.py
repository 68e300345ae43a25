"""Executors: a process pool or Dask behind one concurrent.futures interface.

The only module that imports dask and distributed (lazily: they are an optional extra).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import multiprocessing
import os
import pickle
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures.process import BrokenProcessPool

from harness.errors import PROG, ParameterError, one_line
from harness.parallel.workers import worker_started

DASK_CONNECT_TIMEOUT = "10s"
WORKER_TIMEOUT = 120.0  # s a Dask scheduler may have no workers before a campaign gives up


def start_method() -> str:
    """forkserver where there is one (Linux, macOS), else spawn.

    Not fork: the parent may hold threads (Rerun's and tqdm's, a Dask client's loop) and BLAS
    pools that a forked child inherits in whatever state they were, which can deadlock. The
    fork server is a clean process that imports the harness once (preloaded below) and forks
    each worker from there, so a worker starts in milliseconds instead of re-importing CVXPY
    and MuJoCo as spawn would (~1.5 s each).
    """
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


# The process that starts the fork server, as the server's environment tells it: the server's
# parent may have exited by the time its preload runs (harness.parallel.preload).
STARTED_BY = "HARNESS_FORK_SERVER_OF"


def preloaded_context() -> multiprocessing.context.BaseContext:
    context = multiprocessing.get_context(start_method())
    if context.get_start_method() == "forkserver":
        # Takes effect when the fork server starts (once per process).
        context.set_forkserver_preload(["harness.parallel.preload"])
        os.environ[STARTED_BY] = str(os.getpid())
    return context


def start_fork_server() -> None:
    """Start the pool's fork server now: it preloads in its own process (~1.5 s of imports and
    numba's set-up) while the caller still imports and checks, instead of after that."""
    if preloaded_context().get_start_method() == "forkserver":
        from multiprocessing import forkserver

        forkserver.ensure_running()


class CampaignExecutor:
    """A concurrent.futures.Executor and what the scheduler needs to know about it.

    Attributes:
      executor: submit(fn, *args) -> concurrent.futures.Future.
      workers: processes that run chunks at once.
      description: for the log line ("2 worker processes", "Dask at tcp://...").
      deaths: the exceptions a future raises when its worker died, or its arguments or result
        could not cross to or from it: the scheduler re-runs such a chunk. Any other exception
        from a chunk is a bug of the harness (run_chunk makes an episode's errors rows), and
        propagates.
    """

    def __init__(self, executor: cf.Executor, workers: int, description: str,
                 restart: Callable[[], cf.Executor] | None = None,
                 live_workers: Callable[[], int] | None = None,
                 worker_timeout: float = WORKER_TIMEOUT,
                 deaths: tuple[type[BaseException], ...] = ()):
        self.executor, self.workers, self.description = executor, workers, description
        self.deaths = (BrokenProcessPool, pickle.PicklingError, *deaths)
        self._restart = restart
        self.abandoned = False
        # A cluster's workers come and go: how many are there now (None: a pool's are ours),
        # and how long the scheduler waits with none before it gives up.
        self.live_workers = live_workers
        self.worker_timeout = worker_timeout

    def submit(self, fn, *args) -> cf.Future:
        return self.executor.submit(fn, *args)

    def results(self, futures: list[cf.Future]) -> list:
        """Each future's result, in order; on a cluster that has had no workers for
        worker_timeout seconds, ParameterError (see no_workers) instead of waiting forever."""
        if self.live_workers is None:
            return [future.result() for future in futures]
        out, since = [], None
        for future in futures:
            while True:
                try:
                    out.append(future.result(timeout=WORKER_POLL))
                    since = None
                    break
                except cf.TimeoutError:
                    since = no_workers(self, since)
        return out

    def restart(self) -> None:
        """After a worker process died: a process pool is broken for good and is replaced;
        Dask replaces its workers itself."""
        if self._restart is not None:
            self.executor.shutdown(wait=False, cancel_futures=True)
            self.executor = self._restart()


    def abandon(self) -> None:
        """Stop now (an interrupted campaign): cancel what waits and kill the pool's worker
        processes in the middle of their chunks; nothing is waited for."""
        self.abandoned = True
        # The pool's own processes (a private attribute, read before shutdown clears it).
        processes = list((getattr(self.executor, "_processes", None) or {}).values())
        for process in processes:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                process.kill()
        self.executor.shutdown(wait=False, cancel_futures=True)


class InlineExecutor(cf.Executor):
    """Runs each submitted call at once, in this process: for controllers that exist only here
    (harness.experiment.register_local), which no worker process could import."""

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        future: cf.Future = cf.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as error:  # noqa: BLE001 - the future carries it, as a pool's does
            if isinstance(error, (KeyboardInterrupt, SystemExit)):
                raise
            future.set_exception(error)
        return future


def inline_executor() -> CampaignExecutor:
    """One "worker": this process (InlineExecutor)."""
    return CampaignExecutor(InlineExecutor(), 1, "this process")


WORKER_POLL = 2.0  # s between looks at a cluster's workers while nothing finishes


def no_workers(executor: CampaignExecutor, since: float | None, progress=None) -> float | None:
    """While nothing finishes on a cluster: since when it has had no workers (None: it has
    some). Says once that it waits (on `progress`, a harness.campaign.Progress, or stderr);
    gives up after worker_timeout.

    Raises:
      ParameterError: no workers for worker_timeout seconds.
    """
    if executor.live_workers is None or executor.live_workers() > 0:
        return None
    now = time.monotonic()
    if since is None:
        message = (f"{PROG}: waiting for workers: {executor.description} has none (giving "
                   f"up after {executor.worker_timeout:g} s)")
        if progress is not None:
            progress.write(message)
        else:
            print(message, file=sys.stderr, flush=True)
        return now
    if now - since > executor.worker_timeout:
        raise ParameterError(f"`dask`: {executor.description} has had no workers for "
                             f"{executor.worker_timeout:g} s; start some (dask worker ADDRESS "
                             f"--nthreads 1), or raise `worker_timeout`")
    return since


def check_workers(workers: int | None, dask: str | None = None) -> None:
    """Raises ParameterError: `workers` given and below 1, or given with a scheduler's
    address (whose workers are the cluster's)."""
    if workers is not None and workers < 1:
        raise ParameterError(f"`workers` must be >= 1, got {workers}")
    if dask is not None and dask != "local" and workers is not None:
        raise ParameterError(f"`workers` {workers}: the workers of `dask` {dask} are the "
                             f"cluster's (started with dask worker); leave `workers` out")


@contextlib.contextmanager
def open_executor(*, workers: int | None = None, dask: str | None = None,
                  worker_timeout: float = WORKER_TIMEOUT) -> Iterator[CampaignExecutor]:
    """A process pool of `workers` (default: the cores), or Dask: "local" starts a LocalCluster
    of `workers` single-threaded worker processes, "tcp://HOST:PORT" connects to a scheduler.

    Args:
      worker_timeout: s a Dask scheduler may have no workers (none yet, or all died) before
        the campaign gives up; it says it is waiting meanwhile.

    Raises:
      ParameterError: workers < 1, `workers` with a scheduler's address (its workers are the
        cluster's), Dask not installed, or the scheduler cannot be reached.
    """
    check_workers(workers, dask)
    if not (isinstance(worker_timeout, (int, float)) and worker_timeout > 0):
        raise ParameterError(f"`worker_timeout` must be a number of seconds > 0, got "
                             f"{worker_timeout!r}")
    if dask is None:
        count = workers or os.cpu_count() or 1
        context = preloaded_context()

        def pool() -> cf.Executor:
            # The plans this process has solved (a campaign checks every configuration's
            # before it runs) go to each worker as it starts.
            from controllers.trajectory import known_plans

            return cf.ProcessPoolExecutor(max_workers=count, mp_context=context,
                                          initializer=worker_started,
                                          initargs=(os.getpid(), known_plans()))

        executor = CampaignExecutor(pool(), count, f"{count} worker process"
                                    f"{'es' if count > 1 else ''}", restart=pool)
        try:
            yield executor
        finally:
            executor.executor.shutdown(wait=not executor.abandoned, cancel_futures=True)
        return
    with _dask_executor(dask, workers, worker_timeout) as executor:
        yield executor


@contextlib.contextmanager
def _dask_executor(dask: str, workers: int | None,
                   worker_timeout: float) -> Iterator[CampaignExecutor]:
    """open_executor's Dask half: a LocalCluster of our own, or a scheduler's client."""
    try:
        import distributed
    except ImportError:
        raise ParameterError("`dask` needs the dask extra: pip install -e '.[dask]'") from None
    with contextlib.ExitStack() as stack:
        if dask == "local":
            import dask as dask_config

            count = workers or os.cpu_count() or 1
            # Dask's nannies start workers by spawn; from our preloaded fork server instead,
            # they start with the harness imported (seconds saved per worker).
            stack.enter_context(dask_config.config.set(
                {"distributed.worker.multiprocessing-method": preloaded_context()
                 .get_start_method()}))
            # Free ports for the scheduler and its HTTP server, not 8786 and 8787: when another
            # cluster holds those, Dask's "already in use" warning is not ours to print.
            # silence_logs=ERROR: the workers' warnings are Dask's bookkeeping (an interrupt
            # prints one per cancelled chunk); their errors still show.
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=count, threads_per_worker=1, processes=True,
                dashboard_address=":0", scheduler_port=0, silence_logs=logging.ERROR))
            client = stack.enter_context(distributed.Client(cluster))
            description = f"Dask LocalCluster of {count} worker processes"
        else:
            try:
                client = stack.enter_context(
                    distributed.Client(dask, timeout=DASK_CONNECT_TIMEOUT))
            except (OSError, ValueError, TypeError) as error:
                raise ParameterError(f"`dask` {dask}: cannot reach the scheduler: "
                                 f"{one_line(error)}") from None
            count = sum(w.get("nthreads", 1)
                        for w in client.scheduler_info()["workers"].values()) or 1
            description = f"Dask at {dask} ({count} worker threads)"
        # pure=False: a chunk re-run after a worker died must run again, not be deduplicated.
        try:
            # A task whose workers kept dying is KilledWorker; one whose connection to the
            # scheduler dropped is CommClosedError (an OSError).
            yield CampaignExecutor(client.get_executor(pure=False), count, description,
                                   live_workers=lambda: len(client.nthreads()),
                                   worker_timeout=worker_timeout,
                                   deaths=(distributed.KilledWorker,
                                           distributed.comm.CommClosedError))
        except KeyboardInterrupt:
            # Closing the client cancels the running chunks, and Dask and Tornado log each
            # cancelled future with its traceback: an interrupt's one line is ours to print.
            for name in ("distributed", "tornado"):
                logging.getLogger(name).setLevel(logging.CRITICAL + 1)
            raise

