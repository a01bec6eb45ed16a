"""Whole-body IK: reachable targets reached with the feet fixed and the limits kept; unreachable ones best effort;
tied arms untouched; feed-forward torques that balance the dynamics (``docs/wholebody.md``)."""

import math

import numpy as np
import pinocchio as pin
import proxsuite
import pytest
from conftest import cached_robot, random_configuration

from dipmpc.wholebody import kernels
from dipmpc.errors import ConfigurationError
from dipmpc.wholebody import IKStatus, IKWeights, WholeBodyIK

SETTLE_DT_S = 0.01  # long ticks: the IK settles in fewer of them


def leaned_targets(robot, theta1_deg=2.0, hip_deg=-6.0, k2_change=0.03, frontal_deg=1.0):
    """Sub-CoM targets of a pendulum state near standing: rod 1 leaned forward and left, rod 2 bent back."""
    state = robot.pendulum_state(robot.q_standing)
    sagittal, frontal = state.sagittal, state.frontal
    theta1 = sagittal.theta1_rad + math.radians(theta1_deg)
    theta2 = theta1 + sagittal.hip_angle_rad + math.radians(hip_deg)
    sagittal = sagittal.with_coordinates((theta1, theta2, sagittal.d1_m, sagittal.d2_m + k2_change * sagittal.l2_m))
    theta1 = frontal.theta1_rad + math.radians(frontal_deg)
    frontal = frontal.with_coordinates((theta1, theta1 + frontal.hip_angle_rad, frontal.d1_m, frontal.d2_m))
    return robot.sub_coms_from_pendulum(sagittal, frontal)


def run(ik, q, lower, upper, ticks, on_tick=None):
    for _ in range(ticks):
        result = ik.solve(q, lower, upper)
        if on_tick is not None:
            on_tick(q, result)
        q = result.q_ref
    return q, result


def sole_drift_m(robot, q):
    return max(
        np.linalg.norm(placement.translation - standing.translation)
        + np.linalg.norm(pin.log3(standing.rotation.T @ placement.rotation))
        for placement, standing in zip(robot.sole_placements(q), robot.sole_placements(robot.q_standing))
    )


@pytest.mark.parametrize("name", ["talos", "g1", "icub"])
def test_reachable_targets_are_reached_with_feet_fixed_and_limits_kept(name):
    robot = cached_robot(name)
    model = robot.model
    ik = WholeBodyIK(robot, dt_s=SETTLE_DT_S)
    lower, upper = leaned_targets(robot)
    worst = {"limit": 0.0, "speed": 0.0}

    def check(q, result):
        assert result.status is IKStatus.SOLVED
        joints = result.q_ref[7:]
        worst["limit"] = max(
            worst["limit"], np.max(model.lowerPositionLimit[7:] - joints), np.max(joints - model.upperPositionLimit[7:])
        )
        worst["speed"] = max(worst["speed"], np.max(np.abs(result.v_ref[6:]) - model.velocityLimit[6:]))

    q, result = run(ik, robot.q_standing, lower, upper, 200, check)
    reached_lower, reached_upper = robot.sub_coms(q)
    assert np.linalg.norm(reached_lower - lower) <= 1e-3
    assert np.linalg.norm(reached_upper - upper) <= 1e-3
    # The start is 1-2 cm away: the test means something only if the IK really moved.
    assert np.linalg.norm(robot.sub_coms(robot.q_standing)[1] - upper) > 0.01
    assert sole_drift_m(robot, q) <= 1e-6
    assert worst["limit"] <= 0.0 and worst["speed"] <= 1e-12
    assert result.com_residual_m <= 1e-3 and np.all(np.isfinite(result.q_ref))


def test_a_smooth_reference_is_tracked_at_1khz_with_the_feet_still():
    robot = cached_robot("talos")
    ik = WholeBodyIK(robot, dt_s=1e-3)
    lower0, upper0 = robot.sub_coms(robot.q_standing)
    q, drift = robot.q_standing, 0.0
    for tick in range(500):
        sway = 0.02 * math.sin(2 * math.pi * tick * 1e-3) * np.array([1.0, 0.5, 0.0])
        result = ik.solve(q, lower0 + 0.5 * sway, upper0 + sway)
        q = result.q_ref
        drift = max(drift, sole_drift_m(robot, q))
        tracking = np.linalg.norm(robot.sub_coms(q)[1] - (upper0 + sway))
        assert tracking <= 1e-3, tick
    assert drift <= 1e-6


