"""The certified solve: the exact optimum of the condensed problem on a guessed active set.

Whatever supplies the guess (an interior-point point, or the previous MPC step's solution), the
result is accepted only if the KKT conditions certify it, which for this convex problem is
sufficient for optimality: the same optimum, to rounding, from any starting point.

The whole solve (every Newton step, active-set change and the certificate) is one compiled
call (numba): at this size (a KKT system of 2N + m <= 30 unknowns) the numpy version spent
~6 us of call overhead per Newton step around ~4.5 us of LAPACK, 4-5 steps when bounds are
active, plus ~20 us per solve; compiled, the same algorithm takes ~2 us per Newton step and
~2 us to call (measured along mpc-wind: ~6 us a solve at physics rate, 1.5 steps; ~11 us at
the control rate, 3.5 steps).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from controllers.mpc.condensed import CondensedProblem

# Relative stationarity residual at which a refined point is accepted as the exact optimum:
# double-precision Newton on a system with condition ~1e3 (H's) lands at ~1e-13.
KKT_RTOL = 1e-10

# Newton steps per solve, over all the active sets it visits. From an interior-point point it
# takes one or two, from the previous step's solution three to six (measured on mpc-wind: the
# wind kick moves q by a few percent); more means the guess is poor and the interior-point
# path is the cheaper way to the optimum.
NEWTON_STEPS = 12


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
    sufficient for this convex problem: stationarity to KKT_RTOL, lambda >= 0 and every
    inactive control strictly inside the bound. Where a guess fails, a bound with lambda < 0
    leaves the set and a violated one joins it (primal-dual active-set step).
    """
    U_out = np.empty(U.size)
    multipliers_out = np.empty(multipliers.size)
    if _solve(problem.H, problem.H_inverse, np.ascontiguousarray(q, dtype=np.float64),
              float(problem.a_max), np.ascontiguousarray(U, dtype=np.float64),
              np.ascontiguousarray(multipliers, dtype=np.float64), U_out, multipliers_out,
              KKT_RTOL, NEWTON_STEPS):
        return U_out, multipliers_out
    return None


