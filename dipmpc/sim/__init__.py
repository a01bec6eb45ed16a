"""MuJoCo simulation of the humanoids: the model built from the robot description, and a stepping loop."""

from .model import ModelOptions, MujocoHumanoid, build_mujoco_model
from .simulation import FootContact, Simulation

__all__ = ["FootContact", "ModelOptions", "MujocoHumanoid", "Simulation", "build_mujoco_model"]