def test_feed_forward_velocity_closes_the_lag_of_a_moving_target():
    robot = cached_robot("g1")
    lower0, upper0 = robot.sub_coms(robot.q_standing)
    velocity = np.array([0.05, 0.0, 0.0])  # m/s
    lags = []
    for feed_forward in (None, velocity):
        ik = WholeBodyIK(robot, dt_s=1e-3)
        q = robot.q_standing
        for tick in range(200):
            target = upper0 + velocity * tick * 1e-3
            q = ik.solve(q, lower0, target, upper_com_velocity_m_s=feed_forward).q_ref
        lags.append(np.linalg.norm(robot.sub_coms(q)[1] - (upper0 + velocity * 200 * 1e-3)))
    # Without feed-forward the IK trails by one tick (50 µm); with it, by much less.
    assert lags[1] < 0.2 * lags[0]


def test_arms_tied_leaves_the_arm_joints_untouched():
    robot = cached_robot("talos")
    arms_q = robot.arm_v_indices + 1  # one-dof joints: q index = v index + 1
    q0 = robot.q_standing.copy()
    q0[arms_q] += 0.1 * np.sign(robot.model.upperPositionLimit[arms_q] - q0[arms_q])  # arms away from standing
    free, tied = WholeBodyIK(robot, dt_s=SETTLE_DT_S), WholeBodyIK(robot, arms_tied=True, dt_s=SETTLE_DT_S)
    lower, upper = leaned_targets(robot)
    q_tied, result = run(tied, q0, lower, upper, 100)
    assert np.array_equal(q_tied[arms_q], q0[arms_q])
    assert np.all(result.v_ref[robot.arm_v_indices] == 0.0)
    assert sole_drift_m(robot, q_tied) <= 1e-6
    q_free, _ = run(free, q0, lower, upper, 100)
    assert np.abs(q_free[arms_q] - q0[arms_q]).max() > 1e-3  # free arms do move (toward standing, and to help)


def test_unreachable_targets_give_a_best_effort_and_report_the_residual():
    robot = cached_robot("g1")
    model = robot.model
    ik = WholeBodyIK(robot, dt_s=SETTLE_DT_S)
    lower, upper = robot.sub_coms(robot.q_standing)
    lower, upper = lower + [1.0, 0.0, 0.0], upper + [1.0, 0.0, 2.0]  # a metre ahead, two above: out of reach
    q, result = run(ik, robot.q_standing, lower, upper, 300)
    assert result.status in (IKStatus.SOLVED, IKStatus.MAX_ITERATIONS)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(result.v_ref))
    reached_lower, reached_upper = robot.sub_coms(q)
    # The residual reported is the error that is left (the step is tiny once the IK has given all it can).
    assert np.allclose(result.lower_com_residual_m, lower - reached_lower, atol=2e-3)
    assert np.allclose(result.upper_com_residual_m, upper - reached_upper, atol=2e-3)
    assert result.com_residual_m > 0.5
    assert sole_drift_m(robot, q) <= 1e-6
    assert np.all(q[7:] >= model.lowerPositionLimit[7:]) and np.all(q[7:] <= model.upperPositionLimit[7:])


def test_a_joint_found_outside_its_limits_never_moves_further_out():
    robot = cached_robot("talos")
    model = robot.model
    ik = WholeBodyIK(robot)
    q = robot.q_standing.copy()
    knee = model.idx_qs[model.getJointId("leg_left_4_joint")]
    limit = model.lowerPositionLimit[knee]
    q[knee] = limit - 0.01  # over-stretched
    ik.reset(q)
    lower, upper = robot.sub_coms(q)
    for _ in range(20):
        # Asking to stand taller pulls the knee straighter still; its limit lets it only bend back.
        result = ik.solve(q, lower + [0, 0, 0.05], upper + [0, 0, 0.05])
        assert result.status is IKStatus.SOLVED
        assert result.q_ref[knee] >= min(q[knee], limit)
        q = result.q_ref
    assert q[knee] >= limit


