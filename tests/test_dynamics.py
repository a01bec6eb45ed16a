"""The torque-level whole-body QP: its solutions meet their constraints, the closed form is ProxQP's optimum, feasible
targets are met, and the soles' contact model and the external-force observer are what they say."""

import copy
import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot, random_configuration

import dipmpc
from dipmpc.bounds import ankle_bound_ns, push_geometry
from dipmpc.sim import Simulation
from dipmpc.wholebody import (
    DynamicsStatus,
    DynamicsTargets,
    DynamicsWeights,
    ExternalWrenchObserver,
    InverseDynamics,
    SoleContacts,
)
from dipmpc.wholebody.ik import MAX_INNER_ITERATIONS


def near_standing(robot, rng, spread=0.15):
    """A configuration near the standing posture with the soles where they stand, and a random velocity."""
    q = random_configuration(robot, rng, spread)
    q[:7] = robot.q_standing[:7]
    v = rng.normal(0.0, 0.3, robot.model.nv)
    return q, v


def random_targets(rng, pushed=False):
    return DynamicsTargets(
        com_acceleration=rng.normal(0.0, 3.0, 3), relative_acceleration=rng.normal(0.0, 3.0, 3),
        trunk_rotation=pin.exp3(rng.normal(0.0, 0.2, 3)), posture_q=None,
        external_force_n=np.array([rng.normal(0, 150), rng.normal(0, 150), 0.0]) if pushed else None,
        external_point_m=np.array([0.0, 0.0, 1.2]) if pushed else None,
    )  # fmt: skip


def check_solution(dynamics, result, targets, tolerance=1e-6):
    """Everything the QP holds hard, on the generalised accelerations, torques and corner forces it returned."""
    state, model = dynamics.state, dynamics.robot.model
    nv = model.nv
    forces = result.corner_forces_n.reshape(8, 3)
    contact = state.contact @ forces.ravel()
    external = np.zeros(nv)
    if targets.external_force_n is not None:
        data = model.createData()
        pin.computeJointJacobians(model, data, state.q)
        pin.updateFramePlacements(model, data)
        trunk = data.oMf[dynamics.trunk_frame_id]
        jacobian = pin.getFrameJacobian(model, data, dynamics.trunk_frame_id, pin.LOCAL_WORLD_ALIGNED)
        arm = targets.external_point_m - trunk.translation
        external = (jacobian[:3] - pin.skew(arm) @ jacobian[3:]).T @ targets.external_force_n
    # The equations of motion, all nv rows, with the torques on the actuated ones.
    generalised = np.concatenate([np.zeros(6), result.tau_Nm])
    residual = state.mass_matrix @ result.accelerations + state.bias - generalised - contact - external
    assert np.abs(residual).max() < tolerance * 1e3
    # Both soles held: their accelerations are the hold's targets.
    kp, kd = dynamics.sole_gains
    sole_targets = kp * state.sole_errors - kd * state.sole_velocities - state.sole_drifts
    np.testing.assert_allclose(state.sole_jacobians @ result.accelerations, sole_targets, atol=tolerance * 100)
    # Each corner force inside the friction pyramid (never pulling), each sole's CoP inside its rectangle.
    axis_friction = dynamics.contacts.axis_friction_coefficient
    assert np.all(forces[:, 2] >= -tolerance)
    assert np.all(np.abs(forces[:, :2]) <= axis_friction * forces[:, 2:3] + tolerance)
    # Each sole's least load is carried straight down, a quarter at each corner: its sideways force within the
    # friction of its load above the least one.
    least = dynamics.contacts.min_normal_force_n
    assert np.all(forces[:, 2] >= least / 4 - tolerance)
    for sole in range(2):
        total = forces[4 * sole : 4 * sole + 4].sum(axis=0)
        assert np.all(np.abs(total[:2]) <= axis_friction * (total[2] - least) + tolerance)
    corners = dynamics.contacts.corners_m
    for sole in range(2):
        load = forces[4 * sole : 4 * sole + 4, 2]
        assert load.sum() >= dynamics.contacts.min_normal_force_n - tolerance
        local_cop = (load[:, None] * corners).sum(axis=0) / load.sum()
        assert corners[:, 0].min() - 1e-9 <= local_cop[0] <= corners[:, 0].max() + 1e-9
        assert corners[:, 1].min() - 1e-9 <= local_cop[1] <= corners[:, 1].max() + 1e-9
    # The joints' torque limits.
    assert np.all(np.abs(result.tau_Nm) <= model.effortLimit[6:] * (1 + 1e-9) + tolerance)


