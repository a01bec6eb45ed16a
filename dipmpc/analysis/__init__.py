"""The paper's analysis of a motion: reconfiguration indicators (:mod:`.indicators`), its figures
(:mod:`.figures`, imported on demand because it loads matplotlib) and its published values (:mod:`.paper`)."""

from .indicators import (
    COORDINATES,
    MotionIndicators,
    PendulumMotion,
    RodMotion,
    configuration_indicators,
    motion_indicators,
    pearson_rho,
    pendulum_from_points,
    pendulum_from_states,
)

__all__ = [
    "COORDINATES",
    "MotionIndicators",
    "PendulumMotion",
    "RodMotion",
    "configuration_indicators",
    "motion_indicators",
    "pearson_rho",
    "pendulum_from_points",
    "pendulum_from_states",
]
