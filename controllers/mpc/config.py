"""The MPC's options (MPCConfig) and the names they accept: the floor of the package, below
every module that reads them (condensed, solvers, controller), so nothing imports upward."""

from __future__ import annotations

from dataclasses import dataclass

TERMINALS = ("seed", "dare")
BACKENDS = ("clarabel", "cvxpy")
DISCOUNT_FLOOR = 1e-12

@dataclass(frozen=True)
class MPCConfig:
    """Options of the MPC.

    Attributes:
      horizon: N, prediction steps of dt (the seed's 10).
      discount: mu in (0, 1]. Default 1: the seed gives no value, over a 1 s horizon there is
        nothing worth discounting, and with mu = 1 the stage cost is the trajectory program's,
        so terminal="dare" makes the MPC the constrained infinite-horizon LQR.
      terminal: "seed" (task.Q_terminal, the seed's 5 I) or "dare" (Riccati cost-to-go).
      backend: "clarabel" (the fast path: the conic program built once, only its data updated
        per step) or "cvxpy" (the reference: CVXPY with Parameters, DPP).
      warm_start: start each step's certified solve from the previous step's solution (the
        result is the same optimum; off, every step runs the interior-point solver). The
        reference backend ignores it.
    """

    horizon: int = 10
    discount: float = 1.0
    terminal: str = "seed"
    backend: str = "clarabel"
    warm_start: bool = True

    def __post_init__(self):
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) \
                or self.horizon < 1:
            raise ValueError(f"mpc.horizon must be an integer >= 1, got {self.horizon!r}")
        if not (isinstance(self.discount, (int, float)) and 0 < self.discount <= 1):
            raise ValueError(f"mpc.discount must be a number in (0, 1], got {self.discount!r}")
        # The last stage weighs discount^(N-1) against the first's 1: below ~1e-12 of it, the
        # condensed Hessian is singular in double precision (its condition is ~1/that).
        if self.discount ** (self.horizon - 1) < DISCOUNT_FLOOR:
            least = DISCOUNT_FLOOR ** (1 / max(self.horizon - 1, 1))
            raise ValueError(f"mpc.discount={self.discount!r} with mpc.horizon={self.horizon} "
                             f"weighs the last stage {self.discount ** (self.horizon - 1):.3g} "
                             f"of the first, below double precision's reach; use "
                             f"mpc.discount >= {least:.3g} or a shorter horizon")
        if self.terminal not in TERMINALS:
            raise ValueError(f"mpc.terminal must be one of {', '.join(TERMINALS)}, "
                             f"got {self.terminal!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"mpc.backend must be one of {', '.join(BACKENDS)}, "
                             f"got {self.backend!r}")
        if not isinstance(self.warm_start, bool):
            raise ValueError(f"mpc.warm_start must be true or false, got {self.warm_start!r}")
