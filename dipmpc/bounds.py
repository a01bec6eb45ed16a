r"""Analytic limits of push recovery without stepping, for a horizontal push at any height.

The body is one rigid body pivoting at the ankle point: mass :math:`m`, its CoM :math:`c` above the ankle and
:math:`z_0 = c + h_a` above the ground (the ankle is :math:`h_a` above the sole), rotational inertia :math:`I_c`
about its CoM (about the axis normal to the push's plane). A horizontal force :math:`F` pushes it for :math:`Δt`
at the height :math:`h` above the ground. :math:`x` runs along the push from the CoM's ground projection (the
model puts the CoM above the ankle), :math:`δ` is the distance from there to the support edge, and moments count
positive when they tip the body along the push. The body recovers when it stops short of the edge with the centre
of pressure inside the support.

**Ankle only.** Leaning by a small angle :math:`θ` about the ankle, the body's moment balance about the ankle is
:math:`I_a \ddot θ = m g c θ + F (h - h_a) + τ_a`, with :math:`I_a = I_c + m c^2` its composite inertia about the
ankle and :math:`F (h - h_a)` the push's moment about it. The feet are massless, so the ankle torque is the moment
of the ground's reaction :math:`(R_x, R_z)`, acting at the centre of pressure :math:`p` on the sole, about the
ankle: :math:`τ_a = -p R_z - h_a R_x`, with :math:`R_z = m g` and :math:`R_x = m c \ddot θ - F` (the CoM's
horizontal acceleration is :math:`c \ddot θ`). Hence

.. math:: J \ddot θ = m g (c θ - p) + F h, \qquad J = I_c + m c z_0,

the moment balance about the point of the ground under the CoP, where the push's arm is its full height
:math:`h`. With the CoP held at the edge, :math:`p = δ` (the most the ankles can do), the CoM's position
relative to the edge, :math:`y = c θ - δ`, obeys :math:`\ddot y = ω^2 (y + F h / (m g))` with
:math:`ω^2 = m g c / J`. Its capture point :math:`ξ = y + \dot y / ω` obeys :math:`\dot ξ = ω ξ + ω F h / (m g)`
while pushed, from :math:`ξ = -δ` at rest; the body stops short of the edge if and only if :math:`ξ \le 0` when
the push ends:

.. math:: F_{max} = \frac{m g δ}{h (1 - e^{-ωΔt})}.

**Ankle and hip.** The hip also turns the upper body, taken as a flywheel whose turning moves no mass
(Pratt et al. 2006, Stephens 2007): inertia :math:`I_f`, torque :math:`|τ| \le τ_{max}`, turning by at most
:math:`θ_{max}` in the push direction, at rest when the push starts. Its reaction :math:`-τ` on the body joins the
push: :math:`\ddot y = ω^2 (y + (F h - τ(t)) / (m g))`, so the body stops short of the edge if and only if
:math:`-δ + \frac{1}{m g} \int_0^\infty ω e^{-ωt} (F h [t < Δt] - τ(t)) dt \le 0`. The flywheel's best torque is
:math:`τ_{max}` for :math:`T_1` then :math:`-τ_{max}` for :math:`T_1`, which stops it after turning by
:math:`θ_{max}` with :math:`T_1 = \sqrt{I_f θ_{max} / τ_{max}}` and gives
:math:`\int_0^\infty ω e^{-ωt} τ dt = τ_{max} (1 - e^{-ωT_1})^2`:

.. math:: F_{max} = \frac{m g δ + τ_{max} (1 - e^{-ωT_1})^2}{h (1 - e^{-ωΔt})}.

The impulse is :math:`J = F_{max} Δt`. Without the hip (:math:`τ_{max} = 0`) the second bound is the first. For a
point mass (:math:`I_c = 0`) pivoting on the ground (:math:`h_a = 0`, :math:`c = z_0`) and pushed at its CoM
(:math:`h = z_0`), :math:`ω = \sqrt{g / z_0}` and these are the linear inverted pendulum's bounds:
:math:`F_{max} = m g δ / (z_0 (1 - e^{-ωΔt}))` and
:math:`F_{max} = [m g δ + τ_{max} (1 - e^{-ωT_1})^2] / (z_0 (1 - e^{-ωΔt}))`. A push above the CoM has a longer arm
(:math:`h > z_0`): it gives the body angular momentum about its CoM as well as momentum, and the ankles recover
from less; the body's rotational inertia makes it slower to tip (a smaller :math:`ω`), and they recover from more.

For a humanoid the flywheel is the upper body turning about the hips: :math:`I_f = I_2 + m_2 d_2^2`,
:math:`τ_{max}` the hip torque limit, :math:`θ_{max}` the hip angle range left in the push direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

DIRECTIONS = {"forward": 0.0, "left": 90.0, "backward": 180.0, "right": 270.0}


@dataclass(frozen=True)
class PushGeometry:
    """What the bounds need to know about a body in one push direction (SI units).

    Attributes:
        mass_kg: The body's mass.
        com_height_m: Height of its CoM above the ground.
        edge_distance_m: From the CoM's ground projection to the support edge, along the push.
        hip_torque_max_nm, hip_range_rad, flywheel_inertia_kgm2: The hip's flywheel: torque limit, range of
            turning left along the push, inertia.
        push_height_m: Height of the push above the ground; ``None``: the CoM's height.
        rotational_inertia_kgm2: The body's inertia about its CoM, about the axis normal to the push's plane
            (zero for a point mass).
        ankle_height_m: Height of the pivot (the ankle point) above the ground.
        gravity_m_s2: Gravitational acceleration.
    """

    mass_kg: float
    com_height_m: float
    edge_distance_m: float
    hip_torque_max_nm: float
    hip_range_rad: float
    flywheel_inertia_kgm2: float
    gravity_m_s2: float = 9.81
    push_height_m: float | None = None
    rotational_inertia_kgm2: float = 0.0
    ankle_height_m: float = 0.0

    def __post_init__(self) -> None:
        if not self.mass_kg > 0.0:
            raise ValueError(f"PushGeometry.mass_kg must be positive, got {self.mass_kg}")
        if not 0.0 <= self.ankle_height_m < self.com_height_m:
            raise ValueError(
                f"PushGeometry needs the ankle ({self.ankle_height_m} m) at or above the ground and below the CoM "
                f"({self.com_height_m} m)"
            )
        if self.push_height_m is not None and not self.push_height_m > 0.0:
            raise ValueError(f"PushGeometry.push_height_m must be above the ground, got {self.push_height_m} m")
        for name in ("hip_torque_max_nm", "hip_range_rad", "flywheel_inertia_kgm2", "rotational_inertia_kgm2"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"PushGeometry.{name} must be non-negative, got {getattr(self, name)}")

    @property
    def push_arm_m(self) -> float:
        """The push's height above the ground (m): its arm about the centre of pressure."""
        return self.com_height_m if self.push_height_m is None else self.push_height_m

    @property
    def omega_1_s(self) -> float:
        r""":math:`ω = \sqrt{m g c / (I_c + m c z_0)}` (1/s), the rate at which the body tips away from the edge."""
        lever = self.com_height_m - self.ankle_height_m
        moment = self.rotational_inertia_kgm2 + self.mass_kg * lever * self.com_height_m
        return math.sqrt(self.mass_kg * self.gravity_m_s2 * lever / moment)


