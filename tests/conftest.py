import importlib.util
import subprocess

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from controllers.task import Task
from controllers.trajectory import plan_trajectory

# pytester: tests/test_pytest_plugin.py runs the harness_validate fixture in a pytest of its own.
pytest_plugins = ["pytester"]


@pytest.fixture(scope="session")
def task() -> Task:
    return Task()


@pytest.fixture(scope="session")
def plan(task):
    return plan_trajectory(task)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


@pytest.fixture(scope="module")
def no_tune_figures():
    """`tune` without its PNGs (history, importances: ~0.5 s of CPU a command, Optuna's fANOVA
    and matplotlib), for a module none of whose tests reads them (pytestmark usefixtures);
    tests/test_tune.py and test_tune_html.py draw and read them."""
    from harness.commands import tune as tune_command

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tune_command, "write_figures", lambda *args, **kwargs: [])
        yield


@pytest.fixture(scope="session", autouse=True)
def single_threaded_blas():
    """As the CLI runs: BLAS threads only spin on these tiny matrices (see harness.cli)."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield


@pytest.fixture(scope="session")
def blueprint_active_first():
    """A check of an .rrd file: it holds one blueprint, activated (make_active: true) by one
    command that comes before any chunk of the recording's data, as `rerun rrd print` (the
    SDK's own CLI) lists the file's messages in order."""
    import rerun.chunk as rrc

    from harness.commands.view import _cli_binary

    def check(path):
        reader = rrc.RrdReader(path)
        assert len(reader.blueprints()) == 1, f"{path}: {reader.blueprints()}"
        text = subprocess.run([str(_cli_binary()), "rrd", "print", str(path)],
                              capture_output=True, text=True, check=True).stdout
        lines = [line for line in text.splitlines()
                 if line.startswith(("Chunk(", "BlueprintActivationCommand"))]
        activations = [i for i, line in enumerate(lines)
                       if line.startswith("BlueprintActivationCommand")]
        assert len(activations) == 1, f"{path}: {len(activations)} activations"
        command = lines[activations[0]]
        assert "make_active: true" in command and \
            reader.blueprints()[0].recording_id in command, command
        data = [entity for entity in reader.store().schema().entity_paths()
                if not entity.startswith("/__properties")]
        first = min(i for i, line in enumerate(lines)
                    if any(f" - {entity} - " in line for entity in data))
        assert activations[0] < first, f"{path}: activated after {lines[first]}"

    return check


def pytest_collection_modifyitems(config, items):
    """Tests marked `dask` need the optional extra; make test installs it, a bare install
    skips them."""
    if importlib.util.find_spec("distributed") is not None:
        return
    skip = pytest.mark.skip(reason="needs the dask extra: pip install -e '.[dask]'")
    for item in items:
        if "dask" in item.keywords:
            item.add_marker(skip)
