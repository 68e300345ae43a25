"""`python -m harness campaign`: the only module of the package that prints, returns an exit
code or names a command-line flag."""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from controllers.trajectory import TrajectoryError
from harness import robots
from harness.campaign.dataset import (
    LOCK,
    MANIFEST,
    RECORDING,
    RESULTS,
    SUMMARY,
    exclusive,
    prepare_directory,
    remove_empty,
)
from harness.campaign.directory import default_directory
from harness.campaign.progress import Progress
from harness.campaign.schedule import CampaignResult, run_campaign
from harness.campaign.size import check_budgets, check_size
from harness.commands.preamble import check_executor_options, refuse_inside
from harness.errors import PROG, ParameterError, flags_named
from harness.experiment import prepare
from harness.files import check_writable, json_text, write_text
from harness.parallel import WORKER_TIMEOUT, open_executor
from harness.requirements import warnings as warnings_of
from harness.scenarios import Configuration, configurations, parse_sweep
from harness.seeds import seed_range

# The library's parameters as this command's flags (harness.errors.ParameterError).
FLAGS = {"seeds": "--seeds", "first_seed": "--first-seed", "sweep": "--sweep",
         "overrides": "--set", "sim": "--sim", "workers": "--workers", "dask": "--dask",
         "directory": "--out", "resume": "--resume", "radius": "--radius",
         "allow_version_mix": "--allow-version-mix", "worker_timeout": "--worker-timeout"}


def command(*, names: Sequence[str], seeds: int, first_seed: int = 0,
            sweeps: Sequence[str] = (), overrides: Sequence[str] = (), sim: str | None = None,
            controller: str | None = None, requires: Sequence[str] = (),
            workers: int | None = None, dask: str | None = None,
            out: str | None = None, resume: bool = False, radius: float | None = None,
            record: bool = True, png: bool = False, json_path: str | None = None,
            quiet: bool = False, html: str | None = None, allow_version_mix: bool = False,
            worker_timeout: float = WORKER_TIMEOUT) -> int:
    """`python -m harness campaign`: validate everything, run, write and print the outputs.

    Raises:
      ValueError: bad input, before any episode runs (the CLI prints it as one line, exit 2).
    """
    with flags_named(FLAGS):
        seed_span = seed_range(first_seed, seeds)
        if radius is not None and not (math.isfinite(radius) and radius > 0):
            raise ParameterError(f"`radius` must be a number > 0, got {radius}")
        parsed = [parse_sweep(s) for s in sweeps]
        configs = configurations(names, sweeps=parsed, overrides=overrides, sim=sim,
                                 controller=controller, requires=requires)
        if radius is None:  # the robot's own "close to the goal" (a campaign flies one robot)
            radius = robots.get(configs[0].scenario.robot).arrives_radius
        check_size(len(configs), seed_span)
        check_executor_options(workers, dask, worker_timeout)
        _workers_note(workers, dask)
        check_budgets(configs)  # before a plan is built: task.K=2000000 would not fit
        _prepare_all(configs)
        # Each requirement's warning once, however many configurations share it.
        for text in dict.fromkeys(w for c in configs for w in warnings_of(c.scenario)):
            print(f"{PROG}: warning: {text}", file=sys.stderr)
        if out is not None and not out.strip():
            raise ParameterError("`directory` is empty; give a directory, or leave --out out "
                                 "for the default")
        directory = Path(out) if out else default_directory(names, parsed, [*overrides,
                                                                            *requires], sim,
                                                            controller, seed_span)
        if json_path:
            _own_files_refused(json_path, directory, record=record)
            check_writable(json_path)
        if html:
            from harness.html_report import check_target

            check_target(html, inside={"--json": json_path, "--out": str(directory)})
        if png:
            from harness.plot import require_matplotlib

            require_matplotlib()
        # DIR is held before anything in it is read, made or removed: a second campaign there
        # is refused as "in use" and touches nothing of the first's.
        with exclusive(directory):
            result = _run_held(configs, seed_span, directory, resume=resume, workers=workers,
                               dask=dask, radius=radius, quiet=quiet,
                               allow_version_mix=allow_version_mix,
                               worker_timeout=worker_timeout)
            if result is None:
                return 130
            _write_outputs(result, directory, record=record, png=png, json_path=json_path,
                           radius=radius, html=html)
    from harness import stats  # as in schedule: not in the workers' preloaded imports

    # The numbers are written either way; an episode that raised or diverged is a failure of
    # the configuration, not a statistic, so the exit code says so.
    broken = stats.broken_count(result.summary)
    if broken:
        print(f"{PROG}: {broken} episode(s) raised or diverged (see errors and diverged "
              f"above)", file=sys.stderr)
        return 1
    # So is a plant that is not its planning model where the scenario says it is: its
    # figures are not the physics' (run --strict, compare and validate say so too).
    wrong = sum(c["not_conforming"] for c in result.summary["configs"])
    if wrong:
        print(f"{PROG}: {wrong} episode(s) ran on a plant that is not its planning model "
              f"(see NOT CONFORMING above)", file=sys.stderr)
        return 1
    return 0