def test_non_finite_input_holds_and_the_next_tick_recovers():
    robot = cached_robot("icub")
    ik = WholeBodyIK(robot)
    lower, upper = robot.sub_coms(robot.q_standing)
    bad = ik.solve(robot.q_standing, lower + [np.nan, 0, 0], upper)
    assert bad.status is IKStatus.INVALID_INPUT
    assert np.array_equal(bad.q_ref, robot.q_standing) and not bad.v_ref.any()
    q_nan = robot.q_standing.copy()
    q_nan[10] = np.inf
    held = ik.solve(q_nan, lower, upper)
    assert held.status is IKStatus.INVALID_INPUT and np.all(np.isfinite(held.q_ref))
    good = ik.solve(robot.q_standing, lower + [0.005, 0, 0], upper)
    assert good.status is IKStatus.SOLVED and np.linalg.norm(good.v_ref) > 0


def test_wrong_shapes_and_names_raise_clear_errors():
    robot = cached_robot("g1")
    ik = WholeBodyIK(robot)
    lower, upper = robot.sub_coms(robot.q_standing)
    with pytest.raises(ValueError, match="q must have shape"):
        ik.solve(robot.q_standing[:-1], lower, upper)
    with pytest.raises(ValueError, match="lower_com_m must be a 3-vector"):
        ik.solve(robot.q_standing, lower[:2], upper)
    with pytest.raises(ConfigurationError, match="not a link of g1"):
        WholeBodyIK(robot, trunk_link="chest")
    with pytest.raises(ValueError, match="trunk_per_rad2"):
        IKWeights(trunk_per_rad2=-1.0)


@pytest.mark.parametrize("name, link", [("talos", "torso_2_link"), ("g1", "torso_link"), ("icub", "chest")])
def test_the_trunk_is_where_arms_and_head_branch_off(name, link):
    assert WholeBodyIK(cached_robot(name)).trunk_link == link


def contact_jacobians(robot, q):
    model, data = robot.model, robot.model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    return [pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED) for f in robot.sole_frame_ids]


@pytest.mark.parametrize("name", ["talos", "g1", "icub"])
def test_feed_forward_torques_and_wrenches_balance_the_dynamics(name):
    robot = cached_robot(name)
    model, data = robot.model, robot.model.createData()
    ik = WholeBodyIK(robot)
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = random_configuration(robot, rng, spread=0.3)
        v = rng.normal(0.0, 0.5, model.nv)
        out = ik.feedforward(q, v)
        left, right = contact_jacobians(robot, q)
        generalised = np.concatenate((np.zeros(6), out.tau_Nm)) + left.T @ out.left_wrench + right.T @ out.right_wrench
        expected = pin.rnea(model, data, q, v, np.zeros(model.nv))
        assert np.abs(generalised - expected).max() <= 1e-8 * max(1.0, np.abs(expected).max())


def test_feed_forward_shares_the_weight_by_where_the_com_is():
    robot = cached_robot("talos")
    ik = WholeBodyIK(robot)
    weight_n = robot.total_mass_kg * 9.81
    standing = ik.feedforward(robot.q_standing)
    assert standing.left_wrench[2] + standing.right_wrench[2] == pytest.approx(weight_n, rel=1e-3)
    assert standing.left_share == pytest.approx(0.5, abs=0.05)
    # Lean the robot over its left foot with the IK: the left sole takes more.
    lower, upper = robot.sub_coms(robot.q_standing)
    q, _ = run(WholeBodyIK(robot, dt_s=SETTLE_DT_S), robot.q_standing, lower + [0, 0.04, 0], upper + [0, 0.06, 0], 100)
    leaning = ik.feedforward(q)
    assert leaning.left_share > 0.7
    assert leaning.left_wrench[2] > 2.0 * leaning.right_wrench[2] > 0.0
    # The ankles hold the sagittal moment of the standing posture's CoM offset, i.e. the torques are not zero.
    assert np.abs(standing.tau_Nm).max() > 1.0


