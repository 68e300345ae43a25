"""The certified solve: the exact optimum of the condensed problem on a guessed active set.

Whatever supplies the guess (an interior-point point, or the previous MPC step's solution), the
result is accepted only if the KKT conditions certify it, which for this convex problem is
sufficient for optimality: the same optimum, to rounding, from any starting point.
"""

from __future__ import annotations

import weakref

import numpy as np
from scipy.linalg.lapack import dgesv as _lapack_gesv  # np.linalg.solve's checks cost 3x more

from controllers.mpc.condensed import CondensedProblem

# Relative stationarity residual at which a refined point is accepted as the exact optimum:
# double-precision Newton on a system with condition ~1e3 (H's) lands at ~1e-13.
_KKT_RTOL = 1e-10

# Newton steps per solve, over all the active sets it visits. From an interior-point point it
# takes one or two, from the previous step's solution three to six (measured on mpc-wind: the
# wind kick moves q by a few percent); more means the guess is poor and the interior-point
# path is the cheaper way to the optimum.
_NEWTON_STEPS = 12

_PAIR = np.array([0, 1])

# Active sets recur from step to step (a saturated segment shifts along the horizon), so each
# one's Newton system is laid out once; a horizon of N has 2^N sets, hence the bound.
_CACHED_SETS = 512


