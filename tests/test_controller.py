"""The robot-loop controller in MuJoCo, in torque and position mode: it stands, never returns NaN, and holds safely on
bad input."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot

from dipmpc.controller import BalanceController, ControllerMode, default_actuation
from dipmpc.sim import Simulation
from dipmpc.wholebody import DynamicsResult, DynamicsStatus

STAND_S = 2.0


def run(robot, controller, seconds, push_n=None, push_at_s=0.5):
    simulation = Simulation(robot)
    simulation.set_joint_gains(controller.stiffness_nm_rad, controller.damping_nms_rad)
    simulation.reset()
    controller.reset()
    commands = []
    for tick in range(int(round(seconds / simulation.timestep_s))):
        if push_n is not None and tick == int(round(push_at_s / simulation.timestep_s)):
            simulation.anchor_feet()
            simulation.push(np.asarray(push_n, dtype=float), 0.1)
        command = controller.step(simulation.q, simulation.v)
        commands.append(command)
        simulation.step(command.tau_ff, command.q_ref, command.v_ref)
        if simulation.fallen:
            break
    return simulation, commands


@pytest.mark.parametrize(
    "strategy, actuation",
    [("pd", None), ("com", "torque"), ("ankle", "torque"), ("hip", "torque"), ("full", "torque"), ("full", "position")],
)
@pytest.mark.parametrize("robot_name", ["talos", "g1"])
def test_robot_stands_still_under_every_strategy(robot_name, strategy, actuation):
    robot = cached_robot(robot_name)
    simulation, commands = run(robot, BalanceController(robot, strategy, actuation=actuation), STAND_S)
    assert not simulation.fallen, simulation.fall_reason
    assert not simulation.stepped
    standing = robot.pendulum_state(robot.q_standing).sagittal
    final = robot.pendulum_state(simulation.q).sagittal
    assert abs(final.theta1_rad - standing.theta1_rad) < 0.01
    assert all(command.status.ok for command in commands)
    assert all(np.all(np.isfinite(c.tau_ff)) and np.all(np.isfinite(c.q_ref)) for c in commands)


def test_full_recovers_a_moderate_push_and_comes_back():
    robot = cached_robot("talos")
    simulation, commands = run(robot, BalanceController(robot, "full"), 3.0, push_n=[120.0, 0.0, 0.0])
    assert not simulation.fallen and not simulation.stepped
    leans = [c.pendulum.sagittal.theta1_rad for c in commands if c.pendulum is not None]
    standing = robot.pendulum_state(robot.q_standing).sagittal.theta1_rad
    assert max(leans) > standing + 0.002  # the push did something
    assert abs(leans[-1] - standing) < 0.01  # ... and the robot came back


def test_bad_numbers_give_a_held_safe_command_not_nan():
    robot = cached_robot("g1")
    controller = BalanceController(robot, "full")
    good = controller.step(robot.q_standing, np.zeros(robot.model.nv))
    q = robot.q_standing.copy()
    q[10] = np.nan
    held = controller.step(q, np.zeros(robot.model.nv))
    assert held.status.mode == ControllerMode.HOLDING and "not finite" in held.status.message
    assert np.array_equal(held.q_ref, good.q_ref)
    assert np.all(np.isfinite(held.tau_ff)) and np.all(held.v_ref == 0.0)
    v = np.full(robot.model.nv, np.inf)
    assert controller.step(robot.q_standing, v).status.mode == ControllerMode.HOLDING


def test_programming_mistakes_raise_clear_errors():
    robot = cached_robot("g1")
    with pytest.raises(ValueError, match="unknown strategy 'lip'"):
        BalanceController(robot, "lip")
    with pytest.raises(ValueError, match="unknown actuation 'velocity'"):
        BalanceController(robot, "full", actuation="velocity")
    with pytest.raises(ValueError, match="'com' is the torque-level"):
        BalanceController(robot, "com", actuation="position")
    controller = BalanceController(robot, "ankle")
    with pytest.raises(ValueError, match="shapes"):
        controller.step(robot.q_standing[:-1], np.zeros(robot.model.nv))


def test_a_robot_leaning_beyond_recovery_is_reported_fallen():
    robot = cached_robot("talos")
    controller = BalanceController(robot, "hip")
    q = robot.q_standing.copy()
    # Tip the whole robot forward about the ankle line by 45 degrees.
    angle = np.pi / 4
    q[3:7] = [0.0, np.sin(angle / 2), 0.0, np.cos(angle / 2)]
    command = controller.step(q, np.zeros(robot.model.nv))
    assert command.status.mode == ControllerMode.FALLEN
    assert np.all(np.isfinite(command.tau_ff))


def test_tied_arms_keep_their_standing_angles():
    robot = cached_robot("talos")
    simulation, commands = run(robot, BalanceController(robot, "full", arms_tied=True), 1.5, push_n=[100.0, 0, 0])
    arm_q = [robot.model.idx_qs[j] - 7 for j in robot.arm_joint_ids if robot.model.nqs[j] == 1]
    for command in commands:
        assert np.allclose(command.q_ref[arm_q], robot.q_standing[7:][arm_q], atol=1e-9)


def test_a_lightly_loaded_leg_holds_its_foot_where_the_ik_anchored_it():
    robot = cached_robot("talos")
    model, data = robot.model, robot.model.createData()
    controller = BalanceController(robot, "full")
    q = robot.q_standing.copy()
    q[1] += 0.02  # the base has run 2 cm to the left of where the feet were planted ...
    v = np.zeros(model.nv)
    v[1] = 0.3  # ... and goes on at 0.3 m/s
    standing_q_ref, standing_v_ref = robot.q_standing[7:].copy(), np.zeros(model.nv - 6)
    left, right = robot.sole_frame_ids
    pin.framesForwardKinematics(model, data, robot.q_standing)
    right_anchor = data.oMf[right].copy()

    q_ref, v_ref = standing_q_ref.copy(), standing_v_ref.copy()
    controller._hold_unloaded_feet(q, v, q_ref, v_ref, left_share=1.0)  # the right foot carries nothing
    held_q = np.concatenate([q[:7], q_ref])
    held_v = np.concatenate([v[:6], v_ref])
    pin.computeJointJacobians(model, data, held_q)
    pin.updateFramePlacements(model, data)
    # One Newton step: the 2 cm error shrinks to its square's order.
    assert np.linalg.norm(pin.log6(data.oMf[right].actInv(right_anchor)).vector) < 0.02 * 0.02
    # At the measured configuration, the leg's velocity references keep the foot still as the base moves.
    pin.computeJointJacobians(model, data, q)
    assert np.linalg.norm(pin.getFrameJacobian(model, data, right, pin.LOCAL) @ held_v) < 1e-6
    right_leg = [model.joints[j].idx_v - 6 for j in model.supports[model.frames[right].parentJoint] if j > 1]
    others = np.setdiff1d(np.arange(model.nv - 6), right_leg)
    assert np.array_equal(q_ref[others], standing_q_ref[others]) and np.array_equal(v_ref[others], 0.0 * v_ref[others])
    assert np.abs(q_ref[right_leg] - standing_q_ref[right_leg]).max() > 0.01  # it did move the leg

    q_ref, v_ref = standing_q_ref.copy(), standing_v_ref.copy()
    controller._hold_unloaded_feet(q, v, q_ref, v_ref, left_share=0.5)  # evenly loaded: the IK's references stand
    assert np.array_equal(q_ref, standing_q_ref) and np.array_equal(v_ref, standing_v_ref)
    with pytest.raises(ValueError, match="foot_hold_share"):
        BalanceController(robot, "full", foot_hold_share=0.8)


def test_between_plans_the_measured_pendulum_state_is_computed_when_read_and_is_the_ticks_own():
    robot = cached_robot("g1")
    controller = BalanceController(robot, "full", mpc_every=5, planning="inline")
    _, commands = run(robot, controller, 0.3, push_n=[0.0, 40.0, 0.0], push_at_s=0.1)
    rng = np.random.default_rng(5)
    q, v = robot.q_standing.copy(), rng.normal(0.0, 0.2, robot.model.nv)
    for tick in range(7):
        command = controller.step(q, v)
        planned = tick % 5 == 0  # a new plan every 5 ticks: its tick needs the state, the others do not
        assert callable(command.measured_pendulum) is not planned
        q_then, v_then = q.copy(), v.copy()
        q[7:] += 0.01  # the caller reuses its buffers: the command's state is the tick's, not theirs
        v += 0.1
        expected = robot.pendulum_state(q_then, v_then)
        for plane in ("sagittal", "frontal"):  # the planning ticks map the torque QP's pass: equal to rounding
            got, want = dataclasses.astuple(command.pendulum.plane(plane)), dataclasses.astuple(expected.plane(plane))
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12), plane
        assert not callable(command.measured_pendulum)  # computed once, then kept
    assert all(c.pendulum is not None for c in commands)


def test_the_sub_com_targets_of_a_plan_are_its_references_placed_on_the_robot():
    """The controller places a new plan's references for every tick until the next plan in one batch: each is what
    the plan's reference at that tick places through the inverse map."""
    robot = cached_robot("talos")
    controller = BalanceController(robot, "full", planning="inline")
    rng = np.random.default_rng(2)
    state = robot.pendulum_state(robot.q_standing, rng.normal(0.0, 0.3, robot.model.nv))
    plan = controller.mpc.solve(state)
    positions, steps, rates, accelerations = controller._planned_sub_coms(plan, state)
    assert positions.shape == (controller.mpc_every + 2, 2, 3)
    for tick, placed in enumerate(positions):
        references = {p: state.plane(p).with_coordinates(*plan.planes[p].reference(tick * controller.tick_s))
                      for p in ("sagittal", "frontal")}  # fmt: skip
        lower, upper = robot.sub_coms_from_pendulum(references["sagittal"], references["frontal"], "sagittal")
        np.testing.assert_allclose(placed, [lower, upper], rtol=0, atol=1e-12)
    h = controller.tick_s
    np.testing.assert_allclose(steps, np.diff(positions, axis=0), atol=1e-15)
    np.testing.assert_allclose(rates * h, steps, atol=1e-15)
    np.testing.assert_allclose(accelerations * h**2, np.diff(steps, axis=0), atol=1e-15)
    assert np.abs(rates).max() > 1e-4  # the plan moves: the comparison above compared motion, not stillness


