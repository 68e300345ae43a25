"""Seeded disturbance models, owned by the harness and shared by every plant.

A wind draws from its own numpy Generator, so one seed is one weather on every plant and for
every controller: that is what makes a twin run or a paired comparison paired.
"""

from __future__ import annotations

import numpy as np


class GaussianWind:
    """The seed's eq. (10): w_k ~ N(0, Sigma), one velocity kick per control interval.

    Args:
      covariance: (4, 4) PSD (singular is fine: the seed's Sigma has zero position rows).
      seed: the only source of randomness; the same seed gives the same draws.
    """

    def __init__(self, covariance: np.ndarray, seed: int):
        covariance = np.asarray(covariance, dtype=float)
        eigenvalues, eigenvectors = np.linalg.eigh(covariance)
        # L @ L.T == covariance without Cholesky, which rejects the seed's singular Sigma.
        self._root = eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None))
        self.covariance = covariance
        self.seed = int(seed)

    def draws(self, n_intervals: int) -> np.ndarray:
        """w_0 .. w_{n-1}: (n_intervals, 4), the same array for the same seed and n."""
        rng = np.random.default_rng(self.seed)
        return rng.standard_normal((n_intervals, self._root.shape[1])) @ self._root.T
