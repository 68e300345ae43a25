"""The MPC as a problem in the controls alone: U -> 1/2 U'HU + q'U, ||u_t|| <= a_max.

Condensing eliminates the states through the prediction X = Phi x_0 + Gamma U; the Hessian H
does not depend on the state or the goal, so it is built (and inverted) once per task and only
the linear term q = F_x x_0 + F_g g changes per step. The offset-free MPC predicts with a push
d (X = Phi x_0 + Gamma U + Gamma_d d) and weighs the controls about the steady control u_s:
both only add to the linear term, q += F_d d + F_s u_s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from controllers.mpc.config import MPCConfig
from controllers.task import Task


def terminal_weight(task: Task, config: MPCConfig) -> np.ndarray:
    """(4, 4) P of the terminal cost."""
    if config.terminal == "seed":
        return task.Q_terminal
    # Discounted tail sum_{t>=N} mu^t (...) = mu^N x_N' P_mu x_N, P_mu the Riccati solution of
    # (sqrt(mu) A, sqrt(mu) B, Q, R); mu = 1 is the plain DARE.
    A, B = task.discrete_model()
    root = np.sqrt(config.discount)
    P = scipy.linalg.solve_discrete_are(root * A, root * B, task.Q, task.R)
    return config.discount ** config.horizon * (P + P.T) / 2


@dataclass(frozen=True, eq=False)
class CondensedProblem:
    """The MPC as a problem in the controls alone, U = [u_0; ..; u_{N-1}] (2N,).

    Predicted states X = [x_1; ..; x_N] = Phi x_0 + Gamma U, and the cost is
    1/2 U' H U + (F_x x_0 + F_g g)' U + const, subject to ||u_t|| <= a_max. Offset-free: the
    prediction adds Gamma_d d and the control cost is about u_s, sum (u_t - u_s)' R (u_t - u_s),
    which adds (F_d d + F_s u_s)' U to the cost.

    Attributes:
      H: (2N, 2N) Hessian, positive definite (R is); H_inverse its inverse.
      F_x: (2N, 4), F_g: (2N, 4) the linear term's dependence on x_0 and on the goal.
      Phi: (4N, 4), Gamma: (4N, 2N) the prediction.
      a_max: the norm bound.
      Gamma_d: (4N, 2) the prediction's dependence on a constant push d.
      F_d: (2N, 2), F_s: (2N, 2) the linear term's dependence on d and on u_s.
      F_offset: (2N, 8) [F_g, F_d, F_s], so that q = F_x x_0 + F_offset [g; d; u_s] is the
        compiled solve's q = F_x x_0 + F_g g with a longer goal.
    """

    H: np.ndarray
    H_inverse: np.ndarray
    F_x: np.ndarray
    F_g: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    a_max: float
    Gamma_d: np.ndarray
    F_d: np.ndarray
    F_s: np.ndarray
    F_offset: np.ndarray

    @property
    def horizon(self) -> int:
        return self.H.shape[0] // 2

    def linear_term(self, x0: np.ndarray, goal: np.ndarray,
                    offset: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """q (2N,) from x_0 (4,) towards goal (4,); offset = (d (2,), u_s (2,)) or None."""
        q = self.F_x @ x0 + self.F_g @ goal
        if offset is not None:
            q = q + self.F_d @ offset[0] + self.F_s @ offset[1]
        return q

    def predict(self, x0: np.ndarray, U: np.ndarray,
                disturbance: np.ndarray | None = None) -> np.ndarray:
        """(N + 1, 4) states x_0 .. x_N under the controls U (2N,) and a constant push d (2,)."""
        X = self.Phi @ x0 + self.Gamma @ U
        if disturbance is not None:
            X = X + self.Gamma_d @ disturbance
        return np.vstack([x0, X.reshape(-1, 4)])


def condense(task: Task, config: MPCConfig) -> CondensedProblem:
    A, B = task.discrete_model()
    N, mu = config.horizon, config.discount
    Phi = np.zeros((4 * N, 4))
    Gamma = np.zeros((4 * N, 2 * N))
    powers = [np.eye(4)]
    for _ in range(N):
        powers.append(A @ powers[-1])
    for t in range(N):  # row block t is x_{t+1} = A^{t+1} x_0 + sum_{j<=t} A^{t-j} B u_j
        Phi[4 * t:4 * t + 4] = powers[t + 1]
        for j in range(t + 1):
            Gamma[4 * t:4 * t + 4, 2 * j:2 * j + 2] = powers[t - j] @ B
    state_weights = [mu**t * task.Q for t in range(1, N)] + [terminal_weight(task, config)]
    W = scipy.linalg.block_diag(*state_weights)
    R_bar = scipy.linalg.block_diag(*[mu**t * task.R for t in range(N)])
    H = 2 * (Gamma.T @ W @ Gamma + R_bar)
    goals = np.tile(np.eye(4), (N, 1))  # (4N, 4): stacks g N times
    H = (H + H.T) / 2
    repeat = np.tile(np.eye(2), (N, 1))  # (2N, 2): the same control (or push) at every step
    Gamma_d = Gamma @ repeat  # a push acts like a control held over the whole horizon
    F_g = -2 * Gamma.T @ W @ goals
    F_d = 2 * Gamma.T @ W @ Gamma_d
    F_s = -2 * R_bar @ repeat
    return CondensedProblem(H=H, H_inverse=np.linalg.inv(H), F_x=2 * Gamma.T @ W @ Phi,
                            F_g=F_g, Phi=Phi, Gamma=Gamma, a_max=task.a_max, Gamma_d=Gamma_d,
                            F_d=F_d, F_s=F_s,
                            F_offset=np.ascontiguousarray(np.hstack([F_g, F_d, F_s])))
