"""python -m harness: parses the command line, dispatches, and maps errors to exit codes.

Each command's work and printed text live in its module of harness.commands. Errors in what
the user typed are one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import contextlib
import os
import select
import sys

import numpy as np
from threadpoolctl import threadpool_limits

# Only what parsing, `list` and `show` need is imported here: each other command imports its
# module when it runs (in its _cmd_ function below), so `--help` and `list` answer without
# loading CVXPY, MuJoCo, numba, pyarrow or Rerun (tests/test_startup.py).
from controllers.trajectory import TrajectoryError
from harness.commands.arguments import parser
from harness.commands.outputs import Outputs
from harness.commands.scenarios import command_list, command_show
from harness.errors import PROG, ControllerError, EstimateError, UsageError
from harness.parallel import start_fork_server

# What each error is to the user, in one table: the first row whose types match wins.
# ValueError covers every refusal of bad input (OutputError, BudgetError, SuiteError,
# ParameterError, the plant's ModelError); FileNotFoundError is said as its own message, any
# other OSError (the file system refused something no check foresaw) as "file: reason".
ERRORS: tuple[tuple[tuple[type[BaseException], ...], str, int], ...] = (
    ((UsageError, ValueError, FileNotFoundError, TrajectoryError), "error", 2),
    ((ControllerError,), "controller error", 1),
    ((EstimateError,), "estimate failed", 1),
    ((OSError,), "error", 2),
)
# `--json -` and `--junit -`: the document on standard output, through this name (files.py
# writes it through descriptor 1, after what was printed before).
STANDARD_OUTPUT = "/dev/stdout"
INTERRUPTED = 130
BROKEN_PIPE = 128 + 13  # SIGPIPE's status, as a shell reports a filter cut short


def _cmd_run(args) -> int:  # run and compare
    from harness.scenarios import resolve

    # Resolved before the episode's code is imported (~2 s of CVXPY, MuJoCo and numba), so a
    # misspelt scenario or key is answered at once; the command resolves them again (ms).
    for name in [args.scenario] if args.command == "run" else args.scenarios:
        resolve(name, args.overrides, sim=args.sim, controller=args.controller,
                requires=args.requires)
    from harness.commands.run import command_compare, command_run  # local: see the imports

    return (command_run if args.command == "run" else command_compare)(args)


def _cmd_check_model(args) -> int:
    from harness import scenarios

    scenarios.with_overrides(scenarios.get(args.scenario), args.overrides)  # as _cmd_run
    from harness.commands.check_model import command_check_model

    return command_check_model(args)


def _pool_early(args) -> None:
    """A pool's fork server preloads (~2 s) while the command imports and checks."""
    if args.dask in (None, "local"):
        start_fork_server()


def _cmd_campaign(args) -> int:
    _pool_early(args)
    from harness.commands.campaign import command as campaign_command

    return campaign_command(
        names=args.scenarios, seeds=args.seeds, first_seed=args.first_seed, sweeps=args.sweep,
        overrides=args.overrides, sim=args.sim, controller=args.controller,
        requires=args.requires, workers=args.workers, dask=args.dask, out=args.out,
        resume=args.resume,
        radius=args.radius, record=not args.no_record, png=args.png, json_path=args.json,
        quiet=args.quiet, html=args.html, allow_version_mix=args.allow_version_mix,
        worker_timeout=args.worker_timeout)


def _cmd_falsify(args) -> int:
    _pool_early(args)
    from harness.commands.search import falsify_command

    return falsify_command(name=args.scenario, fails=args.fails, overrides=args.overrides,
                           sim=args.sim, controller=args.controller, requires=args.requires,
                           budget=args.budget, seed=args.seed, workers=args.workers,
                           dask=args.dask, out=args.out, json_path=args.json,
                           record=not args.no_record, quiet=args.quiet,
                           worker_timeout=args.worker_timeout, outputs=args.outputs,
                           gradient=args.gradient)


def _cmd_estimate(args) -> int:
    _pool_early(args)
    from harness.commands.search import estimate_command

    return estimate_command(name=args.scenario, fails=args.fails, overrides=args.overrides,
                            sim=args.sim, controller=args.controller, requires=args.requires,
                            budget=args.budget, method=args.method, seed=args.seed,
                            level_size=args.level_size, workers=args.workers, dask=args.dask,
                            out=args.out, json_path=args.json, quiet=args.quiet,
                            worker_timeout=args.worker_timeout, outputs=args.outputs,
                            gradient=args.gradient)


def _cmd_validate(args) -> int:
    from harness.validate.suite import load_suite

    # Read before the fork server starts and the command's code is imported (pyarrow, SciPy's
    # stats: ~2 s), so a missing or malformed suite is answered at once; read again there (ms).
    load_suite(args.suite)
    _pool_early(args)
    from harness.commands.validate import command as validate_command

    return validate_command(suite=args.suite, controller=args.controller, seeds=args.seeds,
                            workers=args.workers, dask=args.dask, junit=args.junit,
                            json_path=args.json, out=args.out, quiet=args.quiet,
                            fixed=args.fixed, max_seeds=args.max_seeds,
                            round_size=args.round_size, html=args.html,
                            worker_timeout=args.worker_timeout, overrides=args.overrides)


