"""The `falsify` and `estimate` commands: check everything, search, write and print.

Bad input (an unknown metric or requirement, a budget < 1, an unwritable --out) raises before
any episode runs; the CLI turns it into one line and exit code 2. `falsify` exits 1 when it
found a failure (and its weather file replays through `run` failing the same way), 0 when it
found none within the budget; `estimate` exits 0.
"""

from __future__ import annotations

import hashlib
import json
import shlex
import shutil
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from harness import requirements, scenarios
from harness.campaign import MAX_EPISODES, MAX_SEED
from harness.commands.preamble import EXECUTOR_FLAGS, check_executor_options, refuse_inside
from harness.commands.search_gradient import gradient_mode, refuse_model, subspace_mode
from harness.commands.search_parts import PartFiles
from harness.disturbance import fit_weather, layout, read_weather, write_weather
from harness.errors import PROG, flags_named
from harness.files import check_writable, json_text, make_directory, write_text
from harness.parallel import WORKER_TIMEOUT
from harness.scenarios import replay_words
from harness.search.estimate import DEFAULT_BUDGET, DEFAULT_METHOD
from harness.search.failure import Failure, parse_fails
from harness.search.points import Evaluator, still_problem

SEARCH_DIR = Path("recordings") / "search"
WEATHER = "weather.npz"
LEAST_GUIDED = 3  # episodes of one model-guided iteration: the nominal weather, a start, a step
RECORDING = "failure.rrd"


def _configuration(name, overrides, sim, controller, requires, gradient=None):
    """The scenario as `run` resolves it, as a campaign Configuration (workers cache a Setup
    per configuration); `--gradient model` on a robot without model passes refused now."""
    from harness.scenarios import Configuration, resolve

    scenario = resolve(name, overrides, sim=sim, controller=controller, requires=requires)
    refuse_model(gradient, scenario)
    return Configuration(label=name, scenario=scenario, overrides=tuple(overrides), sweep=(),
                         config_hash=scenarios.config_hash(scenario), requires=tuple(requires))


def _prepared(configuration, budget: int, workers: int | None,
              seed: int = 0, worker_timeout: float = WORKER_TIMEOUT, dask: str | None = None):
    from controllers.trajectory import TrajectoryError
    from harness.experiment import prepare

    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"--budget must be an integer >= 1 (episodes), got {budget!r}")
    check_executor_options(workers, dask, worker_timeout)
    if not 0 <= seed <= MAX_SEED:  # OpenTURNS' and numpy's generators take 64-bit seeds
        raise ValueError(f"--seed must be an integer from 0 to {MAX_SEED}, got {seed}")
    if budget > MAX_EPISODES:
        raise ValueError(f"--budget {budget} is over the limit of {MAX_EPISODES} episodes a "
                         f"search holds (a campaign's too)")
    problem = still_problem(configuration.scenario, configuration.label)
    if problem is not None:
        raise ValueError(problem)
    for text in requirements.warnings(configuration.scenario):
        print(f"{PROG}: warning: {text}", file=sys.stderr)
    try:
        # an infeasible plan or a bad MJCF: now, in one line
        return prepare(configuration.scenario)
    except TrajectoryError as error:
        raise ValueError(f"{configuration.label}: {error}") from None


def _directory(out: str | None, kind: str, name: str, words: list[str]) -> Path:
    """--out, or recordings/search/<kind>-<scenario>-<hash of the command>; refused when it
    holds anything already (another search's rows or weather would be mixed in or shown as
    this one's)."""
    if out is not None and not out.strip():
        raise ValueError("--out: an empty path names no directory")
    digest = hashlib.sha256(json.dumps(words).encode()).hexdigest()[:6]
    directory = Path(out) if out else SEARCH_DIR / f"{kind}-{name}-{digest}"
    # Directories alone (an empty results.parquet/ left by a kill -9 before its first part)
    # hold no search's files: the same --out runs again.
    if directory.is_dir() and any(not p.is_dir() for p in directory.rglob("*")):
        raise ValueError(f"--out {directory} is not empty (an earlier search's files are "
                         f"there); choose another --out or remove it")
    if directory.exists() and not directory.is_dir():
        raise ValueError(f"--out {directory} is a file, not a directory")
    return directory


@contextmanager
def _fresh(directory: Path):
    """Create --out for a search; when the search stops by an error or an interrupt before
    writing anything there, remove it again: an empty directory would stand for a search that
    did not happen (and refuse nothing, but look like a result)."""
    existed = directory.exists()
    make_directory(directory, label="--out", parents=True)
    try:
        yield directory
    except BaseException:
        if not existed and not any(p.is_file() for p in directory.rglob("*")):
            shutil.rmtree(directory, ignore_errors=True)  # ours, and holding no file
        raise


