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


def start(directory: Path) -> tuple[subprocess.Popen, list[str]]:
    """A campaign of 2 worker processes long enough to interrupt; returns it once its
    workers run (their start line is on stderr)."""
    process = subprocess.Popen(
        [sys.executable, "-m", "harness", "campaign", "lqr-wind", "--sim", "analytic",
         "--seeds", "20000", "--set", "steps=20", "--workers", "2", "--out", str(directory),
         "--no-record"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(process.stderr), daemon=True).start()
    deadline = time.monotonic() + 60
    while not any("episodes on 2 worker processes" in line for line in lines):
        assert process.poll() is None, lines
        assert time.monotonic() < deadline, "the campaign did not start"
        time.sleep(0.05)
    while len(descendants(process.pid)) < 3:  # fork server and two workers
        assert time.monotonic() < deadline, "no workers"
        time.sleep(0.05)
    return process, lines


def none_survive(pids: set[int], seconds: float = 10.0) -> set[int]:
    deadline = time.monotonic() + seconds
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return {p for p in pids if alive(p)}


@pytest.mark.parametrize("presses", [1, 2])
def test_ctrl_c_writes_what_finished_then_stops_and_leaves_no_process(presses, tmp_path):
    directory = tmp_path / "interrupted"
    process, lines = start(directory)
    time.sleep(1.0)  # some chunks finish
    family = descendants(process.pid)
    pressed = time.monotonic()
    for _ in range(presses):
        os.killpg(process.pid, signal.SIGINT)  # as a terminal sends it: to the group
        time.sleep(0.05)
    try:
        code = process.wait(timeout=20)
    finally:  # a campaign that did not stop must not outlive its test
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    stopped = time.monotonic() - pressed
    # A second Ctrl-C may land anywhere, the interpreter's exit included: it then ends by the
    # signal itself (-SIGINT), as Python does for an interrupt nothing handled.
    assert code == 130 or (presses == 2 and code == -signal.SIGINT), code
    assert stopped < 10, f"took {stopped:.1f} s to stop"
    assert not none_survive(family)
    written = read_rows(directory)
    text = "".join(lines)
    if presses == 1:
        assert "interrupted" in text and "--resume" in text
        assert written is not None and written.num_rows > 0, text
        assert f"{written.num_rows} episode(s) this run wrote" in text, text
    assert not list(directory.rglob("*.partial"))


def test_workers_die_with_a_killed_campaign(tmp_path):
    process, _ = start(tmp_path / "killed")
    family = descendants(process.pid)
    process.kill()  # kill -9 of the campaign alone, not its group
    process.wait(timeout=10)
    survivors = none_survive(family)
    assert not survivors, [Path(f"/proc/{p}/cmdline").read_bytes() for p in survivors]
