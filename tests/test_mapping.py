"""The body-to-pendulum map: exact total CoM, exact inverse, rates from the Jacobians (``docs/model.md``)."""

import math
import pickle

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_configuration

from dipmpc.mapping import planar_state, planar_sub_coms

CONFIGURATIONS = 50


def test_pendulum_masses_sit_on_the_sub_coms_and_total_com_is_exact(robot):
    rng = np.random.default_rng(1)
    for _ in range(CONFIGURATIONS):
        q = random_configuration(robot, rng)
        state = robot.pendulum_state(q)
        lower, upper = robot.sub_coms(q)
        assert np.linalg.norm(state.lower_com_m - lower) <= 1e-9
        assert np.linalg.norm(robot.com(q) - state.com_m) <= 1e-9
        assert state.com_error_m <= 1e-9


def test_inverse_map_round_trips(robot):
    rng = np.random.default_rng(2)
    for _ in range(CONFIGURATIONS):
        q = random_configuration(robot, rng)
        state = robot.pendulum_state(q)
        lower, upper = robot.sub_coms_from_pendulum(state.sagittal, state.frontal)
        true_lower, true_upper = robot.sub_coms(q)
        assert np.linalg.norm(lower - true_lower) <= 1e-9
        assert np.linalg.norm(upper - true_upper) <= 1e-9


def test_planar_map_inverts_pendulum_coordinates():
    rng = np.random.default_rng(3)
    for _ in range(200):
        theta1, theta2 = rng.uniform(-0.6, 0.6, 2)
        d1, d2, l1 = rng.uniform(0.2, 0.8, 3)
        ankle = rng.uniform(-0.5, 0.5, 2)
        lower, upper = planar_sub_coms(theta1, theta2, d1, d2, l1, *ankle)
        state = planar_state(ankle, (0, 0), lower, (0, 0), upper, (0, 0), (0, 0), l1, 1.0)
        assert np.allclose(state.q, [theta1, theta2, d1, d2], atol=1e-12, rtol=0)


def test_rates_equal_finite_differences(robot):
    rng = np.random.default_rng(4)
    step = 1e-6
    for _ in range(CONFIGURATIONS):
        q = random_configuration(robot, rng)
        v = rng.normal(0.0, 0.5, robot.model.nv)
        state = robot.pendulum_state(q, v)
        after = robot.pendulum_state(pin.integrate(robot.model, q, step * v))
        before = robot.pendulum_state(pin.integrate(robot.model, q, -step * v))
        for plane in ("sagittal", "frontal"):
            finite = (after.plane(plane).q - before.plane(plane).q) / (2 * step)
            assert np.abs(state.plane(plane).dq - finite).max() <= 1e-6, plane


def test_sub_com_jacobians_match_finite_differences(robot):
    rng = np.random.default_rng(5)
    q = random_configuration(robot, rng)
    lower_jacobian, upper_jacobian = robot.sub_com_jacobians(q)
    step = 1e-6
    for index in rng.choice(robot.model.nv, 8, replace=False):
        dv = np.zeros(robot.model.nv)
        dv[index] = step
        plus = robot.sub_coms(pin.integrate(robot.model, q, dv))
        minus = robot.sub_coms(pin.integrate(robot.model, q, -dv))
        assert np.allclose((plus[0] - minus[0]) / (2 * step), lower_jacobian[:, index], atol=1e-7)
        assert np.allclose((plus[1] - minus[1]) / (2 * step), upper_jacobian[:, index], atol=1e-7)


def test_residual_is_the_hip_offset_from_the_rod_top(robot):
    q = robot.q_standing
    state = robot.pendulum_state(q)
    hip = robot.hip_point(q)
    for plane, axis in (("sagittal", 0), ("frontal", 1)):
        s = state.plane(plane)
        top = (s.ankle_horizontal_m + s.l1_m * math.sin(s.theta1_rad), s.ankle_vertical_m + s.l1_m * math.cos(s.theta1_rad))
        assert s.residual_horizontal_m == pytest.approx(hip[axis] - top[0], abs=1e-12)
        assert s.residual_vertical_m == pytest.approx(hip[2] - top[1], abs=1e-12)