def _outside(json_path: str | None, directory: Path) -> None:
    """--json may not name a file of the search's own directory (its weather file, its
    recording, its dataset's parts)."""
    refuse_inside(json_path, "--json", directory, f"--out {directory}",
                  what="where the search writes its own files")
    if json_path is not None:
        check_writable(json_path, label="--json")


def _say(lines: list[str], data: dict, json_path: str | None) -> None:
    """The summary, then the JSON: flushed in that order, so that --json /dev/stdout (a
    stream shared with the summary) gets the two one after the other, never interleaved."""
    print("\n".join(lines), flush=True)
    if json_path:
        write_text(json_path, json_text(data, number_rows=True), label="--json")
        print(f"  wrote {json_path}", flush=True)


def falsify_command(*, name: str, fails: str, overrides=(), sim=None, controller=None,
                    requires=(), budget: int = 1000, seed: int = 0, workers=None, dask=None,
                    out=None, json_path=None, record: bool = True, quiet: bool = False,
                    worker_timeout: float = WORKER_TIMEOUT, outputs=None,
                    gradient: str | None = None) -> int:
    """`python -m harness falsify`; `outputs` (harness.commands.outputs.Outputs) learns the
    files it means to write, for an interrupt's message; gradient: model, fd or None."""
    from harness.parallel import open_executor
    from harness.search.falsify import Outcome, falsify, least_budget
    from harness.search.guided import falsify_guided

    configuration = _configuration(name, overrides, sim, controller, requires, gradient)
    scenario = configuration.scenario
    failure = parse_fails(fails, tuple(n for n, _ in scenario.requirements), scenario.robot)
    setup = _prepared(configuration, budget, workers, seed, worker_timeout, dask)
    mode = gradient_mode(gradient, setup, failure)
    _one_iteration(name, least_budget(scenario) if mode == "fd" else LEAST_GUIDED, budget, mode)
    replay = replay_words(name, overrides, sim=sim, controller=controller, requires=requires)
    directory = _directory(out, "falsify", name, [*replay, fails, budget, seed]
                           + ([] if mode == "fd" else ["--gradient", mode]))
    _outside(json_path, directory)
    with _fresh(directory):
        weather_path = check_writable(directory / WEATHER, label="the weather file")
        recording_path = check_writable(directory / RECORDING, label="the recording") if record \
            else None
        for path in (weather_path, recording_path, json_path):
            if outputs is not None and path is not None:
                outputs.plan(path)
        shape = layout(scenario)
        if not quiet:
            print(f"falsify {name}: {fails!r} on {scenario.sim.plant} ({scenario.controller}), "
                  f"{shape.n_active} of {shape.size} normals move the episode"
                  + (f" ({', '.join(shape.inert())} do not)" if shape.inert() else ""),
                  file=sys.stderr)
        started = time.perf_counter()
        with flags_named(EXECUTOR_FLAGS), open_executor(workers=workers, dask=dask,
                                               worker_timeout=worker_timeout) as executor:
            evaluator = Evaluator(configuration, failure, executor, budget=budget)
            found = (falsify_guided if mode == "model" else falsify)(evaluator, seed=seed)
        elapsed = time.perf_counter() - started
        data = _falsify_data(name, fails, mode, found, elapsed)
        lines = [f"falsify {name}: {fails}"]
        code = 0
        if found.found:
            normals = shape.unflatten(evaluator.space.embed(found.y)[0])
            write_weather(weather_path, scenario, normals,
                          source=f"falsify {fails!r}, beta {found.beta:.6g}")
            replayed, value = _replay(scenario, failure, weather_path, recording_path)
            replay = shlex.join([*replay, "--weather", str(weather_path)])
            if replayed:
                code = 1
                data.update(found=True, beta=found.beta,
                            first_order_probability=found.first_order_probability,
                            metric={failure.metric: value}, weather=str(weather_path),
                            replay=replay)
                lines += [
                    f"  FOUND: the most likely failing weather is beta = {found.beta:.4g} standard "
                    f"deviations from the nominal one (||z|| over the normals that move it)"
                    if found.converged else
                    f"  FOUND a failing weather at ||z|| = {found.beta:.4g}: NOT CONVERGED "
                    f"({found.searched}), so the most likely failure's beta is at most this; "
                    f"raise --budget for the design point",
                    f"  {failure.metric} = {_number(value)} on that episode (replayed from the "
                    f"weather file: it fails the same way)",
                    _first_order(found),
                ]
            else:
                data["outcome"] = Outcome.NOT_REPLAYED
                lines.append(f"  a failing point was found (beta {found.beta:.4g}) but its weather "
                             f"file did not fail again through run ({failure.metric} = "
                             f"{_number(value)}): not reported as a failure; is the controller "
                             f"deterministic?")
        else:
            lines.append(f"  none found within {budget} episodes: {found.searched}")
        lines.append(_counts(mode, found, elapsed))
        if data["found"]:
            written = [str(weather_path)] + ([str(recording_path)] if recording_path else [])
            lines += [f"  wrote {', '.join(written)}", f"  replay: {data['replay']}"]
        _say(lines, data, json_path)
        return code


