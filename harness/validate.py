"""Verdicts: a suite of statistical checks, run as campaigns, each PASS, FAIL or INCONCLUSIVE.

A suite is a TOML file parsed into frozen Check values. A check's statistic (a median, a
quantile, a mean, a success rate, a paired difference against another controller on the same
seeds) comes with its 95 % confidence interval from harness.stats, and the verdict is a
function of that interval and the threshold: PASS when the whole interval is on the good side,
FAIL when it is wholly on the bad side, INCONCLUSIVE otherwise. A hard check (statistic "max",
or `hard = true`) FAILs on a single episode beyond the threshold, and every check FAILs on an
episode that raised or diverged: such an episode has no value to average away. The table, the
JSON report and the JUnit XML file are views of the verdicts.
"""

from __future__ import annotations

import dataclasses
import math
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from harness import scenarios, stats
from harness.campaign import Configuration, configurations, open_executor, run_campaign

SUITES_DIR = Path(__file__).resolve().parent / "suites"
DEFAULT_SUITE = SUITES_DIR / "default.toml"
UNDER_TEST = "under-test"  # a check's controller: the one being validated (--controller)
DEFAULT_CONTROLLER = "mpc"
STATISTICS = ("median", "p90", "p99", "mean", "max", "rate", "paired")
COMPARATORS = ("<", "<=", ">", ">=")
# The scalar columns of a campaign row that a check may judge (the run JSON, flattened);
# tests/test_validate.py holds this list to the columns a real row has.
METRICS = (
    "final_position_error", "final_state_error", "max_control_norm",
    "control_bound_violation", "bound_violation_steps", "realised_cost", "solver_failures",
    "solve_ms_median", "solve_ms_p95", "solve_ms_max", "act_ms_median", "act_ms_p95",
    "act_ms_max", "model_residual_max", "model_residual_rms", "wait_steps_median",
    "wait_steps_max", "steps", "physics_steps",
)
PASS, FAIL, INCONCLUSIVE = "PASS", "FAIL", "INCONCLUSIVE"
WORST = 3


class SuiteError(ValueError):
    """A malformed suite: the message names the file, the check and the field."""


@dataclass(frozen=True)
class Check:
    """One claim, judged on a campaign's rows.

    Attributes:
      name: what it claims, in words.
      scenario: a scenario name (`python -m harness list`).
      overrides: `KEY=VALUE` assignments, as `--set` takes them.
      controller: UNDER_TEST (the controller being validated, `--controller`) or a fixed
        controller name or MODULE:FACTORY (e.g. "open-loop" for the report's reference plan).
      metric: a column of the campaign rows (METRICS).
      statistic: one of STATISTICS. "rate" is the share of episodes with metric <= radius;
        "paired" is the median over seeds of (this controller's metric - `against`'s).
      comparator, threshold: the claim is `statistic comparator threshold`.
      seeds: episodes (seeds first_seed .. first_seed + seeds - 1).
      radius: for "rate".
      against: for "paired": the other controller, on the same scenario and seeds.
      hard: FAIL on any single episode beyond the threshold ("max" is always hard).
      sim: the plant, "mujoco" or "analytic".
    """

    name: str
    scenario: str
    metric: str
    statistic: str
    comparator: str
    threshold: float
    seeds: int
    overrides: tuple[str, ...] = ()
    controller: str = UNDER_TEST
    radius: float | None = None
    against: str | None = None
    hard: bool = False
    sim: str = "mujoco"

    @property
    def is_hard(self) -> bool:
        return self.hard or self.statistic == "max"


@dataclass(frozen=True)
class Suite:
    """Attributes: name (the file's stem), path, checks, first_seed."""

    name: str
    path: Path
    checks: tuple[Check, ...]
    first_seed: int = 0


_FIELDS = {f.name for f in dataclasses.fields(Check)}
_REQUIRED = ("name", "scenario", "metric", "statistic", "comparator", "threshold", "seeds")


