"""The RDIP's equations of motion against an independent Pinocchio model, and their physics."""

import math

import numpy as np
import pytest
from conftest import cached_robot
from rdip_pinocchio import build_model, forward_dynamics, mass_matrix_and_bias

from dipmpc.pendulum import ACTUATION, PendulumParameters, ReconfigurablePendulum, forces_and_reaction

TALOS_LIKE = PendulumParameters(48.7, 41.6, 0.64, 0.80, 4.6, 1.8, ankle_height_m=0.107)
POINT_MASSES = PendulumParameters(18.2, 15.2, 0.62, 0.55)


def random_state(rng):
    q = np.r_[rng.uniform(-0.8, 0.8, 2), rng.uniform(0.1, 0.8, 2)]
    return q, rng.normal(0.0, 1.5, 4)


@pytest.mark.parametrize("params", [TALOS_LIKE, POINT_MASSES], ids=["inertias", "point-masses"])
def test_mass_matrix_and_bias_equal_pinocchio(params):
    pendulum, model = ReconfigurablePendulum(params), build_model(params)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(200):
        q, dq = random_state(rng)
        mass, bias = mass_matrix_and_bias(model, q, dq)
        worst = max(
            worst,
            np.abs(pendulum.mass_matrix(q) - mass).max() / np.abs(mass).max(),
            np.abs(pendulum.bias(q, dq) - bias).max() / np.abs(bias).max(),
        )
    assert worst <= 1e-9


def test_forward_dynamics_equals_aba_and_inverts():
    pendulum, model = ReconfigurablePendulum(TALOS_LIKE), build_model(TALOS_LIKE)
    rng = np.random.default_rng(1)
    for _ in range(200):
        q, dq = random_state(rng)
        u, f_ext = rng.normal(0, 50, 4), rng.normal(0, 10, 4)
        ddq = pendulum.forward_dynamics(q, dq, u, f_ext)
        reference = forward_dynamics(model, q, dq, ACTUATION @ u + f_ext)
        assert np.abs(ddq - reference).max() <= 1e-9 * max(1.0, np.abs(reference).max())
        assert np.allclose(pendulum.inverse_dynamics(q, dq, ddq, f_ext), u, atol=1e-9)


@pytest.mark.parametrize("params", [TALOS_LIKE, POINT_MASSES], ids=["inertias", "point-masses"])
def test_batched_forces_and_reaction_equal_the_per_state_dynamics(params):
    """forces_and_reaction (all of a horizon's nodes at once, for the MPC) gives M q̈ + b and m1 p̈1 + m2 p̈2 as the
    per-state methods do, and acceleration_coefficients its coefficients on q̈."""
    pendulum = ReconfigurablePendulum(params)
    rng = np.random.default_rng(2)
    states = [(*random_state(rng), rng.normal(0.0, 5.0, 4)) for _ in range(50)]
    q, dq, ddq = (np.array(column).T for column in zip(*states))  # (4, 50) each
    batched = forces_and_reaction(params, q, dq, ddq)
    assert batched.shape == (6, 50)
    for k, (qk, dqk, ddqk) in enumerate(states):
        p1, p2 = pendulum.accelerations(qk, dqk, ddqk)
        generalised = pendulum.mass_matrix(qk) @ ddqk + pendulum.bias(qk, dqk)
        expected = np.r_[generalised, params.m1_kg * p1 + params.m2_kg * p2]
        assert np.abs(batched[:, k] - expected).max() <= 1e-12 * max(1.0, np.abs(expected).max())
        j1, j2 = pendulum.jacobians(qk)
        coefficients = np.vstack([pendulum.mass_matrix(qk), params.m1_kg * j1 + params.m2_kg * j2])
        difference = pendulum.acceleration_coefficients(qk) - coefficients
        assert np.abs(difference).max() <= 1e-12 * np.abs(coefficients).max()


def rk4(pendulum, q, dq, dt, steps):
    u = np.zeros(4)
    for _ in range(steps):
        f = lambda qq, vv: (vv, pendulum.forward_dynamics(qq, vv, u))  # noqa: E731
        k1 = f(q, dq)
        k2 = f(q + 0.5 * dt * k1[0], dq + 0.5 * dt * k1[1])
        k3 = f(q + 0.5 * dt * k2[0], dq + 0.5 * dt * k2[1])
        k4 = f(q + dt * k3[0], dq + dt * k3[1])
        q = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        dq = dq + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return q, dq


def test_unforced_motion_conserves_energy():
    pendulum = ReconfigurablePendulum(TALOS_LIKE)
    q0, dq0 = np.array([0.3, -0.2, 0.5, 0.45]), np.array([1.0, -1.0, 1.0, 1.0])
    # 5 s: the rods fall and swing round; with no force holding them, the masses slide off along the rods.
    q, dq = rk4(pendulum, q0, dq0, 1e-3, 5_000)
    energy0 = pendulum.energy(q0, dq0)
    # Relative to the energy that changes form during the motion (potential drop of the fall).
    scale = TALOS_LIKE.total_mass_kg * TALOS_LIKE.gravity_m_s2 * (TALOS_LIKE.l1_m + TALOS_LIKE.l2_m)
    assert abs(q[0] - q0[0]) > 1.0  # the test motion is not trivial
    assert abs(pendulum.energy(q, dq) - energy0) / scale <= 1e-6


