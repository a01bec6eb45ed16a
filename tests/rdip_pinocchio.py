"""The RDIP built as a Pinocchio multibody model: an independent computation of its dynamics.

Tree: revolute θ1 (about y) at the pivot → prismatic d1 along the rod → point mass m1 (with inertia I1 about y);
rod 1 → revolute φ = θ2 - θ1 at the rod's top (distance l1) → prismatic d2 → point mass m2 (I2). Pinocchio's
configuration is ``(θ1, d1, φ, d2)``, a linear map of the pendulum's ``(θ1, θ2, d1, d2)``.
"""

import numpy as np
import pinocchio as pin

from dipmpc.pendulum import PendulumParameters

# q_pinocchio = TO_PINOCCHIO @ q_pendulum
TO_PINOCCHIO = np.array([
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [-1.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
])  # fmt: skip


def _point_mass(mass: float, inertia_y: float) -> pin.Inertia:
    return pin.Inertia(mass, np.zeros(3), np.diag([0.0, inertia_y, 0.0]))


def build_model(params: PendulumParameters) -> pin.Model:
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -params.gravity_m_s2])
    rod1 = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "theta1")
    slider1 = model.addJoint(rod1, pin.JointModelPZ(), pin.SE3.Identity(), "d1")
    model.appendBodyToJoint(slider1, _point_mass(params.m1_kg, params.inertia1_kgm2), pin.SE3.Identity())
    top = pin.SE3(np.eye(3), np.array([0.0, 0.0, params.l1_m]))
    rod2 = model.addJoint(rod1, pin.JointModelRY(), top, "phi")
    slider2 = model.addJoint(rod2, pin.JointModelPZ(), pin.SE3.Identity(), "d2")
    model.appendBodyToJoint(slider2, _point_mass(params.m2_kg, params.inertia2_kgm2), pin.SE3.Identity())
    return model


def mass_matrix_and_bias(model: pin.Model, q, dq):
    """M and b of the pendulum's coordinates, from Pinocchio's crba and nle in its own coordinates."""
    data = model.createData()
    q_pin, dq_pin = TO_PINOCCHIO @ q, TO_PINOCCHIO @ dq
    mass = pin.crba(model, data, q_pin)
    mass = np.triu(mass) + np.triu(mass, 1).T
    bias = pin.nle(model, data, q_pin, dq_pin)
    # Kinetic energy and virtual work are invariant: M = Pᵀ M_pin P, b = Pᵀ b_pin.
    return TO_PINOCCHIO.T @ mass @ TO_PINOCCHIO, TO_PINOCCHIO.T @ bias


def forward_dynamics(model: pin.Model, q, dq, generalised_force):
    """Pendulum accelerations from Pinocchio's ABA, given generalised forces in the pendulum's coordinates."""
    data = model.createData()
    tau_pin = np.linalg.solve(TO_PINOCCHIO.T, generalised_force)
    ddq_pin = pin.aba(model, data, TO_PINOCCHIO @ q, TO_PINOCCHIO @ dq, tau_pin)
    return np.linalg.solve(TO_PINOCCHIO, ddq_pin)