def load_suite(path: str | Path | None = None) -> Suite:
    """Parse and validate a suite file (default: the shipped one).

    Raises:
      SuiteError: unreadable TOML, or a check with an unknown or missing field, an unknown
        scenario, metric, statistic, comparator or controller; one line naming it.
    """
    path = Path(path) if path is not None else DEFAULT_SUITE
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SuiteError(f"suite {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise SuiteError(f"suite {path}: cannot read it: {error}") from None
    except tomllib.TOMLDecodeError as error:
        raise SuiteError(f"suite {path}: not valid TOML: {error}") from None
    defaults = data.get("defaults", {})
    unknown = set(data) - {"defaults", "check"}
    if unknown:
        raise SuiteError(f"suite {path}: unknown table(s) {', '.join(sorted(unknown))}; a "
                         f"suite has [defaults] and [[check]]")
    if not isinstance(defaults, dict) or set(defaults) - (_FIELDS | {"first_seed"}):
        raise SuiteError(f"suite {path}: [defaults] may set {', '.join(sorted(_FIELDS))}, "
                         f"first_seed")
    first_seed = defaults.pop("first_seed", 0)
    if isinstance(first_seed, bool) or not isinstance(first_seed, int) or first_seed < 0:
        raise SuiteError(f"suite {path}: [defaults] first_seed must be an integer >= 0")
    raw = data.get("check", [])
    if not isinstance(raw, list) or not raw:
        raise SuiteError(f"suite {path}: no [[check]] tables")
    checks, names = [], set()
    for index, entry in enumerate(raw):
        label = f"suite {path}: check {entry.get('name', f'#{index + 1}')!r}"
        check = _check(label, {**defaults, **entry})
        if check.name in names:
            raise SuiteError(f"{label}: the name is used twice")
        names.add(check.name)
        checks.append(check)
    return Suite(name=path.stem, path=path, checks=tuple(checks), first_seed=first_seed)


def _check(label: str, entry: dict[str, Any]) -> Check:
    unknown = set(entry) - _FIELDS
    if unknown:
        raise SuiteError(f"{label}: unknown field {sorted(unknown)[0]!r}; fields: "
                         f"{', '.join(sorted(_FIELDS))}")
    for field in _REQUIRED:
        if field not in entry:
            raise SuiteError(f"{label}: field {field!r} is missing")
    if entry["scenario"] not in scenarios.names():
        raise SuiteError(f"{label}: field 'scenario': unknown scenario {entry['scenario']!r}; "
                         f"known: {', '.join(scenarios.names())}")
    if entry["metric"] not in METRICS:
        raise SuiteError(f"{label}: field 'metric': unknown metric {entry['metric']!r}; "
                         f"known: {', '.join(METRICS)}")
    if entry["statistic"] not in STATISTICS:
        raise SuiteError(f"{label}: field 'statistic': {entry['statistic']!r} is not one of "
                         f"{', '.join(STATISTICS)}")
    if entry["comparator"] not in COMPARATORS:
        raise SuiteError(f"{label}: field 'comparator': {entry['comparator']!r} is not one of "
                         f"{', '.join(COMPARATORS)}")
    threshold = entry["threshold"]
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) \
            or not math.isfinite(threshold):
        raise SuiteError(f"{label}: field 'threshold': expected a finite number, got "
                         f"{threshold!r}")
    seeds = entry["seeds"]
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise SuiteError(f"{label}: field 'seeds': expected an integer >= 1, got {seeds!r}")
    if not str(entry["name"]).strip():
        raise SuiteError(f"{label}: field 'name': a check needs a name (what it claims)")
    radius = entry.get("radius")
    if entry["statistic"] == "rate" and (isinstance(radius, bool)
                                         or not isinstance(radius, (int, float))
                                         or not math.isfinite(radius) or radius <= 0):
        raise SuiteError(f"{label}: field 'radius': statistic 'rate' needs a radius in m > 0, "
                         f"got {radius!r}")
    if not isinstance(entry.get("hard", False), bool):
        raise SuiteError(f"{label}: field 'hard': expected true or false, got "
                         f"{entry['hard']!r}")
    if entry["statistic"] == "paired" and entry.get("against") == entry.get("controller",
                                                                            UNDER_TEST):
        raise SuiteError(f"{label}: field 'against': a paired check compares two different "
                         f"controllers, got {entry['against']!r} against itself")
    if entry["statistic"] == "paired" and not isinstance(entry.get("against"), str):
        raise SuiteError(f"{label}: field 'against': statistic 'paired' needs the controller "
                         f"to compare with")
    overrides = entry.get("overrides", [])
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise SuiteError(f"{label}: field 'overrides': expected a list of \"KEY=VALUE\" strings")
    sim = entry.get("sim", "mujoco")
    if sim not in scenarios.PLANTS:
        raise SuiteError(f"{label}: field 'sim': {sim!r} is not one of "
                         f"{', '.join(scenarios.PLANTS)}")
    check = Check(name=str(entry["name"]), scenario=entry["scenario"], metric=entry["metric"],
                  statistic=entry["statistic"], comparator=entry["comparator"],
                  threshold=float(threshold), seeds=seeds, overrides=tuple(overrides),
                  controller=str(entry.get("controller", UNDER_TEST)),
                  radius=None if entry.get("radius") is None else float(entry["radius"]),
                  against=entry.get("against"), hard=bool(entry.get("hard", False)), sim=sim)
    try:  # the overrides and controllers must resolve now, before any episode runs
        for controller in _controllers(check, DEFAULT_CONTROLLER):
            _configuration(check, controller)
            if controller not in scenarios.BUILTIN_CONTROLLERS:
                from harness.experiment import load_factory

                load_factory(controller)  # a module that cannot be imported: bad input
    except ValueError as error:
        raise SuiteError(f"{label}: {error}") from None
    return check


