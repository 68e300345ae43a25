"""The seed's point mass: a 1 kg body on slide joints x, y, its control a 2-D acceleration in
a norm ball, planned on the exact ZOH of the double integrator (controllers.model).

Its figures are today's (models/point_mass.xml, harness/plants/mujoco.py reads the joints and
actuators named here); the kicks are the seed's eq. (10) on the state, of which MuJoCo can push
only the velocity rows (as a force over the interval)."""

from __future__ import annotations

import numpy as np

from controllers.model import double_integrator
from harness.robots.base import Channel, Drawing, LinearModel, NormBall, Robot


def _goal_error(x: np.ndarray, goal: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=float) - np.asarray(goal, dtype=float)


POINT_MASS = Robot(
    name="point-mass",
    description="the seed's 1 kg point mass in the plane, a 2-D acceleration in a norm ball",
    model="point_mass.xml",
    states=(Channel("px", "m"), Channel("py", "m"), Channel("vx", "m/s"),
            Channel("vy", "m/s")),
    controls=(Channel("ux", "m/s^2"), Channel("uy", "m/s^2")),
    joints=("x", "y"),
    actuators=("ax", "ay"),
    body="robot",
    control_set=NormBall("a_max"),
    disturbances=(Channel("px", "m"), Channel("py", "m"), Channel("vx", "m/s"),
                  Channel("vy", "m/s")),
    controllers=("open-loop", "tvlqr", "mpc", "mpc-offset-free"),
    planning_model=LinearModel(double_integrator),
    goal_error=_goal_error,
    drawing=Drawing(outline=((-0.1, -0.1), (0.1, -0.1), (0.1, 0.1), (-0.1, 0.1))),
    arrives_radius=0.5,  # m: the seed report's "close to the goal", a campaign's success radius
)