def test_closed_form_ticks_are_the_qp_optimum_and_the_limits_hold_when_proxqp_is_needed():
    """Ticks solved in closed form (TALOS's grippers stand at their limit, so most of these hold a bound) give the
    step ProxQP gives when it solves the same QP tightly; far targets, which the velocity limits cut short, still go
    to ProxQP and keep the limits."""
    robot = cached_robot("talos")
    fast = WholeBodyIK(robot, dt_s=1e-3)
    tight = WholeBodyIK(robot, dt_s=1e-3, eps_abs=1e-11, max_iterations=1000)
    tight._closed_form = False  # always ProxQP
    lower0, upper0 = robot.sub_coms(robot.q_standing)
    q, closed_form = robot.q_standing, 0
    for tick in range(100):
        sway = 0.02 * math.sin(2 * math.pi * tick * 1e-3) * np.array([1.0, 0.5, 0.0])
        targets = (lower0 + 0.5 * sway, upper0 + sway)
        result, reference = fast.solve(q, *targets), tight.solve(q, *targets)
        assert result.status is reference.status is IKStatus.SOLVED
        closed_form += result.iterations == 0
        assert np.abs(result.q_ref - reference.q_ref).max() <= 1e-9
        q = result.q_ref
    assert closed_form >= 90
    # Far targets: the velocity limits bind, ProxQP iterates, and the step stays inside them.
    result = fast.solve(q, lower0 + [0.05, 0, 0], upper0 + [0.1, 0, 0])
    assert result.status is IKStatus.SOLVED and result.iterations > 0
    assert np.all(np.abs(result.v_ref[6:]) <= robot.model.velocityLimit[6:] + 1e-12)



def test_the_closed_form_step_is_the_optimum_of_random_box_qps_or_declines():
    """On random QPs of the IK's shape, many with bounds at zero (joints at a limit): whenever the closed form
    answers, with or without holding joints at bounds, it is the tightly solved optimum; otherwise it declines."""
    ik = WholeBodyIK(cached_robot("g1"))
    n = ik.free_v_indices.size
    rng = np.random.default_rng(3)
    answered = held = 0
    for _ in range(300):
        tasks = 10.0 * rng.normal(size=(9, n))
        hessian, gradient = tasks.T @ tasks + np.eye(n), rng.choice([0.1, 1.0, 10.0]) * rng.normal(size=n)
        equality, target = rng.normal(size=(6, n)), 0.1 * rng.normal(size=6)
        low, high = -rng.uniform(0.0, 3.0, n), rng.uniform(0.0, 3.0, n)
        low[rng.random(n) < 0.2], high[rng.random(n) < 0.2] = 0.0, 0.0
        step = ik._closed_form_step(tasks, 1.0, gradient, equality, target, low, high)
        if step is None:
            continue
        qp = proxsuite.proxqp.dense.QP(n, 6, 0, True)
        qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.max_iter = 1e-12, 0.0, 100000
        qp.init(hessian, gradient, equality, target, None, None, None, low, high)
        qp.solve()
        assert np.abs(step - qp.results.x).max() <= 1e-9
        answered += 1
        held += np.any((step == low) | (step == high))
    assert answered >= 10 and held >= 5

def test_accelerations_and_feedforward_share_kinematics_only_at_the_same_configuration():
    robot = cached_robot("talos")
    model = robot.model
    ik = WholeBodyIK(robot)
    rng = np.random.default_rng(7)
    q = random_configuration(robot, rng, spread=0.2)
    v = rng.normal(0.0, 0.5, model.nv)
    lower, upper = rng.normal(0.0, 0.5, 3), rng.normal(0.0, 0.5, 3)
    accelerations = ik.accelerations(q, v, lower, upper)
    shared = ik.feedforward(q, v, accelerations)
    fresh = WholeBodyIK(robot).feedforward(q.copy(), v, accelerations)
    assert np.array_equal(shared.tau_Nm, fresh.tau_Nm) and shared.left_share == fresh.left_share
    # The same array changed in place is a new configuration.
    q[7:] += 0.05
    moved, fresh = ik.feedforward(q, v, accelerations), WholeBodyIK(robot).feedforward(q.copy(), v, accelerations)
    assert np.array_equal(moved.tau_Nm, fresh.tau_Nm)
    assert np.array_equal(ik.accelerations(q, v, lower, upper), WholeBodyIK(robot).accelerations(q, v, lower, upper))