def _controllers(check: Check, under_test: str) -> list[str]:
    """The controller(s) a check runs: its own, and for "paired" the one it is compared with."""
    own = under_test if check.controller == UNDER_TEST else check.controller
    if check.statistic == "paired":
        return [own, under_test if check.against == UNDER_TEST else check.against]
    return [own]


def _configuration(check: Check, controller: str) -> Configuration:
    (configuration,) = configurations([check.scenario], overrides=check.overrides,
                                      sim=check.sim, controller=controller)
    return configuration


@dataclass(frozen=True)
class Verdict:
    """A check judged.

    Attributes:
      check: what was claimed.
      controller: the controller the check ran (after --controller).
      verdict: PASS, FAIL or INCONCLUSIVE.
      value: the statistic (None when there is nothing to compute it from).
      ci: its 95 % interval, or None (hard checks judge every episode instead).
      n: episodes judged.
      reason: one line saying why, with the numbers.
      worst: the seeds that broke it or came closest: {seed, value, why, command}.
      seeds_hint: for INCONCLUSIVE, about how many seeds would likely decide it (None when
        more seeds would not: the statistic sits on the threshold).
    """

    check: Check
    controller: str
    verdict: str
    value: float | None
    ci: tuple[float, float] | None
    n: int
    reason: str
    worst: tuple[dict, ...] = ()
    seeds_hint: int | None = None

    def to_dict(self) -> dict:
        check = dataclasses.asdict(self.check)
        check["overrides"] = list(check["overrides"])
        return {**check, "controller": self.controller, "verdict": self.verdict,
                "value": self.value, "ci": None if self.ci is None else list(self.ci),
                "n": self.n, "reason": self.reason, "worst": list(self.worst),
                "seeds_hint": self.seeds_hint}


def _holds(value: float, comparator: str, threshold: float) -> bool:
    return {"<": value < threshold, "<=": value <= threshold, ">": value > threshold,
            ">=": value >= threshold}[comparator]


def judge_interval(value: float | None, ci: tuple[float, float] | None, comparator: str,
                   threshold: float) -> str:
    """PASS when the whole interval satisfies `comparator threshold`, FAIL when none of it
    does, INCONCLUSIVE otherwise (and when there is no interval)."""
    if value is None or ci is None:
        return INCONCLUSIVE
    low, high = ci
    if _holds(low, comparator, threshold) and _holds(high, comparator, threshold):
        return PASS
    if not _holds(low, comparator, threshold) and not _holds(high, comparator, threshold):
        return FAIL
    return INCONCLUSIVE


def seeds_to_decide(n: int, value: float, ci: tuple[float, float], threshold: float) -> int | None:
    """Seeds at which the interval would likely clear the threshold: its reach toward the
    threshold shrinks as 1 / sqrt(n), so it clears |value - threshold| at n (reach / gap)^2."""
    gap = abs(value - threshold)
    # The half of the interval that reaches across the threshold: bootstrap intervals of a
    # skewed statistic are not symmetric.
    half = ci[1] - value if threshold > value else value - ci[0]
    if gap == 0 or not math.isfinite(half):
        return None
    return max(n + 1, math.ceil(n * (half / gap) ** 2 * 1.1))


