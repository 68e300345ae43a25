"""`--set 'task.Q[px,py]=5'` sets those diagonal entries of the weight and keeps the rest, with
the robot's channel names as `tune --param` takes them (one parsing: harness.scenarios.channels);
a bad selector is one line naming the assignment and what is accepted."""

import numpy as np
import pytest

from harness.cli import main
from harness.scenarios import resolve


def test_a_selector_sets_the_named_diagonal_entries_and_keeps_the_rest():
    base = np.asarray(resolve("mpc-wind", []).task.Q, dtype=float)
    Q = np.asarray(resolve("mpc-wind", ["task.Q[px,py]=5"]).task.Q, dtype=float)
    expected = base.copy()
    expected[0, 0] = expected[1, 1] = 5.0
    assert np.array_equal(Q, expected)
    R = np.asarray(resolve("mpc-wind", ["task.R=[[1,0],[0,1]]", "task.R[uy]=[3]"]).task.R)
    assert np.array_equal(R, [[1, 0], [0, 3]])
    per_channel = resolve("mpc-wind", ["task.Q[vx,vy]=[2, 7]"]).task.Q
    assert per_channel[2][2] == 2 and per_channel[3][3] == 7


@pytest.mark.parametrize("assignment, said", [
    ("task.Q[pz]=5", "robot point-mass has no state 'pz'; its states: px, py, vx, vy"),
    ("task.Q[px,px]=5", "channel 'px' named twice"),
    ("task.a_max[px]=5", "channels select diagonal entries of task.Q, task.Q_terminal, task.R"),
    ("task.Q[px,py]=[1,2,3]", "expected a number or a list of 2 numbers (one per channel)"),
])
def test_a_bad_selector_is_one_line(assignment, said, capsys):
    assert main(["show", "mpc-wind", "--set", assignment]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and said in err and "--set" in err, err