@pytest.mark.parametrize("robot_name", ["talos", "g1"])
def test_solutions_meet_every_hard_constraint_at_random_states(robot_name):
    robot = cached_robot(robot_name)
    dynamics = InverseDynamics(robot)
    rng = np.random.default_rng(3)
    for trial in range(12):
        q, v = near_standing(robot, rng)
        targets = random_targets(rng, pushed=trial % 2 == 1)
        dynamics.update(q, v)
        result = dynamics.solve(targets)
        assert result.status in (DynamicsStatus.SOLVED, DynamicsStatus.RELAXED), result.status
        check_solution(dynamics, result, targets)


@pytest.mark.parametrize("robot_name", ["talos", "g1"])
def test_the_pendulum_state_from_the_ticks_pass_is_the_robots_map(robot_name):
    # The torque loop maps the robot onto its pendulum from InverseDynamics.update's pass, not one of its own.
    robot = cached_robot(robot_name)
    dynamics = InverseDynamics(robot)
    rng = np.random.default_rng(5)
    for _ in range(4):
        q = random_configuration(robot, rng, spread=0.3)
        v = rng.normal(0.0, 0.5, robot.model.nv)
        dynamics.update(q, v)
        shared, own = dynamics.pendulum_state(), robot.pendulum_state(q, v)
        for plane in ("sagittal", "frontal"):
            np.testing.assert_allclose(shared.plane(plane).q, own.plane(plane).q, atol=1e-12)
            np.testing.assert_allclose(shared.plane(plane).dq, own.plane(plane).dq, atol=1e-12)
        np.testing.assert_allclose(shared.upper_com_m, own.upper_com_m, atol=1e-12)


def test_a_copied_qp_computes_its_state_from_its_own_pinocchio_data():
    # update reads Pinocchio's data through views; a copy must read its own data, not the original's.
    robot = cached_robot("talos")
    original = InverseDynamics(robot)
    rng = np.random.default_rng(8)
    original.update(*near_standing(robot, rng))
    copied, fresh = copy.deepcopy(original), InverseDynamics(robot)
    q, v = near_standing(robot, rng)
    copied.update(q, v)
    fresh.update(q, v)
    for name in ("com", "upper_com", "com_velocity", "upper_com_velocity", "lower_com", "ankle_point", "sole_errors"):
        np.testing.assert_allclose(getattr(copied.state, name), getattr(fresh.state, name), atol=1e-12, err_msg=name)
    np.testing.assert_allclose(copied.pendulum_state().sagittal.dq, fresh.pendulum_state().sagittal.dq, atol=1e-12)


def test_the_closed_form_is_proxqps_optimum():
    robot = cached_robot("talos")
    closed, reference = InverseDynamics(robot), InverseDynamics(robot)
    reference.closed_form = False
    rng = np.random.default_rng(5)
    solved_in_closed_form = 0
    for _ in range(10):
        q, v = near_standing(robot, rng)
        targets = random_targets(rng)
        for dynamics in (closed, reference):
            dynamics.update(q, v)
        # The closed form takes over from the second tick of a workspace on: solve twice.
        closed.solve(targets)
        fast, slow = closed.solve(targets), reference.solve(targets)
        solved_in_closed_form += fast.iterations == 0
        np.testing.assert_allclose(fast.tau_Nm, slow.tau_Nm, atol=2e-3 * robot.model.effortLimit[6:].max())
        np.testing.assert_allclose(fast.sole_wrenches, slow.sole_wrenches, atol=0.5)
    assert solved_in_closed_form >= 8


@pytest.mark.parametrize("robot_name", ["talos", "g1"])
def test_a_sole_the_push_unloads_is_asked_for_no_sideways_force(robot_name):
    """Pushed sideways hard, the QP leaves the trailing sole its least load only, and that sole no friction: should
    the ground not bear the few newtons, the foot misses no sideways force the torques counted on (it would slide)."""
    robot = cached_robot(robot_name)
    dynamics = InverseDynamics(robot)
    dynamics.update(robot.q_standing, np.zeros(robot.model.nv))
    weight = robot.total_mass_kg * 9.81
    # A sideways push at the trunk, 0.4 m above the CoM.
    targets = DynamicsTargets(external_force_n=np.array([0.0, 0.15 * weight, 0.0]),
                              external_point_m=robot.com(robot.q_standing) + np.array([0.0, 0.0, 0.4]))  # fmt: skip
    result = dynamics.solve(targets)
    assert result.status is DynamicsStatus.SOLVED
    loads = result.sole_wrenches[:, 2]
    trailing = int(np.argmin(loads))
    assert loads[trailing] == pytest.approx(dynamics.contacts.min_normal_force_n, abs=1e-4)
    assert np.abs(result.sole_wrenches[trailing, :2]).max() < 1e-4
    # The loaded sole takes the push's sideways force.
    assert -result.sole_wrenches[1 - trailing, 1] > 0.05 * weight
    check_solution(dynamics, result, targets)