def _rows(table: pa.Table, configuration: Configuration, seeds: range) -> pa.Table:
    mask = pc.and_(pc.equal(table.column("config_hash"), configuration.config_hash),
                   pc.and_(pc.greater_equal(table.column("seed"), seeds.start),
                           pc.less(table.column("seed"), seeds.stop)))
    return table.filter(mask).sort_by("seed")


def _broken(table: pa.Table) -> list[tuple[int, str]]:
    """(seed, why) of episodes that raised or diverged."""
    out = []
    seeds = table.column("seed").to_pylist()
    errors = table.column("error").to_pylist()
    diverged = (table.column("diverged_time").to_pylist() if "diverged_time"
                in table.column_names else [None] * len(seeds))
    for seed, error, when in zip(seeds, errors, diverged, strict=True):
        if error is not None:
            out.append((seed, f"error: {error}"))
        elif when is not None:
            out.append((seed, f"diverged at t={when:.3f} s"))
    return out


def judge(check: Check, table: pa.Table, configuration: Configuration, seeds: range,
          against: Configuration | None = None) -> Verdict:
    """The verdict of one check on the campaign rows (a function of rows and check only)."""
    rows = _rows(table, configuration, seeds)
    controller = configuration.scenario.controller
    command = configuration.replay_command
    broken = _broken(rows)
    if against is not None:
        broken += [(s, f"{against.scenario.controller}: {why}")
                   for s, why in _broken(_rows(table, against, seeds))]
    if broken:
        worst = tuple({"seed": s, "value": None, "why": why, "command": command(s)}
                      for s, why in broken[:WORST])
        return Verdict(check, controller, FAIL, None, None, rows.num_rows,
                       f"{len(broken)} episode(s) raised or diverged (first: seed "
                       f"{broken[0][0]}, {broken[0][1]})", worst)
    values = stats.column(rows, check.metric)
    seed_list = rows.column("seed").to_pylist()
    if check.statistic == "paired":
        other = stats.column(_rows(table, against, seeds), check.metric)
        values = values - other
    n = int(np.count_nonzero(np.isfinite(values)))
    if n == 0:
        return Verdict(check, controller, INCONCLUSIVE, None, None, 0,
                       f"no episode reported {check.metric}")
    bad_first = check.comparator in ("<", "<=")  # large values are the bad ones
    order = np.argsort(-values if bad_first else values, kind="stable")
    if check.is_hard:
        beyond = [i for i in order if not _holds(values[i], check.comparator, check.threshold)]
        worst_value = float(values[order[0]])
        if beyond:
            worst = tuple({"seed": seed_list[i], "value": float(values[i]),
                           "why": f"{check.metric} {values[i]:.4g}",
                           "command": command(seed_list[i])} for i in beyond[:WORST])
            return Verdict(check, controller, FAIL, worst_value, None, n,
                           f"{len(beyond)} of {n} episodes have {check.metric} "
                           f"{'above' if bad_first else 'below'} {check.threshold:g} (worst "
                           f"{worst_value:.4g}, seed {seed_list[order[0]]})", worst)
        return Verdict(check, controller, PASS, worst_value, None, n,
                       f"every one of {n} episodes has {check.metric} {check.comparator} "
                       f"{check.threshold:g} (worst {worst_value:.4g})")
    estimate = _estimate(check, values)
    verdict = judge_interval(estimate.value, estimate.ci, check.comparator, check.threshold)
    worst = tuple({"seed": seed_list[i], "value": float(values[i]),
                   "why": f"{'difference' if against is not None else check.metric} "
                          f"{values[i]:.4g}", "command": command(seed_list[i])}
                  for i in order[:WORST]) if verdict != PASS else ()
    hint = None
    if verdict == INCONCLUSIVE and estimate.ci is not None:
        hint = seeds_to_decide(n, estimate.value, estimate.ci, check.threshold)
    ci_text = ("no interval" if estimate.ci is None else
               f"95 % CI [{estimate.ci[0]:.4g}, {estimate.ci[1]:.4g}]")
    reason = (f"{check.statistic} {estimate.value:.4g} ({ci_text}) against "
              f"{check.comparator} {check.threshold:g} over {n} seeds")
    if hint is not None:
        reason += f"; ~{hint} seeds would likely decide it"
    return Verdict(check, controller, verdict, estimate.value, estimate.ci, n, reason, worst,
                   hint)


