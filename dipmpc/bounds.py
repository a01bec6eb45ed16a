r"""Analytic limits of push recovery without stepping (DESIGN §6).

Both bounds model the robot as a point mass at the CoM height :math:`z_0` with :math:`ω = \sqrt{g / z_0}`,
pushed at the CoM by a rectangular force of duration :math:`Δt`, and ask that the capture point stays inside the
support. :math:`δ` is the distance from the CoM's ground projection to the support edge in the push direction.

- Ankle only (the linear inverted pendulum with the CoP at the edge):
  :math:`F_{max} = m g δ / (z_0 (1 - e^{-ωΔt}))`.
- Ankle and hip (a flywheel with :math:`|τ| \le τ_{max}` over a lean range :math:`θ_{max}`, inertia :math:`I`;
  Pratt et al. 2006, Stephens 2007): :math:`F_{max} = [m g δ + τ_{max} (1 - e^{-ωT_1})^2] /
  (z_0 (1 - e^{-ωΔt}))` with :math:`T_1 = \sqrt{I θ_{max} / τ_{max}}`.

The impulse is :math:`J = F_{max} Δt`. For a humanoid the flywheel is the upper body turning about the hips:
:math:`I = I_2 + m_2 d_2^2`, :math:`τ_{max}` the hip torque limit, :math:`θ_{max}` the hip angle range left in
the push direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

DIRECTIONS = {"forward": 0.0, "left": 90.0, "backward": 180.0, "right": 270.0}


@dataclass(frozen=True)
class PushGeometry:
    """What the bounds need to know about a robot in one push direction (SI units)."""

    mass_kg: float
    com_height_m: float
    edge_distance_m: float
    hip_torque_max_nm: float
    hip_range_rad: float
    flywheel_inertia_kgm2: float
    gravity_m_s2: float = 9.81

    @property
    def omega_1_s(self) -> float:
        return math.sqrt(self.gravity_m_s2 / self.com_height_m)


def ankle_bound_ns(geometry: PushGeometry, duration_s: float = 0.1) -> float:
    """Largest impulse (N s) the ankles alone can recover from (capture point at the support edge)."""
    g = geometry
    force = g.mass_kg * g.gravity_m_s2 * g.edge_distance_m / (g.com_height_m * _push_factor(g, duration_s))
    return force * duration_s


def ankle_hip_bound_ns(geometry: PushGeometry, duration_s: float = 0.1) -> float:
    """Largest impulse (N s) ankles plus a bang-bang hip flywheel can recover from."""
    g = geometry
    if g.hip_torque_max_nm <= 0.0 or g.hip_range_rad <= 0.0:
        return ankle_bound_ns(geometry, duration_s)
    spin_up_s = math.sqrt(g.flywheel_inertia_kgm2 * g.hip_range_rad / g.hip_torque_max_nm)
    flywheel = g.hip_torque_max_nm * (1.0 - math.exp(-g.omega_1_s * spin_up_s)) ** 2
    force = (g.mass_kg * g.gravity_m_s2 * g.edge_distance_m + flywheel) / (g.com_height_m * _push_factor(g, duration_s))
    return force * duration_s


def _push_factor(geometry: PushGeometry, duration_s: float) -> float:
    return 1.0 - math.exp(-geometry.omega_1_s * duration_s)


def direction_plane(direction: str | float) -> tuple[str, float]:
    """The pendulum plane a push direction acts in, and its sign along that plane's axis.

    ``direction`` is ``forward``, ``backward``, ``left``, ``right`` or an angle in degrees from +x towards +y;
    angles are assigned to the plane they are closest to.
    """
    degrees = DIRECTIONS.get(direction) if isinstance(direction, str) else float(direction)
    if degrees is None:
        raise ValueError(f"unknown push direction {direction!r}: use {', '.join(DIRECTIONS)} or an angle in degrees")
    radians = math.radians(degrees)
    x, y = math.cos(radians), math.sin(radians)
    return ("sagittal", math.copysign(1.0, x)) if abs(x) >= abs(y) else ("frontal", math.copysign(1.0, y))


def push_geometry(robot, direction: str | float) -> PushGeometry:
    """The push geometry of a :class:`~dipmpc.humanoid.Humanoid` at its standing posture."""
    from .limits import planar_limits

    plane, sign = direction_plane(direction)
    axis = 0 if plane == "sagittal" else 1
    q = robot.q_standing
    com = robot.com(q)
    polygon = robot.support_polygon(q)
    edge = polygon[:, axis].max() - com[axis] if sign > 0 else com[axis] - polygon[:, axis].min()
    limits = planar_limits(robot, plane)
    state = robot.pendulum_state(q).plane(plane)
    params = robot.pendulum_parameters[plane]
    hip_low, hip_high = limits.reach.hip_angle_rad
    hip_range = hip_high - state.hip_angle_rad if sign > 0 else state.hip_angle_rad - hip_low
    return PushGeometry(
        mass_kg=robot.total_mass_kg,
        com_height_m=float(com[2]),
        edge_distance_m=float(edge),
        hip_torque_max_nm=limits.hip_torque_max_nm,
        hip_range_rad=max(0.0, float(hip_range)),
        flywheel_inertia_kgm2=params.inertia2_kgm2 + params.m2_kg * state.d2_m**2,
        gravity_m_s2=params.gravity_m_s2,
    )