def _falsify_data(name: str, fails: str, mode: str, found, elapsed: float) -> dict:
    """falsify's JSON before the replay fills in what was found."""
    return {"scenario": name, "fails": fails, "found": False, "beta": None,
            "first_order_probability": None, "metric": None, "episodes": found.episodes,
            "gradient": mode, "model_passes": found.model_passes,
            "fd_fallbacks": found.fd_fallbacks, "model_difference": found.model_difference,
            "first_failure_episode": found.first_failure_episode,
            "method": found.method, "weather": None, "replay": None, "elapsed_s": elapsed,
            "converged": found.converged, "outcome": found.outcome}


def _counts(mode: str, found, elapsed: float) -> str:
    """The summary's line of what the search spent: episodes, and model passes beside them."""
    passes = "" if mode == "fd" else (
        f", {found.model_passes} model passes beside them"
        + (f" ({found.fd_fallbacks} iterations fell back to differences)"
           if found.fd_fallbacks else ""))
    first = ("" if found.first_failure_episode is None
             else f"; the first failure was episode {found.first_failure_episode}")
    iterations = f"{found.iterations} gradient iteration{'' if found.iterations == 1 else 's'}"
    return (f"  {found.episodes} episodes ({iterations}{passes}) in "
            f"{elapsed:.1f} s{first}; {found.method}")


def _one_iteration(name: str, least: int, budget: int, mode: str = "fd") -> None:
    if budget < least:  # below it the search would search nothing and say "none found"
        step = (f"{least - 2} episodes of gradient" if mode == "fd" else
                "a step (its gradient is a model pass)")
        kind = "search" if mode == "fd" else "model-guided"
        raise ValueError(f"--budget {budget} is below one {kind} iteration on {name}: the "
                         f"nominal weather, a start and {step}; give --budget {least} at least")


def _first_order(found) -> str:
    if found.nominal_fails:
        return ("  no first-order probability: the nominal weather (z = 0) already fails, so "
                "there is no design point to linearise about (`estimate` measures P)")
    if not found.converged:  # beta bounds the design point's from above, so Phi(-beta) below
        return (f"  first-order probability at least Phi(-beta) = "
                f"{found.first_order_probability:.3g} (not converged: FORM's approximation at "
                f"the design point, whose beta is at most this one; `estimate` measures P)")
    return (f"  first-order probability Phi(-beta) = {found.first_order_probability:.3g} "
            f"(FORM's approximation, which can be far off: `estimate` measures it)")


def _replay(scenario, failure: Failure, weather_path: Path, recording_path: Path | None):
    """Replay the weather file as `run --weather` does (a fresh Setup, the file read back):
    (fails the same way, the metric's value); and record that episode."""
    from harness.experiment import prepare, run_normals
    from harness.metrics import flatten_metrics, report

    normals = fit_weather(read_weather(weather_path), scenario, path=weather_path)
    run = run_normals(prepare(scenario), normals)
    values = flatten_metrics(report(run))
    diverged = run.episode.divergence is not None
    value = values.get(failure.column)
    if recording_path is not None:
        from harness.record import write_recording

        write_recording(recording_path, [run])
    return failure.fails(failure.margin(value, diverged=diverged)), value