def polish(problem: CondensedProblem, q: np.ndarray, U: np.ndarray,
           multipliers: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The exact optimum from a nearby point, or None if it cannot be certified.

    Args:
      problem: the condensed problem.
      q: (2N,) its linear term at this step.
      U: (2N,) the starting controls; multipliers: (N,) >= 0, of the norm bounds.

    Returns:
      (U (2N,), multipliers (N,)) certified optimal, new arrays; or None.

    An interior-point method stops at a tolerance; its controls are then off by up to ~1e-4
    where a bound is nearly degenerate. A bound is taken as active where its multiplier exceeds
    its slack a - ||u_t|| (near the central path one is orders of magnitude above the other,
    but for a nearly degenerate bound; at a previous exact optimum one of them is zero). On
    that active set the optimum solves the KKT equations
        H U + q + sum_i lambda_i E_i' u_i = 0,   (||u_i||^2 - a^2) / 2 = 0   (i active)
    which Newton's method solves to rounding in a few steps from a nearby point (with no
    active bound it is U = -H^-1 q). The result is certified optimal by the KKT conditions,
    sufficient for this convex problem: stationarity to _KKT_RTOL, lambda >= 0 and every
    inactive control strictly inside the bound. Where a guess fails, a bound with lambda < 0
    leaves the set and a violated one joins it (primal-dual active-set step).

    Not re-entrant for one problem (the Newton systems are reused buffers): one controller
    solves one step at a time.
    """
    N, a = problem.horizon, problem.a_max
    a2 = a * a
    squared = _pair_norms(U)
    active = multipliers > a - np.sqrt(squared)
    # lambda below is the multiplier of (||u||^2 - a^2) / 2, the conic one divided by ||u|| = a.
    system = _system(problem, active)
    system.load(U, multipliers / a)
    tolerance = (_KKT_RTOL * max(np.maximum.reduce(np.abs(q)), 1.0)) ** 2
    # The active set is corrected as Newton goes, not only once it has converged on a wrong
    # set: a bound joining at the end of a saturated segment (the usual change from one MPC
    # step to the next) then costs one or two steps instead of a second convergence.
    # A guess is judged only after a Newton step from it: at the point it was made from, a
    # bound that just left is still on the sphere and would count as violated.
    stepped = False
    for iteration in range(_NEWTON_STEPS + 1):
        converged = system.residual(q) <= tolerance
        if converged or stepped:
            squared = _pair_norms(system.U)
            violated = squared >= a2
            violated[system.active] = False
            negative = system.lam < 0
            if np.count_nonzero(violated) or np.count_nonzero(negative):
                lam = np.zeros(N)
                lam[system.active] = system.lam
                active = system.mask.copy()
                active[system.active[negative]] = False
                active |= violated
                U = system.U
                system = _system(problem, active)
                system.load(U, lam)  # joining bounds start at lambda = 0, as they are
                stepped = False
                continue
            if converged:
                return system.certified(squared)
        if iteration == _NEWTON_STEPS or not system.step():
            return None
        stepped = True
    return None


def _pair_norms(U: np.ndarray) -> np.ndarray:
    """(N,) ||u_t||^2 of U (2N,)."""
    squares = U * U
    return squares[0::2] + squares[1::2]


_SYSTEMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _system(problem: CondensedProblem, active: np.ndarray) -> _NewtonSystem:
    """The Newton system of the active set `active` ((N,) bool), laid out once per set."""
    systems = _SYSTEMS.get(problem)
    if systems is None:
        systems = _SYSTEMS[problem] = {}
    key = active.tobytes()
    system = systems.get(key)
    if system is None:
        if len(systems) >= _CACHED_SETS:
            systems.clear()
        system = systems[key] = _NewtonSystem(problem, active.copy())
    return system


class _NewtonSystem:
    """The KKT equations of one active set, with the m active bounds as equalities, and the
    buffers Newton's method works in.

    The Newton matrix is the KKT matrix [[H + diag(lambda on active entries), E'], [E, 0]],
    E's row i holding u_i' at bound i's entries: 2N + m unknowns. One LAPACK LU (dgesv) per
    step; at 2N + m <= 30 it costs ~5 us, about what the dozen numpy calls that assemble it
    cost, so a Schur complement on H's known inverse (a 3m-sized solve, but more arrays to
    assemble per step) does not pay. Per step, the entries that change (H's diagonal plus
    lambda, and u_i in the border row and column) are written by one np.put.

    Attributes:
      active: (m,) indices of the active bounds.
      U: (2N,), lam: (m,) the last iterate (views into the buffers, overwritten by the next
        solve).
    """

    def __init__(self, problem: CondensedProblem, mask: np.ndarray):
        H, self.a_max = problem.H, problem.a_max
        self.H_inverse = problem.H_inverse
        active = np.flatnonzero(mask)
        n, m = H.shape[0], active.size
        size = n + m
        self.n, self.m, self.mask, self.active = n, m, mask, active
        entries = (2 * active[:, None] + _PAIR).ravel()  # U's entries on active bounds
        rows = np.arange(n, size).repeat(2)
        self.entries = entries
        self.kkt = np.zeros((size, size))
        self.kkt[:n, :n] = H
        self.top_left = self.kkt[:n, :n]
        # np.put repeats its values cyclically: [u, diag] fills the border row, the diagonal
        # and, wrapping round, the border column.
        self.positions = np.concatenate((entries * size + rows, entries * (size + 1),
                                         rows * size + entries))
        self.values = np.empty(4 * m)
        self.on_bound, self.diagonal_now = self.values[:2 * m], self.values[2 * m:]
        self.squares = np.empty(2 * m)
        self.pair_sum = np.kron(np.eye(m), np.full((2, 1), 0.5))  # (2m, m): halved pair sums
        self.diagonal = H.diagonal()[entries].copy()
        self.repeat = rows  # z[rows] is lambda, each entry twice
        self.z = np.empty(size)  # the iterate [U; lambda], stepped in place
        self.U, self.lam = self.z[:n], self.z[n:]
        self.residual_ = np.empty(size)
        self.stationarity, self.feasibility = self.residual_[:n], self.residual_[n:]

    def load(self, U: np.ndarray, lam: np.ndarray) -> None:
        """Start from U (2N,) and lam (N,), of which the active entries are used."""
        self.z[:self.n] = U
        lam.take(self.active, out=self.lam)

    def residual(self, q: np.ndarray) -> float:
        """Squared norm of the KKT residual at the iterate (0 with no active bound, where the
        iterate is set to the exact U = -H^-1 q), the Newton matrix assembled there."""
        if self.m == 0:
            np.dot(self.H_inverse, q, out=self.U)
            np.negative(self.U, out=self.U)
            return 0.0
        z = self.z
        # A dozen small numpy calls per step, and one LAPACK call: written for few calls.
        z.take(self.entries, out=self.on_bound)
        np.add(self.diagonal, z.take(self.repeat), out=self.diagonal_now)
        np.put(self.kkt, self.positions, self.values)
        # (H + diag(lambda)) U: the stationarity's lambda_i u_i terms come with it.
        np.dot(self.top_left, self.U, out=self.stationarity)
        self.stationarity += q
        np.multiply(self.on_bound, self.on_bound, out=self.squares)
        np.dot(self.squares, self.pair_sum, out=self.feasibility)
        self.feasibility -= self.a_max * self.a_max / 2
        # The 2-norm test implies the max-norm one the certificate states.
        return self.residual_ @ self.residual_

    def step(self) -> bool:
        """One Newton step from the iterate `residual` assembled at; False if singular."""
        if self.m == 0:
            return True
        _, _, step, info = _lapack_gesv(self.kkt, self.residual_)
        if info:
            return False
        self.z -= step
        return True

    def certified(self, squared: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(U (2N,), multipliers (N,)) as new arrays, active controls put on the sphere."""
        U = self.U.copy()
        N = squared.size
        multipliers = np.zeros(N)
        if self.m:
            # Newton leaves active controls within ~1e-9 of the sphere, on either side: put
            # them on it, so the bound holds to rounding (far below the accuracy asked of U).
            U.reshape(N, 2)[self.active] *= (self.a_max / np.sqrt(squared[self.active]))[:, None]
            multipliers[self.active] = self.lam * self.a_max
        return U, multipliers