def _run_held(configs: Sequence[Configuration], seed_span: range, directory: Path, *,
              resume: bool, workers: int | None, dask: str | None, radius: float,
              quiet: bool, allow_version_mix: bool,
              worker_timeout: float) -> CampaignResult | None:
    """The campaign, DIR held; None when interrupted (what finished is on disk, said)."""
    manifest_existed = (directory / MANIFEST).is_file()
    try:
        # Refusals (a non-empty DIR, another campaign's) come now, before Dask is reached; the
        # run below then reopens the directory this call has just made or checked.
        prepare_directory(directory, configs, resume=resume,
                          allow_version_mix=allow_version_mix)
        progress = None if quiet else Progress()
        with open_executor(workers=workers, dask=dask,
                           worker_timeout=worker_timeout) as executor:
            return run_campaign(configs, seed_span, directory=directory, executor=executor,
                                resume=True, radius=radius, progress=progress,
                                allow_version_mix=allow_version_mix, held=True)
    except KeyboardInterrupt as interrupt:
        written = getattr(interrupt, "written", None)
        done = "" if written is None else f"{written} episode(s) this run wrote are "
        print(f"{PROG}: interrupted; {done or 'the finished episodes are '}in {directory}: "
              f"the same command with --resume runs the rest", file=sys.stderr)
        return None
    except ValueError:
        if not manifest_existed and not any((directory / RESULTS).glob("part-*")):
            remove_empty(directory)  # e.g. an unreachable scheduler: leave nothing behind
        raise


def warnings(summary: dict) -> list[str]:
    """The summary's notes a reader must not miss: rows that a fresh controller does not
    reproduce, and rows of more than one code version."""
    lines = []
    for found in summary.get("not_reproduced", ()):
        seeds = found["seeds"]
        shown = ", ".join(map(str, seeds[:5])) + (" ..." if len(seeds) > 5 else "")
        lines.append(f"WARNING: {found['config']}: {len(seeds)} of {found['checked']} rows "
                     f"re-run on a fresh controller did not reproduce (seeds {shown}): the "
                     f"controller keeps state across reset or draws unseeded random numbers, "
                     f"so its rows and replay commands disagree")
    versions = summary.get("code_versions", ())
    if len(versions) > 1:
        lines.append(f"WARNING: the rows were written by {len(versions)} code versions "
                     f"({', '.join(versions)}; column code_version)")
    return lines


def _own_files_refused(json_path: str, directory: Path, *, record: bool) -> None:
    """--json must not name a file the campaign writes itself (the next resume would read a
    summary as its manifest, or a reader a JSON file as a part)."""
    own = {MANIFEST, SUMMARY, LOCK, RESULTS, *([RECORDING] if record else [])}
    refuse_inside(json_path, "--json", directory, f"the campaign's directory {directory}",
                  owned=lambda entry: entry in own,
                  what="one of the campaign's own files (its manifest, summary, lock, "
                       "recording or results)")


def _workers_note(workers: int | None, dask: str | None) -> None:
    """More worker processes than cores is allowed (a test of the scheduling), but the
    episodes then share cores: wall and solve times are inflated, rows are not."""
    cores = os.cpu_count() or 1
    if workers is not None and workers > cores and (dask is None or dask == "local"):
        print(f"{PROG}: note: --workers {workers} on {cores} cores: the workers share them, so "
              f"the wall and solve times in the rows are inflated (the rows are the same)",
              file=sys.stderr)


def _prepare_all(configs: Sequence[Configuration]) -> None:
    """Plans, plants and controller factories fail here (an infeasible a_max, a missing MJCF,
    a user's factory that cannot be imported) rather than as a column of errors."""
    for config in configs:
        try:
            prepare(config.scenario)
        except (ValueError, TrajectoryError) as error:
            raise ValueError(f"{config.label}: {error}") from None


def _write_outputs(result: CampaignResult, directory: Path, *, record: bool, png: bool,
                   json_path: str | None, radius: float, html: str | None = None) -> None:
    """The summary (printed, and as JSON), the recording and figures; then what was written."""
    from harness.summary_text import summary_table  # not in the workers' preloaded imports

    text = summary_table(result.summary)
    summary_json = json_text(result.summary)
    write_text(directory / SUMMARY, summary_json)
    if json_path:
        write_text(json_path, summary_json)
    print(text)
    for line in warnings(result.summary):
        print(line)
    written = [directory / SUMMARY, directory / RESULTS]
    if record:
        from harness.campaign.recording import write_campaign_recording

        written.append(write_campaign_recording(directory / RECORDING, result, radius=radius))
    if png:
        from harness.plot import write_campaign_figures

        written += write_campaign_figures(directory, result, radius=radius)
    if json_path:
        written.append(Path(json_path))
    if html:
        from harness.html_report import write_campaign_report

        written.append(write_campaign_report(html, result, radius=radius,
                                             recording=directory / RECORDING if record else None))
    print("wrote " + ", ".join(str(p) for p in written))
    if record:
        print(f"  (open the recording with: rerun {directory / RECORDING})")
