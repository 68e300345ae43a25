"""Offset-free MPC's model, estimator and target (Muske and Badgwell 2002; Pannocchia and
Rawlings 2003; Maeder, Borrelli and Morari 2009).

The disturbance-augmented model, in continuous time with the state z = [x; d]:

    x' = A x + B u + B_d d + w,   d' = w_d,   y = C x + C_d d + v

with B_d = B (the push is an acceleration, like the control), C = I (the harness measures the
whole state) and C_d = 0. w is white acceleration noise on the velocities of density
kick_std^2 / dt (the seed's kicks: variance kick_std^2 per interval), w_d makes d a random walk
of variance disturbance_std^2 per interval, v the measurement noise of each call.

Discretised by Van Loan over whatever time elapsed between two controller calls (dt at the
control rate, less with replan_every): A(tau), B(tau) are the exact ZOH of the augmented system
and Q(tau) the covariance the white noises add over tau; the steady-state Kalman filter of that
model (gain from the discrete algebraic Riccati equation) runs at every call. Its estimate of
x replaces the measurement the MPC starts from, and its d enters the prediction.

Target: the steady state and control that hold the goal against d. For the double integrator
(A - I) x_s + B (u_s + d) = 0 gives v_s = 0 and u_s = -d, with the position free (the goal's):
x_s = goal, u_s = -d. When ||d|| > a_max no control can cancel it: u_s = -d a_max / ||d||, the
most the bound allows, and the step is counted as saturated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from controllers.model import CONTROL_DIM, STATE_DIM, double_integrator, zoh
from controllers.mpc.config import MPCConfig
from controllers.task import Task

# The harness calls at one period (a few with delays that shift nothing here): a handful of
# filters is all an episode builds; a caller with irregular times still gets correct ones.
_PERIODS_KEPT = 16
_PERIOD_ATOL = 1e-12  # s
# Measurement stds below this count as it: the Riccati equation needs a positive definite
# measurement covariance. 1e-6 (m, m/s) is far below the state noise the filter expects over
# the shortest call period (one 1 ms physics step: kick_std sqrt(1e-3 / dt) = 0.03 m/s and
# 1.8e-5 m), so with an exact measurement the estimate of x is the measurement to ~1e-6.
MEASUREMENT_FLOOR = 1e-6


def check_detectable(A: np.ndarray, B_d: np.ndarray, C: np.ndarray, C_d: np.ndarray) -> None:
    """Refuse a disturbance model whose disturbance cannot be told apart from the state.

    Offset-free tracking needs the augmented system detectable: (C, A) detectable and
    rank [[A - I, B_d], [C, C_d]] = n_x + n_d (Pannocchia and Rawlings 2003, Lemma 1).

    Raises:
      ValueError: one line naming the condition that fails.
    """
    n_x, n_d = A.shape[0], B_d.shape[1]
    matrix = np.block([[A - np.eye(n_x), B_d], [C, C_d]])
    rank = np.linalg.matrix_rank(matrix)
    if rank < n_x + n_d:
        raise ValueError(f"the disturbance model is not detectable: rank [[A - I, B_d], [C, "
                         f"C_d]] = {rank} < n_x + n_d = {n_x + n_d}, so some disturbance looks "
                         f"like a state (an output disturbance on a double integrator's "
                         f"position does); use an input disturbance, B_d = B")
    for eigenvalue in np.linalg.eigvals(A):
        if abs(eigenvalue) >= 1 - 1e-12 and np.linalg.matrix_rank(
                np.vstack([A - eigenvalue * np.eye(n_x), C])) < n_x:
            raise ValueError(f"(C, A) is not detectable: the mode at eigenvalue "
                             f"{eigenvalue:.6g} is not seen by C")


@dataclass(frozen=True, eq=False)
class PeriodFilter:
    """The model and steady-state gain over one call period tau.

    Attributes:
      A: (6, 6), B: (6, 2) the augmented ZOH model over tau; Q: (6, 6) its noise covariance.
      P: (6, 6) the steady-state prior covariance (the DARE's solution); L: (6, 4) the gain:
        z+ = z- + L (y - C_z z-), z- = A z + B u.
      M: (6, 6) (I - L C_z) A, N: (6, 2) (I - L C_z) B: the same update as z+ = M z + N u + L y,
        three products per call.
    """

    tau: float
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    P: np.ndarray
    L: np.ndarray
    M: np.ndarray
    N: np.ndarray


def augmented_continuous(B_d: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(A_z (6, 6), B_z (6, 2)) of z = [x; d] in continuous time, B_d (4, 2) default B."""
    A, B = double_integrator()
    B_d = B if B_d is None else B_d
    A_z = np.zeros((STATE_DIM + CONTROL_DIM,) * 2)
    A_z[:STATE_DIM, :STATE_DIM] = A
    A_z[:STATE_DIM, STATE_DIM:] = B_d
    B_z = np.vstack([B, np.zeros((CONTROL_DIM, CONTROL_DIM))])
    return A_z, B_z


def noise_density(config: MPCConfig, dt: float) -> np.ndarray:
    """(6, 6) spectral density of [w; w_d]: kick_std^2 / dt on the velocities, disturbance_std^2
    / dt on d, so that over dt they add those variances."""
    return np.diag([0.0, 0.0, config.kick_std**2, config.kick_std**2,
                    config.disturbance_std**2, config.disturbance_std**2]) / dt


def discretise(A_c: np.ndarray, B_c: np.ndarray, density: np.ndarray,
               tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, Q) over tau: the exact ZOH, and Q = int_0^tau e^{A s} W e^{A' s} ds by Van Loan's
    exp([[-A, W], [0, A']] tau) = [[., M12], [0, M22]], Q = M22' M12."""
    A, B = zoh(A_c, B_c, tau)
    n = A_c.shape[0]
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = -A_c
    block[:n, n:] = density
    block[n:, n:] = A_c.T
    M = scipy.linalg.expm(block * tau)
    Q = M[n:, n:].T @ M[:n, n:]
    return A, B, (Q + Q.T) / 2


def steady_gain(A: np.ndarray, C: np.ndarray, Q: np.ndarray,
                R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P, L): the prior covariance solving P = A (P - P C'(C P C' + R)^-1 C P) A' + Q (the
    filter's DARE, the control one's dual) and the measurement-update gain P C'(C P C' + R)^-1."""
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    P = (P + P.T) / 2
    L = np.linalg.solve(C @ P @ C.T + R, C @ P).T
    return P, L


def target(goal: np.ndarray, d: np.ndarray, a_max: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """(x_s (4,), u_s (2,), saturated): the steady state and control that hold the goal
    against the push d (module docstring); saturated when ||d|| > a_max and u_s is the most
    the bound allows against it."""
    norm = float(np.hypot(d[0], d[1]))
    if norm <= a_max:
        return goal, -d, False
    return goal, -d * (a_max / norm), True


class DisturbanceEstimator:
    """The steady-state Kalman filter of the augmented model, run at every controller call.

    The first call takes the measurement as the state and d = 0. Each later call predicts over
    the time elapsed since the previous one with the control held meanwhile, then corrects
    with the new measurement by the steady-state gain of that period (computed once per
    period: the harness calls at a fixed period, dt or dt / calls per interval).

    Args:
      task: its dt scales the noise densities; config: the noise stds.
      B_d: (4, 2) how d enters the state in continuous time (default B, an acceleration);
      C_d: (4, 2) how it enters the measurement (default 0). Refused when not detectable.
    """

    def __init__(self, task: Task, config: MPCConfig, *, B_d: np.ndarray | None = None,
                 C_d: np.ndarray | None = None):
        self.A_c, self.B_c = augmented_continuous(B_d)
        C_d = np.zeros((STATE_DIM, CONTROL_DIM)) if C_d is None else np.asarray(C_d, float)
        self.C = np.hstack([np.eye(STATE_DIM), C_d])
        A_dt, _ = zoh(self.A_c, self.B_c, task.dt)
        check_detectable(A_dt[:STATE_DIM, :STATE_DIM], A_dt[:STATE_DIM, STATE_DIM:],
                         np.eye(STATE_DIM), C_d)
        self.density = noise_density(config, task.dt)
        stds = config.measurement_std or (0.0,) * STATE_DIM
        self.R = np.diag(np.maximum(stds, MEASUREMENT_FLOOR) ** 2)
        self._filters: dict[float, PeriodFilter] = {}
        self._last: PeriodFilter | None = None
        self.reset()

    def reset(self) -> None:
        self.z: np.ndarray | None = None
        self.time: float | None = None

    def period_filter(self, tau: float) -> PeriodFilter:
        """The filter of period tau, reused for periods equal to 1e-12 s: call times are sums
        of physics steps (0.1 * 3 = 0.30000000000000004), equal periods only to rounding.
        Built once per period (~1 ms: two matrix exponentials and the DARE)."""
        last = self._last
        if last is not None and abs(tau - last.tau) <= _PERIOD_ATOL:
            return last
        key = round(tau, 12)
        found = self._filters.get(key)
        if found is None:
            A, B, Q = discretise(self.A_c, self.B_c, self.density, key)
            P, L = steady_gain(A, self.C, Q, self.R)
            update = np.eye(len(A)) - L @ self.C
            found = PeriodFilter(tau=key, A=A, B=B, Q=Q, P=P, L=L, M=update @ A, N=update @ B)
            if len(self._filters) < _PERIODS_KEPT:
                self._filters[key] = found
        self._last = found
        return found

    def update(self, t: float, y: np.ndarray, u_held: np.ndarray | None) -> np.ndarray:
        """The estimate z = [x; d] (6,) at time t from the measurement y (4,), the control
        held since the previous call being u_held (2,)."""
        y = np.asarray(y, dtype=float)
        if self.z is None or self.time is None or t <= self.time or u_held is None:
            self.z = np.concatenate([y, np.zeros(CONTROL_DIM)])
        else:
            f = self.period_filter(t - self.time)
            self.z = f.M @ self.z + f.N @ u_held + f.L @ y
        self.time = t
        return self.z
