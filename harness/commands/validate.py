"""`python -m harness validate`: the only module of the package that prints or names a flag."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from harness import robots
from harness.campaign import MAX_EPISODES
from harness.campaign.dataset import RESULTS
from harness.campaign.progress import Progress
from harness.commands.preamble import check_executor_options, distinct, refuse_inside
from harness.errors import PROG, flags_named
from harness.files import check_writable, write_text
from harness.parallel import WORKER_TIMEOUT
from harness.seeds import count_problem
from harness.validate.check import configuration_of, controllers_of
from harness.validate.report import json_report, junit_xml, table_text
from harness.validate.run import plan, validate
from harness.validate.suite import load_suite, under_test_of

# The library's parameters as this command's flags (harness.errors.ParameterError).
FLAGS = {"seeds": "--seeds", "workers": "--workers", "dask": "--dask", "directory": "--out",
         "worker_timeout": "--worker-timeout"}


def command(*, suite: str | None, controller: str | None, seeds: int | None,
            workers: int | None, dask: str | None, junit: str | None, json_path: str | None,
            out: str | None, quiet: bool, html: str | None = None, fixed: bool = False,
            max_seeds: int | None = None, round_size: int | None = None,
            worker_timeout: float = WORKER_TIMEOUT, overrides: Sequence[str] = ()) -> int:
    """`python -m harness validate`: 0 when nothing FAILs, 1 when something does.

    Bad input (a malformed suite, an unwritable output, a controller that cannot be loaded)
    raises before any episode runs; the CLI makes it one line and exit code 2.
    """
    loaded = load_suite(suite)
    under_test = controller or under_test_of(loaded)
    if seeds is not None and count_problem(seeds) is not None:
        raise ValueError(f"--seeds {count_problem(seeds)}")
    for flag, value in (("--max-seeds", max_seeds), ("--round", round_size)):
        if value is not None and count_problem(value) is not None:
            raise ValueError(f"{flag} {count_problem(value)}")
    for flag, value in (("--seeds", seeds), ("--max-seeds", max_seeds), ("--round", round_size)):
        if value is not None and value > MAX_EPISODES:  # before anything is sized by it
            raise ValueError(f"{flag} {value} is over the limit of {MAX_EPISODES} episodes a "
                             f"campaign holds")
    for check in loaded.checks:  # the controller under test must resolve in every check
        try:
            for name in controllers_of(check, under_test):
                configuration_of(check, name)
        except ValueError as error:
            raise ValueError(f"check {check.name!r}: {error}") from None
    try:  # and --set in every check, on the configurations it applies to (validate's plan)
        plan(loaded, under_test, tuple(overrides))
    except ValueError as error:
        said = " ".join(str(error).split())
        raise ValueError(said if said.startswith("--set") else f"--set: {said}") from None
    if under_test not in robots.builtin_controllers():
        from harness.experiment import probe_factory

        probe_factory(under_test)  # no module, or no controller made: now, in one line
    check_executor_options(workers, dask, worker_timeout)
    distinct({"--junit": junit, "--json": json_path})
    if out is not None:  # a report inside --out's campaigns (DIR/seeds-N/) would replace one
        for flag, path in (("--junit", junit), ("--json", json_path)):
            refuse_inside(path, flag, out, f"--out {out}",
                          owned=lambda entry: entry.startswith("seeds-"),
                          what="among its campaigns (seeds-N/)")
    for path in (junit, json_path):
        if path is not None:
            check_writable(path)
    if html is not None:
        from harness.html_report import check_target

        check_target(html, inside={"--json": json_path, "--junit": junit, "--out": out})
    try:
        with flags_named(FLAGS):
            report = validate(loaded, controller=under_test, seeds=seeds, workers=workers,
                              dask=dask, directory=out, progress=None if quiet else Progress(),
                              fixed=fixed, max_seeds=max_seeds, round_size=round_size,
                              worker_timeout=worker_timeout, overrides=overrides)
    except KeyboardInterrupt:
        if out is None:  # the campaigns were in a temporary directory, gone with it
            raise
        print(f"{PROG}: {_interrupted(out, fixed)}", file=sys.stderr)
        return 130
    # Every file first, then the table: a reader that goes away early (`| head`) cuts the
    # printing short, never a report CI then finds missing.
    wrote = []
    if json_path is not None:
        write_text(json_path, json_report(report))
        wrote.append(f"wrote {json_path}")
    if junit is not None:
        write_text(junit, junit_xml(report))
        wrote.append(f"wrote {junit}")
    if html is not None:
        from harness.html_report import write_validate_report

        wrote.append(f"wrote {write_validate_report(html, report)}  (open it from disk, or: "
                     f"python -m harness view {html})")
    print("\n".join([table_text(report), *wrote]))
    return 1 if report.failed else 0


def _interrupted(out: str, fixed: bool) -> str:
    """Ctrl-C's line with --out: what DIR keeps (as `campaign --out` says it), no report."""
    what = "episode" if fixed else "round"
    if not any(Path(out).glob(f"*/{RESULTS}/part-*")):
        return f"interrupted before any {what} finished; no report was written"
    return (f"interrupted; the finished {what}s are kept in {out} (run the same command to "
            f"resume); no report was written")
