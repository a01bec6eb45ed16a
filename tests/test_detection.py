"""Detection of URDFs written the ways real ones are: each case of tests/urdf_factory.py that detection must handle
itself, and what it says of it in ``robot.config.description``."""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from urdf_factory import FOOT_BOX_CENTRE_M, FOOT_BOX_SIZE_M, humanoid_urdf, write_package

import dipmpc
from dipmpc.bench.push_recovery import robot_labels
from dipmpc.bench.report import format_markdown
from dipmpc.sim import build_mujoco_model

# What the synthetic robot is, upright: the sole box and the masses above and below the waist.
SOLE_X_M = (FOOT_BOX_CENTRE_M[0] - FOOT_BOX_SIZE_M[0] / 2, FOOT_BOX_CENTRE_M[0] + FOOT_BOX_SIZE_M[0] / 2)
SOLE_HALF_WIDTH_M = FOOT_BOX_SIZE_M[1] / 2
UPPER_MASS_KG = 8.0 + 1.0 + 2 * 1.5


def _load(tmp_path: Path, text: str) -> dipmpc.Humanoid:
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return dipmpc.load_robot(path)


def _assert_stands(robot: dipmpc.Humanoid) -> None:
    """Soles flat on the ground pointing forward, every joint in its limits, the CoM over the soles' middle."""
    q = robot.q_standing
    for placement in robot.sole_placements(q):
        assert abs(placement.translation[2]) < 1e-9
        assert np.allclose(placement.rotation, np.eye(3), atol=1e-8)
    model = robot.model
    assert np.all(q[7:] >= model.lowerPositionLimit[7:] - 1e-9)
    assert np.all(q[7:] <= model.upperPositionLimit[7:] + 1e-9)
    polygon = robot.support_polygon(q)
    com = robot.com(q)
    assert polygon[:, 0].min() < com[0] < polygon[:, 0].max()
    assert abs(com[1]) < 1e-6


def test_a_root_fixed_to_the_world_is_freed_and_said(tmp_path):
    robot = _load(tmp_path, humanoid_urdf(fixed_to_world=True))
    assert robot.model.joints[1].shortname() == "JointModelFreeFlyer"
    assert robot.description.root_link == "pelvis"
    assert "dropped the joint 'world_joint' that fixed 'pelvis' to the world" in robot.config.description
    reference = _load(tmp_path, humanoid_urdf())
    assert robot.total_mass_kg == pytest.approx(reference.total_mass_kg)
    assert np.allclose(robot.com(robot.q_standing), reference.com(reference.q_standing))


@pytest.mark.parametrize("knee_limits", [(0.0, 2.2), (0.2, 2.2), (-2.2, 0.0)])
def test_a_zero_posture_at_or_outside_the_knee_limits_stands_with_the_knees_bent(tmp_path, knee_limits):
    robot = _load(tmp_path, humanoid_urdf(knee_limits=knee_limits))
    _assert_stands(robot)
    knee = robot.model.getJointId("left_knee")
    bend = robot.q_standing[robot.model.idx_qs[knee]]
    low, high = knee_limits
    # Bent into the range, at least the margin off its limits and off straight, but only slightly.
    assert low + 0.049 < bend < high - 0.049 and abs(bend) > 0.049
    assert abs(bend) < max(abs(low), abs(high), 0.05) + 0.1
    # The CoM stands over the middle of the soles, not just inside them.
    sole = robot.sole_placements(robot.q_standing)[0].act(np.array([0.5 * sum(robot.config.sole_x_m), 0.0, 0.0]))
    assert robot.com(robot.q_standing)[0] == pytest.approx(sole[0], abs=1e-4)
    assert "standing posture" in robot.config.description and "knees bent" in robot.config.description


@pytest.mark.parametrize("y_up, says_y_up", [(False, None), (True, None), (False, True)],
                         ids=["z-up file", "y-up file", "z-up file that says y-up"])  # fmt: skip
