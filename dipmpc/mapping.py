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

from .jit import njit
from .records import builder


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


# A planar state's fields as numbers, in PlanarState's order.
PLANAR_VALUES = 14
# What map_both_planes writes: the sagittal state's fields, the frontal one's, then the lower CoM (m, world axes).
BOTH_PLANES_VALUES = 2 * PLANAR_VALUES + 3


# The map makes three of these per call.
_planar_state = builder(PlanarState)
_pendulum_state = builder(PendulumState)


def pendulum_state_from_values(values: np.ndarray, com, upper_com, m1_kg: float, m2_kg: float) -> PendulumState:
    """The state that :func:`map_both_planes` wrote into ``values``, with the whole and upper CoMs (3, m) it was
    computed from (arrays the state keeps) and the lower and upper masses (kg)."""
    numbers = values.tolist()
    return _pendulum_state((
        _planar_state(numbers[:PLANAR_VALUES]), _planar_state(numbers[PLANAR_VALUES : 2 * PLANAR_VALUES]), com,
        values[2 * PLANAR_VALUES :].copy(), upper_com, m1_kg, m2_kg,
    ))  # fmt: skip


def planar_state(
    ankle, ankle_rate, lower_com, lower_com_rate, upper_com, upper_com_rate, hip_point, l1_m, l2_m
) -> PlanarState:
    """Map planar points ``(horizontal, vertical)`` and their rates onto the pendulum (see the module docstring)."""
    values = np.empty(PLANAR_VALUES)
    _planar_map(
        values, 0, float(ankle[0]), float(ankle[1]), float(ankle_rate[0]), float(ankle_rate[1]),
        float(lower_com[0]), float(lower_com[1]), float(lower_com_rate[0]), float(lower_com_rate[1]),
        float(upper_com[0]), float(upper_com[1]), float(upper_com_rate[0]), float(upper_com_rate[1]),
        float(hip_point[0]), float(hip_point[1]), float(l1_m), float(l2_m),
    )  # fmt: skip
    return _planar_state(values.tolist())


@njit
def _planar_map(out, offset, a_h, a_v, va_h, va_v, c1_h, c1_v, vc1_h, vc1_v, c2_h, c2_v, vc2_h, vc2_v, hip_h, hip_v,
                l1_m, l2_m):  # fmt: skip
    """The map in one plane (the module docstring's formulas and their rates), written into ``out[offset:]`` in
    :class:`PlanarState`'s field order."""
    r1_h, r1_v = c1_h - a_h, c1_v - a_v
    w1_h, w1_v = vc1_h - va_h, vc1_v - va_v
    d1 = math.hypot(r1_h, r1_v)
    dtheta1 = (r1_v * w1_h - r1_h * w1_v) / (d1 * d1)
    sin1, cos1 = r1_h / d1, r1_v / d1
    top_h, top_v = a_h + l1_m * sin1, a_v + l1_m * cos1
    r2_h, r2_v = c2_h - top_h, c2_v - top_v
    w2_h, w2_v = vc2_h - (va_h + l1_m * cos1 * dtheta1), vc2_v - (va_v - l1_m * sin1 * dtheta1)
    d2 = math.hypot(r2_h, r2_v)
    out[offset] = math.atan2(r1_h, r1_v)
    out[offset + 1] = math.atan2(r2_h, r2_v)
    out[offset + 2] = d1
    out[offset + 3] = d2
    out[offset + 4] = dtheta1
    out[offset + 5] = (r2_v * w2_h - r2_h * w2_v) / (d2 * d2)
    out[offset + 6] = (r1_h * w1_h + r1_v * w1_v) / d1
    out[offset + 7] = (r2_h * w2_h + r2_v * w2_v) / d2
    out[offset + 8] = l1_m
    out[offset + 9] = l2_m
    out[offset + 10] = a_h
    out[offset + 11] = a_v
    out[offset + 12] = hip_h - top_h
    out[offset + 13] = hip_v - top_v


