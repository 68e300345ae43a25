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