def test_a_target_left_out_is_the_sub_com_where_it_is_moved_by_its_velocity():
    robot = cached_robot("talos")
    rng = np.random.default_rng(11)
    q = random_configuration(robot, rng, spread=0.1)
    lower, upper = robot.sub_coms(q)
    lower_velocity, upper_velocity = rng.normal(0.0, 0.2, 3), rng.normal(0.0, 0.2, 3)
    ik = WholeBodyIK(robot)
    ik.reset(q)  # the soles' references where q has them
    shifted = ik.solve(q, None, None, lower_velocity, upper_velocity)
    ik.reset(q)
    targeted = ik.solve(q, lower, upper, lower_velocity, upper_velocity)
    assert shifted.status is targeted.status is IKStatus.SOLVED
    np.testing.assert_allclose(shifted.q_ref, targeted.q_ref, rtol=0, atol=1e-12)
    # It did move the sub-CoMs: by the velocities over the tick, to first order.
    moved_lower, moved_upper = robot.sub_coms(shifted.q_ref)
    dt = 1e-3
    assert np.linalg.norm(moved_lower - lower - dt * lower_velocity) < 0.2 * dt * np.linalg.norm(lower_velocity)
    assert np.linalg.norm(moved_upper - upper - dt * upper_velocity) < 0.2 * dt * np.linalg.norm(upper_velocity)
    ik.reset(q)
    held = ik.solve(q, None, None)
    assert held.status is IKStatus.SOLVED and np.linalg.norm(held.lower_com_residual_m) < 1e-6


def test_the_low_rank_equality_qp_meets_its_kkt_conditions_as_the_dense_solve_does():
    """The IK's and the acceleration QP's solve (damping plus a few rows, by the Woodbury identity) meets the KKT
    conditions to round-off, on random problems of their shapes, strongly weighted rows included, and agrees with
    the dense KKT solve (to its own accuracy on the ill-conditioned ones); it declines, rather than answer, when the
    equality rows are dependent."""
    rng = np.random.default_rng(11)
    # With rows weighted 1e3 the KKT matrix's condition is ~1e10: both solves are then only that accurate (measured
    # against 40-digit arithmetic, both err by up to 4e-8), so they agree to 1e-6 there.
    for rows_count, n, weight, agreement in ((9, 32, 1.0, 1e-12), (15, 38, 1e3, 1e-6), (9, 23, 1e-2, 1e-12)):
        for _ in range(20):
            rows = weight * rng.normal(size=(rows_count, n))
            damping = rng.uniform(0.1, 10.0)
            linear, equality, target = rng.normal(size=n), rng.normal(size=(6, n)), rng.normal(size=6)
            solved, x, multipliers = kernels.low_rank_equality_qp(damping, rows, linear, equality, target)
            assert solved
            hessian = damping * np.eye(n) + rows.T @ rows
            stationarity = hessian @ x + equality.T @ multipliers - linear
            size = np.abs(hessian).max() * np.abs(x).max() + np.abs(linear).max()
            assert np.abs(stationarity).max() <= 1e-13 * size
            assert np.abs(equality @ x - target).max() <= 1e-12 * (np.abs(equality).max() * np.abs(x).max() + 1.0)
            kkt = np.block([[hessian, equality.T], [equality, np.zeros((6, 6))]])
            dense = np.linalg.solve(kkt, np.concatenate([linear, target]))
            assert np.abs(x - dense[:n]).max() <= agreement * np.abs(dense[:n]).max()
    equality[5] = equality[4]
    assert not kernels.low_rank_equality_qp(1.0, rows, linear, equality, target)[0]


@pytest.mark.parametrize("reference", [pin.LOCAL, pin.LOCAL_WORLD_ALIGNED])
def test_a_sole_jacobians_base_columns_are_inverted_exactly(reference):
    robot = cached_robot("talos")
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(5)
    for _ in range(5):
        pin.computeJointJacobians(model, data, random_configuration(robot, rng))
        pin.updateFramePlacements(model, data)
        block = pin.getFrameJacobian(model, data, robot.sole_frame_ids[0], reference)[:, :6]
        np.testing.assert_allclose(kernels._base_block_inverse(block) @ block, np.eye(6), atol=1e-12)