@njit
def map_both_planes(com, upper_com, com_rate, upper_com_rate, ankle_left, ankle_right, ankle_rate_sum, hip_left,
                    hip_right, total_over_lower, upper_over_lower, l1_m, l2_m, out):  # fmt: skip
    """Both planes' pendulum from the whole and upper CoMs, the ankle and hip joints' origins (3, m, world axes),
    the CoMs' rates and the two ankles' summed rate (3, m/s), into ``out`` (:data:`BOTH_PLANES_VALUES`): the lower
    CoM is the whole minus the upper, weighted by the masses' ratios to the lower mass."""
    for axis in range(3):
        out[2 * PLANAR_VALUES + axis] = total_over_lower * com[axis] - upper_over_lower * upper_com[axis]
    lower = out[2 * PLANAR_VALUES :]
    for axis in range(2):
        _planar_map(
            out, PLANAR_VALUES * axis,
            0.5 * (ankle_left[axis] + ankle_right[axis]), 0.5 * (ankle_left[2] + ankle_right[2]),
            0.5 * ankle_rate_sum[axis], 0.5 * ankle_rate_sum[2],
            lower[axis], lower[2],
            total_over_lower * com_rate[axis] - upper_over_lower * upper_com_rate[axis],
            total_over_lower * com_rate[2] - upper_over_lower * upper_com_rate[2],
            upper_com[axis], upper_com[2], upper_com_rate[axis], upper_com_rate[2],
            0.5 * (hip_left[axis] + hip_right[axis]), 0.5 * (hip_left[2] + hip_right[2]), l1_m, l2_m,
        )  # fmt: skip


@njit
def map_both_planes_from_jacobians(com, upper_com, com_jacobian, upper_jacobian, joint_jacobians, ankle_supports, v,
                                   ankle_left, ankle_right, hip_left, hip_right, total_over_lower, upper_over_lower,
                                   l1_m, l2_m, out):  # fmt: skip
    """:func:`map_both_planes` with the rates from the CoMs' Jacobians (3 x nv) and the joints' stacked Jacobian
    (6 x nv, Pinocchio's ``data.J``: each column a joint axis's spatial motion at the world origin) times the
    velocity ``v`` (nv). ``ankle_supports`` (2 x nv) marks the columns that move the left and the right ankle."""
    rates = np.zeros((3, 3))
    for column in range(v.shape[0]):
        rate = v[column]
        for row in range(3):
            rates[0, row] += com_jacobian[row, column] * rate
            rates[1, row] += upper_jacobian[row, column] * rate
        for side in range(2):
            if ankle_supports[side, column]:
                # A point p moves at the origin's linear velocity plus the angular velocity cross p.
                p = ankle_left if side == 0 else ankle_right
                wx, wy, wz = joint_jacobians[3, column], joint_jacobians[4, column], joint_jacobians[5, column]
                rates[2, 0] += (joint_jacobians[0, column] + wy * p[2] - wz * p[1]) * rate
                rates[2, 1] += (joint_jacobians[1, column] + wz * p[0] - wx * p[2]) * rate
                rates[2, 2] += (joint_jacobians[2, column] + wx * p[1] - wy * p[0]) * rate
    map_both_planes(com, upper_com, rates[0], rates[1], ankle_left, ankle_right, rates[2], hip_left, hip_right,
                    total_over_lower, upper_over_lower, l1_m, l2_m, out)  # fmt: skip


def planar_sub_coms(theta1, theta2, d1, d2, l1, ankle_h, ankle_v):
    """Lower and upper CoM ``(horizontal, vertical)`` of a pendulum configuration with its ankle at ``ankle``."""
    sin1, cos1 = math.sin(theta1), math.cos(theta1)
    sin2, cos2 = math.sin(theta2), math.cos(theta2)
    lower = (ankle_h + d1 * sin1, ankle_v + d1 * cos1)
    upper = (ankle_h + l1 * sin1 + d2 * sin2, ankle_v + l1 * cos1 + d2 * cos2)
    return lower, upper