def polish_from(problem: CondensedProblem, x0: np.ndarray, goal: np.ndarray, U: np.ndarray,
                multipliers: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
    """polish() at the step from state x0 (4,) towards goal (4,), its linear term computed in
    the same compiled call: (q (2N,), polish()'s result). For the warm path, whose inputs are
    the solver's own contiguous float64 arrays."""
    n = U.size
    q = np.empty(n)
    U_out = np.empty(n)
    multipliers_out = np.empty(multipliers.size)
    if _solve_from(problem.H, problem.H_inverse, problem.F_x, problem.F_g, x0, goal,
                   float(problem.a_max), U, multipliers, q, U_out, multipliers_out, KKT_RTOL,
                   NEWTON_STEPS):
        return q, (U_out, multipliers_out)
    return q, None


def polish_from_offset(problem: CondensedProblem, x0: np.ndarray, goal: np.ndarray,
                       disturbance: np.ndarray, steady: np.ndarray, U: np.ndarray,
                       multipliers: np.ndarray
                       ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
    """polish_from() for the offset-free MPC: q = F_x x0 + F_g goal + F_d d + F_s u_s in the
    same compiled call (d (2,) the estimated push, u_s (2,) the target's control)."""
    n = U.size
    q = np.empty(n)
    U_out = np.empty(n)
    multipliers_out = np.empty(multipliers.size)
    if _solve_from_offset(problem.H, problem.H_inverse, problem.F_x, problem.F_offset, x0, goal,
                          disturbance, steady, float(problem.a_max), U, multipliers, q, U_out,
                          multipliers_out, KKT_RTOL, NEWTON_STEPS):
        return q, (U_out, multipliers_out)
    return q, None


@njit(cache=True)
def _solve_from_offset(H, H_inverse, F_x, F_offset, x0, goal, d, u_s, a, U0, multipliers0, q,
                       U, multipliers, rtol, max_steps):
    for k in range(q.size):  # q = F_x x0 + [F_g, F_d, F_s] [goal; d; u_s]
        total = 0.0
        for j in range(x0.size):
            total += F_x[k, j] * x0[j]
        for j in range(goal.size):
            total += F_offset[k, j] * goal[j]
        for j in range(2):
            total += F_offset[k, goal.size + j] * d[j] + F_offset[k, goal.size + 2 + j] * u_s[j]
        q[k] = total
    return _solve(H, H_inverse, q, a, U0, multipliers0, U, multipliers, rtol, max_steps)


@njit(cache=True)
def _solve_from(H, H_inverse, F_x, F_g, x0, goal, a, U0, multipliers0, q, U, multipliers,
                rtol, max_steps):
    for k in range(q.size):  # q = F_x x0 + F_g goal
        total = 0.0
        for j in range(x0.size):
            total += F_x[k, j] * x0[j]
        for j in range(goal.size):
            total += F_g[k, j] * goal[j]
        q[k] = total
    return _solve(H, H_inverse, q, a, U0, multipliers0, U, multipliers, rtol, max_steps)


@njit(cache=True)
def _solve(H, H_inverse, q, a, U0, multipliers0, U, multipliers, rtol, max_steps):  # noqa: PLR0912
    """polish() in one compiled call: writes U (2N,) and multipliers (N,); True if certified.

    The iterate is z = [U; lam_active], lam the multiplier of (||u||^2 - a^2) / 2 (the conic
    one divided by ||u|| = a). The Newton matrix of an active set of m bounds is the KKT matrix
    [[H + diag(lambda on active entries), E'], [E, 0]], E's row j holding u_i' at bound i's
    entries; it is solved by its Schur complement (_schur_solve) or, where that does not
    apply, by LU with partial pivoting, as LAPACK's dgesv would.
    """
    n = H.shape[0]
    N = n // 2
    a2 = a * a
    lam = np.zeros(N)
    active = np.zeros(N, dtype=np.bool_)
    for k in range(n):
        U[k] = U0[k]
    for i in range(N):
        squared = U[2 * i] ** 2 + U[2 * i + 1] ** 2
        if multipliers0[i] > a - np.sqrt(squared):
            active[i] = True
            lam[i] = multipliers0[i] / a
    largest = 1.0
    for k in range(n):
        largest = max(largest, abs(q[k]))
    tolerance = (rtol * largest) ** 2
    index = np.empty(N, dtype=np.int64)
    size_max = n + N
    K = np.empty((size_max, size_max))
    r = np.empty(size_max)
    L = np.empty((n, n))
    W = np.empty((N, n))
    S = np.empty((N, N))
    y = np.empty(n)
    # The active set is corrected as Newton goes, not only once it has converged on a wrong
    # set: a bound joining at the end of a saturated segment (the usual change from one MPC
    # step to the next) then costs one or two steps instead of a second convergence.
    # A guess is judged only after a Newton step from it: at the point it was made from, a
    # bound that just left is still on the sphere and would count as violated.
    stepped = False
    for iteration in range(max_steps + 1):
        m = 0
        for i in range(N):
            if active[i]:
                index[m] = i
                m += 1
        # The KKT residual at the iterate (0 with no active bound, where the iterate is set
        # to the exact U = -H^-1 q).
        residual = 0.0
        if m == 0:
            for k in range(n):
                total = 0.0
                for j in range(n):
                    total += H_inverse[k, j] * q[j]
                U[k] = -total
        else:
            for k in range(n):
                total = q[k] + lam[k // 2] * U[k]  # lam is 0 off the active bounds
                for j in range(n):
                    total += H[k, j] * U[j]
                r[k] = total
                residual += total * total
            for j in range(m):
                i = index[j]
                value = (U[2 * i] ** 2 + U[2 * i + 1] ** 2 - a2) / 2
                r[n + j] = value
                residual += value * value
        converged = residual <= tolerance
        if converged or stepped:
            changed = False
            for i in range(N):
                if active[i]:
                    if lam[i] < 0:  # leaves the set
                        active[i] = False
                        lam[i] = 0.0
                        changed = True
                elif U[2 * i] ** 2 + U[2 * i + 1] ** 2 >= a2:  # joins, at lambda = 0
                    active[i] = True
                    changed = True
            if changed:
                stepped = False
                continue
            if converged:
                # Newton leaves active controls within ~1e-9 of the sphere, on either side:
                # put them on it, so the bound holds to rounding (far below the accuracy asked
                # of U).
                for i in range(N):
                    multipliers[i] = 0.0
                for j in range(m):
                    i = index[j]
                    scale = a / np.sqrt(U[2 * i] ** 2 + U[2 * i + 1] ** 2)
                    U[2 * i] *= scale
                    U[2 * i + 1] *= scale
                    multipliers[i] = lam[i] * a
                return True
        if iteration == max_steps:
            return False
        # One Newton step: the KKT matrix at the iterate, solved against the residual; by its
        # Schur complement while H + diag(lambda) is positive definite (always, but for a bound
        # about to leave with lambda < 0), else by LU.
        size = n + m
        if _schur_solve(H, lam, U, index, m, r, L, W, S, y):
            for k in range(n):
                U[k] -= r[k]
            for j in range(m):
                lam[index[j]] -= r[n + j]
            stepped = True
            continue
        for k in range(size):
            for j in range(size):
                K[k, j] = 0.0
        for k in range(n):
            for j in range(n):
                K[k, j] = H[k, j]
            K[k, k] += lam[k // 2]
        for j in range(m):
            i = index[j]
            for c in range(2):
                K[n + j, 2 * i + c] = U[2 * i + c]
                K[2 * i + c, n + j] = U[2 * i + c]
        if not _lu_solve(K, r, size):
            return False
        for k in range(n):
            U[k] -= r[k]
        for j in range(m):
            lam[index[j]] -= r[n + j]
        stepped = True
    return False


@njit(cache=True)
def _cholesky(A, shift, stride, L, n):
    """Lower Cholesky factor of A[:n, :n] + diag(shift[j // stride]) (no shift for stride 0)
    into L (which may be A itself: each entry is read before it is overwritten). False when
    the matrix is not positive definite."""
    for j in range(n):
        total = A[j, j] + (shift[j // stride] if stride else 0.0)
        for k in range(j):
            total -= L[j, k] * L[j, k]
        if total <= 0.0:
            return False
        diagonal = np.sqrt(total)
        L[j, j] = diagonal
        for i in range(j + 1, n):
            total = A[i, j]
            for k in range(j):
                total -= L[i, k] * L[j, k]
            L[i, j] = total / diagonal
    return True


@njit(cache=True)
def _schur_solve(H, lam, U, index, m, r, L, W, S, y):
    """Solve the Newton system [[M, E'], [E, 0]] d = r (M = H + diag(lambda), E's row j u_i'
    at bound i = index[j]'s entries) in place, d in r[:n + m], by the Schur complement:
    M = L L' (Cholesky), W = L^-1 E', y = L^-1 r_1; then (W W') d_lambda = W y - r_2 and
    d_U = L'^-1 (y - W' d_lambda). ~3x fewer operations than LU of the whole matrix, E' being
    two entries per column. False (r untouched) when M or W W' is not positive definite."""
    n = H.shape[0]
    if not _cholesky(H, lam, 2, L, n):
        return False
    for j in range(m):  # W[j] = L^-1 (u_i at entries 2i, 2i + 1), zero before entry 2i
        first = 2 * index[j]
        for k in range(first):
            W[j, k] = 0.0
        for k in range(first, n):
            total = U[k] if k < first + 2 else 0.0
            for p in range(first, k):
                total -= L[k, p] * W[j, p]
            W[j, k] = total / L[k, k]
    for k in range(n):
        total = r[k]
        for p in range(k):
            total -= L[k, p] * y[p]
        y[k] = total / L[k, k]
    for j in range(m):  # S = W W' (lower part), right-hand side W y - r_2 into r[n:]
        for i in range(j + 1):
            total = 0.0
            for k in range(n):
                total += W[j, k] * W[i, k]
            S[j, i] = total
        total = -r[n + j]
        for k in range(n):
            total += W[j, k] * y[k]
        r[n + j] = total
    if not _cholesky(S, lam, 0, S, m):  # in place (lower)
        return False
    for j in range(m):  # d_lambda: forward then back substitution with S's factor
        total = r[n + j]
        for k in range(j):
            total -= S[j, k] * r[n + k]
        r[n + j] = total / S[j, j]
    for j in range(m - 1, -1, -1):
        total = r[n + j]
        for k in range(j + 1, m):
            total -= S[k, j] * r[n + k]
        r[n + j] = total / S[j, j]
    for k in range(n):  # y - W' d_lambda
        total = y[k]
        for j in range(m):
            total -= W[j, k] * r[n + j]
        y[k] = total
    for k in range(n - 1, -1, -1):  # d_U = L'^-1 (y - W' d_lambda)
        total = y[k]
        for p in range(k + 1, n):
            total -= L[p, k] * r[p]
        r[k] = total / L[k, k]
    return True


@njit(cache=True)
def _lu_solve(K, r, size):
    """Solve K[:size, :size] x = r[:size] in place (x in r, K overwritten) by Gaussian
    elimination with partial pivoting; False if a pivot is exactly zero (singular)."""
    for k in range(size):
        pivot_row = k
        largest = abs(K[k, k])
        for i in range(k + 1, size):
            if abs(K[i, k]) > largest:
                largest = abs(K[i, k])
                pivot_row = i
        if largest == 0.0:
            return False
        if pivot_row != k:
            for j in range(k, size):
                K[k, j], K[pivot_row, j] = K[pivot_row, j], K[k, j]
            r[k], r[pivot_row] = r[pivot_row], r[k]
        pivot = K[k, k]
        for i in range(k + 1, size):
            factor = K[i, k] / pivot
            if factor != 0.0:
                for j in range(k + 1, size):
                    K[i, j] -= factor * K[k, j]
                r[i] -= factor * r[k]
    for k in range(size - 1, -1, -1):
        total = r[k]
        for j in range(k + 1, size):
            total -= K[k, j] * r[j]
        r[k] = total / K[k, k]
    return True
