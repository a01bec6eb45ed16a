"""The reconfigurable double inverted pendulum (RDIP): parameters and equations of motion.

Planar model (``docs/model.md``). Rod 1 pivots at the ankle point, rod 2 at the top of rod 1; point mass ``m1`` slides
along rod 1 at distance ``d1`` from the ankle, ``m2`` along rod 2 at ``d2`` from the top of rod 1. Leans ``θ1``,
``θ2`` are absolute angles from the vertical, positive towards the plane's positive horizontal axis (+x forward
in the sagittal plane, +y to the robot's left in the frontal plane).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .jit import njit

GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class PendulumParameters:
    """Physical parameters of one planar RDIP.

    Attributes:
        m1_kg: Lower-body mass (legs and pelvis).
        m2_kg: Upper-body mass (everything in the waist joint's subtree).
        l1_m: Length of rod 1, ankle point to hip point.
        l2_m: Length of rod 2, hip point to head point.
        inertia1_kgm2: Rotational inertia of the lower body about its CoM, about the axis normal to the plane.
        inertia2_kgm2: The same for the upper body. Both zero for the paper's point-mass model.
        ankle_height_m: Height of the ankle point above the sole (the pivot is not on the ground).
        gravity_m_s2: Gravitational acceleration.
    """

    m1_kg: float
    m2_kg: float
    l1_m: float
    l2_m: float
    inertia1_kgm2: float = 0.0
    inertia2_kgm2: float = 0.0
    ankle_height_m: float = 0.0
    gravity_m_s2: float = GRAVITY_M_S2

    def __post_init__(self) -> None:
        for name in ("m1_kg", "m2_kg", "l1_m", "l2_m"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"PendulumParameters.{name} must be positive, got {getattr(self, name)}")
        for name in ("inertia1_kgm2", "inertia2_kgm2", "ankle_height_m"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"PendulumParameters.{name} must be non-negative, got {getattr(self, name)}")

    @property
    def total_mass_kg(self) -> float:
        return self.m1_kg + self.m2_kg


# Generalised-force map: u = (τ1 ankle, τ2 hip, f1, f2) -> Q = S u. The hip torque acts between the rods, so it
# drives θ2 and reacts on θ1.
ACTUATION = np.array([
    [1.0, -1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
])  # fmt: skip
ACTUATION_INVERSE = np.linalg.inv(ACTUATION)

COORDINATES = ("theta1_rad", "theta2_rad", "d1_m", "d2_m")
INPUTS = ("ankle_torque_nm", "hip_torque_nm", "force1_n", "force2_n")


def mass_matrix_rows(p: PendulumParameters, q, lib=math) -> list[list]:
    """Entries of M(q), written once for floats (``lib=math``) and for symbolic maths (``lib=casadi``)."""
    theta1, theta2, d1, d2 = q[0], q[1], q[2], q[3]
    m1, m2, l1 = p.m1_kg, p.m2_kg, p.l1_m
    c, s = lib.cos(theta1 - theta2), lib.sin(theta1 - theta2)
    m12 = m2 * l1 * d2 * c
    m14 = -m2 * l1 * s
    return [
        [m1 * d1 * d1 + m2 * l1 * l1 + p.inertia1_kgm2, m12, 0.0, m14],
        [m12, m2 * d2 * d2 + p.inertia2_kgm2, 0.0, 0.0],
        [0.0, 0.0, m1, 0.0],
        [m14, 0.0, 0.0, m2],
    ]


def bias_terms(p: PendulumParameters, q, dq, lib=math) -> list:
    """Entries of b(q, q̇) (see :func:`mass_matrix_rows` for ``lib``)."""
    theta1, theta2, d1, d2 = q[0], q[1], q[2], q[3]
    w1, w2, v1, v2 = dq[0], dq[1], dq[2], dq[3]
    m1, m2, l1, g = p.m1_kg, p.m2_kg, p.l1_m, p.gravity_m_s2
    c, s = lib.cos(theta1 - theta2), lib.sin(theta1 - theta2)
    return [
        2 * m1 * d1 * v1 * w1 + m2 * l1 * (2 * v2 * w2 * c + d2 * w2 * w2 * s) - g * (m1 * d1 + m2 * l1) * lib.sin(theta1),
        m2 * d2 * (2 * v2 * w2 - l1 * w1 * w1 * s) - g * m2 * d2 * lib.sin(theta2),
        -m1 * d1 * w1 * w1 + g * m1 * lib.cos(theta1),
        -m2 * (l1 * w1 * w1 * c + d2 * w2 * w2) + g * m2 * lib.cos(theta2),
    ]


def mass_accelerations(p: PendulumParameters, q, dq, ddq, lib=math):
    """Accelerations ``((ẍ1, z̈1), (ẍ2, z̈2))`` of the two masses (see :func:`mass_matrix_rows` for ``lib``)."""
    theta1, theta2, d1, d2 = q[0], q[1], q[2], q[3]
    w1, w2, v1, v2 = dq[0], dq[1], dq[2], dq[3]
    a1, a2, b1, b2 = ddq[0], ddq[1], ddq[2], ddq[3]
    l1 = p.l1_m
    u1, n1 = (lib.sin(theta1), lib.cos(theta1)), (lib.cos(theta1), -lib.sin(theta1))
    u2, n2 = (lib.sin(theta2), lib.cos(theta2)), (lib.cos(theta2), -lib.sin(theta2))
    # p1 = d1 u1, p2 = l1 u1 + d2 u2, differentiated twice (du/dθ = n, dn/dθ = -u).
    first = tuple(
        b1 * u1[i] + d1 * a1 * n1[i] + 2 * v1 * w1 * n1[i] - d1 * w1 * w1 * u1[i] for i in (0, 1)
    )
    second = tuple(
        l1 * a1 * n1[i] - l1 * w1 * w1 * u1[i] + b2 * u2[i] + d2 * a2 * n2[i] + 2 * v2 * w2 * n2[i]
        - d2 * w2 * w2 * u2[i]
        for i in (0, 1)
    )
    return first, second


def forces_and_reaction(p: PendulumParameters, q, dq, ddq) -> np.ndarray:
    """The generalised forces ``M(q) q̈ + b(q, q̇)`` (rows 0-3: N m, N m, N, N) and the mass-acceleration part of
    the ground reaction ``m1 p̈1 + m2 p̈2`` (rows 4-5: N, horizontal then vertical; the reaction is that minus
    ``m g e_z``) at ``k`` states at once, given as (4, k) arrays: (6, k).

    The same dynamics as :func:`mass_matrix_rows`, :func:`bias_terms` and :func:`mass_accelerations`
    (tests/test_pendulum.py checks them against those), in one compiled loop (:func:`compiled_forces_and_reaction`): the MPC
    evaluates them along its horizon every tick, where those generic forms cost ~50 µs of NumPy's per-operation
    overhead. ``q, dq, ddq`` may also be one state each, (4,): the result is then (6,).

    Plane vectors ``(x, z)`` are complex numbers ``z + i x``, so that rod i's direction ``u_i = (sin θi, cos θi)``
    is ``e^{iθi}``, its normal ``n_i = (cos θi, -sin θi)`` is ``i e^{iθi}``, and a vector's components along
    ``(u_i, n_i)`` are the real and imaginary parts of it times ``e^{-iθi}``. A point at distance ``r`` along rod
    i from the rod's base accelerates relative to the base by ``(r̈ + 2 i ṙ θ̇ + r (i θ̈ - θ̇²)) e^{iθi}``; the
    generalised forces are the Jacobians' projections of ``F_k = m_k (p̈_k + g e_z)`` plus the rods' rotational
    inertia.
    """
    q, dq, ddq = (np.asarray(x, dtype=float) for x in (q, dq, ddq))
    single = q.ndim == 1
    if single:
        q, dq, ddq = q[:, None], dq[:, None], ddq[:, None]
    result = compiled_forces_and_reaction(
        p.m1_kg, p.m2_kg, p.l1_m, p.gravity_m_s2, p.inertia1_kgm2, p.inertia2_kgm2, q, dq, ddq
    )
    return result[:, 0] if single else result


class ReconfigurablePendulum:
    r"""Equations of motion of the planar reconfigurable double inverted pendulum.

    Coordinates ``q = (θ1, θ2, d1, d2)`` (rad, rad, m, m), the pivot (ankle point) at the origin; with
    :math:`u(θ) = (\sin θ, \cos θ)` the masses sit at :math:`p_1 = d_1 u(θ_1)` and
    :math:`p_2 = l_1 u(θ_1) + d_2 u(θ_2)` in (horizontal, vertical) coordinates. Lagrange's equations give

    .. math:: M(q) \ddot q + b(q, \dot q) = S u + Q_{ext},

    with :math:`b` the Coriolis, centrifugal and gravity terms, :math:`u = (τ_1, τ_2, f_1, f_2)`: ankle torque
    on rod 1 (N m), hip torque of rod 1 on rod 2 (N m), forces along the rods on the masses (N), and
    :math:`S` = :data:`ACTUATION`. Torques are positive in the sense of increasing θ (towards +horizontal).

    The model is fully actuated; what makes balancing hard is that τ1 is bounded by the centre of pressure
    staying under the feet (:meth:`cop`).
    """

    def __init__(self, params: PendulumParameters):
        self.params = params

    # --- dynamics --------------------------------------------------------------------------------------------

    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia matrix M(q) (4 x 4; kg m², kg m, kg)."""
        return np.array(mass_matrix_rows(self.params, q))

    def bias(self, q, dq) -> np.ndarray:
        """Coriolis, centrifugal and gravity generalised forces b(q, q̇) (N m, N m, N, N)."""
        return np.array(bias_terms(self.params, q, dq))

    def forward_dynamics(self, q, dq, u, f_ext=None) -> np.ndarray:
        """Accelerations q̈ under inputs ``u`` and optional external generalised forces ``f_ext``."""
        rhs = ACTUATION @ np.asarray(u, dtype=float) - self.bias(q, dq)
        if f_ext is not None:
            rhs += f_ext
        return np.linalg.solve(self.mass_matrix(q), rhs)

    def inverse_dynamics(self, q, dq, ddq, f_ext=None) -> np.ndarray:
        """Inputs u = (τ1, τ2, f1, f2) that produce accelerations ``ddq`` (the model is fully actuated)."""
        generalised = self.mass_matrix(q) @ np.asarray(ddq, dtype=float) + self.bias(q, dq)
        if f_ext is not None:
            generalised -= f_ext
        return ACTUATION_INVERSE @ generalised

    def point_jacobian(self, q, height_m: float) -> np.ndarray:
        """Jacobian (2 x 4) of the material point of the rods at ``height_m`` above the pivot.

        The point is on rod 1 if it is below rod 1's top, else on rod 2; it belongs to the rod, not to the
        sliding mass, so a force there does no work on ``d1``, ``d2``.
        """
        theta1, theta2 = q[0], q[1]
        l1 = self.params.l1_m
        n1 = (math.cos(theta1), -math.sin(theta1))
        top = l1 * math.cos(theta1)
        if height_m <= top:
            s = height_m / math.cos(theta1)
            return np.array([[s * n1[0], 0.0, 0.0, 0.0], [s * n1[1], 0.0, 0.0, 0.0]])
        s = (height_m - top) / math.cos(theta2)
        n2 = (math.cos(theta2), -math.sin(theta2))
        return np.array([[l1 * n1[0], s * n2[0], 0.0, 0.0], [l1 * n1[1], s * n2[1], 0.0, 0.0]])

    def push_forces(self, q, force_n: float, height_m: float) -> np.ndarray:
        """Generalised forces of a horizontal force ``force_n`` (N) at ``height_m`` above the pivot."""
        return self.point_jacobian(q, height_m)[0] * force_n

    # --- kinematics and derived quantities -------------------------------------------------------------------

    def positions(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Mass positions p1, p2 (horizontal, vertical; m) relative to the pivot."""
        theta1, theta2, d1, d2 = q
        l1 = self.params.l1_m
        u1 = np.array([math.sin(theta1), math.cos(theta1)])
        u2 = np.array([math.sin(theta2), math.cos(theta2)])
        return d1 * u1, l1 * u1 + d2 * u2

    def jacobians(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians (2 x 4) of the two mass positions."""
        theta1, theta2, d1, d2 = q
        l1 = self.params.l1_m
        u1, n1 = (math.sin(theta1), math.cos(theta1)), (math.cos(theta1), -math.sin(theta1))
        u2, n2 = (math.sin(theta2), math.cos(theta2)), (math.cos(theta2), -math.sin(theta2))
        j1 = np.array([[d1 * n1[0], 0.0, u1[0], 0.0], [d1 * n1[1], 0.0, u1[1], 0.0]])
        j2 = np.array([[l1 * n1[0], d2 * n2[0], 0.0, u2[0]], [l1 * n1[1], d2 * n2[1], 0.0, u2[1]]])
        return j1, j2

    def acceleration_coefficients(self, q) -> np.ndarray:
        """The coefficients (6 x 4) on q̈ of :func:`forces_and_reaction` at ``q``: the mass matrix M(q) (rows 0-3)
        and the mass-weighted Jacobians m1 J1 + m2 J2 (rows 4-5, see :meth:`jacobians`), in one array."""
        p = self.params
        return compiled_acceleration_coefficients(
            p.m1_kg, p.m2_kg, p.l1_m, p.inertia1_kgm2, p.inertia2_kgm2, np.asarray(q, dtype=float)
        )

    def com(self, q) -> np.ndarray:
        """Total CoM (horizontal, vertical; m) relative to the pivot."""
        p1, p2 = self.positions(q)
        return (self.params.m1_kg * p1 + self.params.m2_kg * p2) / self.params.total_mass_kg

    def accelerations(self, q, dq, ddq) -> tuple[np.ndarray, np.ndarray]:
        """Mass accelerations p̈1, p̈2 (m/s²)."""
        first, second = mass_accelerations(self.params, q, dq, ddq)
        return np.array(first), np.array(second)

    def ground_reaction(self, q, dq, ddq, external_force_n: float = 0.0) -> np.ndarray:
        """Ground reaction force (horizontal, vertical; N) that the motion needs, with a horizontal push."""
        p = self.params
        a1, a2 = self.accelerations(q, dq, ddq)
        total = p.m1_kg * a1 + p.m2_kg * a2
        return np.array([total[0] - external_force_n, total[1] + p.total_mass_kg * p.gravity_m_s2])

    def cop(self, q, dq, ddq, u=None, push_force_n: float = 0.0, push_height_m: float = 0.0) -> float:
        """Horizontal centre of pressure (m, relative to the pivot) that the motion implies on the ground.

        The feet are massless: the moment balance of a foot about the ankle, ``ankle_height_m`` above the
        ground, gives ``p = -(τ1 + h_a R_h) / R_z`` with ``R`` the ground reaction (:meth:`ground_reaction`).
        ``u`` defaults to :meth:`inverse_dynamics` of the motion under the push, which fixes τ1.
        """
        if u is None:
            push = self.push_forces(q, push_force_n, push_height_m) if push_force_n else None
            u = self.inverse_dynamics(q, dq, ddq, push)
        reaction = self.ground_reaction(q, dq, ddq, push_force_n)
        return -(u[0] + self.params.ankle_height_m * reaction[0]) / reaction[1]

    def energy(self, q, dq) -> float:
        """Kinetic plus potential energy (J), potential zero at the pivot height."""
        p = self.params
        dq = np.asarray(dq, dtype=float)
        kinetic = 0.5 * dq @ self.mass_matrix(q) @ dq
        p1, p2 = self.positions(q)
        return float(kinetic + p.gravity_m_s2 * (p.m1_kg * p1[1] + p.m2_kg * p2[1]))

    # --- linearisation ---------------------------------------------------------------------------------------

    def _mass_matrix_derivatives(self, q) -> np.ndarray:
        """∂M/∂q_k stacked as (4, 4, 4): index k first."""
        p = self.params
        theta1, theta2, d1, d2 = q
        m1, m2, l1 = p.m1_kg, p.m2_kg, p.l1_m
        c, s = math.cos(theta1 - theta2), math.sin(theta1 - theta2)
        dm = np.zeros((4, 4, 4))
        for k, (dm12, dm14) in enumerate(((-m2 * l1 * d2 * s, -m2 * l1 * c), (m2 * l1 * d2 * s, m2 * l1 * c))):
            dm[k, 0, 1] = dm[k, 1, 0] = dm12
            dm[k, 0, 3] = dm[k, 3, 0] = dm14
        dm[2, 0, 0] = 2 * m1 * d1
        dm[3, 0, 1] = dm[3, 1, 0] = m2 * l1 * c
        dm[3, 1, 1] = 2 * m2 * d2
        return dm

    def bias_derivatives(self, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """Closed-form ∂b/∂q and ∂b/∂q̇ (4 x 4 each)."""
        p = self.params
        theta1, theta2, d1, d2 = q
        w1, w2, v1, v2 = dq
        m1, m2, l1, g = p.m1_kg, p.m2_kg, p.l1_m, p.gravity_m_s2
        c, s = math.cos(theta1 - theta2), math.sin(theta1 - theta2)
        sin1, cos1, sin2, cos2 = math.sin(theta1), math.cos(theta1), math.sin(theta2), math.cos(theta2)
        db_dq = np.array([
            [m2 * l1 * (-2 * v2 * w2 * s + d2 * w2 * w2 * c) - g * (m1 * d1 + m2 * l1) * cos1,
             m2 * l1 * (2 * v2 * w2 * s - d2 * w2 * w2 * c),
             2 * m1 * v1 * w1 - g * m1 * sin1,
             m2 * l1 * w2 * w2 * s],
            [-m2 * d2 * l1 * w1 * w1 * c,
             m2 * d2 * l1 * w1 * w1 * c - g * m2 * d2 * cos2,
             0.0,
             m2 * (2 * v2 * w2 - l1 * w1 * w1 * s) - g * m2 * sin2],
            [-g * m1 * sin1, 0.0, -m1 * w1 * w1, 0.0],
            [m2 * l1 * w1 * w1 * s, -m2 * l1 * w1 * w1 * s - g * m2 * sin2, 0.0, -m2 * w2 * w2],
        ])  # fmt: skip
        db_ddq = np.array([
            [2 * m1 * d1 * v1, 2 * m2 * l1 * (v2 * c + d2 * w2 * s), 2 * m1 * d1 * w1, 2 * m2 * l1 * w2 * c],
            [-2 * m2 * d2 * l1 * w1 * s, 2 * m2 * d2 * v2, 0.0, 2 * m2 * d2 * w2],
            [-2 * m1 * d1 * w1, 0.0, 0.0, 0.0],
            [-2 * m2 * l1 * w1 * c, -2 * m2 * d2 * w2, 0.0, 0.0],
        ])  # fmt: skip
        return db_dq, db_ddq

    def linearize(self, q, dq, u) -> tuple[np.ndarray, np.ndarray]:
        r"""Continuous-time Jacobians of :math:`\dot x = f(x, u)`, :math:`x = (q, \dot q)`, at ``(q, dq, u)``.

        .. math:: \partial \ddot q / \partial q_k = -M^{-1} (\partial_k M \, \ddot q + \partial_k b), \quad
                  \partial \ddot q / \partial \dot q = -M^{-1} \partial_{\dot q} b, \quad
                  \partial \ddot q / \partial u = M^{-1} S.

        Returns ``(A, B)`` of shapes (8, 8) and (8, 4).
        """
        mass = self.mass_matrix(q)
        ddq = np.linalg.solve(mass, ACTUATION @ np.asarray(u, dtype=float) - self.bias(q, dq))
        db_dq, db_ddq = self.bias_derivatives(q, dq)
        dm = self._mass_matrix_derivatives(q)
        dm_ddq = np.einsum("kij,j->ik", dm, ddq)
        a = np.zeros((8, 8))
        a[:4, 4:] = np.eye(4)
        a[4:, :4] = -np.linalg.solve(mass, dm_ddq + db_dq)
        a[4:, 4:] = -np.linalg.solve(mass, db_ddq)
        b = np.zeros((8, 4))
        b[4:] = np.linalg.solve(mass, ACTUATION)
        return a, b

    def discretize(self, q, dq, u, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold discretisation ``x+ = Ad x + Bd u`` of :meth:`linearize` over ``dt_s``."""
        return zero_order_hold(*self.linearize(q, dq, u), dt_s)


def zero_order_hold(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad, Bd) = (e^{A dt}, ∫ e^{A s} ds B)`` from one matrix exponential of the augmented system."""
    n, m = b.shape
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n] = a
    augmented[:n, n:] = b
    exponential = scipy.linalg.expm(augmented * dt_s)
    return exponential[:n, :n], exponential[:n, n:]


# --- compiled forms, for the MPC's rows along its horizon (dipmpc.mpc.kernels) ----------------------------------


@njit
def compiled_forces_and_reaction(m1, m2, l1, gravity, inertia1, inertia2, q, dq, ddq):
    """The body of :func:`dipmpc.pendulum.forces_and_reaction` (see its docstring for the complex-number form),
    for ``k`` states given as (4, k) arrays: (6, k)."""
    count = q.shape[1]
    result = np.empty((6, count))
    for k in range(count):
        direction1, direction2 = np.exp(1j * q[0, k]), np.exp(1j * q[1, k])
        spin1, spin2 = dq[0, k], dq[1, k]
        turning1, turning2 = 1j * ddq[0, k] - spin1 * spin1, 1j * ddq[1, k] - spin2 * spin2
        mass1 = (ddq[2, k] + q[2, k] * turning1 + 2j * dq[2, k] * spin1) * direction1
        relative2 = (ddq[3, k] + q[3, k] * turning2 + 2j * dq[3, k] * spin2) * direction2
        mass2 = l1 * turning1 * direction1 + relative2
        reaction = m1 * mass1 + m2 * mass2
        in_rod1 = m1 * (mass1 + gravity) * np.conj(direction1)
        force2 = m2 * (mass2 + gravity)
        in_rod1_of_2, in_rod2 = force2 * np.conj(direction1), force2 * np.conj(direction2)
        result[0, k] = q[2, k] * in_rod1.imag + l1 * in_rod1_of_2.imag + inertia1 * ddq[0, k]
        result[1, k] = q[3, k] * in_rod2.imag + inertia2 * ddq[1, k]
        result[2, k] = in_rod1.real
        result[3, k] = in_rod2.real
        result[4, k] = reaction.imag
        result[5, k] = reaction.real
    return result


@njit
def compiled_acceleration_coefficients(m1, m2, l1, inertia1, inertia2, q):
    """The coefficients (6 x 4) on q̈ of :func:`compiled_forces_and_reaction` at ``q`` (4,): with no gravity and at
    rest those forces are linear in q̈, so its columns are the forces of unit accelerations, exactly."""
    states = np.empty((4, 4))
    for column in range(4):
        states[:, column] = q
    return compiled_forces_and_reaction(m1, m2, l1, 0.0, inertia1, inertia2, states, np.zeros((4, 4)), np.eye(4))


@njit
def compiled_push_forces(l1, q, height_m, force_n):
    """Generalised forces (4,) of a horizontal force ``force_n`` (N) at ``height_m`` above the pivot, on the material
    point of the rods there (:meth:`dipmpc.pendulum.ReconfigurablePendulum.push_forces`): its lever arm about the
    ankle is the height itself, split between the rods at rod 1's top."""
    forces = np.zeros(4)
    top = l1 * np.cos(q[0])
    if height_m <= top:
        forces[0] = height_m * force_n
    else:
        forces[0] = top * force_n
        forces[1] = (height_m - top) * force_n
    return forces