def test_collada_feet_of_its_own_package_give_the_sole(tmp_path, y_up, says_y_up):
    urdf = write_package(tmp_path, humanoid_urdf(foot_geometry="mesh"), y_up=y_up, says_y_up=says_y_up)
    robot = dipmpc.load_robot(urdf)
    # A file that says y-up but is placed as written (as icub-models places iCub's feet) is read as written, and
    # detection says so; turned, its foot would be 0.06 m long and 0.2 m tall.
    assert ("read as written" in robot.config.description) == (says_y_up is True)
    assert robot.config.sole_x_m == pytest.approx(SOLE_X_M, abs=1e-6)
    assert robot.config.sole_y_m == pytest.approx((-SOLE_HALF_WIDTH_M, SOLE_HALF_WIDTH_M), abs=1e-6)
    folder = tmp_path / "synthetic_description"
    assert f"package://synthetic_description is {folder}" in robot.config.description
    assert "foot.dae" in robot.config.description
    _assert_stands(robot)


def test_a_package_that_cannot_be_found_is_named_in_the_error(tmp_path):
    with pytest.raises(dipmpc.RobotDescriptionError) as error:
        _load(tmp_path, humanoid_urdf(foot_geometry="mesh"))
    message = str(error.value)
    assert "no collision or visual geometry" in message and "sole_x_m=" in message
    assert "package://synthetic_description" in message


def test_a_robot_without_foot_geometry_is_refused_with_the_fix(tmp_path):
    with pytest.raises(dipmpc.RobotDescriptionError, match=r"foot link 'left_ankle_roll_link' has no collision or "
                                                           r"visual geometry.*sole_x_m=\(min, max\)"):  # fmt: skip
        _load(tmp_path, humanoid_urdf(foot_geometry="none"))
    # ... and naming the sole makes it load.
    path = tmp_path / "robot.urdf"
    leg = {"sole_offset_m": (0.0, 0.0, -0.07)}
    robot = dipmpc.load_robot(path, sole_x_m=(-0.05, 0.1), sole_y_m=(-0.04, 0.04), left_leg=leg, right_leg=leg)
    assert robot.config.sole_x_m == (-0.05, 0.1)


def test_a_trunk_at_the_root_is_re_rooted_at_the_pelvis(tmp_path):
    robot = _load(tmp_path, humanoid_urdf(trunk_as_root=True))
    assert robot.description.root_link == "pelvis"
    assert robot.config.waist_joint == "waist"
    assert robot.upper_mass_kg == pytest.approx(UPPER_MASS_KG)
    assert "made 'pelvis' the floating base" in robot.config.description
    assert "waist 'waist': the first joint on the chain from the pelvis 'pelvis' to the head 'head'" in (
        robot.config.description
    )
    # The same robot as when the pelvis is the root: same CoM and sub-CoMs at the same joint angles.
    reference = _load(tmp_path, humanoid_urdf())
    assert robot.total_mass_kg == pytest.approx(reference.total_mass_kg)
    rng = np.random.default_rng(3)
    for _ in range(5):
        angles = {name: rng.uniform(-0.5, 0.5) for name in reference.model.names[2:]}
        q_ref = reference.configuration_from_joints(angles, reference.q_standing)
        # The URDF's waist turns the pelvis under the trunk: the same posture is the reference's waist angle negated.
        q = robot.configuration_from_joints(angles | {"waist": -angles["waist"]}, robot.q_standing)
        for humanoid, config in ((reference, q_ref), (robot, q)):
            pin.framesForwardKinematics(humanoid.model, humanoid.data, config)
        foot = "left_ankle_roll_link"
        lower, upper = (reference.data.oMf[reference.model.getFrameId(foot)].actInv(c) for c in reference.sub_coms(q_ref))
        lower2, upper2 = (robot.data.oMf[robot.model.getFrameId(foot)].actInv(c) for c in robot.sub_coms(q))
        assert np.allclose(lower, lower2, atol=1e-12) and np.allclose(upper, upper2, atol=1e-12)


