"""The study: Optuna's storage, sampler and pruner around harness.tune.rounds.

The study lives in an Optuna RDB storage (SQLite under the output directory unless told
otherwise), written by Optuna after every trial, so a study killed at any point keeps every
finished trial, and several processes (machines, with a server URL) sharing one storage run
distinct trials: Optuna numbers trials in the storage. A trial left RUNNING by a killed
process is marked FAIL by the heartbeat once it has been silent for GRACE_S, and is not
counted: a resumed study runs what is missing to reach `trials` finished ones.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.errors import ParameterError
from harness.parallel import CampaignExecutor
from harness.tune.objective import Constraint, Measure
from harness.tune.rounds import CandidateRefused
from harness.tune.space import Param, candidate

SAMPLERS = ("tpe", "cmaes", "nsga2")
PRUNERS = ("median", "none")
STUDY_NAME = "tune"
HEARTBEAT_S = 2  # a running trial tells the storage it is alive this often
GRACE_S = 10  # ... and is failed (a killed process's) when silent this long
SQLITE_TIMEOUT_S = 60  # a process waits this long for another's write lock on the file
SCHEMA_ATTEMPTS = 5  # opening a new storage again after another process created it
SCHEMA_RACES = ("already exists", "UNIQUE constraint failed", "duplicate key")


@dataclass(frozen=True)
class Study:
    """A tuning study, as the storage keeps it (`spec`) and this process runs it.

    Attributes:
      problem: what every candidate shares and how one is scored: a harness.tune.rounds.
        Problem (a scenario) or a harness.tune.suite.SuiteProblem (a suite's margins).
      params, objectives, constraints: the space and what scores a candidate.
      seeds: the tuning seeds, the same for every candidate (paired).
      trials: finished trials (complete, pruned, or refused by the scenario) to reach.
      round_size: seeds per round (None: all at once, nothing to prune on).
      sampler, pruner: one of SAMPLERS, PRUNERS.
      startup_trials: trials before the pruner (and TPE's model) start judging.
      seed: the sampler's random seed (None: fresh randomness, as processes sharing a
        storage want).
      storage: an RDB URL (sqlite:///PATH, postgresql://...); name: the study's in it.
    """

    problem: Any
    params: tuple[Param, ...]
    objectives: tuple[Measure, ...]
    seeds: range
    trials: int
    constraints: tuple[Constraint, ...] = ()
    round_size: int | None = None
    sampler: str = "tpe"
    pruner: str = "median"
    startup_trials: int = 5
    seed: int | None = None
    storage: str = ""
    name: str = STUDY_NAME

    @property
    def constrained(self) -> bool:
        """Constraints to tell the sampler of: given, or the problem's own (a suite's)."""
        return bool(self.constraints) or getattr(self.problem, "constrained", False)

    def spec(self) -> dict:
        """What decides the study's trials; a resumed study must have the same."""
        return {**self.problem.spec(), "params": [q.text for q in self.params],
                "objectives": [m.text for m in self.objectives],
                "constraints": [c.text for c in self.constraints],
                "seeds": [self.seeds.start, self.seeds.stop - 1], "round": self.round_size}


def check_options(study: Study) -> None:
    """Sampler, pruner and objectives that go together; counts that are counts.

    Raises:
      ParameterError: naming the parameter and what goes with what.
    """
    if study.sampler not in SAMPLERS:
        raise ParameterError(f"`sampler` must be one of {', '.join(SAMPLERS)}, got "
                             f"{study.sampler!r}")
    if study.pruner not in PRUNERS:
        raise ParameterError(f"`pruner` must be one of {', '.join(PRUNERS)}, got "
                             f"{study.pruner!r}")
    if not 1 <= len(study.objectives) <= 2:
        raise ParameterError(f"`objective`: give one or two, got {len(study.objectives)}")
    if study.sampler == "cmaes" and len(study.objectives) > 1:
        raise ParameterError("`sampler` cmaes is single-objective; with two `objective` use "
                             "nsga2 (the default) or tpe")
    if study.sampler == "cmaes" and study.constrained:
        raise ParameterError("`sampler` cmaes takes no `constraint`, nor a suite's (no check "
                             "may FAIL): Optuna's CmaEsSampler ignores constraints; use tpe "
                             "or nsga2")
    for name, value in (("trials", study.trials), ("startup_trials", study.startup_trials)):
        if isinstance(value, bool) or not isinstance(value, int) or value < (name == "trials"):
            raise ParameterError(f"`{name}` must be an integer >= {int(name == 'trials')}, "
                                 f"got {value!r}")
    unbound = [p.text for p in study.params if p.channels and not p.start]
    if unbound:
        raise ParameterError(f"`param` {unbound[0]!r}: its channels have no starting matrix; "
                             f"give Study the parameters check_space returns")
    if study.round_size is not None and study.round_size < 1:
        raise ParameterError(f"`round` must be >= 1, got {study.round_size}")


def storage_of(url: str):
    """Optuna's RDB storage at `url`, with the heartbeat that fails a killed process's trial.

    Raises:
      ParameterError: the storage cannot be opened (the message names `storage`).
    """
    import optuna

    engine = {"connect_args": {"timeout": SQLITE_TIMEOUT_S}} if url.startswith("sqlite") else {}
    for attempt in range(SCHEMA_ATTEMPTS):
        try:
            with warnings.catch_warnings(), _creating(url):
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(url, engine_kwargs=engine,
                                                  heartbeat_interval=HEARTBEAT_S,
                                                  grace_period=GRACE_S)
        except Exception as error:  # SQLAlchemy's many kinds: a bad URL, no driver, no server
            text = " ".join(str(error).split())
            # Two processes opening a new storage at once both see no tables (or no schema
            # version row) and both create them: the later one's CREATE or INSERT fails. They
            # are there then, and opening again finds them. (On one machine _creating keeps
            # SQLite files from racing at all; a server's storage shared by machines cannot.)
            if any(race in text for race in SCHEMA_RACES) and attempt + 1 < SCHEMA_ATTEMPTS:
                time.sleep(0.1 * (attempt + 1))
                continue
            raise ParameterError(f"`storage` {url}: cannot open it: {text[:300]}") from None


@contextlib.contextmanager
def _creating(url: str):
    """For a SQLite file, an exclusive lock on its directory while the storage is opened (and
    its schema created): processes of one machine sharing it open it one after another."""
    path = url.removeprefix("sqlite:///") if url.startswith("sqlite:///") else None
    try:
        fd = os.open(os.path.dirname(os.path.abspath(path)), os.O_RDONLY) if path else None
    except OSError:  # no such directory: RDBStorage says so
        fd = None
    if fd is None:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def _sampler(study: Study, offset: int = 0):
    import optuna

    # (seed, trials held) mixed, not added: seed 11 after one trial and seed 12 after none,
    # two processes on one storage, would draw the same candidates.
    seed = (None if study.seed is None else study.seed if offset == 0 else
            int(np.random.SeedSequence([study.seed, offset]).generate_state(1)[0]))
    if study.sampler == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=seed, n_startup_trials=study.startup_trials)
    if study.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=max(study.startup_trials, 1))