def estimate_command(*, name: str, fails: str, overrides=(), sim=None, controller=None,
                     requires=(), budget: int = DEFAULT_BUDGET, method: str = DEFAULT_METHOD,
                     seed: int = 0,
                     level_size: int | None = None, workers=None, dask=None, out=None,
                     json_path=None, quiet: bool = False, worker_timeout: float = WORKER_TIMEOUT,
                     outputs=None, gradient: str | None = None) -> int:
    """`python -m harness estimate`; `outputs` as falsify's; gradient: how cross entropy
    finds its subspace, model, fd or None (model where a model pass applies)."""
    from harness.parallel import open_executor
    from harness.search.estimate import METHODS, MIN_LEVEL, estimate, least_budget
    from harness.search.falsify import directions
    from harness.search.points import space

    if method not in METHODS:
        raise ValueError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    configuration = _configuration(name, overrides, sim, controller, requires, gradient)
    scenario = configuration.scenario
    failure = parse_fails(fails, tuple(n for n, _ in scenario.requirements), scenario.robot)
    setup = _prepared(configuration, budget, workers, seed, worker_timeout, dask)
    mode = subspace_mode(gradient, setup, failure, method)
    least, why = least_budget(method, directions(space(scenario).layout).shape[1], mode)
    if budget < least:
        raise ValueError(f"--budget {budget} is too small for a trustworthy interval by "
                         f"--method {method} on {name}: {least} at least ({why}); or "
                         + ("--method subset (from 400) or mc (any)" if method == "ce"
                            else "--method mc (any)"))
    if level_size is not None and method == "mc":
        raise ValueError("--level-size is for --method ce and subset; plain Monte Carlo has "
                         "no levels")
    if level_size is not None and not (isinstance(level_size, int) and MIN_LEVEL <= level_size
                                       <= budget // 2):
        raise ValueError(f"--level-size must be an integer from {MIN_LEVEL} to --budget / 2 "
                         f"({budget // 2}: two levels at least), got {level_size!r}")
    words = replay_words(name, overrides, sim=sim, controller=controller, requires=requires)
    directory = _directory(out, "estimate", name,
                           [*words, fails, budget, method, seed, level_size]
                           + ([] if mode == "fd" else ["--gradient", mode]))
    _outside(json_path, directory)
    with _fresh(directory):
        parts = PartFiles(directory / "results.parquet",
                          on_write=None if outputs is None else outputs.wrote)
        for path in (parts.directory, json_path):
            if outputs is not None and path is not None:
                outputs.plan(path)
        shape = layout(scenario)
        if not quiet:
            print(f"estimate {name}: P({_event(fails)}) on {scenario.sim.plant} "
                  f"({scenario.controller}) by {method}, {budget} episodes at most, "
                  f"{shape.n_active} normals",
                  file=sys.stderr)
        started = time.perf_counter()
        with flags_named(EXECUTOR_FLAGS), open_executor(workers=workers, dask=dask,
                                               worker_timeout=worker_timeout) as executor:
            evaluator = Evaluator(configuration, failure, executor, budget=budget,
                                  on_rows=parts.write)
            found = estimate(evaluator, method=method, seed=seed, level_size=level_size,
                             gradient=mode)
        elapsed = time.perf_counter() - started
        data = {"scenario": name, "fails": fails,
                "probability": found.probability if found.reached else None,
                "ci": list(found.ci) if found.reached else None, "cov": found.cov,
                "episodes": found.episodes, "failures_seen": found.failures_seen,
                "method": found.method, "reached": found.reached, "gradient": mode,
                "model_passes": evaluator.model_passes,
                "upper_bound": None if found.reached else found.probability,
                "elapsed_s": elapsed}
        head = _estimate_head(found, budget)
        # Only plain Monte Carlo draws by frequency: the other methods aim at the failures.
        aimed = "" if "plain Monte Carlo" in found.method else (
            " (drawn where failures are likely, not by frequency)")
        lines = [f"estimate {name}: P({_event(fails)})", head,
                 f"  {found.episodes} episodes, {found.failures_seen} failed{aimed}, "
                 f"{elapsed:.1f} s; {found.method}"
                 + ("" if not evaluator.model_passes else
                    f"; its subspace from {evaluator.model_passes} model gradients"),
                 f"  wrote {parts.directory}"]
        _say(lines, data, json_path)
        return 0


def _event(fails: str) -> str:
    """What P is of: the failure as --fails says it, a requirement's as its breaking (the
    bare name would read as the probability that it holds)."""
    return f"{fails} broken" if fails.startswith("requirement:") else fails


def _estimate_head(found, budget: int) -> str:
    """The estimate's first line: P with its interval, or the bound it states and why."""
    from harness.search.estimate import MIN_LEVEL

    if found.reached:
        return (f"  P = {found.probability:.3g}, 95 % interval [{found.ci[0]:.3g}, "
                f"{found.ci[1]:.3g}]" + ("" if found.cov is None else
                                          f", coefficient of variation {found.cov:.2f}"))
    if budget - found.episodes >= MIN_LEVEL:  # it stopped, not for want of episodes
        return (f"  P < {found.probability:.3g} (not an estimate: the levels did not reach "
                f"the failure domain, and {budget - found.episodes} of --budget {budget} "
                f"episodes were left unspent, so a larger --budget alone would not help; "
                f"{found.failures_seen} failed)")
    return (f"  P < {found.probability:.3g} (not an estimate: the levels the budget holds did "
            f"not reach the failure domain, and the {found.failures_seen} failures seen on the "
            f"way are too few to estimate from; raise --budget)")


def _number(value) -> str:
    return "null" if value is None else f"{value:.6g}"
