"""The Ornstein-Uhlenbeck gusts start stationary, and every random source draws from the
SeedSequence child its index in harness.wind.STREAMS names (an index never changes meaning).

The stationarity oracle is the law itself, estimated across independent seeds (an ensemble at
fixed j, not a time average, so the first samples count as much as the thousandth); the stream
oracle is numpy's SeedSequence(seed).spawn written out here."""

import numpy as np

from harness import scenarios
from harness.experiment import run_scenario
from harness.scenarios import WindConfig
from harness.wind import draw_weather, ornstein_uhlenbeck


def test_ou_gusts_are_stationary_from_the_first_sample():
    """Across 4 000 seeds each of g_0, g_1, g_2 has variance std^2 and consecutive samples
    correlate by phi = exp(-h / tau) = exp(-1/2). Bounds are 4 standard errors: a sample
    variance of n = 4 000 normals has relative sd sqrt(2 / n) = 2.2 % (4 sd: 8.9 %), a sample
    correlation sd (1 - phi^2) / sqrt(n) = 0.010 (4 sd: 0.04), a mean sd std / sqrt(n).
    A start drawn with the innovation's variance instead (std^2 (1 - phi^2): -37 %) or an
    innovation left unscaled (g_1 variance std^2 (1 + phi^2): +37 %) is far outside."""
    n, h, tau = 4000, 0.5, 1.0
    mean, std = np.array([1.0, -2.0]), np.array([0.5, 2.0])
    g = np.stack([ornstein_uhlenbeck(np.random.default_rng(seed), n_steps=3, timestep=h,
                                     mean=mean, std=std, tau=tau) for seed in range(n)])
    phi = np.exp(-h / tau)
    for j in range(3):
        assert np.all(np.abs(g[:, j].var(axis=0) / std**2 - 1) <= 4 * np.sqrt(2 / n)), j
        assert np.all(np.abs(g[:, j].mean(axis=0) - mean) <= 4 * std / np.sqrt(n)), j
    for j in range(2):
        for axis in range(2):
            r = np.corrcoef(g[:, j, axis], g[:, j + 1, axis])[0, 1]
            assert abs(r - phi) <= 4 * (1 - phi**2) / np.sqrt(n), (j, axis)


def child(seed: int, index: int) -> np.random.Generator:
    """The generator of child `index` of SeedSequence(seed), as numpy defines it."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[index])


def test_gusts_draw_from_child_zero_of_the_seed():
    """STREAMS[0] is "gusts": the weather's gusts are the OU process driven by child 0, never by
    the sensor's child 1 (which would tie the gusts to the sensor noise of the same run)."""
    wind = WindConfig(gusts="force", mean=(0.1, -0.2), std=(0.8, 0.5), tau=0.3)
    weather = draw_weather(wind, np.zeros((4, 4)), 11, n_intervals=3, steps_per_interval=10,
                           timestep=0.01)
    expected = ornstein_uhlenbeck(child(11, 0), n_steps=30, timestep=0.01, mean=wind.mean,
                                  std=wind.std, tau=wind.tau)
    np.testing.assert_array_equal(weather.gust, expected)
    wrong = ornstein_uhlenbeck(child(11, 1), n_steps=30, timestep=0.01, mean=wind.mean,
                               std=wind.std, tau=wind.tau)
    assert not np.allclose(weather.gust, wrong)


def test_sensor_noise_of_each_call_is_child_one_of_the_seed_in_call_order():
    """STREAMS[1] is "sensor": call i measures its true state plus row i of child 1's
    (n_calls, 4) normals times the std, re-planning twice per interval (so a call index and an
    interval index differ). x + e - x recovers e to rounding of |x| ~ 5: 1e-12."""
    std = np.array([0.02, 0.03, 0.05, 0.1])
    scenario = scenarios.with_overrides(scenarios.get("lqr-wind"), [
        "sim.plant=analytic", "steps=4", "replan_every=50", f"sensor.noise_std={std.tolist()}"])
    episode = run_scenario(scenario, seed=3).episode
    assert len(episode.times) == 8
    expected = child(3, 1).standard_normal((8, 4)) * std
    np.testing.assert_allclose(episode.measurements - episode.states[:-1], expected, rtol=0,
                               atol=1e-12)
