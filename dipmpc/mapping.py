"""The map between a humanoid's two sub-CoMs and the state of its reconfigurable pendulum (``docs/model.md``).

In each plane the pendulum's masses are placed exactly on the robot's lower and upper sub-CoMs:

- rod 1 points from the ankle point ``a`` to the lower CoM ``c1``: ``θ1 = atan2(c1 - a)``, ``d1 = |c1 - a|``;
- rod 1 keeps its length ``l1``, so its top is ``h = a + l1 (sin θ1, cos θ1)``;
- rod 2 points from ``h`` to the upper CoM ``c2``: ``θ2 = atan2(c2 - h)``, ``d2 = |c2 - h|``.

The pendulum's total CoM is therefore the robot's, and the map inverts exactly. What it cannot represent is the
robot's hip point not lying at ``h`` (bent knees put the lower CoM off the ankle-hip line): that offset is the
``residual``. Rates come from the sub-CoM Jacobians, differentiating the same formulas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class PlanarState:
    """The pendulum state in one plane, with the data needed to map it back to the robot.

    Horizontal coordinates are along the plane's axis (x for sagittal, y for frontal), vertical along z, both in
    the world frame (m). Angles in rad, rates in rad/s and m/s.
    """

    theta1_rad: float
    theta2_rad: float
    d1_m: float
    d2_m: float
    dtheta1_rad_s: float
    dtheta2_rad_s: float
    dd1_m_s: float
    dd2_m_s: float
    l1_m: float
    l2_m: float
    ankle_horizontal_m: float
    ankle_vertical_m: float
    residual_horizontal_m: float
    residual_vertical_m: float

    @property
    def k1(self) -> float:
        """Normalised position of the lower mass, ``d1 / l1`` (paper eq. 5, as a fraction)."""
        return self.d1_m / self.l1_m

    @property
    def k2(self) -> float:
        """Normalised position of the upper mass, ``d2 / l2``."""
        return self.d2_m / self.l2_m

    @property
    def hip_angle_rad(self) -> float:
        """Relative angle of rod 2 to rod 1, ``θ2 - θ1``."""
        return self.theta2_rad - self.theta1_rad

    @property
    def residual_m(self) -> float:
        """Distance from the robot's hip point to the top of the pendulum's rod 1."""
        return math.hypot(self.residual_horizontal_m, self.residual_vertical_m)

    @property
    def q(self) -> np.ndarray:
        """Generalised coordinates ``(θ1, θ2, d1, d2)``."""
        return np.array([self.theta1_rad, self.theta2_rad, self.d1_m, self.d2_m])

    @property
    def dq(self) -> np.ndarray:
        """Generalised velocities ``(θ1', θ2', d1', d2')``."""
        return np.array([self.dtheta1_rad_s, self.dtheta2_rad_s, self.dd1_m_s, self.dd2_m_s])

    def sub_coms(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Inverse map: the lower and upper CoM positions ``(horizontal, vertical)`` this state places."""
        return planar_sub_coms(
            self.theta1_rad, self.theta2_rad, self.d1_m, self.d2_m, self.l1_m,
            self.ankle_horizontal_m, self.ankle_vertical_m,
        )  # fmt: skip

    def with_coordinates(self, q, dq=(0.0, 0.0, 0.0, 0.0)) -> "PlanarState":
        """The same plane (rod lengths, ankle, residual) at other coordinates ``q`` and rates ``dq``."""
        return PlanarState(
            float(q[0]), float(q[1]), float(q[2]), float(q[3]),
            float(dq[0]), float(dq[1]), float(dq[2]), float(dq[3]),
            self.l1_m, self.l2_m, self.ankle_horizontal_m, self.ankle_vertical_m,
            self.residual_horizontal_m, self.residual_vertical_m,
        )  # fmt: skip

    def as_dict(self) -> dict[str, float]:
        """Plain numbers for JSON output."""
        return {
            "theta1_rad": self.theta1_rad,
            "theta2_rad": self.theta2_rad,
            "d1_m": self.d1_m,
            "d2_m": self.d2_m,
            "dtheta1_rad_s": self.dtheta1_rad_s,
            "dtheta2_rad_s": self.dtheta2_rad_s,
            "dd1_m_s": self.dd1_m_s,
            "dd2_m_s": self.dd2_m_s,
            "k1": self.k1,
            "k2": self.k2,
            "hip_angle_rad": self.hip_angle_rad,
            "residual_m": self.residual_m,
        }