def _estimate(check: Check, values: np.ndarray) -> stats.Estimate:
    values = values[np.isfinite(values)]
    if check.statistic in ("median", "paired"):
        return stats.median(values)
    if check.statistic == "p90":
        return stats.percentile(values, 90)
    if check.statistic == "p99":
        return stats.percentile(values, 99)
    if check.statistic == "mean":
        return stats.bootstrap(values, np.mean)
    # "rate": the share within the radius, Wilson's interval.
    return stats.rate(int(np.count_nonzero(values <= check.radius)), len(values))


@dataclass(frozen=True)
class Report:
    """Attributes: suite, controller (under test), verdicts, elapsed_s, episodes; rows (the
    campaign rows judged) and judged ((configuration, paired one or None, seeds) per verdict),
    for views that draw what was judged (harness.html_report)."""

    suite: Suite
    controller: str
    verdicts: tuple[Verdict, ...]
    elapsed_s: float
    episodes: int
    rows: pa.Table | None = dataclasses.field(default=None, compare=False, repr=False)
    judged: tuple = dataclasses.field(default=(), compare=False, repr=False)

    def counts(self) -> dict[str, int]:
        return {v: sum(1 for x in self.verdicts if x.verdict == v)
                for v in (PASS, FAIL, INCONCLUSIVE)}

    @property
    def failed(self) -> bool:
        return any(v.verdict == FAIL for v in self.verdicts)

    def to_dict(self) -> dict:
        return {"suite": str(self.suite.path), "controller": self.controller,
                "counts": self.counts(), "episodes": self.episodes,
                "elapsed_s": self.elapsed_s, "checks": [v.to_dict() for v in self.verdicts]}


def validate(suite: Suite, *, controller: str = DEFAULT_CONTROLLER, seeds: int | None = None,
             workers: int | None = None, dask: str | None = None,
             directory: str | Path | None = None, progress=None) -> Report:
    """Run every check's campaign (each configuration once, on the most seeds any check asks
    of it) and judge the checks.

    Args:
      controller: the controller under test (a built-in name or MODULE:FACTORY).
      seeds: every check's seed count instead of the suite's (a single-seed check stays one).
      directory: where the campaigns are kept (one per seed count); None: a temporary one.
    """
    started = time.perf_counter()
    plan = []  # (check, its configuration, the paired one or None, seeds)
    for check in suite.checks:
        n = check.seeds if seeds is None or check.seeds == 1 else seeds
        names = _controllers(check, controller)
        own = _configuration(check, names[0])
        other = _configuration(check, names[1]) if check.statistic == "paired" else None
        plan.append((check, own, other, range(suite.first_seed, suite.first_seed + n)))
    needed: dict[str, tuple[Configuration, int]] = {}
    for _, own, other, span in plan:
        for configuration in (own, other):
            if configuration is not None:
                before = needed.get(configuration.config_hash, (configuration, 0))[1]
                needed[configuration.config_hash] = (configuration, max(before, len(span)))
    by_count: dict[int, list[Configuration]] = {}
    for configuration, count in needed.values():
        by_count.setdefault(count, []).append(configuration)
    tables, episodes = [], 0
    with open_executor(workers=workers, dask=dask) as executor:
        for count, configs in sorted(by_count.items()):
            where = None if directory is None else Path(directory) / f"seeds-{count}"
            result = run_campaign(configs, range(suite.first_seed, suite.first_seed + count),
                                  directory=where, executor=executor, resume=where is not None
                                  and where.exists(), progress=progress)
            tables.append(result.rows)
            episodes += result.episodes_run
    table = pa.concat_tables(tables, promote_options="permissive")
    verdicts = tuple(judge(check, table, own, span, other) for check, own, other, span in plan)
    return Report(suite=suite, controller=controller, verdicts=verdicts,
                  elapsed_s=time.perf_counter() - started, episodes=episodes, rows=table,
                  judged=tuple((own, other, span) for _, own, other, span in plan))