@pytest.mark.parametrize("robot_name, arms_tied", [("talos", True), ("g1", False)])
def test_the_planned_accelerations_keep_both_soles_still_and_give_the_sub_coms_what_they_ask(robot_name, arms_tied):
    """From a moving, bent configuration, the acceleration QP's answer leaves both soles unaccelerated (their
    classical acceleration, computed afresh by Pinocchio, is zero) and gives the sub-CoMs nearly the horizontal
    accelerations asked for (within 5 % of the request; their vertical ones the legs trade against each other)."""
    robot = cached_robot(robot_name)
    model = robot.model
    ik = WholeBodyIK(robot, arms_tied=arms_tied)
    rng = np.random.default_rng(9)
    q = random_configuration(robot, rng, spread=0.1)
    v = rng.normal(0.0, 0.3, model.nv)
    lower, upper = np.array([0.05, -0.02, 0.01]), np.array([0.2, 0.1, -0.05])
    a = ik.accelerations(q, v, lower, upper, posture_gains=(0.0, 0.0), trunk_gains=(0.0, 0.0))
    data = model.createData()
    pin.forwardKinematics(model, data, q, v, a)
    for sole in robot.sole_frame_ids:
        drift = pin.getFrameClassicalAcceleration(model, data, sole, pin.LOCAL_WORLD_ALIGNED).vector
        assert np.abs(drift).max() <= 1e-9
    if arms_tied:
        assert np.all(a[robot.arm_v_indices] == 0.0)
    # The sub-CoMs' accelerations: the whole CoM's and the upper body's subtree, from the same pass.
    pin.centerOfMass(model, data, q, v, a, True)
    upper_acceleration = data.oMi[robot.waist_joint_id].rotation @ data.acom[robot.waist_joint_id]
    lower_acceleration = (robot.total_mass_kg * data.acom[0] - robot.upper_mass_kg * upper_acceleration) / robot.lower_mass_kg
    np.testing.assert_allclose(lower_acceleration[:2], lower[:2], atol=0.05 * np.abs(lower).max())
    np.testing.assert_allclose(upper_acceleration[:2], upper[:2], atol=0.05 * np.abs(upper).max())


def test_the_compiled_rotation_and_placement_logs_are_pinocchios():
    """The IK kernel's own log3 and log6 (the trunk's and soles' errors) agree with Pinocchio's, for small errors
    as the IK sees them, large ones, and rotations within 1e-5 rad of π, where the usual formula fails."""
    rng = np.random.default_rng(2)
    angles = [0.0, 1e-9, 1e-5, 1e-3, 0.3, 2.0, math.pi - 1e-2, math.pi - 1e-5, math.pi]
    for angle in angles:
        for _ in range(5):
            axis = rng.normal(size=3)
            rotation = pin.exp3(angle * axis / np.linalg.norm(axis))
            expected = pin.log3(rotation)
            found = kernels.rotation_log(rotation)
            if angle > math.pi - 1e-4:  # ω and -ω are the same rotation at π
                assert min(np.abs(found - expected).max(), np.abs(found + expected).max()) <= 1e-6
            else:
                assert np.abs(found - expected).max() <= 1e-12
            placement, reference = pin.SE3.Random(), pin.SE3(rotation, rng.normal(size=3))
            reference = placement * reference
            if angle <= math.pi - 1e-2:
                np.testing.assert_allclose(kernels.placement_error(placement.homogeneous, reference.homogeneous),
                                           pin.log6(placement.actInv(reference)).vector, atol=1e-11)  # fmt: skip


@pytest.mark.parametrize("reference", [pin.LOCAL, pin.LOCAL_WORLD_ALIGNED])
def test_frame_jacobians_from_the_joints_jacobians_are_pinocchios(reference):
    """The kernels' frame Jacobians (the IK's trunk and soles, the shared kinematics' soles) are Pinocchio's, from
    the same pass, at random configurations."""
    robot = cached_robot("talos")
    model, data = robot.model, robot.model.createData()
    ik = WholeBodyIK(robot)
    rng = np.random.default_rng(4)
    out = np.zeros((6, model.nv))
    for _ in range(5):
        pin.jacobianCenterOfMass(model, data, random_configuration(robot, rng), True)
        for row, frame_id in enumerate((ik.trunk_frame_id, *robot.sole_frame_ids)):
            placement = pin.updateFramePlacement(model, data, frame_id).homogeneous
            kernels.frame_jacobian(data.J, placement, ik._frame_supports[row], reference == pin.LOCAL, out)
            np.testing.assert_allclose(out, pin.getFrameJacobian(model, data, frame_id, reference), atol=1e-13)