def _cmd_tune(args) -> int:
    _pool_early(args)
    from harness.commands.tune import command as tune_command

    return tune_command(args)


def _cmd_view(args) -> int:
    from harness.commands.view import command as view_command

    return view_command(path=args.path, port=args.port)


COMMANDS = {"list": command_list, "show": command_show, "run": _cmd_run,
            "compare": _cmd_run, "campaign": _cmd_campaign,
            "validate": _cmd_validate, "check-model": _cmd_check_model,
            "falsify": _cmd_falsify, "estimate": _cmd_estimate, "tune": _cmd_tune,
            "view": _cmd_view}


def _message(error: BaseException) -> str:
    if isinstance(error, OSError) and not isinstance(error, FileNotFoundError):
        where = f"{error.filename}: " if error.filename else ""
        return f"{where}{error.strerror or error}"
    return str(error)


def main(argv: list[str] | None = None) -> int:
    np.set_printoptions(precision=4, suppress=True)
    outputs = Outputs()
    try:
        args = parser().parse_args(argv)
        args.outputs = outputs
        # With a document on standard output, what the command prints for a reader (its
        # table, its "wrote" lines) goes to stderr: stdout then holds the document alone.
        printed = (contextlib.redirect_stdout(sys.stderr) if _to_standard_output(args)
                   else contextlib.nullcontext())
        # OpenBLAS threads on 20 x 20 MPC matrices spin the other core and double the solve
        # time (measured 300 vs 174 us); a run is one thread, campaigns add processes.
        with threadpool_limits(limits=1, user_api="blas"), printed:
            code = COMMANDS[args.command](args)
        sys.stdout.flush()  # a reader gone shows here, in the handlers below, not at exit
        return code
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; {outputs.report() or 'no file was written'}",
              file=sys.stderr)
        return INTERRUPTED
    except BrokenPipeError as error:
        if not _stdout_gone():  # another pipe (a Dask connection): an error like any other
            return _report(error, outputs)
        # The reader went away (`show mpc-wind | head`): as any Unix filter, stop quietly with
        # SIGPIPE's status. Standard output goes to /dev/null first, or the interpreter's own
        # flush at exit would raise again ("Exception ignored ... BrokenPipeError").
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return BROKEN_PIPE
    except Exception as error:
        return _report(error, outputs)


def _to_standard_output(args) -> bool:
    """`--json -` or `--junit -` (any command's): True, and the option set to standard output.

    Raises:
      UsageError: `--html -` (a report is a directory), or two documents on standard output.
    """
    if getattr(args, "html", None) == "-":
        raise UsageError("--html -: a report is a directory of files, which standard output "
                         "cannot hold; give a directory name (- is accepted by --json and "
                         "--junit)")
    dashed = [flag for flag in ("json", "junit") if getattr(args, flag, None) == "-"]
    if len(dashed) > 1:
        raise UsageError("--json - and --junit - both name standard output; give one of them "
                         "a file")
    for flag in dashed:
        setattr(args, flag, STANDARD_OUTPUT)
    return bool(dashed)


def _report(error: Exception, outputs: Outputs) -> int:
    """The error's one line on stderr (with the files written so far) and its exit code; an
    error no row of ERRORS names is a bug, raised with its traceback."""
    for types, kind, code in ERRORS:
        if isinstance(error, types):
            files = outputs.report()
            text = " ".join(_message(error).split())  # one line, whatever the message held
            print(f"{PROG}: {kind}: {text}{f' ({files})' if files else ''}", file=sys.stderr)
            return code
    raise error


def _stdout_gone() -> bool:
    """Standard output is a pipe whose reader has closed it (poll reports an error on it)."""
    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & select.POLLERR for _, events in poll.poll(0))
    except (AttributeError, ValueError, OSError):  # no poll (Windows), or no real stdout
        return False


def entry() -> None:
    """`python -m harness` and the `freeflyer` script: main(), then the exit.

    An interrupted campaign abandoned its process pool (its workers killed mid-chunk, what
    finished already written): the interpreter's exit would then join the pool's manager
    thread, which can wait forever on a pipe no worker writes to again (seen under load on a
    second Ctrl-C). Then nothing is left to flush but the standard streams.
    """
    code = main()
    if code == INTERRUPTED:
        sys.stdout.flush()
        sys.stderr.flush()
        # os._exit skips the atexit hook that unlinks the pool's semaphores and tells the
        # resource tracker so; the tracker would then print "leaked semaphore objects" after
        # our one line. Run just those finalizers (exit priority >= 0: the semaphores' and
        # queues' closing, none of which joins a thread).
        from multiprocessing import util

        util._run_finalizers(0)
        os._exit(code)
    sys.exit(code)