def test_bent_knees_show_up_in_the_residual(robot):
    """Crouching moves the lower CoM off the ankle-hip line, which the map reports rather than hides."""
    q = robot.q_standing.copy()
    base = robot.pendulum_state(q).sagittal.residual_m
    for leg in robot.config.legs:
        knee = robot.model.parents[robot.model.getJointId(leg.ankle_pitch_joint)]
        index = robot.model.idx_qs[knee]
        low, high = robot.model.lowerPositionLimit[index], robot.model.upperPositionLimit[index]
        q[index] = low + 0.5 * (high - low)
    assert robot.pendulum_state(q).sagittal.residual_m > base + 0.005


def test_pendulum_parameters_describe_the_standing_robot(robot):
    params = robot.pendulum_parameters["sagittal"]
    assert params.m1_kg + params.m2_kg == pytest.approx(robot.total_mass_kg, rel=1e-12)
    state = robot.pendulum_state(robot.q_standing)
    # A humanoid's lower CoM sits in the upper half of the legs, and nobody stands bent over.
    assert 0.5 < state.sagittal.k1 < 0.9
    assert 0.2 < state.sagittal.k2 < 0.8
    assert abs(state.sagittal.theta1_rad) < 0.15
    assert abs(state.frontal.theta1_rad) < 0.02


def test_a_state_keeps_its_values_when_the_robot_is_mapped_again(robot):
    # The map writes into buffers it reuses and reads Pinocchio's CoMs, which the next pass overwrites.
    rng = np.random.default_rng(5)
    q, other = random_configuration(robot, rng), random_configuration(robot, rng)
    state = robot.pendulum_state(q)
    kept = (state.com_m.copy(), state.lower_com_m.copy(), state.upper_com_m.copy(), state.sagittal.q, state.frontal.q)
    robot.pendulum_state(other, rng.normal(0.0, 0.5, robot.model.nv))
    again = (state.com_m, state.lower_com_m, state.upper_com_m, state.sagittal.q, state.frontal.q)
    for before, after in zip(kept, again):
        assert np.array_equal(before, after)
    assert np.linalg.norm(state.com_m - robot.com(other)) > 1e-6


def test_torque_loop_map_equals_the_map_from_the_configuration(robot):
    rng = np.random.default_rng(6)
    q, v = random_configuration(robot, rng), rng.normal(0.0, 0.5, robot.model.nv)
    # The torque loop's pass: joint placements and velocities, and the CoMs in world axes from their Jacobians.
    data, com_data = robot.model.createData(), robot.model.createData()
    pin.forwardKinematics(robot.model, data, q, v)
    com_jacobian = pin.jacobianCenterOfMass(robot.model, com_data, q, True)
    upper_jacobian = pin.getJacobianSubtreeCenterOfMass(robot.model, com_data, robot.waist_joint_id)
    com, upper = com_data.com[0].copy(), com_data.com[robot.waist_joint_id].copy()
    from_motion = robot.pendulum_state_from_motion(data, com, upper, com_jacobian @ v, upper_jacobian @ v)
    direct = robot.pendulum_state(q, v)
    for plane in ("sagittal", "frontal"):
        assert np.allclose(from_motion.plane(plane).q, direct.plane(plane).q, atol=1e-12, rtol=0)
        assert np.allclose(from_motion.plane(plane).dq, direct.plane(plane).dq, atol=1e-9, rtol=0)
    assert np.allclose(from_motion.lower_com_m, direct.lower_com_m, atol=1e-12, rtol=0)


def test_a_copied_robot_maps_from_its_own_pinocchio_data(robot):
    # The map reads Pinocchio's data through views; a copy must read its own data, not the original's.
    rng = np.random.default_rng(7)
    q, other = random_configuration(robot, rng), random_configuration(robot, rng)
    v = rng.normal(0.0, 0.5, robot.model.nv)
    copied = pickle.loads(pickle.dumps(robot))
    robot.pendulum_state(q)
    from_copy, from_robot = copied.pendulum_state(other, v), robot.pendulum_state(other, v)
    for plane in ("sagittal", "frontal"):
        assert np.array_equal(from_copy.plane(plane).q, from_robot.plane(plane).q)
        assert np.array_equal(from_copy.plane(plane).dq, from_robot.plane(plane).dq)
    assert np.allclose(from_copy.com_m, robot.com(other), atol=1e-12, rtol=0)