def _pruner(study: Study):
    import optuna

    if study.pruner == "none" or len(study.objectives) > 1:
        return optuna.pruners.NopPruner()
    return optuna.pruners.MedianPruner(n_startup_trials=study.startup_trials)


def open_study(study: Study):
    """The Optuna study in `study.storage`, created or loaded; a loaded one must have the same
    spec (scenario, space, objectives, seeds).

    Raises:
      ParameterError: the storage holds a study of that name made for something else.
    """
    import optuna

    # Optuna logs each failed trial with its traceback (an interrupt, a refused candidate):
    # the command says these itself, in one line.
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    storage = storage_of(study.storage)
    directions = [m.direction for m in study.objectives]
    try:
        loaded = optuna.create_study(storage=storage, study_name=study.name,
                                     directions=directions, sampler=_sampler(study),
                                     pruner=_pruner(study), load_if_exists=True)
    except ValueError as error:  # directions differ from the stored study's
        raise ParameterError(f"`storage` {study.storage}: study {study.name!r}: "
                             f"{error}") from None
    spec = json.dumps(study.spec(), sort_keys=True)
    stored = loaded.user_attrs.get("spec")
    if stored is None:
        loaded.set_user_attr("spec", spec)
    elif stored != spec:
        theirs = json.loads(stored)
        differ = [k for k in theirs if theirs.get(k) != study.spec().get(k)]
        mine = study.spec()
        said = "; ".join(f"{k}: {theirs[k]}, given {mine.get(k)}" for k in differ)
        raise ParameterError(f"`storage` {study.storage}: study {study.name!r} was made for "
                             f"other {', '.join(differ)} ({said}); give the same options, or "
                             f"another `out` or `study`")
    held = len(loaded.get_trials(deepcopy=False))
    if held and study.seed is not None:
        # A resumed study with the same --seed would draw its first trials again (a sampler's
        # random stream restarts with its seed): the seed is moved on by the trials held,
        # the same for every run of the same command on the same storage.
        loaded.sampler = _sampler(study, offset=held)
    return loaded


def finished(optuna_study) -> int:
    """Trials that count toward `trials`: complete, pruned, or refused by the scenario (a
    trial failed by an interrupt or a killed process is run again)."""
    from optuna.trial import TrialState

    return sum(1 for t in optuna_study.get_trials(deepcopy=False)
               if t.state in (TrialState.COMPLETE, TrialState.PRUNED)
               or (t.state == TrialState.FAIL and "refused" in t.user_attrs))


def run_study(study: Study, *, executor: CampaignExecutor, on_trial=None):
    """Run trials until `study.trials` are finished in the storage (by any process sharing it).

    Args:
      on_trial: called with (optuna study, frozen trial) after each trial of this process.

    Returns:
      the Optuna study.
    """

    loaded = open_study(study)
    missing = study.trials - finished(loaded)
    if missing <= 0:
        return loaded

    def objective(trial):
        trial.set_user_attr("pid", os.getpid())
        assignments = candidate(study.params, trial)
        trial.set_user_attr("assignments", assignments)
        try:
            values, violations, episodes = study.problem.scores(
                assignments, study, executor=executor, trial=trial)
        except CandidateRefused as error:
            trial.set_user_attr("refused", str(error))
            raise
        trial.set_user_attr("episodes", episodes)
        trial.set_user_attr("constraints", violations)
        # Optuna 5's way (constraints_func is deprecated there): the samplers read each
        # trial's constraints from the storage, so every process sharing it sees them.
        for number, value in enumerate(violations):
            trial.set_constraint(str(number), value)
        return values if len(values) > 1 else values[0]

    def stop(optuna_study, trial):
        if on_trial is not None:
            on_trial(optuna_study, trial)
        if finished(optuna_study) >= study.trials:
            optuna_study.stop()  # another process sharing the storage may have finished them

    loaded.optimize(objective, n_trials=missing, callbacks=[stop], catch=(CandidateRefused,),
                    gc_after_trial=False)
    return loaded