@pytest.mark.parametrize(
    "rotation, up, forward",
    [
        (pin.rpy.rpyToMatrix(-np.pi / 2, 0.0, 0.0), "+y", "+x"),  # y up, x forward (the OpenSim convention)
        (pin.rpy.rpyToMatrix(0.0, 0.0, np.pi / 2), "+z", "+y"),  # z up, facing y
        (pin.rpy.rpyToMatrix(0.0, -np.pi / 2, np.pi), "+x", "-x"),  # lying on its back, head along x
    ],
    ids=["y up", "facing y", "head along x"],
)
def test_a_zero_posture_not_upright_is_turned_upright(tmp_path, rotation, up, forward):
    robot = _load(tmp_path, humanoid_urdf(base_rotation=rotation))
    _assert_stands(robot)
    assert robot.config.waist_joint == "waist"
    assert robot.config.left_leg.hip_pitch_joint == "left_hip_pitch"
    assert robot.config.sole_x_m == pytest.approx(SOLE_X_M, abs=1e-9)
    assert robot.upper_mass_kg == pytest.approx(UPPER_MASS_KG)
    assert "turned the base link 'pelvis'" in robot.config.description
    # The head stands above the pelvis, the left foot on the left.
    q = robot.q_standing
    assert robot.head_point(q)[2] > robot.hip_point(q)[2] + 0.3
    assert robot.sole_placements(q)[0].translation[1] > 0.05


def test_a_robot_whose_legs_point_nowhere_says_which_axes_were_tried(tmp_path):
    with pytest.raises(dipmpc.RobotDescriptionError, match="with any axis of the base as up"):
        _load(tmp_path, humanoid_urdf(legs=1))


def test_massless_moving_links_get_a_gram_in_mujoco_and_the_mass_stays(tmp_path):
    robot = _load(tmp_path, humanoid_urdf(fingers=3))
    simulated = build_mujoco_model(robot)
    assert len(simulated.massless_bodies) == 6
    assert any("6 massless moving bodies" in note for note in simulated.notes)
    total = float(simulated.model.body_subtreemass[0])
    assert total == pytest.approx(robot.total_mass_kg, rel=0.01)
    assert total > robot.total_mass_kg  # the grams are there, and they are all that was added
    assert total - robot.total_mass_kg == pytest.approx(6 * 1e-3)


def test_joints_that_move_nothing_need_no_torque_limit_for_torque_mode(tmp_path):
    from dipmpc.controller import default_actuation

    # Fingers without inertia or effort (as Romeo's hands are written) leave the robot in torque mode ...
    assert default_actuation(_load(tmp_path, humanoid_urdf(fingers=3, finger_effort_nm=0.0))) == "torque"
    # ... a joint that carries mass without a torque limit does not.
    assert default_actuation(_load(tmp_path, humanoid_urdf(ankle_effort_nm=0.0))) == "position"


def test_standing_torques_balance_the_weight_above_the_ankles(tmp_path):
    robot = _load(tmp_path, humanoid_urdf())
    torques = robot.standing_torques_nm()
    model, q = robot.model, robot.q_standing
    ankles = [model.idx_vs[j] - 6 for j in robot.ankle_joint_ids]
    # Everything but the feet hangs on the two ankle pitch joints: their torques sum to its weight's moment.
    pin.centerOfMass(model, robot.data, q)
    pin.computeSubtreeMasses(model, robot.data)
    feet = [model.frames[f].parentJoint for f in robot.sole_frame_ids]
    feet_mass = sum(robot.data.mass[j] for j in feet)
    feet_com = sum(robot.data.mass[j] * robot.data.oMi[j].act(robot.data.com[j]) for j in feet) / feet_mass
    above_mass = robot.total_mass_kg - feet_mass
    above_x = (robot.total_mass_kg * robot.com(q)[0] - feet_mass * feet_com[0]) / above_mass
    moment = above_mass * 9.81 * (above_x - robot.ankle_point(q)[0])
    assert abs(sum(torques[i] for i in ankles)) == pytest.approx(abs(moment), rel=1e-3)
    share, joint = robot.standing_torque_share()
    assert share == pytest.approx(np.max(np.abs(torques)) / 100.0)
    weak_share, weak_joint = _load(tmp_path, humanoid_urdf(ankle_effort_nm=0.01)).standing_torque_share()
    assert weak_share > 10.0 and "ankle" in weak_joint


