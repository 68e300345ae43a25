"""A pytest plugin: validate a controller against a suite inside a test.

Installed with the package (entry point `pytest11: harness`), so any project that has
freeflyer-harness installed can write::

    def test_my_controller_meets_the_claims(harness_validate):
        harness_validate("mypackage.controllers:make_controller", suite="tests/quick.toml")

The test fails when a check FAILs (with `strict=True` also when one is INCONCLUSIVE); the
assertion message is the verdict table `python -m harness validate` prints, with the command
that replays each of a failing check's worst seeds. Nothing heavy is imported until the fixture
is called: loading the plugin costs every pytest run nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from harness.validate import Report

__all__ = ["ValidationFailed", "harness_validate", "validate_controller"]


class ValidationFailed(AssertionError):
    """A suite's verdicts failed the test; the message is the verdict table."""


def validate_controller(controller: str | Callable[[], object] | object = "mpc",
                        suite: str | Path | None = None, *,
                        overrides: Sequence[str] = (), seeds: int | None = None,
                        fixed: bool = False, workers: int | None = None,
                        max_seeds: int | None = None, round_size: int | None = None,
                        strict: bool = False, directory: str | Path | None = None) -> Report:
    """Run `suite` (default: the shipped one) on `controller` and return the Report; raise
    ValidationFailed with the verdict table when a check FAILs (or, with `strict`, is
    INCONCLUSIVE).

    Args:
      controller: a built-in name (`mpc`, `tvlqr`, `mpc-offset-free`, `open-loop`) or
        `MODULE:FACTORY`, as `--controller` takes it (the module must be importable: on
        sys.path or installed, for the worker processes too); or the factory itself, or a
        controller object (harness.validate.validate: a lambda or an object runs in the
        test's own process, one episode after another).
      overrides: `KEY=VALUE` assignments for the controller under test (`--set`).
      suite: a suite TOML file; its checks' `overrides` (`steps=...`), `seeds` and `sim`
        keep a test fast.
      seeds: every check's seed count (`validate --seeds`).
      fixed: fixed-n verdicts (`--fixed`); else sequential.
      workers: worker processes (`--workers`; default: the cores).
      max_seeds: every sequential check's ceiling (`--max-seeds`).
      round_size: episodes per sequential round (`--round`).
      strict: fail on INCONCLUSIVE checks too.
      directory: where the campaigns are kept (None: a temporary directory).

    Raises:
      ValidationFailed: a check FAILed (or was INCONCLUSIVE under `strict`).
      ValueError: a malformed suite or a controller that cannot be loaded (before any
        episode runs).
    """
    from harness import robots
    from harness.validate import FAIL, INCONCLUSIVE, load_suite, table_text, validate

    loaded = load_suite(suite)
    if isinstance(controller, str) and controller not in robots.builtin_controllers():
        from harness.experiment import probe_factory

        probe_factory(controller)  # no module, or no controller made: one line, now
    report = validate(loaded, controller=controller, overrides=overrides, seeds=seeds,
                      workers=workers,
                      directory=directory, fixed=fixed, max_seeds=max_seeds,
                      round_size=round_size)
    bad = {FAIL, INCONCLUSIVE} if strict else {FAIL}
    failing = [v for v in report.verdicts if v.status in bad]
    if failing:
        names = ", ".join(repr(v.check.name) for v in failing)
        raise ValidationFailed(f"{report.controller} on suite {loaded.name}: "
                               f"{len(failing)} check(s) {'/'.join(sorted(bad))}: {names}\n"
                               f"{table_text(report)}")
    return report


@pytest.fixture
def harness_validate(request, tmp_path_factory) -> Callable[..., Report]:
    """`harness_validate(controller="mpc", suite=None, **options) -> Report`: validate a
    controller against a suite and fail the test with the verdict table (and the replay
    commands of the failing seeds) when a check FAILs. `suite` None: the test's
    `@pytest.mark.harness_suite(path)`, else the shipped suite. Options: those of
    `validate_controller`. The campaigns go to a temporary directory of the test's."""
    marker = request.node.get_closest_marker("harness_suite")

    def run(controller="mpc", suite: str | Path | None = None, **options) -> Report:
        __tracebackhide__ = True
        if suite is None and marker is not None:
            suite = marker.args[0]
        options.setdefault("directory", tmp_path_factory.mktemp("harness-validate"))
        try:
            return validate_controller(controller, suite, **options)
        except ValidationFailed as failed:
            message = str(failed)
        pytest.fail(message, pytrace=False)  # outside the except: the table once, unchained

    return run


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "harness_suite(path): the suite a test's `harness_validate` runs when "
        "it is given none")

