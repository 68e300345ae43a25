import numpy as np
import pytest

from controllers.task import Task
from controllers.trajectory import plan_trajectory


@pytest.fixture(scope="session")
def task() -> Task:
    return Task()


@pytest.fixture(scope="session")
def plan(task):
    return plan_trajectory(task)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)