def test_the_push_command_says_when_standing_saturates_the_torques(tmp_path, capsys):
    from dipmpc.cli import main

    path = tmp_path / "weak.urdf"
    path.write_text(humanoid_urdf(ankle_effort_nm=1.0, name="weak"))
    status = main(["push", str(path), "--impulse", "0", "--strategy", "pd", "--settle", "0.02", "--observe", "0.02",
                   "--duration", "0.01"])  # fmt: skip
    output = capsys.readouterr().out
    assert status == 0
    assert "weak: standing alone takes" in output and "small pushes saturate its torques" in output


def test_tables_name_robots_by_their_urdf_name(tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    first.mkdir(), second.mkdir()
    robots = {}
    for folder, name in ((first, "alpha"), (second, "alpha")):
        (folder / "robot.urdf").write_text(humanoid_urdf(name=name))
    (tmp_path / "beta.urdf").write_text(humanoid_urdf(name="beta"))
    for path in (first / "robot.urdf", second / "robot.urdf", tmp_path / "beta.urdf"):
        robots[str(path)] = dipmpc.load_robot(path)
    labels = robot_labels(robots)
    assert labels[str(tmp_path / "beta.urdf")] == "beta"
    # Two robots that share a name and a file name are told apart by their folders.
    assert labels[str(first / "robot.urdf")] == "alpha (a/robot.urdf)"
    assert labels[str(second / "robot.urdf")] == "alpha (b/robot.urdf)"
    assert str(tmp_path) not in " ".join(labels.values())


def test_the_first_failure_says_when_the_torques_saturated():
    row = {
        "robot": "weak", "direction": "forward", "strategy": "full", "j_max_ns": 1.0, "censored": False,
        "monotone": True, "ankle_bound_ns": 10.0, "j_max_over_ankle_bound": 0.1, "ankle_hip_bound_ns": 12.0,
        "j_max_over_ankle_hip_bound": 0.08, "trials": 3, "first_failure_ns": 2.0,
        "first_failure_reason": "fell at 1.50 s: base tilted 60 degrees", "push_duration_s": 0.1,
        "at_first_failure": {"max_torque_ratio": 1.0},
    }
    results = {
        "command": "dipmpc bench push", "push_points": {},
        "protocol": {"settle_s": 1.0, "push_duration_s": 0.1, "observe_s": 4.0, "resolution_ns": 1.0},
        "rows": [row, {**row, "strategy": "pd", "at_first_failure": {"max_torque_ratio": 0.5}},
                 {**row, "strategy": "hip", "first_failure_ns": 8.0}],  # saturated, but not by a small push
    }
    text = format_markdown(results)
    assert text.count("joint torques saturated under a small push (0.20 of the ankle bound, max |torque| / limit "
                      "1.00)") == 1


def test_the_pendulum_command_shows_what_detection_decided(tmp_path, capsys):
    from dipmpc.cli import main

    path = tmp_path / "robot.urdf"
    path.write_text(humanoid_urdf(fixed_to_world=True))
    assert main(["pendulum", str(path)]) == 0
    output = capsys.readouterr().out
    assert output.startswith("synthetic: ") and "dropped the joint 'world_joint'" in output