def test_linearisation_equals_finite_differences():
    pendulum = ReconfigurablePendulum(TALOS_LIKE)
    rng = np.random.default_rng(2)
    step = 1e-6
    for _ in range(20):
        q, dq = random_state(rng)
        u = rng.normal(0, 50, 4)
        a, b = pendulum.linearize(q, dq, u)
        x = np.r_[q, dq]

        def f(xx, uu):
            return np.r_[xx[4:], pendulum.forward_dynamics(xx[:4], xx[4:], uu)]

        a_fd = np.column_stack([(f(x + step * e, u) - f(x - step * e, u)) / (2 * step) for e in np.eye(8)])
        b_fd = np.column_stack([(f(x, u + step * e) - f(x, u - step * e)) / (2 * step) for e in np.eye(4)])
        assert np.abs(a - a_fd).max() <= 1e-6 * max(1.0, np.abs(a).max())
        assert np.abs(b - b_fd).max() <= 1e-6 * max(1.0, np.abs(b).max())


def test_discretisation_matches_integration_of_the_linear_model():
    pendulum = ReconfigurablePendulum(TALOS_LIKE)
    q, dq, u = np.array([0.02, -0.03, 0.5, 0.43]), np.zeros(4), np.array([-3.0, 1.0, 470.0, 400.0])
    a, b = pendulum.linearize(q, dq, u)
    ad, bd = pendulum.discretize(q, dq, u, 0.1)
    x, du = np.array([0.01, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0, 0.0])
    state = x.copy()
    for _ in range(10_000):  # Euler steps of 10 µs over 0.1 s
        state = state + 1e-5 * (a @ state + b @ du)
    assert np.allclose(ad @ x + bd @ du, state, atol=1e-5)


def test_straight_rigid_pendulum_is_the_single_inverted_pendulum():
    """With θ2 = θ1 and d fixed, the RDIP projected on that motion is a single rigid pendulum."""
    params = TALOS_LIKE
    pendulum = ReconfigurablePendulum(params)
    d1, d2 = 0.5, 0.4
    tangent = np.array([1.0, 1.0, 0.0, 0.0])
    inertia = params.m1_kg * d1**2 + params.m2_kg * (params.l1_m + d2) ** 2 + params.inertia1_kgm2 + params.inertia2_kgm2
    moment = params.m1_kg * d1 + params.m2_kg * (params.l1_m + d2)
    for theta, rate in ((0.0, 0.0), (0.2, 0.5), (-0.4, -1.0)):
        q, dq = np.array([theta, theta, d1, d2]), rate * tangent
        assert tangent @ pendulum.mass_matrix(q) @ tangent == pytest.approx(inertia, rel=1e-12)
        assert tangent @ pendulum.bias(q, dq) == pytest.approx(-params.gravity_m_s2 * moment * math.sin(theta), rel=1e-12)


def test_linearised_single_mass_is_the_linear_inverted_pendulum():
    """Both masses at the hip, pivot on the ground: ẍ = ω² (x - p) with ω² = g / l1.

    Rod 2 keeps a small inertia so that its angle stays defined; with d2 = 0 it does not move the CoM.
    """
    params = PendulumParameters(30.0, 20.0, 0.8, 0.5, inertia2_kgm2=1e-3)
    pendulum = ReconfigurablePendulum(params)
    q = np.array([0.0, 0.0, params.l1_m, 0.0])
    u_static = pendulum.inverse_dynamics(q, np.zeros(4), np.zeros(4))
    a, b = pendulum.linearize(q, np.zeros(4), u_static)
    omega2 = params.gravity_m_s2 / params.l1_m
    # Ankle-only motion: θ̈ from the linear model, for a small lean θ and ankle torque τ.
    theta, torque = 0.01, -2.0
    # The hip keeps θ2 = θ1 (τ2 chosen by inverse dynamics); here both masses are at the hip, so rod 2 is idle.
    x = np.array([theta, theta, params.l1_m, 0.0, 0, 0, 0, 0]) - np.r_[q, np.zeros(4)]
    ddq = (a @ x + b @ np.array([torque, 0.0, 0.0, 0.0]))[4:]
    com_x, com_accel = params.l1_m * theta, params.l1_m * ddq[0]
    cop = -torque / (params.total_mass_kg * params.gravity_m_s2)
    assert com_accel == pytest.approx(omega2 * (com_x - cop), rel=1e-9)


def test_static_cop_is_under_the_com():
    pendulum = ReconfigurablePendulum(TALOS_LIKE)
    q = np.array([0.03, -0.05, 0.5, 0.43])
    cop = pendulum.cop(q, np.zeros(4), np.zeros(4))
    assert cop == pytest.approx(pendulum.com(q)[0], abs=1e-12)


def test_accelerating_forward_moves_the_cop_back():
    """Pushing the CoM forward takes a CoP behind it (ẍ = ω²(x - p) in the LIP's words)."""
    pendulum = ReconfigurablePendulum(TALOS_LIKE)
    q = np.array([0.0, 0.0, 0.5, 0.43])
    still = pendulum.cop(q, np.zeros(4), np.zeros(4))
    forward = pendulum.cop(q, np.zeros(4), np.array([0.5, 0.5, 0.0, 0.0]))
    assert forward < still - 0.01


def test_robot_parameters_give_a_standing_pendulum():
    robot = cached_robot("talos")
    params = robot.pendulum_parameters["sagittal"]
    pendulum = ReconfigurablePendulum(params)
    state = robot.pendulum_state(robot.q_standing).sagittal
    cop = pendulum.cop(state.q, np.zeros(4), np.zeros(4))
    # The pendulum's static CoP is the robot's CoM projection, relative to the ankle point.
    assert cop == pytest.approx(robot.com(robot.q_standing)[0] - state.ankle_horizontal_m, abs=1e-9)