def test_a_pushed_robot_leaves_its_qp_to_proxqp_on_few_ticks():
    """G1 pushed forward with half its ankle-only bound: a tick whose closed-form search misses the optimum goes to
    ProxQP (hundreds of µs more). The ticks after one start from ProxQP's active set and find it again; from none,
    they missed it on 82 ticks of the recovery's first 1.5 s."""
    robot = cached_robot("g1")
    simulation = Simulation(robot)
    controller = dipmpc.BalanceController(robot, "full", tick_s=simulation.timestep_s, actuation="torque",
                                          planning="inline")  # fmt: skip
    simulation.set_joint_gains(controller.stiffness_nm_rad, controller.damping_nms_rad)
    solve, by_proxqp = controller.dynamics.solve, []

    def counted(targets):
        result = solve(targets)
        by_proxqp.append(result.iterations > 0)
        return result

    controller.dynamics.solve = counted
    impulse_ns = 0.5 * ankle_bound_ns(push_geometry(robot, "forward"), 0.1)
    for tick in range(2500):
        if tick == 1000:
            simulation.push(np.array([impulse_ns / 0.1, 0.0, 0.0]), 0.1)
        command = controller.step(simulation.q, simulation.v)
        simulation.step(command.tau_ff, command.q_ref, command.v_ref)
    assert not simulation.fallen and not simulation.stepped
    assert sum(by_proxqp[1:]) <= 5, f"{sum(by_proxqp[1:])} of {len(by_proxqp) - 1} ticks went to ProxQP"


def test_feasible_targets_are_met():
    """At standing, small CoM and shape accelerations are within every limit: with the other tasks' weights small,
    the QP realises them (the default weights trade a few percent of them for a still posture)."""
    robot = cached_robot("talos")
    dynamics = InverseDynamics(robot, weights=DynamicsWeights(trunk=0.0, posture=1e-4, force=1e-9))
    state = dynamics.update(robot.q_standing, np.zeros(robot.model.nv))
    com, relative = np.array([0.2, -0.1, 0.05]), np.array([-0.3, 0.2, 0.1])
    result = dynamics.solve(DynamicsTargets(com_acceleration=com, relative_acceleration=relative))
    forces = result.corner_forces_n.reshape(8, 3).sum(axis=0)
    achieved_com = forces / robot.total_mass_kg + np.array([0.0, 0.0, -9.81])
    upper = state.upper_jacobian @ result.accelerations + state.upper_drift
    lower = (robot.total_mass_kg * achieved_com - robot.upper_mass_kg * upper) / robot.lower_mass_kg
    np.testing.assert_allclose(achieved_com, com, atol=2e-3)
    np.testing.assert_allclose(upper - lower, relative, atol=2e-3)


def test_the_whole_coms_task_weighs_more_along_x():
    """A CoM acceleration the contacts cannot give, against a shape task that pulls the other way: the heavier
    forward weight trades the shape for the CoM along x only."""
    robot = cached_robot("talos")
    errors = {}
    for factor in (1.0, 5.0):
        dynamics = InverseDynamics(robot, weights=DynamicsWeights(com_x_factor=factor))
        dynamics.update(robot.q_standing, np.zeros(robot.model.nv))
        com = np.array([3.0, 3.0, 0.0])
        shape = np.array([-6.0, -6.0, 0.0])
        result = dynamics.solve(DynamicsTargets(com_acceleration=com, relative_acceleration=shape))
        achieved = result.corner_forces_n.reshape(8, 3).sum(axis=0) / robot.total_mass_kg + np.array([0.0, 0.0, -9.81])
        errors[factor] = np.abs(achieved - com)
    assert errors[5.0][0] < 0.6 * errors[1.0][0]
    assert errors[5.0][1] == pytest.approx(errors[1.0][1], rel=0.1)


def test_standing_torques_hold_the_weight_like_gravity_compensation():
    robot = cached_robot("g1")
    dynamics = InverseDynamics(robot)
    dynamics.update(robot.q_standing, np.zeros(robot.model.nv))
    result = dynamics.solve(DynamicsTargets(com_acceleration=np.zeros(3)))
    # The ground carries the weight, shared by the feet.
    assert result.sole_wrenches[:, 2].sum() == pytest.approx(robot.total_mass_kg * 9.81, rel=1e-3)
    assert 0.4 < result.left_share < 0.6
    assert np.abs(result.accelerations).max() < 1e-3


