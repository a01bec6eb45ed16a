"""dipmpc: model-predictive balance control of humanoids through the reconfigurable double inverted pendulum."""

from .errors import ConfigurationError, DipmpcError, RobotDescriptionError, UnknownRobotError
from .humanoid import PLANES, Humanoid, load_robot
from .mapping import PendulumState, PlanarState
from .limits import PlanarLimits, planar_limits
from .pendulum import PendulumParameters, ReconfigurablePendulum
from .robot_config import LegConfig, RobotConfig, available_robots

__version__ = "0.1.0"

__all__ = [
    "ConfigurationError",
    "DipmpcError",
    "Humanoid",
    "LegConfig",
    "PLANES",
    "PendulumParameters",
    "PendulumState",
    "PlanarLimits",
    "PlanarState",
    "RobotConfig",
    "ReconfigurablePendulum",
    "RobotDescriptionError",
    "UnknownRobotError",
    "available_robots",
    "load_robot",
    "planar_limits",
]