def ankle_bound_ns(geometry: PushGeometry, duration_s: float = 0.1) -> float:
    """Largest impulse (N s) the ankles alone can recover from (capture point at the support edge)."""
    return _impulse_ns(geometry, 0.0, duration_s)


def ankle_hip_bound_ns(geometry: PushGeometry, duration_s: float = 0.1) -> float:
    """Largest impulse (N s) ankles plus a bang-bang hip flywheel can recover from."""
    g = geometry
    if g.hip_torque_max_nm <= 0.0 or g.hip_range_rad <= 0.0:
        return ankle_bound_ns(geometry, duration_s)
    spin_up_s = math.sqrt(g.flywheel_inertia_kgm2 * g.hip_range_rad / g.hip_torque_max_nm)
    return _impulse_ns(g, g.hip_torque_max_nm * (1.0 - math.exp(-g.omega_1_s * spin_up_s)) ** 2, duration_s)


def static_push_limit_n(geometry: PushGeometry) -> float:
    """Largest steady horizontal force (N) the body bears without moving its CoM: ``m g δ / h``, the ground's moment
    at the support's edge against the push's at its height ``h`` above the ground (:attr:`PushGeometry.push_arm_m`).
    Leaning into the push, away from the edge, bears more."""
    g = geometry
    return g.mass_kg * g.gravity_m_s2 * g.edge_distance_m / g.push_arm_m


def _impulse_ns(geometry: PushGeometry, flywheel_nm: float, duration_s: float) -> float:
    g = geometry
    push_factor = 1.0 - math.exp(-g.omega_1_s * duration_s)
    force = (g.mass_kg * g.gravity_m_s2 * g.edge_distance_m + flywheel_nm) / (g.push_arm_m * push_factor)
    return force * duration_s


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


def push_geometry(robot, direction: str | float, push_height_m: float | None = None) -> PushGeometry:
    """The push geometry of a :class:`~dipmpc.humanoid.Humanoid` at its standing posture.

    Args:
        robot: The humanoid.
        direction: As :func:`direction_plane` takes it.
        push_height_m: Height of the push above the ground (m): the geometry is then the robot as one rigid body
            pivoting at its ankle point, with its composite inertia, pushed there (e.g. at
            ``robot.push_point(robot.q_standing)[2]``, where the push benchmark pushes). ``None``: a point mass
            at the CoM, pivoting on the ground and pushed at its CoM (the linear inverted pendulum's bounds).
    """
    from .limits import planar_limits
    from .pendulum import ReconfigurablePendulum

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
    rigid_body = {}
    if push_height_m is not None:
        # The pendulum's masses sit on the robot's two sub-CoMs and carry their composite inertias: the parallel
        # axis theorem gives the whole body's inertia about its CoM.
        pendulum = ReconfigurablePendulum(params)
        centre = pendulum.com(state.q)
        inertia = params.inertia1_kgm2 + params.inertia2_kgm2 + sum(
            mass * float(((position - centre) ** 2).sum())
            for mass, position in zip((params.m1_kg, params.m2_kg), pendulum.positions(state.q))
        )  # fmt: skip
        rigid_body = dict(push_height_m=float(push_height_m), rotational_inertia_kgm2=inertia,
                          ankle_height_m=params.ankle_height_m)  # fmt: skip
    return PushGeometry(
        mass_kg=robot.total_mass_kg,
        com_height_m=float(com[2]),
        edge_distance_m=float(edge),
        hip_torque_max_nm=limits.hip_torque_max_nm,
        hip_range_rad=max(0.0, float(hip_range)),
        flywheel_inertia_kgm2=params.inertia2_kgm2 + params.m2_kg * state.d2_m**2,
        gravity_m_s2=params.gravity_m_s2,
        **rigid_body,
    )
