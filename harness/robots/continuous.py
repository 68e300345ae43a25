"""A robot's planning model from its continuous dynamics alone: `continuous_model(f,
jacobians, disturbance_matrix)` is the NonlinearModel the harness needs (the held control
integrated by classical RK4, its Jacobians by the chain rule through the four stages, exact
for the discrete map), so a robot of another package writes f and df/d(x, u), not an
integrator.

The model is x' = f(x, u) + G w: the wind's channels w (the robot's disturbances, a world
wrench on its body) enter linearly through G, as MuJoCo's xfrc_applied does for a body whose
velocity states are its joints'. Every function must broadcast over leading dimensions: x
(..., n), u (..., m), as numpy does for `x[..., 2:]` and `u @ T.T`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from harness.robots.base import NonlinearModel


def continuous_model(f: Callable[[np.ndarray, np.ndarray, Any], np.ndarray],
                     jacobians: Callable[[np.ndarray, np.ndarray, Any],
                                         tuple[np.ndarray, np.ndarray]],
                     disturbance_matrix: Callable[[Any], np.ndarray]) -> NonlinearModel:
    """The NonlinearModel of x' = f(x, u, task) + G(task) w, RK4 over each hold.

    Args:
      f: f(x (..., n), u (..., m), task) -> dx/dt (..., n), without the wind.
      jacobians: jacobians(x, u, task) -> (df/dx (..., n, n), df/du (..., n, m)).
      disturbance_matrix: disturbance_matrix(task) -> G (n, k), k the robot's disturbance
        channels.
    """

    def rate(x, u, task, w):
        out = f(x, u, task)
        if w is not None:
            out = out + np.asarray(w) @ disturbance_matrix(task).T
        return out

    def step(x, u, dt, task, *, substeps=1, disturbance=None):
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        h = dt / substeps
        for _ in range(substeps):
            k1 = rate(x, u, task, disturbance)
            k2 = rate(x + h / 2 * k1, u, task, disturbance)
            k3 = rate(x + h / 2 * k2, u, task, disturbance)
            k4 = rate(x + h * k3, u, task, disturbance)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    def step_jacobians(x, u, dt, task):
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        n, m = x.shape[-1], u.shape[-1]
        eye = np.eye(n)
        k, Kx, Ku = [], [], []
        stage_x, stage_dx, stage_du = x, eye, np.zeros((n, m))
        # Each stage's state is x + weight * (the previous stage's rate): its derivative
        # carries the previous stage's, and B enters every stage directly.
        for weight in (dt / 2, dt / 2, dt, None):
            A, B = jacobians(stage_x, u, task)
            k.append(f(stage_x, u, task))
            Kx.append(A @ stage_dx)
            Ku.append(A @ stage_du + B)
            if weight is not None:
                stage_x = x + weight * k[-1]
                stage_dx = eye + weight * Kx[-1]
                stage_du = weight * Ku[-1]
        after = x + dt / 6 * (k[0] + 2 * k[1] + 2 * k[2] + k[3])
        A_d = eye + dt / 6 * (Kx[0] + 2 * Kx[1] + 2 * Kx[2] + Kx[3])
        B_d = dt / 6 * (Ku[0] + 2 * Ku[1] + 2 * Ku[2] + Ku[3])
        return after, A_d, B_d

    def continuous_jacobians(x, u, task):
        return jacobians(np.asarray(x, dtype=float), np.asarray(u, dtype=float), task)

    return NonlinearModel(step=step, step_jacobians=step_jacobians,
                          jacobians=continuous_jacobians)
