"""A campaign's processes, with real signals: one Ctrl-C writes what finished and stops, a
second stops at once, and no worker, fork server or resource tracker outlives the campaign
(kill -9 of the parent included)."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from harness.campaign import read_rows

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def sigint_default() -> None:
    """In the child, before exec: Ctrl-C's default action. A shell starts background jobs
    (`make test &`, nohup, some CI runners) with SIGINT ignored, and Python then installs no
    KeyboardInterrupt handler: the Ctrl-C these tests press would be lost."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def descendants(pid: int) -> set[int]:
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rpartition(")")[2].split()
            except OSError:
                continue
            parents[int(entry.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited; only its parent's wait is missing


def cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def workers(pid: int) -> set[int]:
    """The campaign's pool workers: the fork server's children (a worker forked from it has
    the fork server's command line too, so it is told by its parent)."""
    servers = {p for p in descendants(pid) if b"multiprocessing.forkserver" in cmdline(p)
               and parent(p) == pid}
    return {p for p in descendants(pid) if parent(p) in servers}


def parent(pid: int) -> int | None:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[1])
    except (OSError, IndexError, ValueError):
        return None


# Every wait below is on a condition (a line, a process, a file), not a fixed sleep: on a
# loaded machine the interpreter, the imports and the fork server's preload take many times
# their idle ~3 s. HANG only bounds a wait that would never end; the limits a test asserts
# are derived from how long this campaign took to start on this machine, now.
HANG = 600.0


def wait_for(condition, what: str, process: subprocess.Popen, lines: list[str]) -> None:
    deadline = time.monotonic() + HANG
    while not condition():
        assert process.poll() is None, f"the campaign exited ({process.returncode}) before " \
                                       f"{what}: {''.join(lines)}"
        assert time.monotonic() < deadline, f"{what}: not within {HANG:g} s"
        time.sleep(0.05)


def start(directory: Path) -> tuple[subprocess.Popen, list[str], float]:
    """A campaign of 2 worker processes long enough to interrupt; returns it once both workers
    run, with how long that took (s): the yardstick of this machine's current speed."""
    began = time.monotonic()
    process = subprocess.Popen(
        [sys.executable, "-m", "harness", "campaign", "lqr-wind", "--sim", "analytic",
         "--seeds", "20000", "--set", "steps=20", "--workers", "2", "--out", str(directory),
         "--no-record"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True, preexec_fn=sigint_default)
    lines: list[str] = []
    # Until EOF: every process holding the campaign's stderr has closed it (the resource
    # tracker, which outlives the campaign by a moment, included).
    process.reader = threading.Thread(target=lambda: lines.extend(process.stderr), daemon=True)
    process.reader.start()
    wait_for(lambda: any("episodes on 2 worker processes" in line for line in lines),
             "its start line", process, lines)
    # Both workers forked by the fork server (which has then finished its preload: a Ctrl-C
    # before that is the fork server's to take, not the campaign's).
    wait_for(lambda: len(workers(process.pid)) >= 2, "two workers", process, lines)
    return process, lines, time.monotonic() - began


def limit(startup: float) -> float:
    """How long stopping may take: at least 10 s (idle it takes well under 1 s), more when
    this machine took long to start the campaign (stopping is the same kind of work: a flush,
    signals, processes exiting)."""
    return max(10.0, 2.0 * startup)


def none_survive(pids: set[int], seconds: float = 10.0) -> set[int]:
    deadline = time.monotonic() + seconds
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return {p for p in pids if alive(p)}


@pytest.mark.parametrize("presses", [1, 2])
def test_ctrl_c_writes_what_finished_then_stops_and_leaves_no_process(presses, tmp_path):
    directory = tmp_path / "interrupted"
    process, lines, startup = start(directory)
    # Some chunks finish: their rows are on disk as a part (the writer flushes every
    # FLUSH_SECONDS), so the interrupt has something finished to keep.
    wait_for(lambda: any(directory.rglob("part-*.parquet")), "a first part on disk",
             process, lines)
    family = descendants(process.pid)
    allowed = limit(startup)
    pressed = time.monotonic()
    for _ in range(presses):
        os.killpg(process.pid, signal.SIGINT)  # as a terminal sends it: to the group
        time.sleep(0.05)
    try:
        code = process.wait(timeout=5 * allowed)
    finally:  # a campaign that did not stop must not outlive its test
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    stopped = time.monotonic() - pressed
    # A second Ctrl-C may land anywhere, the interpreter's exit included: it then ends by the
    # signal itself (-SIGINT), as Python does for an interrupt nothing handled.
    assert code == 130 or (presses == 2 and code == -signal.SIGINT), code
    assert stopped < allowed, f"took {stopped:.1f} s to stop (allowed {allowed:.1f} s: the " \
                              f"campaign took {startup:.1f} s to start)"
    assert not none_survive(family, allowed)
    written = read_rows(directory)
    text = "".join(lines)
    if presses == 1:
        assert "interrupted" in text and "--resume" in text
        assert written is not None and written.num_rows > 0, text
        assert written.num_rows < 20000  # it stopped; it did not finish
        assert f"{written.num_rows} episode(s) this run wrote" in text, text
        assert "Traceback" not in text, text
        # Nothing after our one line: the pool's semaphores were released, so the resource
        # tracker has no "leaked semaphore objects" warning to print (two lines once).
        process.reader.join(timeout=allowed)
        text = "".join(lines)
        assert not process.reader.is_alive() and text.rstrip().endswith("runs the rest"), text
        assert "leaked" not in text and "Warning" not in text, text
    assert not list(directory.rglob("*.partial"))


def test_workers_die_with_a_killed_campaign(tmp_path):
    process, _, startup = start(tmp_path / "killed")
    family = descendants(process.pid)
    process.kill()  # kill -9 of the campaign alone, not its group
    process.wait(timeout=HANG)
    survivors = none_survive(family, limit(startup))
    assert not survivors, [cmdline(p) for p in survivors]


# Holds the fork server (only it: its command line names multiprocessing.forkserver) before its
# preload until the test creates RELEASE, having said so in HELD; deaf to the Ctrl-C meanwhile,
# as the preload that follows is (harness.parallel.preload).
HOLD_SERVER = """
import os, pathlib, signal, time
if b"multiprocessing.forkserver" in pathlib.Path("/proc/self/cmdline").read_bytes():
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    pathlib.Path({held!r}).touch()
    deadline = time.monotonic() + 600
    while not os.path.exists({release!r}) and time.monotonic() < deadline:
        time.sleep(0.05)
    signal.signal(signal.SIGINT, handler)
"""


def test_ctrl_c_while_the_campaign_waits_for_the_fork_server_is_one_line(tmp_path):
    """The first chunk handed to the pool waits for the fork server's preload; a Ctrl-C then
    leaves a fork request queued, which the server serves once it is ready, after the campaign
    has gone and released its semaphores: that worker exits silently, after the campaign's one
    line."""
    site, directory = tmp_path / "site", tmp_path / "waiting"
    held, release = tmp_path / "held", tmp_path / "release"
    site.mkdir()
    (site / "sitecustomize.py").write_text(HOLD_SERVER.format(held=str(held),
                                                              release=str(release)))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    process = subprocess.Popen(
        [sys.executable, "-m", "harness", "campaign", "lqr-wind", "--sim", "analytic",
         "--seeds", "4", "--set", "steps=20", "--workers", "2", "--out", str(directory),
         "--no-record"],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True, preexec_fn=sigint_default)
    lines: list[str] = []
    process.reader = threading.Thread(target=lambda: lines.extend(process.stderr), daemon=True)
    process.reader.start()
    try:
        # The manifest is written just before the first chunk is handed out.
        wait_for(lambda: held.exists() and (directory / "campaign.json").exists(),
                 "the campaign at its first chunk", process, lines)
        time.sleep(0.5)  # into the submit, which waits for the held server
        family = descendants(process.pid)
        os.killpg(process.pid, signal.SIGINT)
        code = process.wait(timeout=HANG)
    finally:
        release.touch()
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert code == 130, (code, "".join(lines))
    assert not none_survive(family, 60.0)
    process.reader.join(timeout=60.0)
    text = "".join(lines)
    assert "Traceback" not in text and text.rstrip().endswith("runs the rest"), text
    # The start line ("campaign: 4 episodes on 2 worker processes"), then our one line.
    assert all(line.startswith("campaign: ") for line in text.strip().splitlines()[:-1]), text
