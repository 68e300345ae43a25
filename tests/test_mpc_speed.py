"""The pieces that make an MPC step cheap at physics rate, each against the plain way it
replaces: the compiled Newton solves against numpy's, the lazy prediction against the eager
one, and the plant's one-step path against its rollout path."""

import pickle

import numpy as np
import pytest

from controllers.base import Prediction
from controllers.mpc import MPC, condense
from controllers.mpc import active_set as kernel
from controllers.mpc.config import MPCConfig
from harness.plants.mujoco import MujocoPlant
from harness.scenarios import MODELS_DIR


def kkt_system(problem, rng, active, lam_scale=0.5):
    """A Newton system as _solve builds it: (K, r, lam (N,), U (2N,), index)."""
    n, N = problem.H.shape[0], problem.horizon
    index = np.flatnonzero(active)
    lam = np.zeros(N)
    lam[index] = rng.uniform(0, lam_scale, index.size)
    U = rng.normal(size=n) * problem.a_max
    m = index.size
    K = np.zeros((n + m, n + m))
    K[:n, :n] = problem.H + np.diag(np.repeat(lam, 2))
    for j, i in enumerate(index):
        K[n + j, 2 * i:2 * i + 2] = K[2 * i:2 * i + 2, n + j] = U[2 * i:2 * i + 2]
    return K, rng.normal(size=n + m), lam, U, index


@pytest.mark.parametrize("n_active", [0, 1, 4, 10])
def test_compiled_newton_solves_equal_numpys(task, rng, n_active):
    """Guards the two linear solves of the Newton step (Schur complement, and LU with partial
    pivoting where the Schur form does not apply): each must give np.linalg.solve's step.
    Both are backward stable; cond(K) of these systems is ~1e4 (H's ~1e3, the border rows of
    size a_max), so the two agree to ~1e4 * eps ~ 1e-12 relative; 1e-9 leaves three orders.
    A sign or pivoting slip changes the step by O(1)."""
    problem = condense(task, MPCConfig())
    n, N = problem.H.shape[0], problem.horizon
    for _ in range(5):
        active = np.zeros(N, dtype=bool)
        active[rng.choice(N, n_active, replace=False)] = True
        K, r, lam, U, index = kkt_system(problem, rng, active)
        expected = np.linalg.solve(K, r)
        scale = np.abs(expected).max()
        size = n + index.size
        work = r.copy()
        assert kernel._schur_solve(problem.H, lam, U, index, index.size, work, np.empty((n, n)),
                                   np.empty((N, n)), np.empty((N, N)), np.empty(n))
        np.testing.assert_allclose(work[:size], expected, rtol=0, atol=1e-9 * scale)
        work = r.copy()
        assert kernel._lu_solve(K.copy(), work, size)
        np.testing.assert_allclose(work[:size], expected, rtol=0, atol=1e-9 * scale)


def test_schur_solve_declines_an_indefinite_block_and_lu_still_solves_it(task, rng):
    """Guards the fallback between the two: with a multiplier so negative that H + diag(lambda)
    is indefinite (a bound about to leave the set), the Cholesky-based solve must refuse
    rather than return a wrong step, and LU must still solve the (non-singular) system."""
    problem = condense(task, MPCConfig())
    n, N = problem.H.shape[0], problem.horizon
    active = np.zeros(N, dtype=bool)
    active[[2, 7]] = True
    K, r, lam, U, index = kkt_system(problem, rng, active)
    lam[2] = -2 * np.linalg.eigvalsh(problem.H).max()
    K[4:6, 4:6] = problem.H[4:6, 4:6] + lam[2] * np.eye(2)
    work = r.copy()
    assert not kernel._schur_solve(problem.H, lam, U, index, 2, work, np.empty((n, n)),
                                   np.empty((N, n)), np.empty((N, N)), np.empty(n))
    assert kernel._lu_solve(K.copy(), work, n + 2)
    expected = np.linalg.solve(K, r)
    np.testing.assert_allclose(work[:n + 2], expected, rtol=0,
                               atol=1e-9 * np.abs(expected).max())
    # LU is the fallback for any non-singular system: one with a zero leading pivot (and a
    # random well-conditioned rest) needs its row exchanges.
    A = rng.normal(size=(12, 12)) + 12 * np.eye(12)
    A[[0, 5]] = A[[5, 0]]
    A[0, 0] = 0.0
    b = rng.normal(size=12)
    work = b.copy()
    assert kernel._lu_solve(A.copy(), work, 12)
    np.testing.assert_allclose(work, np.linalg.solve(A, b), rtol=0, atol=1e-9)


def test_prediction_is_built_when_read_and_is_the_eager_one(task, rng):
    """Guards the lazy Prediction: it must be a Prediction, equal the eager states (to the bit:
    the same calls), not change when the caller reuses its state array after act, and pickle
    as a plain Prediction (campaign workers send episodes back)."""
    controller = MPC()
    controller.reset(task)
    x = rng.normal(size=4) * 3
    x_at_call = x.copy()
    controller.act(0.0, x)
    x += 1.0  # the caller reuses its buffer
    prediction = controller.prediction
    assert isinstance(prediction, Prediction)
    eager = controller.problem.predict(x_at_call, prediction.controls.reshape(-1))
    np.testing.assert_array_equal(prediction.states, eager)
    assert prediction.states is prediction.states  # computed once
    copy = pickle.loads(pickle.dumps(prediction))
    assert type(copy) is Prediction
    np.testing.assert_array_equal(copy.states, eager)
    np.testing.assert_array_equal(copy.controls, prediction.controls)


def test_the_plants_one_step_path_is_its_rollout_path(task, rng):
    """Guards MujocoPlant.advance's one-step path (ctrl and the wind force written through
    views): a hold of one interval stepped one step at a time must give rollout's states for
    the same hold, to the bit (both run mj_step on the same inputs), and state() the last."""
    plant = MujocoPlant(MODELS_DIR / "point_mass.xml", dt=task.dt, timestep=0.001)
    u, kick = rng.normal(size=2), rng.normal(size=4)
    plant.reset(task.x_start)
    whole = plant.advance(u, kick, plant.steps_per_interval).copy()
    plant.reset(task.x_start)
    stepped = np.vstack([plant.advance(u, kick, 1) for _ in range(plant.steps_per_interval)])
    np.testing.assert_array_equal(stepped, whole)
    np.testing.assert_array_equal(plant.state(), whole[-1])
