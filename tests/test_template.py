"""The template simulator: falls where physics says, stands where it should, same output for the same input."""

import numpy as np
import pytest
from conftest import cached_robot

from dipmpc.limits import planar_limits
from dipmpc.pendulum import ReconfigurablePendulum
from dipmpc.template import Push, TemplateSimulator


def talos_template(plane="sagittal"):
    robot = cached_robot("talos")
    pendulum = ReconfigurablePendulum(robot.pendulum_parameters[plane])
    q0 = robot.pendulum_state(robot.q_standing).plane(plane).q
    return pendulum, planar_limits(robot, plane), q0


def stiff_hold(pendulum, q0, kp=200.0, kd=30.0):
    """Joint-space PD through inverse dynamics: holds the standing pendulum rigidly."""
    return lambda t, q, dq: pendulum.inverse_dynamics(q, dq, kp * (q0 - q) - kd * dq)


def test_standing_still_stays_still_with_the_cop_under_the_com():
    pendulum, limits, q0 = talos_template()
    run = TemplateSimulator(pendulum, limits).run(stiff_hold(pendulum, q0), q0, duration_s=2.0)
    assert run.survived
    assert np.abs(run.q - q0).max() < 1e-9
    assert np.allclose(run.cop_m, pendulum.com(q0)[0], atol=1e-9)


def test_small_push_survived_big_push_tips_the_foot_forward_or_back():
    pendulum, limits, q0 = talos_template()
    simulator = TemplateSimulator(pendulum, limits)
    controller = stiff_hold(pendulum, q0, kp=60.0, kd=25.0)
    assert simulator.run(controller, q0, Push(30.0, height_m=0.8), duration_s=3.0).survived
    forward = simulator.run(controller, q0, Push(400.0, height_m=0.8), duration_s=3.0)
    assert forward.fell and "front edge" in forward.reason
    assert 0.0 < forward.fall_time_s < 0.5
    backward = simulator.run(controller, q0, Push(-400.0, height_m=0.8), duration_s=3.0)
    assert backward.fell and "back edge" in backward.reason


def test_leaving_the_reach_ranges_ends_the_run():
    pendulum, limits, q0 = talos_template()
    crouch = q0.copy()
    crouch[2] = (limits.reach.k1[0] - 0.05) * pendulum.params.l1_m  # below the reachable k1
    run = TemplateSimulator(pendulum, limits).run(stiff_hold(pendulum, crouch), q0, duration_s=2.0)
    assert run.fell and "k1" in run.reason


def test_inputs_are_clipped_to_the_actuator_limits():
    pendulum, limits, q0 = talos_template()
    greedy = lambda t, q, dq: np.array([0.0, 1e4, 0.0, 0.0])  # noqa: E731
    run = TemplateSimulator(pendulum, limits).run(greedy, q0, duration_s=0.05)
    assert np.abs(run.u[:, 1]).max() == pytest.approx(limits.hip_torque_max_nm)


def test_same_inputs_give_the_same_trajectory():
    pendulum, limits, q0 = talos_template("frontal")
    simulator = TemplateSimulator(pendulum, limits)
    runs = [simulator.run(stiff_hold(pendulum, q0, 80, 20), q0, Push(60.0, start_s=0.2), duration_s=1.0) for _ in range(2)]
    assert np.array_equal(runs[0].q, runs[1].q) and np.array_equal(runs[0].cop_m, runs[1].cop_m)
