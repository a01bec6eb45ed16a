"""dipmpc: model-predictive balance control of humanoids through the reconfigurable double inverted pendulum."""

from .planning import single_threaded_openmp

single_threaded_openmp()  # before anything runs an OpenMP region (see dipmpc.planning)

from .analysis import MotionIndicators, configuration_indicators, motion_indicators, pearson_rho
from .controller import BalanceController, Command, ControllerStatus
from .errors import ConfigurationError, DipmpcError, RobotDescriptionError, UnknownRobotError
from .humanoid import PLANES, Humanoid, load_robot
from .wholebody import FeedForward, IKResult, IKStatus, IKWeights, WholeBodyIK
from .mapping import PendulumState, PlanarState
from .limits import PlanarLimits, planar_limits
from .mpc import BalanceMPC, MPCWeights, Plan, PlanarMPC, PlanarPlan, PlanStatus
from .pendulum import PendulumParameters, ReconfigurablePendulum
from .robot_config import LegConfig, RobotConfig, available_robots

__version__ = "0.2.0"

__all__ = [
    "BalanceController",
    "BalanceMPC",
    "Command",
    "ControllerStatus",
    "MPCWeights",
    "Plan",
    "PlanarMPC",
    "PlanarPlan",
    "PlanStatus",
    "ConfigurationError",
    "DipmpcError",
    "FeedForward",
    "Humanoid",
    "IKResult",
    "IKStatus",
    "IKWeights",
    "LegConfig",
    "MotionIndicators",
    "PLANES",
    "PendulumParameters",
    "PendulumState",
    "PlanarLimits",
    "PlanarState",
    "RobotConfig",
    "ReconfigurablePendulum",
    "RobotDescriptionError",
    "UnknownRobotError",
    "WholeBodyIK",
    "available_robots",
    "configuration_indicators",
    "load_robot",
    "motion_indicators",
    "pearson_rho",
    "planar_limits",
]
