"""Controllers for the planar free-flyer. Knows nothing of MuJoCo, Rerun or the CLI."""

from controllers.base import Controller, Prediction, SolveInfo, SolveStatus
from controllers.model import double_integrator, zoh
from controllers.mpc import MPC, MPCConfig
from controllers.task import Task
from controllers.trajectory import OpenLoop, Plan, TrajectoryError, plan_trajectory

__all__ = [
    "MPC", "Controller", "MPCConfig", "OpenLoop", "Plan", "Prediction", "SolveInfo",
    "SolveStatus", "Task", "TrajectoryError", "double_integrator", "plan_trajectory", "zoh",
]
