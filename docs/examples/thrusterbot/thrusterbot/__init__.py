"""thrusterbot: a robot of its own package, run by the harness without a line of it changed.

A 2 kg puck in the plane pushed by four one-way thrusters (east, west, north, south, each
0 to 1 N). The harness finds it through the entry point its package declares:

    [project.entry-points."harness.robots"]
    thrusterbot = "thrusterbot:ROBOT"

and then runs its scenarios (thrusterbot-nominal, thrusterbot-wind) through run, compare,
campaign, validate and check-model like its own.
"""

from pathlib import Path

import numpy as np

from harness.robots import Box, Channel, Drawing, Robot, RobotTask, continuous_model
from harness.scenarios import Scenario, SimConfig

MASS = 2.0  # kg, the geom's mass in thrusterbot.xml
F_MAX = 1.0  # N, each thruster's ctrlrange
# Body force [F_x, F_y] of the four thrusts [east, west, north, south].
THRUST = np.array([[1.0, -1.0, 0.0, 0.0],
                   [0.0, 0.0, 1.0, -1.0]])
MODEL = str(Path(__file__).with_name("thrusterbot.xml"))


# The planning model, x = [x, y, vx, vy]: dx/dt = [v, THRUST u / m] + G w, w the wind's world
# force [F_x, F_y]. Every function broadcasts over leading dimensions.
def f(x, u, task):
    return np.concatenate([x[..., 2:], u @ THRUST.T / MASS], axis=-1)


def jacobians(x, u, task):
    shape = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    A = np.zeros(shape + (4, 4))
    A[..., 0, 2] = A[..., 1, 3] = 1.0
    B = np.zeros(shape + (4, 4))
    B[..., 2:, :] = THRUST / MASS
    return A, B


def disturbance_matrix(task):
    return np.vstack([np.zeros((2, 2)), np.eye(2) / MASS])


class PD:
    """Position PD, the force split onto the thrusters that push that way, clipped to F_MAX."""

    def __init__(self, kp=2.0, kd=3.0):
        self.kp, self.kd = kp, kd

    def reset(self, task):
        self.goal = np.asarray(task.x_goal)

    def act(self, t, x):
        error = self.goal - x
        force = self.kp * error[:2] + self.kd * error[2:]
        u = np.array([force[0], -force[0], force[1], -force[1]])
        return np.clip(u, 0.0, F_MAX)


def make_pd():
    return PD()


def _build_controller(name, scenario, plan):
    return make_pd  # its one built-in controller, "pd"


def _scenario(name, description, wind):
    return Scenario(name=name, description=description, robot="thrusterbot",
                    task=RobotTask(x_start=[-1.0, 0.5, 0.0, 0.0], x_goal=[0.0, 0.0, 0.0, 0.0],
                                   dt=0.1, duration=10.0, wind_covariance=wind),
                    controller="pd", sim=SimConfig(model=MODEL))


ROBOT = Robot(
    name="thrusterbot",
    description="2 kg puck, four one-way 1 N thrusters (docs/examples/thrusterbot)",
    model=MODEL,
    states=(Channel("x", "m"), Channel("y", "m"), Channel("vx", "m/s"), Channel("vy", "m/s")),
    controls=tuple(Channel(name, "N") for name in ("east", "west", "north", "south")),
    joints=("x", "y"),
    actuators=("east", "west", "north", "south"),
    body="puck",
    control_set=Box(0.0, F_MAX),
    disturbances=(Channel("Fx", "N"), Channel("Fy", "N")),
    controllers=("pd",),
    default_controller="pd",  # what `validate` runs when no --controller is named
    build_controller=_build_controller,
    planning_model=continuous_model(f, jacobians, disturbance_matrix),
    goal_error=lambda x, goal: np.asarray(x, dtype=float) - goal,
    drawing=Drawing(outline=((-0.1, -0.1), (0.1, -0.1), (0.1, 0.1), (-0.1, 0.1)),
                    thruster_positions=((-0.1, 0.0), (0.1, 0.0), (0.0, -0.1), (0.0, 0.1)),
                    thruster_directions=((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))),
    wrench_columns=(0, 1),  # MuJoCo's xfrc_applied F_x, F_y on the puck
    scenarios={
        "thrusterbot-nominal": lambda: _scenario(
            "thrusterbot-nominal", "thrusterbot: PD from (-1, 0.5) to the origin, no wind", 0.0),
        "thrusterbot-wind": lambda: _scenario(
            "thrusterbot-wind", "thrusterbot: the PD in kicks of 0.2 N per 0.1 s", 0.04),
    },
)
