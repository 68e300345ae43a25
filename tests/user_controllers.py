"""Controllers loaded by import path in the CLI tests, as a user's would be."""

import numpy as np


class Brake:
    """Decelerate toward rest: u = -v, clipped to the norm bound."""

    def reset(self, task):
        self.a_max = task.a_max

    def act(self, t, x):
        u = -x[2:]
        norm = np.linalg.norm(u)
        return u if norm <= self.a_max else u * (self.a_max / norm)


def make_brake():
    return Brake()


def make_nothing():
    return object()


class Greedy:
    """Pushes at 1.25 a_max toward the goal: breaks the norm bound on purpose."""

    def reset(self, task):
        self.a_max, self.goal = task.a_max, task.x_goal

    def act(self, t, x):
        direction = self.goal[:2] - x[:2]
        return 1.25 * self.a_max * direction / max(np.linalg.norm(direction), 1e-9)


def make_greedy():
    return Greedy()


class Flaky(Brake):
    """Reports a failed solve on every third step (as a user's optimiser might)."""

    def reset(self, task):
        super().reset(task)
        self.calls = 0
        self.last_solve = None

    def act(self, t, x):
        from controllers.base import SolveInfo, SolveStatus

        self.calls += 1
        status = SolveStatus.FAILED if self.calls % 3 == 0 else SolveStatus.SOLVED
        self.last_solve = SolveInfo(status=status, solve_time=1e-4, detail="flaky")
        return super().act(t, x)


def make_flaky():
    return Flaky()


class Shrinking(Brake):
    """Predicts a horizon that shortens by one state each step (e.g. a time-to-go planner)."""

    def reset(self, task):
        super().reset(task)
        self.prediction = None
        self.steps_left = task.K + 1

    def act(self, t, x):
        from controllers.base import Prediction

        u = super().act(t, x)
        n = max(self.steps_left, 1)
        self.steps_left -= 1
        self.prediction = Prediction(states=np.tile(x, (n + 1, 1)), controls=np.tile(u, (n, 1)))
        return u


def make_shrinking():
    return Shrinking()


class Raising(Brake):
    """Raises from act after half a second (a user's bug)."""

    def act(self, t, x):
        if t >= 0.5:
            raise ValueError("matrix not positive definite")
        return super().act(t, x)


def make_raising():
    return Raising()


class RaisingReset(Brake):
    def reset(self, task):
        raise KeyError("gains")


def make_raising_reset():
    return RaisingReset()


def make_failing_factory():
    raise RuntimeError("no licence for the solver")


class BadSolve(Brake):
    """Exposes a last_solve that is not a SolveInfo."""

    last_solve = "solved in 3 ms"


def make_bad_solve():
    return BadSolve()


class Complex(Brake):
    def act(self, t, x):
        return np.array([1 + 1j, 0])


def make_complex():
    return Complex()


class Column(Brake):
    """Returns the control as a (2, 1) column."""

    def act(self, t, x):
        return super().act(t, x).reshape(2, 1)


def make_column():
    return Column()


class Overshoot:
    """Pushes at 1.005 a_max toward the goal: 0.5 % over the bound, at every step."""

    def reset(self, task):
        self.a_max, self.goal = task.a_max, task.x_goal

    def act(self, t, x):
        direction = self.goal[:2] - x[:2]
        return 1.005 * self.a_max * direction / max(np.linalg.norm(direction), 1e-9)


def make_overshoot():
    return Overshoot()


class Unlucky(Brake):
    """Raises at t = 2 s when the wind has pushed it above y = 2.5 m: on lqr-wind (analytic),
    seeds 0, 4, 6 and 9 of 0-11 (measured), so a campaign has error rows among good ones."""

    def act(self, t, x):
        if abs(t - 2.0) < 1e-9 and x[1] > 2.5:
            raise RuntimeError(f"unlucky gust at y = {x[1]:.2f} m")
        return super().act(t, x)


def make_unlucky():
    return Unlucky()


class Fatal(Brake):
    """Kills its own process at t = 2 s above y = 2.8 m (lqr-wind, analytic: seeds 4 and 9 of
    0-11), as a segfaulting user extension would: the campaign must survive its worker."""

    def act(self, t, x):
        if abs(t - 2.0) < 1e-9 and x[1] > 2.8:
            import os

            os._exit(70)
        if abs(t - 2.0) < 1e-9:
            import time

            time.sleep(0.1)  # the other seeds are still running when seed 4 kills its worker
        return super().act(t, x)


def make_fatal():
    return Fatal()


class WeakPD:
    """A deliberately weak controller for `validate`: a saturated PD regulator to the goal
    with soft gains (no plan, no model), u = proj(-0.15 (p - g) - 0.5 v). It keeps the norm
    bound and never fails a solve, but it is slow to arrive and gives way to the wind (median
    final error 4.45 m on mpc-wind, analytic, 60 seeds, against the MPC's 0.98 m)."""

    def reset(self, task):
        self.a_max, self.goal = task.a_max, task.x_goal

    def act(self, t, x):
        u = -0.15 * (x[:2] - self.goal[:2]) - 0.5 * (x[2:] - self.goal[2:])
        norm = np.linalg.norm(u)
        return u if norm <= self.a_max else u * (self.a_max / norm)


def make_weak_pd():
    return WeakPD()


class OnceOver(Brake):
    """Brakes, but at t = 1 s pushes at 1.01 a_max for one control step: the bound must be
    seen broken on exactly that step's physics steps."""

    def act(self, t, x):
        if abs(t - 1.0) < 1e-9:
            return np.array([1.01 * self.a_max, 0.0])
        return super().act(t, x)


def make_once_over():
    return OnceOver()


class Aging:
    """Coasts less with every call it has ever made, reset or not: a controller with state
    across episodes, which only a fresh instance per episode runs the same way twice."""

    def __init__(self):
        self.calls = 0

    def reset(self, task):
        pass

    def act(self, t, x):
        self.calls += 1
        return np.array([0.01 * self.calls, 0.0])


def make_aging():
    return Aging()


class BlowUp(Brake):
    """Commands 1e200 at t = 0.3 s: MuJoCo zeroes the control and warns (BADCTRL)."""

    def act(self, t, x):
        if abs(t - 0.3) < 1e-9:
            return np.array([1e200, 0.0])
        return super().act(t, x)


def make_blow_up():
    return BlowUp()


class Jittery(Brake):
    """Adds noise from a generator seeded by the OS, not by the episode: no two runs of a seed
    agree."""

    def __init__(self):
        self.rng = np.random.default_rng()

    def act(self, t, x):
        return super().act(t, x) + self.rng.normal(0.0, 1e-3, 2)


def make_jittery():
    return Jittery()
