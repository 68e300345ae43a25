import dataclasses
import pickle

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controllers.task import Task


def test_defaults_are_the_seed_problem():
    task = Task()
    np.testing.assert_array_equal(task.x_start, [-4, 0, -1, 2])
    np.testing.assert_array_equal(task.x_goal, np.zeros(4))
    assert (task.a_max, task.K, task.dt) == (2.0, 50, 0.1)
    np.testing.assert_array_equal(task.Q, 3 * np.eye(4))
    np.testing.assert_array_equal(task.Q_terminal, 5 * np.eye(4))
    np.testing.assert_array_equal(task.R, np.eye(2))
    np.testing.assert_array_equal(task.wind_covariance, np.diag([0, 0, 0.1, 0.1]))


def test_task_is_frozen_picklable_and_replaceable():
    task = Task()
    with pytest.raises(dataclasses.FrozenInstanceError):
        task.a_max = 3.0
    with pytest.raises(ValueError):
        task.x_start[0] = 1.0  # arrays are read-only too
    clone = pickle.loads(pickle.dumps(task))
    np.testing.assert_array_equal(clone.Q, task.Q)
    assert dataclasses.replace(task, a_max=3).a_max == 3.0


@pytest.mark.parametrize("field, value", [
    ("x_start", [1, 2, 3]),
    ("x_start", [0, 0, float("nan"), 0]),
    ("x_goal", "abc"),
    ("a_max", 0),
    ("a_max", -1.0),
    ("a_max", float("inf")),
    ("dt", 0.0),
    ("dt", float("nan")),
    ("K", 0),
    ("K", 2.5),
    ("K", True),
    ("Q", [[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]),  # not symmetric
    ("Q", -1.0),  # not PSD
    ("Q_terminal", [1, 1, 1]),  # wrong shape
    ("R", 0.0),  # PSD but not PD
    ("R", [1, -1]),
    ("wind_covariance", [0, 0, -0.1, 0.1]),
])
def test_bad_values_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        Task(**{field: value})


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_any_a_max_is_accepted_iff_positive_and_finite(a_max):
    if np.isfinite(a_max) and a_max > 0:
        assert Task(a_max=a_max).a_max == a_max
    else:
        with pytest.raises(ValueError, match="a_max"):
            Task(a_max=a_max)


@given(st.lists(st.floats(-10, 10), min_size=4, max_size=4))
def test_diagonal_weights_accepted_iff_nonnegative(diagonal):
    # The task tolerates eigenvalues down to -1e-9 * scale: rounding, not indefiniteness.
    if min(diagonal) >= -1e-9 * max(1.0, *map(abs, diagonal)):
        np.testing.assert_array_equal(Task(Q=diagonal).Q, np.diag(diagonal))
    else:
        with pytest.raises(ValueError, match="Q must be positive semi-definite"):
            Task(Q=diagonal)
