import pickle

import numpy as np

from harness import scenarios
from harness.experiment import run_scenario


def test_one_seed_one_result_bit_for_bit():
    """Campaigns will pair seeds across processes: a run depends on its config and seed only."""
    scenario = scenarios.get("mpc-wind")
    first, second = run_scenario(scenario, seed=11), run_scenario(scenario, seed=11)
    np.testing.assert_array_equal(first.episode.physics_states, second.episode.physics_states)
    np.testing.assert_array_equal(first.episode.controls, second.episode.controls)
    other = run_scenario(scenario, seed=12)
    assert not np.array_equal(first.episode.disturbances, other.episode.disturbances)


def test_scenarios_pickle_for_worker_processes():
    scenario = scenarios.with_overrides(scenarios.get("mpc-wind"),
                                        ["mpc.terminal=dare", "task.a_max=2.5"])
    clone = pickle.loads(pickle.dumps(scenario))
    assert clone.mpc == scenario.mpc and clone.sim == scenario.sim
    assert clone.to_dict() == scenario.to_dict()
