import numpy as np

from harness.wind import GaussianWind

SIGMA = np.diag([0.0, 0.0, 0.1, 0.1])


def test_draws_have_the_stated_covariance():
    w = GaussianWind(SIGMA, seed=1).draws(10_000)
    # Sample variance of 10 000 normals has relative std sqrt(2 / 10 000) = 1.4 %: 5 % is 3.5 sd.
    np.testing.assert_allclose(np.cov(w.T)[2:, 2:], SIGMA[2:, 2:], rtol=0.05, atol=0.005)
    np.testing.assert_array_equal(w[:, :2], 0)  # the seed's wind kicks velocity only
    assert abs(w[:, 2:].mean()) < 4 * np.sqrt(0.1 / 10_000)


def test_full_covariance_is_reproduced():
    root = np.array([[1.0, 0, 0, 0], [0.5, 1, 0, 0], [0, 0.3, 0.2, 0], [0.1, 0, 0, 0.4]])
    sigma = root @ root.T
    w = GaussianWind(sigma, seed=2).draws(10_000)
    np.testing.assert_allclose(np.cov(w.T), sigma, atol=0.05 * np.abs(sigma).max())


def test_one_seed_is_one_weather():
    a = GaussianWind(SIGMA, seed=7).draws(51)
    np.testing.assert_array_equal(a, GaussianWind(SIGMA, seed=7).draws(51))
    assert not np.array_equal(a, GaussianWind(SIGMA, seed=8).draws(51))
    # A longer episode sees the same weather first: prefixes agree.
    np.testing.assert_array_equal(a, GaussianWind(SIGMA, seed=7).draws(200)[:51])