@dataclass(frozen=True, slots=True)
class PendulumState:
    """The pendulum state of a humanoid in both planes, and the Pinocchio CoMs it was computed from (m)."""

    sagittal: PlanarState
    frontal: PlanarState
    com_m: np.ndarray
    lower_com_m: np.ndarray
    upper_com_m: np.ndarray
    m1_kg: float
    m2_kg: float

    @property
    def com_error_m(self) -> float:
        """Distance between the pendulum's total CoM and Pinocchio's (should be at rounding level)."""
        (l_x, l_z), (u_x, u_z) = self.sagittal.sub_coms()
        (l_y, l_zf), (u_y, u_zf) = self.frontal.sub_coms()
        total = self.m1_kg + self.m2_kg
        pendulum = np.array([
            (self.m1_kg * l_x + self.m2_kg * u_x) / total,
            (self.m1_kg * l_y + self.m2_kg * u_y) / total,
            (self.m1_kg * 0.5 * (l_z + l_zf) + self.m2_kg * 0.5 * (u_z + u_zf)) / total,
        ])  # fmt: skip
        return float(np.linalg.norm(pendulum - self.com_m))

    def plane(self, name: str) -> PlanarState:
        if name == "sagittal":
            return self.sagittal
        if name == "frontal":
            return self.frontal
        raise ValueError(f"unknown plane {name!r}: use 'sagittal' or 'frontal'")


def planar_state(
    ankle, ankle_rate, lower_com, lower_com_rate, upper_com, upper_com_rate, hip_point, l1_m, l2_m
) -> PlanarState:
    """Map planar points ``(horizontal, vertical)`` and their rates onto the pendulum (see the module docstring)."""
    a_h, a_v = ankle
    va_h, va_v = ankle_rate
    r1_h, r1_v = lower_com[0] - a_h, lower_com[1] - a_v
    w1_h, w1_v = lower_com_rate[0] - va_h, lower_com_rate[1] - va_v
    d1 = math.hypot(r1_h, r1_v)
    theta1 = math.atan2(r1_h, r1_v)
    dtheta1 = (r1_v * w1_h - r1_h * w1_v) / (d1 * d1)
    dd1 = (r1_h * w1_h + r1_v * w1_v) / d1
    sin1, cos1 = r1_h / d1, r1_v / d1
    top_h, top_v = a_h + l1_m * sin1, a_v + l1_m * cos1
    vtop_h, vtop_v = va_h + l1_m * cos1 * dtheta1, va_v - l1_m * sin1 * dtheta1
    r2_h, r2_v = upper_com[0] - top_h, upper_com[1] - top_v
    w2_h, w2_v = upper_com_rate[0] - vtop_h, upper_com_rate[1] - vtop_v
    d2 = math.hypot(r2_h, r2_v)
    theta2 = math.atan2(r2_h, r2_v)
    dtheta2 = (r2_v * w2_h - r2_h * w2_v) / (d2 * d2)
    dd2 = (r2_h * w2_h + r2_v * w2_v) / d2
    return PlanarState(
        theta1, theta2, d1, d2, dtheta1, dtheta2, dd1, dd2, l1_m, l2_m, a_h, a_v,
        hip_point[0] - top_h, hip_point[1] - top_v,
    )  # fmt: skip


def planar_sub_coms(theta1, theta2, d1, d2, l1, ankle_h, ankle_v):
    """Lower and upper CoM ``(horizontal, vertical)`` of a pendulum configuration with its ankle at ``ankle``."""
    sin1, cos1 = math.sin(theta1), math.cos(theta1)
    sin2, cos2 = math.sin(theta2), math.cos(theta2)
    lower = (ankle_h + d1 * sin1, ankle_v + d1 * cos1)
    upper = (ankle_h + l1 * sin1 + d2 * sin2, ankle_v + l1 * cos1 + d2 * cos2)
    return lower, upper
