"""Cross-entropy importance sampling in the failure's subspace (Uribe, Papaioannou, Marzouk and
Straub 2021, "Cross-entropy-based importance sampling with failure-informed dimension
reduction for rare event simulation", SIAM/ASA JUQ 9(2)): `estimate`'s default method.

The margin of a wind episode moves along few directions of z: the open loop's final position
is a 2-D linear map of 102 normals, a controller's final state mostly a few combinations of
them. The gradients of g at the lowest points of a first, plain Monte Carlo level span that
subspace V (k columns, the eigenvectors of sum grad grad^T / |grad|^2 holding ENERGY of it).
In V the sampling density is adapted by cross entropy (Rubinstein 1999): a Gaussian N(mu,
Sigma) refitted to the weighted points below the RHO quantile of g until that quantile is 0;
outside V, z keeps its own standard-normal law, so the importance weight is the k-dimensional
ratio phi(v) / h(v) alone, whatever the dimension of z. The last density then spends the rest
of the budget, and P is the mean of weight x failed, unbiased whatever V is (a poor V costs
variance, never bias).

The density is a mixture of three parts on the subspace. A tenth of the points is drawn from
the nominal law (defensive mixture, Hesterberg 1995: every weight <= 10). Three tenths are
drawn from N(0, s I), s the elite's weighted mean of ||v||^2 / k (held >= 1): every direction
of the subspace, widened to the failure's distance. Where the failure region surrounds the
nominal point (the open loop's final position beyond R: a ring), a single Gaussian refitted
level after level can slide to one side of it and miss the other: measured on the exact ring
at R = 25 m and 3 000 episodes, 2 of 40 seeds estimated 0.42 and 0.57 of the truth with
intervals of +-20 %. The rest is the cross-entropy Gaussian, its covariance's eigenvalues held
>= 1 (a density narrower than the nominal law along V is the usual way cross entropy
under-covers a half-space). Measured on the exact ring (benchmarks/estimate_coverage.py, 100
repetitions a cell): the 95 % interval covered 91-98 % at budgets of 1 360 to 10 000 and R =
20, 25, 30 m, reaching the failure domain in every repetition.

With model gradients (`gradient="model"`: one pass of the closed loop's adjoint on the
planning model, harness.search.gradient, no episode) the subspace costs nothing of the budget:
MODEL_GRADIENTS of them, at the lowest first-level points, span it over every active normal.
On MuJoCo they are the twin's: a subspace a little off MuJoCo's costs variance, never bias,
since the weights are exact whatever V is. A point whose pass gives no gradient (a weakly
active MPC bound) is left out; with none left, finite differences take over as above.

When the gradients do not share a subspace (k reaches the number of gradients: the failure
needs every direction, as the outside of a sphere does) importance sampling in V would be a
poor bet: the caller falls back to subset sampling with the rest of the budget.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from harness.search.falsify import STEP, search_basis
from harness.search.points import Evaluator

RHO = 0.1  # the quantile of g that sets each adaptation's threshold
GRADIENTS = 5  # gradients of g (at the lowest first-level points) that span the subspace
# Of the budget at most spent on them: a subspace of d directions is told from none only by
# more than d gradients, and a final state's margin moves along <= 4 (at 1 500 episodes and
# 102 a gradient, this allows 4).
GRADIENT_SHARE = 0.3
ENERGY = 0.999  # of the gradients' outer products the subspace holds
# Model gradients cost no episode (an adjoint pass is ~10 ms of a worker's time): enough of
# them to see a subspace of up to 15 directions. The seed's MPC beyond 10 m needs 6-7: from 8
# gradients its subspace had 3-5 directions and 2 of 4 seeds' intervals (3 000 episodes) missed
# the 400 000-episode Monte Carlo value low; from 16, 6-7 directions and all 4 covered it.
MODEL_GRADIENTS = 16
DEFENSIVE = 0.1  # share of points drawn from the nominal law (bounds a weight by 1 / it)
RADIAL = 0.3  # share drawn from N(0, scale I) on the subspace: every direction of it
BATCH = 1000  # final-stage episodes per batch handed to the executor


class Sampled(NamedTuple):
    """What cross entropy measured.

    probability, cov: the estimate and its coefficient of variation; when not `reached`, an
      estimate of P(g <= the last threshold) >= P(failure), to be stated as a bound.
    thresholds: each level's threshold of g; dimension: the subspace's.
    first_level: the first (plain Monte Carlo) level already held RHO failures, and the
      budget was spent as plain Monte Carlo: the caller states it (probability None).
    """

    probability: float | None
    cov: float | None
    thresholds: tuple[float, ...]
    dimension: int
    reached: bool
    first_level: bool = False


class NoSubspace(Exception):
    """No subspace to sample in; the message says why (the gradients span as many directions
    as there are gradients, none moves g, or the budget holds no gradient)."""


def subspace_estimate(evaluator: Evaluator, margins, seed: int, level_size: int, *,
                      gradient: str = "fd") -> Sampled:
    """P(failure) by cross-entropy importance sampling in the failure's subspace, levels of
    level_size episodes; `margins` is evaluator.margins or a counting wrapper of it; the
    subspace from model passes (gradient="model") or finite differences ("fd").

    Raises:
      NoSubspace: see the module doc (the caller falls back).
    """
    rng = np.random.default_rng(seed)
    failing = evaluator.failure.fails  # g < 0, or g <= 0 for <= and >= (works on arrays)
    n = level_size
    Y = rng.standard_normal((n, evaluator.space.size))
    G = margins(Y)
    if np.mean(failing(G)) >= RHO:
        while evaluator.left > 0:
            margins(rng.standard_normal((min(BATCH, evaluator.left), evaluator.space.size)))
        return Sampled(None, None, (0.0,), 0, reached=True, first_level=True)
    V = (_model_subspace(evaluator, Y, G) if gradient == "model" else None)
    if V is None:
        V = _subspace(evaluator, margins, Y, G)
    density = Density(np.zeros(V.shape[1]), np.eye(V.shape[1]))
    v, weights, thresholds = Y @ V, np.ones(n), []
    while True:
        threshold = max(0.0, float(np.quantile(G, RHO)))
        thresholds.append(threshold)
        elite = failing(G) if threshold == 0.0 else G <= threshold
        if not elite.any():  # g sits on a strict failure's boundary and never crosses it
            return Sampled(*_mean(weights * (G <= 0.0)), tuple(thresholds), V.shape[1], False)
        density = density.refit(v, weights, elite)
        # Adapting goes on while a level fits in the budget: a final stage on a density that
        # has not reached the failure domain would only bound P.
        if threshold == 0.0 or evaluator.episodes + n > evaluator.budget:
            break
        v, Y = density.draw(rng, n, V)
        G = margins(Y)
        weights = density.weights(v)
    # P(g <= 0) <= P(g <= threshold), estimated from the last level (drawn from the density
    # before its refit): the bound stated when the failure domain is not reached.
    bound = _mean(weights * (failing(G) if threshold == 0.0 else G <= threshold))
    if threshold > 0.0:
        return Sampled(*bound, tuple(thresholds), V.shape[1], reached=False)
    terms = []
    while evaluator.left > 0:
        v, Y = density.draw(rng, min(BATCH, evaluator.left), V)
        terms.append(density.weights(v) * failing(margins(Y)))
    p, cov = _mean(np.concatenate(terms)) if terms else (0.0, None)
    if p == 0.0:
        # No final stage (the last level took the budget) or no failure in it: the last
        # level, drawn from the density before its refit, is itself an importance sample of
        # P(failure) (its threshold is 0), else nothing was seen to fail and P is bounded.
        return Sampled(*bound, tuple(thresholds), V.shape[1], reached=bound[0] > 0.0)
    return Sampled(p, cov, tuple(thresholds), V.shape[1], reached=True)


def _mean(terms: np.ndarray) -> tuple[float, float | None]:
    p = float(terms.mean())
    if p == 0.0:
        return 0.0, None
    return p, float(terms.std(ddof=1) / math.sqrt(len(terms)) / p)


def _subspace(evaluator: Evaluator, margins, Y: np.ndarray, G: np.ndarray) -> np.ndarray:
    """(n_active, k) orthonormal columns: the span of g's gradients at the GRADIENTS lowest
    points of the first level (finite differences along falsify's search directions, gusts
    in per-interval blocks), k the fewest eigenvectors holding ENERGY."""
    basis = search_basis(evaluator)
    m = basis.shape[1]
    # A gradient costs m episodes: the point itself is a first-level episode already.
    count = min(GRADIENTS, max(1, int(GRADIENT_SHARE * evaluator.budget) // m))
    if evaluator.left < count * m:
        raise NoSubspace(f"the budget left ({evaluator.left}) holds no gradient of g ({m} "
                         f"episodes)")
    directions = []
    steps = STEP * basis.T.toarray()  # (m, n_active): one step along each search direction
    for i in np.argsort(G)[:count]:
        gradient = (margins(Y[i] + steps) - G[i]) / STEP
        size = float(np.linalg.norm(gradient))
        if size > 0.0 and math.isfinite(size):
            directions.append(gradient / size)
    if not directions:
        raise NoSubspace(f"no gradient of g moved it (at the {count} lowest points of the "
                         f"first level)")
    D = np.array(directions)  # (gradients, m)
    values, vectors = np.linalg.eigh(D.T @ D)
    values, vectors = values[::-1], vectors[:, ::-1]
    k = int(np.searchsorted(np.cumsum(values) / values.sum(), ENERGY) + 1)
    if k >= count and count > 1:
        raise NoSubspace(f"the margin's gradients at {count} points span {k} directions: no "
                         f"low-dimensional failure subspace")
    return np.asarray(basis @ vectors[:, :k])


def _model_subspace(evaluator: Evaluator, Y: np.ndarray, G: np.ndarray) -> np.ndarray | None:
    """(n_active, k) orthonormal columns spanned by model gradients of g at the
    MODEL_GRADIENTS lowest first-level points (no episode), k the fewest singular directions
    holding ENERGY; None when no pass gave a gradient (the caller takes differences).

    Raises:
      NoSubspace: the gradients span as many directions as there are of them.
    """
    found = evaluator.gradients(Y[np.argsort(G)[:MODEL_GRADIENTS]])
    directions = []
    for passed in found:
        if passed.gradient is None:
            continue
        size = float(np.linalg.norm(passed.gradient))
        if size > 0.0 and math.isfinite(size):
            directions.append(passed.gradient / size)
    if not directions:
        return None
    # The right singular vectors of D are the eigenvectors of D^T D, without forming the
    # (n_active, n_active) matrix (gusts make n_active thousands).
    _, values, vectors = np.linalg.svd(np.array(directions), full_matrices=False)
    energy = values**2
    k = int(np.searchsorted(np.cumsum(energy) / energy.sum(), ENERGY) + 1)
    if k >= len(directions) and len(directions) > 1:
        raise NoSubspace(f"the margin's model gradients at {len(directions)} points span {k} "
                         f"directions: no low-dimensional failure subspace")
    return vectors[:k].T


class Density:
    """h(v) = DEFENSIVE phi(v) + RADIAL N(v; 0, scale I) + (1 - DEFENSIVE - RADIAL)
    N(v; mean, cov) on the subspace (see the module doc for the parts)."""

    def __init__(self, mean: np.ndarray, cov: np.ndarray, scale: float = 1.0):
        self.mean, self.cov, self.scale = mean, cov, scale
        self.root = np.linalg.cholesky(cov)
        self.precision = np.linalg.inv(cov)
        self.log_det = 2.0 * float(np.log(np.diag(self.root)).sum())

    @property
    def shares(self) -> tuple[float, float, float]:
        """(nominal, radial, fitted) mixture weights."""
        return DEFENSIVE, RADIAL, 1.0 - DEFENSIVE - RADIAL

    def refit(self, v: np.ndarray, weights: np.ndarray, elite: np.ndarray) -> Density:
        """The cross-entropy update: the weighted mean and covariance of the elite points,
        the covariance's eigenvalues held >= 1, and the radial part's scale the elite's
        weighted mean of ||v||^2 / k, held >= 1 (see the module doc)."""
        w = weights[elite]
        mean = (w[:, None] * v[elite]).sum(axis=0) / w.sum()
        d = v[elite] - mean
        cov = (w[:, None] * d).T @ d / w.sum()
        values, vectors = np.linalg.eigh(cov)
        scale = float((w * (v[elite] ** 2).sum(axis=1)).sum() / w.sum() / v.shape[1])
        return Density(mean, (vectors * np.maximum(values, 1.0)) @ vectors.T, max(scale, 1.0))

    def draw(self, rng: np.random.Generator, n: int, V: np.ndarray):
        """(v (n, k), y (n, n_active)): y's part in V drawn from h, the rest nominal."""
        y = rng.standard_normal((n, V.shape[0]))
        nominal = y @ V
        k = V.shape[1]
        fitted = self.mean + rng.standard_normal((n, k)) @ self.root.T
        radial = math.sqrt(self.scale) * rng.standard_normal((n, k))
        part = rng.choice(3, size=n, p=self.shares)[:, None]
        v = np.where(part == 0, nominal, np.where(part == 1, radial, fitted))
        return v, y + (v - nominal) @ V.T

    def weights(self, v: np.ndarray) -> np.ndarray:
        """phi(v) / h(v), each part's density over phi's in logs (a ratio, not a difference
        of tiny densities)."""
        k = v.shape[1]
        squares = (v * v).sum(axis=1)
        d = v - self.mean
        fitted = (0.5 * squares - 0.5 * np.einsum("ij,jk,ik->i", d, self.precision, d)
                  - 0.5 * self.log_det)
        radial = 0.5 * squares * (1.0 - 1.0 / self.scale) - 0.5 * k * math.log(self.scale)
        nominal, share_radial, share_fitted = self.shares
        return 1.0 / (nominal + share_radial * np.exp(np.minimum(radial, 700.0))
                      + share_fitted * np.exp(np.minimum(fitted, 700.0)))
