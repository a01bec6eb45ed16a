"""The nonlinear MPC's rows and slopes against the pendulum and finite differences, and its place in the robot loop.

Its closed-loop contract (constraints along optimal plans, slack only when the hard problem is infeasible) is tested
with the condensed MPC's in tests/test_mpc.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cached_robot

from dipmpc.limits import planar_limits
from dipmpc.mpc import CONFIGURATIONS, PLANES, BalanceMPC, ObservedPush, PlanarMPC, PlanStatus
from dipmpc.mpc import nonlinear_kernels
from dipmpc.mpc.nonlinear import NonlinearMPC, _Evaluation
from dipmpc.pendulum import ReconfigurablePendulum, forces_and_reaction

FINITE_DIFFERENCE_STEP = 1e-6


def sagittal(robot_name: str = "talos"):
    robot = cached_robot(robot_name)
    return (robot.pendulum_parameters["sagittal"], planar_limits(robot, "sagittal"),
            robot.pendulum_state(robot.q_standing).sagittal.q)  # fmt: skip


def point(params, q, dq, ddq, height_m, force_n):
    dynamics, slopes = np.empty(6), np.empty((6, 12))
    nonlinear_kernels.point_dynamics(
        params.m1_kg, params.m2_kg, params.l1_m, params.gravity_m_s2, params.inertia1_kgm2, params.inertia2_kgm2,
        q, dq, ddq, height_m, force_n, True, dynamics, slopes,
    )  # fmt: skip
    return dynamics, slopes


@pytest.mark.parametrize("height_m", [0.3, 0.9], ids=["on-rod-1", "on-rod-2"])
def test_point_dynamics_are_the_pendulums_less_the_push(height_m):
    """At random states: the generalised forces M q̈ + b less the push's, and the reaction's mass part less the push
    (what the inputs and the ground must supply), as :func:`dipmpc.pendulum.forces_and_reaction` and
    :meth:`~dipmpc.pendulum.ReconfigurablePendulum.push_forces` give them."""
    params = sagittal()[0]
    pendulum = ReconfigurablePendulum(params)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = np.r_[rng.uniform(-0.5, 0.5, 2), rng.uniform(0.3, 0.6, 2)]
        dq, ddq, force = rng.normal(0, 1, 4), rng.normal(0, 5, 4), rng.normal(0, 300)
        dynamics, _ = point(params, q, dq, ddq, height_m, force)
        expected = forces_and_reaction(params, q, dq, ddq)
        expected[:4] -= pendulum.push_forces(q, force, height_m)
        expected[4] -= force
        np.testing.assert_allclose(dynamics, expected, rtol=1e-12, atol=1e-9)


def test_point_dynamics_slopes_are_their_derivatives():
    """The slopes in q, q̇ and q̈ (written by hand in complex form) equal central differences of the dynamics to
    their truncation error."""
    params = sagittal()[0]
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(50):
        x = np.r_[rng.uniform(-0.5, 0.5, 2), rng.uniform(0.3, 0.6, 2), rng.normal(0, 1, 4), rng.normal(0, 5, 4)]
        height, force = rng.choice([0.3, 0.9]), rng.normal(0, 300)
        _, slopes = point(params, x[:4], x[4:8], x[8:], height, force)
        for column in range(12):
            up, down = x.copy(), x.copy()
            up[column] += FINITE_DIFFERENCE_STEP
            down[column] -= FINITE_DIFFERENCE_STEP
            difference = (point(params, up[:4], up[4:8], up[8:], height, force)[0]
                          - point(params, down[:4], down[4:8], down[8:], height, force)[0]) / (2 * FINITE_DIFFERENCE_STEP)  # fmt: skip
            worst = max(worst, float(np.max(np.abs(difference - slopes[:, column]) / (1.0 + np.abs(difference)))))
    assert worst < 1e-6


@pytest.mark.parametrize("strategy", ["ankle", "hip", "full"])
def test_every_rows_slopes_in_the_plan_are_its_derivatives(strategy):
    """Each row of the horizon (point rows at both ends of every interval, with a push on the first intervals and the
    CoP rows tightened later; reach rows halfway and at the ends, with the masses' braking room; the final capture
    point; the CoP now should the push stop), assembled into the QP, has the
    derivatives of its value in every planned acceleration, and the QP's bound is the row linearised about the
    plan."""
    params, limits, nominal = sagittal()
    mpc = NonlinearMPC(params, limits, nominal, strategy, intervals_s=[0.01, 0.02, 0.05, 0.1, 0.2, 0.3],
                       later_cop_margin_m=0.02)  # fmt: skip
    problem = mpc.problem
    rng = np.random.default_rng(2)
    q, dq = nominal + rng.normal(0, 0.05, 4), rng.normal(0, 0.3, 4)
    x0 = np.r_[problem.projection @ (q - nominal), problem.projection @ dq]
    accelerations = rng.normal(0, 2, problem.n_accelerations)
    forces = np.zeros(2 * problem.steps)
    forces[:3] = 300.0
    arguments = (x0, q, dq, rng.normal(0, 1, 4), 0.8, forces, rng.normal(0, 1, 4))
    evaluation = _Evaluation(problem, params)
    evaluation.rows(accelerations, *arguments, True)
    every_row = np.arange(problem.n_rows, dtype=np.int64)
    constraints = np.zeros((problem.n_rows, problem.n_accelerations + problem.n_slacks))
    lower = np.zeros(problem.n_rows)
    nonlinear_kernels.assemble_rows(problem.times_s, problem.n_free, problem.row_node, problem.row_interval,
                                    evaluation.slopes, every_row, accelerations, evaluation.values,
                                    problem.slack_of_row, constraints, lower)  # fmt: skip
    slopes = constraints[:, : problem.n_accelerations]
    differences = np.empty_like(slopes)
    moved = _Evaluation(problem, params)
    for column in range(accelerations.size):
        step = np.zeros_like(accelerations)
        step[column] = FINITE_DIFFERENCE_STEP
        moved.rows(accelerations + step, *arguments, False)
        up = moved.values.copy()
        moved.rows(accelerations - step, *arguments, False)
        differences[:, column] = (up - moved.values) / (2 * FINITE_DIFFERENCE_STEP)
    scale = 1.0 + np.abs(differences).max(axis=1, keepdims=True)
    assert np.max(np.abs(slopes - differences) / scale) < 1e-6
    np.testing.assert_allclose(lower, slopes @ accelerations - evaluation.values, atol=1e-12)
    # Each row gives way through one slack column, and only there.
    assert np.all(constraints[:, problem.n_accelerations :].sum(axis=1) == 1.0)


def test_the_nonlinear_configuration_is_a_drop_in_for_the_planar_and_balance_mpcs():
    """PlanarMPC with the configuration builds the nonlinear MPC, and BalanceMPC plans both planes with it: plans with
    the attributes the robot loop reads, the frontal plane hip-only under ``full``."""
    params, limits, nominal = sagittal()
    assert isinstance(PlanarMPC(params, limits, nominal, "full", **CONFIGURATIONS["nonlinear"]), NonlinearMPC)
    robot = cached_robot("talos")
    mpc = BalanceMPC.for_robot(robot, "full", **CONFIGURATIONS["nonlinear"])
    assert {plane: planar.strategy for plane, planar in mpc.mpcs.items()} == {"sagittal": "full", "frontal": "hip"}
    plan = mpc.solve(robot.pendulum_state(robot.q_standing))
    assert plan.status == PlanStatus.OPTIMAL
    for name in PLANES:
        planar = plan.planes[name]
        q, dq = planar.reference(0.0)
        standing = robot.pendulum_state(robot.q_standing).plane(name)
        np.testing.assert_allclose(q, standing.q, atol=1e-9)
        assert planar.first_acceleration.shape == (4,) and np.all(np.isfinite(planar.first_acceleration))
        assert planar.q.shape == (planar.time_s.size, 4) and planar.inputs.shape == (planar.time_s.size - 1, 4)
        assert planar.solve_time_s > 0.0 and planar.iterations >= 1


@pytest.mark.parametrize("height_m", [0.5, 1.0], ids=["on-rod-1", "on-rod-2"])
def test_an_observed_push_at_its_height_and_friction_shape_the_nonlinear_plan(height_m):
    """BalanceMPC.solve with an ObservedPush: the plan's first inputs are the exact inverse dynamics of what it applies
    now under the push at the height given (not at the CoM's), and with a friction coefficient every node's horizontal
    ground reaction stays within it (the plan reports a ``friction`` slack family, zero here)."""
    robot = cached_robot("talos")
    mu = 0.3
    mpc = BalanceMPC.for_robot(robot, "full", friction_coefficient=mu, **CONFIGURATIONS["nonlinear"])
    state = robot.pendulum_state(robot.q_standing)
    force_n = 150.0
    plan = mpc.solve(state, {"sagittal": ObservedPush(force_n, height_m, 0.05)}).sagittal
    assert set(plan.slack) >= {"cop_now_m", "cop_m", "capture_m", "reach", "friction"}
    assert plan.status == PlanStatus.OPTIMAL, plan.slack
    pendulum = mpc.mpcs["sagittal"].pendulum
    q, dq = state.sagittal.q, state.sagittal.dq
    push = pendulum.push_forces(q, force_n, height_m)
    np.testing.assert_allclose(plan.inputs[0], pendulum.inverse_dynamics(q, dq, plan.first_acceleration, push),
                               atol=1e-6)  # fmt: skip
    assert not np.allclose(push, pendulum.push_forces(q, force_n, pendulum.com(q)[1]))
    forces = plan._push[1]
    for k in range(1, plan.q.shape[0] - 1):
        horizontal, vertical = pendulum.ground_reaction(plan.q[k], plan.dq[k], plan.ddq[k], forces[2 * k])
        assert abs(horizontal) <= mu * vertical + 1e-3 * vertical, k


# How far (rad) the push must move the pendulum from standing (the larger of the lean's and the hip's change): in
# torque mode the inverse dynamics holds the ankles stiffly and the plan takes the push mostly at the hip, the lean
# forward staying within 2 mrad; in position mode the body also leans forward by more than 5 mrad.
LEAST_MOVE_RAD = 0.01
LEAST_POSITION_MODE_LEAN_RAD = 0.005


@pytest.mark.parametrize("actuation", ["torque", "position"])
def test_the_robot_loop_recovers_a_moderate_push_with_the_nonlinear_mpc(actuation):
    """TALOS in MuJoCo under ``full`` with the nonlinear configuration, in either actuation: pushed forward, it neither
    falls nor steps, moves away from standing at the ankle or the hip, and comes back, every command ok and finite."""
    from dipmpc.controller import BalanceController
    from dipmpc.sim import Simulation

    robot = cached_robot("talos")
    controller = BalanceController(robot, "full", actuation=actuation, mpc_options=CONFIGURATIONS["nonlinear"])
    assert all(isinstance(mpc, NonlinearMPC) for mpc in controller.mpc.mpcs.values())
    simulation = Simulation(robot)
    simulation.set_joint_gains(controller.stiffness_nm_rad, controller.damping_nms_rad)
    simulation.reset()
    controller.reset()
    commands = []
    for tick in range(int(round(3.0 / simulation.timestep_s))):
        if tick == int(round(0.5 / simulation.timestep_s)):
            simulation.anchor_feet()
            simulation.push(np.array([120.0, 0.0, 0.0]), 0.1)
        command = controller.step(simulation.q, simulation.v)
        commands.append(command)
        simulation.step(command.tau_ff, command.q_ref, command.v_ref)
        if simulation.fallen:
            break
    assert not simulation.fallen and not simulation.stepped, simulation.fall_reason
    assert all(command.status.ok for command in commands)
    assert all(np.all(np.isfinite(c.tau_ff)) and np.all(np.isfinite(c.q_ref)) for c in commands)
    standing = robot.pendulum_state(robot.q_standing).sagittal
    pendulums = [c.pendulum.sagittal for c in commands if c.pendulum is not None]
    leans = np.array([p.theta1_rad for p in pendulums]) - standing.theta1_rad
    hips = np.array([p.theta2_rad for p in pendulums]) - standing.theta2_rad
    assert max(np.abs(leans).max(), np.abs(hips).max()) > LEAST_MOVE_RAD  # the push did something
    if actuation == "position":
        assert leans.max() > LEAST_POSITION_MODE_LEAN_RAD
    assert abs(leans[-1]) < 0.01 and abs(hips[-1]) < 0.01  # ... and the robot came back