def table_text(report: Report) -> str:
    """The verdict table as printed."""
    header = ("check", "statistic [95 % CI]", "threshold", "seeds", "verdict")
    rows = []
    for v in report.verdicts:
        check = v.check
        if v.value is None:
            statistic = "-"
        elif check.is_hard:
            statistic = f"worst {v.value:.4g}"
        elif v.ci is None:
            statistic = f"{check.statistic} {v.value:.4g} (no interval)"
        else:
            statistic = f"{check.statistic} {v.value:.3g} [{v.ci[0]:.3g}, {v.ci[1]:.3g}]"
        rows.append((check.name, statistic, f"{check.comparator} {check.threshold:g}",
                     str(v.n), v.verdict))
    widths = [max(len(r[c]) for r in [header, *rows]) for c in range(len(header))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
             for row in [header, *rows]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    for v in report.verdicts:
        if v.verdict != PASS:
            lines.append(f"{v.verdict}: {v.check.name}: {v.reason}")
            for worst in v.worst:
                lines.append(f"    seed {worst['seed']} ({worst['why']}): {worst['command']}")
    counts = report.counts()
    lines.append(f"{report.controller}: {counts[PASS]} passed, {counts[FAIL]} failed, "
                 f"{counts[INCONCLUSIVE]} inconclusive ({report.episodes} episodes run, "
                 f"{report.elapsed_s:.0f} s)")
    return "\n".join(lines)


def junit_xml(report: Report) -> str:
    """One testsuite, one testcase per check: FAIL as <failure>, INCONCLUSIVE as <skipped>."""
    counts = report.counts()
    suite = ElementTree.Element("testsuite", {
        "name": f"harness validate {report.suite.name}", "tests": str(len(report.verdicts)),
        "failures": str(counts[FAIL]), "errors": "0", "skipped": str(counts[INCONCLUSIVE]),
        "time": f"{report.elapsed_s:.3f}"})
    properties = ElementTree.SubElement(suite, "properties")
    ElementTree.SubElement(properties, "property", {"name": "controller",
                                                    "value": report.controller})
    for v in report.verdicts:
        case = ElementTree.SubElement(suite, "testcase", {
            "classname": f"{report.suite.name}.{v.check.scenario}", "name": v.check.name,
            "time": "0"})
        details = "\n".join([v.reason] + [f"seed {w['seed']} ({w['why']}): {w['command']}"
                                          for w in v.worst])
        if v.verdict == FAIL:
            ElementTree.SubElement(case, "failure", {"message": v.reason,
                                                     "type": "FAIL"}).text = details
        elif v.verdict == INCONCLUSIVE:
            ElementTree.SubElement(case, "skipped", {"message": v.reason})
        ElementTree.SubElement(case, "system-out").text = details
    ElementTree.indent(suite)
    return ElementTree.tostring(suite, encoding="unicode", xml_declaration=True) + "\n"


def command(*, suite: str | None, controller: str | None, seeds: int | None,
            workers: int | None, dask: str | None, junit: str | None, json_path: str | None,
            out: str | None, quiet: bool, html: str | None = None) -> int:
    """`python -m harness validate`: 0 when nothing FAILs, 1 when something does.

    Bad input (a malformed suite, an unwritable output, a controller that cannot be loaded)
    raises before any episode runs; the CLI makes it one line and exit code 2.
    """
    from harness.campaign import Progress
    from harness.files import check_writable, write_text

    loaded = load_suite(suite)
    under_test = controller or DEFAULT_CONTROLLER
    if seeds is not None and seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    for check in loaded.checks:  # the controller under test must resolve in every check
        try:
            for name in _controllers(check, under_test):
                _configuration(check, name)
        except ValueError as error:
            raise ValueError(f"check {check.name!r}: {error}") from None
    if under_test not in scenarios.BUILTIN_CONTROLLERS:
        from harness.experiment import load_factory

        load_factory(under_test)  # a module that cannot be imported fails now, in one line
    for path in (junit, json_path):
        if path is not None:
            check_writable(path)
    if html is not None:
        from harness.html_report import check_target, write_validate_report

        check_target(html)
    report = validate(loaded, controller=under_test, seeds=seeds, workers=workers, dask=dask,
                      directory=out, progress=None if quiet else Progress())
    print(table_text(report))
    if json_path is not None:
        import json

        write_text(json_path, json.dumps(report.to_dict(), indent=1) + "\n")
        print(f"wrote {json_path}")
    if junit is not None:
        write_text(junit, junit_xml(report))
        print(f"wrote {junit}")
    if html is not None:
        print(f"wrote {write_validate_report(html, report)}  (open it from disk, or: "
              f"python -m harness view {html})")
    return 1 if report.failed else 0
