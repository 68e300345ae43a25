"""`python -m harness campaign`: the only module of the package that prints, returns an exit
code or names a command-line flag."""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from controllers.trajectory import TrajectoryError
from harness.campaign.configs import (
    PROG,
    Configuration,
    configurations,
    default_directory,
    parse_sweep,
)
from harness.campaign.dataset import (
    MANIFEST,
    RECORDING,
    RESULTS,
    SUMMARY,
    prepare_directory,
    remove_empty,
)
from harness.campaign.executors import check_workers, open_executor
from harness.campaign.progress import Progress
from harness.campaign.rows import SUCCESS_RADIUS
from harness.campaign.schedule import CampaignResult, check_size, run_campaign
from harness.errors import ParameterError, UsageError
from harness.experiment import prepare
from harness.files import check_writable, json_text, write_text
from harness.seeds import seed_range

# The library's parameters as this command's flags (harness.errors.ParameterError).
FLAGS = {"seeds": "--seeds", "first_seed": "--first-seed", "sweep": "--sweep",
         "overrides": "--set", "sim": "--sim", "workers": "--workers", "dask": "--dask",
         "directory": "--out", "resume": "--resume", "radius": "--radius"}


@contextlib.contextmanager
def flags_named(flags: dict[str, str] = FLAGS) -> Iterator[None]:
    """A library refusal, said in the command's words: `workers` becomes --workers."""
    try:
        yield
    except ParameterError as error:
        raise UsageError(error.worded(flags)) from None


def command(*, names: Sequence[str], seeds: int, first_seed: int = 0,
            sweeps: Sequence[str] = (), overrides: Sequence[str] = (), sim: str | None = None,
            controller: str | None = None, requires: Sequence[str] = (),
            workers: int | None = None, dask: str | None = None,
            out: str | None = None, resume: bool = False, radius: float = SUCCESS_RADIUS,
            record: bool = True, png: bool = False, json_path: str | None = None,
            quiet: bool = False, html: str | None = None) -> int:
    """`python -m harness campaign`: validate everything, run, write and print the outputs.

    Raises:
      ValueError: bad input, before any episode runs (the CLI prints it as one line, exit 2).
    """
    with flags_named():
        seed_span = seed_range(first_seed, seeds)
        if not (math.isfinite(radius) and radius > 0):
            raise ParameterError(f"`radius` must be a number > 0, got {radius}")
        parsed = [parse_sweep(s) for s in sweeps]
        configs = configurations(names, sweeps=parsed, overrides=overrides, sim=sim,
                                 controller=controller, requires=requires)
        check_size(len(configs), seed_span)
        _prepare_all(configs)
        directory = Path(out) if out else default_directory(names, parsed, [*overrides,
                                                                            *requires], sim,
                                                            controller, seed_span)
        if json_path:
            check_writable(json_path)
        if html:
            from harness.html_report import check_target

            check_target(html)
        if png:
            from harness.plot import require_matplotlib

            require_matplotlib()
        check_workers(workers)
        manifest_existed = (directory / MANIFEST).is_file()
        # Refusals (a non-empty DIR, another campaign's) come now, before Dask is reached; the
        # run below then reopens the directory this call has just made or checked.
        prepare_directory(directory, configs, resume=resume)
        progress = None if quiet else Progress()
        try:
            with open_executor(workers=workers, dask=dask) as executor:
                result = run_campaign(configs, seed_span, directory=directory,
                                      executor=executor, resume=True, radius=radius,
                                      progress=progress)
        except KeyboardInterrupt:
            print(f"{PROG}: interrupted; the finished episodes are in {directory}: the same "
                  f"command with --resume runs the rest", file=sys.stderr)
            return 130
        except ValueError:
            if not manifest_existed and not any((directory / RESULTS).glob("part-*")):
                remove_empty(directory)  # e.g. an unreachable scheduler: leave nothing behind
            raise
    from harness import stats  # as in schedule: not in the workers' preloaded imports

    _write_outputs(result, directory, record=record, png=png, json_path=json_path,
                   radius=radius, html=html)
    # The numbers are written either way; an episode that raised or diverged is a failure of
    # the configuration, not a statistic, so the exit code says so.
    broken = stats.broken_count(result.summary)
    if broken:
        print(f"{PROG}: {broken} episode(s) raised or diverged (see errors and diverged "
              f"above)", file=sys.stderr)
        return 1
    return 0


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
    from harness import stats

    text = stats.summary_table(result.summary)
    summary_json = json_text(result.summary)
    write_text(directory / SUMMARY, summary_json)
    if json_path:
        write_text(json_path, summary_json)
    print(text)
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
