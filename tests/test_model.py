import numpy as np
import pytest
import scipy.signal

from controllers.model import double_integrator, zoh


@pytest.mark.parametrize("dt", [0.1, 0.05, 0.37])
def test_zoh_of_double_integrator_is_eqs_5_to_7(dt):
    A_d, B_d = zoh(*double_integrator(), dt)
    expected_A = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1]])
    expected_B = np.array([[dt**2 / 2, 0], [0, dt**2 / 2], [dt, 0], [0, dt]])
    np.testing.assert_allclose(A_d, expected_A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(B_d, expected_B, rtol=0, atol=1e-12)


def test_zoh_matches_scipy_cont2discrete_for_random_systems(rng):
    for _ in range(50):
        n, m = rng.integers(1, 6), rng.integers(1, 4)
        A = rng.normal(size=(n, n))
        B = rng.normal(size=(n, m))
        dt = rng.uniform(0.01, 0.5)
        A_d, B_d = zoh(A, B, dt)
        A_ref, B_ref, *_ = scipy.signal.cont2discrete((A, B, np.eye(n), np.zeros((n, m))), dt,
                                                      method="zoh")
        # Both are expm of the same augmented matrix computed two ways: agreement to a few ulps
        # of the entries' size (exp(||A|| dt) <= e^2.5 here).
        np.testing.assert_allclose(A_d, A_ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(B_d, B_ref, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("dt", [0.0, -0.1, float("nan"), float("inf")])
def test_zoh_rejects_bad_dt(dt):
    with pytest.raises(ValueError, match="dt"):
        zoh(*double_integrator(), dt)