def test_torque_mode_commands_torques_with_a_light_damping_and_no_stiffness():
    """Robots whose joints all have torque limits default to torque mode: at standing the torques hold the weight
    (gravity compensation with the contact forces the QP shares between the feet), the joint gains add no stiffness,
    and a position-mode controller of the same robot keeps its stiff impedance."""
    robot = cached_robot("talos")
    assert default_actuation(robot) == "torque"
    torque = BalanceController(robot, "full")
    position = BalanceController(robot, "full", actuation="position")
    assert torque.actuation == "torque" and np.all(torque.stiffness_nm_rad == 0.0)
    assert np.all(torque.damping_nms_rad > 0.0) and np.all(torque.damping_nms_rad < position.damping_nms_rad)
    command = torque.step(robot.q_standing, np.zeros(robot.model.nv))
    gravity = torque.ik.feedforward(robot.q_standing).tau_Nm
    legs = np.concatenate([torque.ik._legs[0][0], torque.ik._legs[1][0]]) - 6
    np.testing.assert_allclose(command.tau_ff[legs], gravity[legs], atol=0.05 * np.abs(gravity[legs]).max())
    assert command.status.ok and command.status.dynamics == "solved"


def test_absurd_but_finite_torques_are_held_not_commanded(monkeypatch):
    # A solve gone wrong can give numbers that are finite yet absurd; MuJoCo stops a simulation at 1e10.
    robot = cached_robot("g1")
    controller = BalanceController(robot, "com")
    controller.step(robot.q_standing, np.zeros(robot.model.nv))
    nv = robot.model.nv
    absurd = DynamicsResult(np.full(nv - 6, 1e12), np.zeros(nv), np.zeros((2, 4, 3)), np.zeros((2, 6)), np.zeros(6),
                            DynamicsStatus.SOLVED, 3, 0.0)  # fmt: skip
    monkeypatch.setattr(controller.dynamics, "solve", lambda targets: absurd)
    command = controller.step(robot.q_standing, np.zeros(nv))
    assert command.status.mode == ControllerMode.HOLDING and "beyond 1e9" in command.status.message
    assert np.abs(command.tau_ff).max() < 1e4


def test_a_failed_torque_qp_holds_gravity_compensation_and_says_so(monkeypatch):
    robot = cached_robot("g1")
    controller = BalanceController(robot, "com")
    controller.step(robot.q_standing, np.zeros(robot.model.nv))
    nv = robot.model.nv
    failed = DynamicsResult(np.zeros(nv - 6), np.zeros(nv), np.zeros((2, 4, 3)), np.zeros((2, 6)), np.zeros(6),
                            DynamicsStatus.FAILED, 200, 0.0)  # fmt: skip
    monkeypatch.setattr(controller.dynamics, "solve", lambda targets: failed)
    q = robot.q_standing.copy()
    q[7:] += 0.02
    command = controller.step(q, np.zeros(nv))
    assert command.status.mode == ControllerMode.HOLDING and "inverse dynamics" in command.status.message
    assert np.all(np.isfinite(command.tau_ff)) and np.all(command.v_ref == 0.0)
    # Gravity compensation plus a pull back onto the last safe posture: the torques oppose the joints' offset.
    pull = command.tau_ff - controller.ik.feedforward(q).tau_Nm
    assert np.all(pull <= 1e-9) and pull.min() < 0.0
