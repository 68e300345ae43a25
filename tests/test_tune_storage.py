"""The study lives in its storage: a `tune` killed with SIGKILL mid-study keeps every finished
trial, and the same command run again adds only the missing ones; two processes sharing one
storage run distinct trials and stop together at the count asked for."""

import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest

ROOT = Path(__file__).resolve().parent.parent
DEADLINE_S = 240  # a busy machine (make test's xdist workers, two other sessions) is slow


def command(out: Path, trials: int, seed: int, seeds: int = 2) -> list[str]:
    return [sys.executable, "-m", "harness", "tune", "mpc-wind", "--sim", "analytic",
            "--param", "task.Q=log[0.3,30]", "--param", "mpc.horizon=int[5,15]",
            "--trials", str(trials), "--seeds", str(seeds), "--verify-seeds", "0", "--workers", "1",
            "--pruner", "none", "--seed", str(seed), "--out", str(out), "--quiet"]


def trials_in(out: Path) -> list:
    if not (out / "study.db").exists():
        return []
    import sqlalchemy

    try:
        study = optuna.load_study(study_name="tune", storage=f"sqlite:///{out / 'study.db'}")
    except sqlalchemy.exc.DBAPIError:
        # Polled while the child creates the file: both create its schema, and the later
        # one's CREATE or INSERT fails (UNIQUE alembic_version, seen under load). Next poll.
        return []
    except KeyError:  # the file is there, the study not yet
        return []
    return study.get_trials()


def complete(trials) -> list:
    return [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]


def test_a_study_killed_with_sigkill_resumes_without_losing_a_trial(tmp_path, monkeypatch):
    out = tmp_path / "study"
    # The kill comes once the child has said two trials finished (its progress line is
    # printed by an Optuna callback, after the trial is stored): polling the storage instead
    # sometimes saw them only once all five were done, leaving nothing to resume. Trials of 8
    # seeds (~1 s each) leave the kill time to land before the fifth ends.
    words = [w for w in command(out, 5, seed=1, seeds=8) if w != "--quiet"]
    child = subprocess.Popen(words, cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, start_new_session=True, text=True)
    started, said = time.monotonic(), []
    try:
        while sum(line.startswith("tune: trial") for line in said) < 2:
            assert time.monotonic() - started < DEADLINE_S, "no trial finished"
            if select.select([child.stderr], [], [], 1.0)[0]:
                line = child.stderr.readline()
                assert line or child.poll() is None, "".join(said)
                said.append(line)
    finally:
        os.killpg(child.pid, signal.SIGKILL)  # the command and its pool: nothing runs on
        child.wait()
    before = {t.number: (t.params, t.value) for t in complete(trials_in(out))}
    assert len(before) >= 2
    # The same command again, in this process: what is resumed is the storage, which the kill
    # above is about, not a process (and this one's pid differs from the killed one's, which
    # the check of the pids below needs). Its figures are drawn by tune's tests elsewhere.
    from harness.cli import main
    from harness.commands import tune as tune_command

    monkeypatch.setattr(tune_command, "write_figures", lambda *args, **kwargs: [])
    assert main(command(out, 5, seed=1, seeds=8)[3:]) == 0
    after = trials_in(out)
    finished = complete(after)
    assert len(finished) == 5  # what was missing, and no more
    for number, (params, value) in before.items():  # kept as they were
        assert (after[number].params, after[number].value) == (params, value)
    pids = {t.user_attrs["pid"] for t in finished if t.number not in before}
    assert len(pids) == 1 and pids != {t.user_attrs["pid"] for t in complete(after)
                                       if t.number in before}
    # The trial the kill interrupted (if one was running) is not complete and not counted.
    others = [t for t in after if t.state != optuna.trial.TrialState.COMPLETE]
    assert all(t.state in (optuna.trial.TrialState.RUNNING, optuna.trial.TrialState.FAIL)
               for t in others)


@pytest.mark.parametrize("trials", [6])
def test_two_processes_on_one_storage_run_distinct_trials(tmp_path, trials):
    out = tmp_path / "shared"
    out.mkdir()
    children = [subprocess.Popen(command(out, trials, seed=s), cwd=ROOT,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                for s in (11, 12)]
    for child in children:
        _, err = child.communicate(timeout=DEADLINE_S)
        assert child.returncode == 0, err
    finished = complete(trials_in(out))
    # Each stops once the storage holds `trials` finished ones; the other's trial then
    # running finishes too: at most one more than asked.
    assert trials <= len(finished) <= trials + 1
    numbers = [t.number for t in finished]
    assert len(set(numbers)) == len(numbers)
    pids = {t.user_attrs["pid"] for t in finished}
    assert len(pids) == 2  # both ran trials of the one study
    points = {tuple(sorted(t.params.items())) for t in finished}
    assert len(points) == len(finished)  # distinct candidates (the sampler seeds differ)


def test_a_storage_another_process_just_created_opens(tmp_path, monkeypatch):
    """Two processes opening a new SQLite storage at once: the later one's CREATE TABLE fails
    ("already exists", seen in the test above on a busy machine). Provoked here by creating the
    tables between the check and the create of the first attempt, as the other process does."""
    import sqlalchemy

    from harness.tune.study import storage_of

    url = f"sqlite:///{tmp_path / 'study.db'}"
    real = optuna.storages.RDBStorage
    calls = []

    def racing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            real(url)  # the other process, first to the tables
            raise sqlalchemy.exc.OperationalError("CREATE TABLE studies", {},
                                                  Exception("table studies already exists"))
        return real(*args, **kwargs)

    monkeypatch.setattr(optuna.storages, "RDBStorage", racing)
    storage = storage_of(url)
    assert len(calls) == 2 and storage.get_all_studies() == []
