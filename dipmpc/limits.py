"""What a robot's pendulum may do in one plane: centre-of-pressure, torque, force and reach limits."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .robot_config import ReachRanges

# Mass-shift forces may accelerate a mass along its rod by up to this many g against gravity.
_MASS_SHIFT_FORCE_G = 1.0
# Without a measured [reach] table: ranges around the standing state.
_DEFAULT_K_SPAN = (0.05, 0.02)  # k may decrease (crouch) by 0.05 and increase by 0.02
_DEFAULT_LEAN_RAD = math.radians(8.0)
_DEFAULT_HIP_RAD = math.radians(20.0)


@dataclass(frozen=True)
class PlanarLimits:
    """Limits of the planar pendulum of one robot in one plane.

    Attributes:
        cop_range_m: Centre of pressure range (min, max) along the plane's horizontal axis, relative to the
            ankle point's ground projection: the support polygon's extent.
        ankle_torque_max_nm: Actuator limit of the ankle torque τ1 (both legs together); ``inf`` when only the
            CoP limits it (the frontal plane in double support, where τ1 comes from shifting weight between
            the feet).
        hip_torque_max_nm: Limit of the hip torque |τ2| (both legs together).
        force1_range_n, force2_range_n: Ranges of the mass-shift forces along the rods (N); gravity needs
            ``m g cos θ`` to hold a mass still.
        reach: Ranges of k1, k2, the lean θ1 and the hip angle θ2 - θ1.
    """

    cop_range_m: tuple[float, float]
    ankle_torque_max_nm: float
    hip_torque_max_nm: float
    force1_range_n: tuple[float, float]
    force2_range_n: tuple[float, float]
    reach: ReachRanges

    def with_reach(self, **ranges) -> "PlanarLimits":
        return replace(self, reach=replace(self.reach, **ranges))

    def with_cop_margin(self, margin_m: float, name: str = "cop_margin_m") -> "PlanarLimits":
        """These limits with the CoP kept ``margin_m`` (m) inside the support's edges; ``name`` is the option the
        error for a margin that is negative, not finite or leaves no support names."""
        low, high = self.cop_range_m
        if not (math.isfinite(margin_m) and 0.0 <= 2.0 * margin_m < high - low):
            raise ValueError(f"{name} must be >= 0 m and leave some of the support {self.cop_range_m}, "
                             f"got {margin_m!r}")  # fmt: skip
        return replace(self, cop_range_m=(low + margin_m, high - margin_m))


def planar_limits(robot, plane: str) -> PlanarLimits:
    """Limits of ``robot``'s pendulum in ``plane`` (``"sagittal"`` or ``"frontal"``) at its standing posture."""
    if plane not in ("sagittal", "frontal"):
        raise ValueError(f"unknown plane {plane!r}: use 'sagittal' or 'frontal'")
    axis = 0 if plane == "sagittal" else 1
    q = robot.q_standing
    polygon = robot.support_polygon(q)
    ankle = robot.ankle_point(q)
    cop_range = (float(polygon[:, axis].min() - ankle[axis]), float(polygon[:, axis].max() - ankle[axis]))
    effort = robot.model.effortLimit
    idx_v = robot.model.idx_vs
    hips = robot.hip_joint_ids if plane == "sagittal" else robot.hip_roll_joint_ids
    hip_torque = float(sum(effort[idx_v[j]] for j in hips))
    ankle_torque = float(sum(effort[idx_v[j]] for j in robot.ankle_joint_ids)) if plane == "sagittal" else math.inf
    params = robot.pendulum_parameters[plane]
    g = params.gravity_m_s2
    force1 = (0.0, (1.0 + _MASS_SHIFT_FORCE_G) * params.m1_kg * g)
    force2 = (0.0, (1.0 + _MASS_SHIFT_FORCE_G) * params.m2_kg * g)
    reach = robot.config.reach[plane] if robot.config.reach else _default_reach(robot.pendulum_state(q).plane(plane))
    return PlanarLimits(cop_range, ankle_torque, hip_torque, force1, force2, reach)


def _default_reach(state) -> ReachRanges:
    return ReachRanges(
        k1=(state.k1 - _DEFAULT_K_SPAN[0], state.k1 + _DEFAULT_K_SPAN[1]),
        k2=(state.k2 - _DEFAULT_K_SPAN[0], state.k2 + _DEFAULT_K_SPAN[1]),
        theta1_rad=(state.theta1_rad - _DEFAULT_LEAN_RAD, state.theta1_rad + _DEFAULT_LEAN_RAD),
        hip_angle_rad=(state.hip_angle_rad - _DEFAULT_HIP_RAD, state.hip_angle_rad + _DEFAULT_HIP_RAD),
    )


def reach_violation(limits: PlanarLimits, q, l1_m: float, l2_m: float) -> str | None:
    """Which reach range ``q = (θ1, θ2, d1, d2)`` leaves, as a phrase, or ``None`` when inside all of them."""
    reach = limits.reach
    values = {
        "k1": q[2] / l1_m,
        "k2": q[3] / l2_m,
        "theta1_rad": q[0],
        "hip_angle_rad": q[1] - q[0],
    }
    for name, value in values.items():
        low, high = getattr(reach, name)
        if not low <= value <= high:
            return f"{name} = {value:.4f} outside [{low:.4f}, {high:.4f}]"
    return None