def test_sole_contacts_pyramid_and_errors():
    robot = cached_robot("talos")
    contacts = SoleContacts.for_robot(robot, friction_coefficient=0.6, facets=4, cop_margin_m=0.01)
    # Every edge lies on the cone of μ and inside every face.
    edges = contacts.generators
    assert np.allclose(np.hypot(edges[0], edges[1]), 0.6 * edges[2])
    assert np.all(contacts.cone_rows @ edges <= 1e-12)
    assert contacts.axis_friction_coefficient == pytest.approx(0.6 * math.cos(math.pi / 4))
    assert contacts.corners_m[:, 0].max() == pytest.approx(robot.config.sole_x_m[1] - 0.01)
    assert contacts.min_normal_force_n == pytest.approx(0.005 * robot.total_mass_kg * 9.81)
    with pytest.raises(ValueError, match="friction_coefficient"):
        SoleContacts.for_robot(robot, friction_coefficient=0.0)
    with pytest.raises(ValueError, match="facets"):
        SoleContacts.for_robot(robot, facets=6)
    with pytest.raises(ValueError, match="cop_margin_m"):
        SoleContacts.for_robot(robot, cop_margin_m=0.2)


def run_observed(robot, seconds, force_n=None, start_s=0.3, duration_s=10.0):
    """Stand ``robot`` under the torque QP in MuJoCo, optionally pushed by a constant force at its trunk; returns the
    observer's estimates per tick and the tick the push began."""
    simulation = Simulation(robot)
    simulation.reset()
    simulation.set_joint_gains(0.0, 0.0)
    dynamics = InverseDynamics(robot)
    observer = ExternalWrenchObserver(robot.total_mass_kg, simulation.timestep_s)
    standing_com = robot.com(robot.q_standing)
    estimates, push_tick = [], round(start_s / simulation.timestep_s)
    for tick in range(round(seconds / simulation.timestep_s)):
        if force_n is not None and tick == push_tick:
            simulation.push(np.asarray(force_n, dtype=float), duration_s)
        state = dynamics.update(simulation.q, simulation.v)
        observer.update(state)
        estimates.append((observer.force_n.copy(), observer.push_height_above_com_m(), state.com.copy()))
        targets = DynamicsTargets(com_acceleration=30.0 * (standing_com - state.com) - 11.0 * state.com_velocity)
        result = dynamics.solve(targets)
        observer.commanded(result.contact_momentum_rate)
        simulation.step(result.tau_Nm)
    return estimates, push_tick, simulation


def test_the_observer_sees_a_steady_push_within_ten_percent_in_a_fifth_of_a_second():
    robot = cached_robot("talos")
    force = np.array([60.0, -40.0, 0.0])
    estimates, push_tick, simulation = run_observed(robot, 0.6, force)
    push_height = simulation.push_point_m()[2]
    seen, height, com = estimates[push_tick + 200]
    assert np.linalg.norm(seen[:2] - force[:2]) < 0.1 * np.linalg.norm(force)
    assert height == pytest.approx(push_height - com[2], abs=0.05)


def test_the_observer_sees_no_push_when_nothing_pushes():
    robot = cached_robot("talos")
    estimates, _, simulation = run_observed(robot, 10.0)
    assert not simulation.fallen
    assert max(np.hypot(f[0], f[1]) for f, _, _ in estimates[50:]) < 5.0


def test_a_tick_whose_qp_has_no_solution_ends_within_its_iteration_caps():
    # Arm and trunk joints a millimetre from their upper limits, moving towards them at 3 rad/s, with a twentieth of
    # their torque: they cannot brake in time, so the QP has no solution until its joint limits are relaxed. With
    # ProxQP's default inner cap that tick took 15 000 iterations; the caps bound every attempt.
    robot = dipmpc.load_robot("talos")
    model = robot.model
    model.effortLimit[6:] *= 0.05
    dynamics = InverseDynamics(robot)
    q, v = robot.q_standing.copy(), np.zeros(model.nv)
    for joint in range(2, model.njoints):
        if model.names[joint].startswith(("arm", "torso")):
            q[model.joints[joint].idx_q] = model.upperPositionLimit[model.joints[joint].idx_q] - 1e-3
            v[model.joints[joint].idx_v] = 3.0
    dynamics.update(q, v)
    targets = DynamicsTargets(com_acceleration=np.zeros(3))
    result = dynamics.solve(targets)
    assert result.status is DynamicsStatus.RELAXED
    assert result.iterations <= 3 * dynamics._max_iterations * MAX_INNER_ITERATIONS
    assert np.all(np.isfinite(result.tau_Nm))
    assert np.all(np.abs(result.tau_Nm) <= model.effortLimit[6:] * (1 + 1e-9) + 1e-6)
