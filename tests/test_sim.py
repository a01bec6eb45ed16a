"""The MuJoCo simulation: the model mirrors Pinocchio's, the state converts exactly, pushes and falls are seen."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from conftest import CONFIGURED_ROBOTS, cached_robot, random_configuration
from urdf_factory import humanoid_urdf

import dipmpc
from dipmpc.sim import Simulation, build_mujoco_model

# The joint impedance of the posture hold: kp = KP_PER_EFFORT x the joint's effort limit (N m/rad per N m),
# kd = KD_PER_KP_S x kp.
KP_PER_EFFORT, KD_PER_KP_S = 10.0, 0.05


@pytest.fixture(scope="module")
def synthetic_robot(tmp_path_factory) -> dipmpc.Humanoid:
    path = tmp_path_factory.mktemp("urdf") / "synthetic.urdf"
    path.write_text(humanoid_urdf())
    return dipmpc.load_robot(path)


@pytest.fixture(params=[*CONFIGURED_ROBOTS, "synthetic"])
def any_robot(request, synthetic_robot) -> dipmpc.Humanoid:
    return synthetic_robot if request.param == "synthetic" else cached_robot(request.param)


_simulations: dict[str, Simulation] = {}


def simulation(robot: dipmpc.Humanoid) -> Simulation:
    """One simulation per robot for the whole file, reset (and its joint gains cleared) for each test."""
    if robot.name not in _simulations:
        _simulations[robot.name] = Simulation(robot)
    sim = _simulations[robot.name]
    sim.reset()
    sim.set_joint_gains(0.0, 0.0)
    return sim


def static_torques(robot: dipmpc.Humanoid, q: np.ndarray) -> np.ndarray:
    """Joint torques holding ``q`` against gravity, the weight carried by both soles (least-norm wrenches)."""
    model, data = robot.model, robot.data
    gravity = pin.computeGeneralizedGravity(model, data, q)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    jacobian = np.vstack([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED) for f in robot.sole_frame_ids])
    wrenches = np.linalg.lstsq(jacobian[:, :6].T, gravity[:6], rcond=None)[0]
    return gravity[6:] - jacobian[:, 6:].T @ wrenches


class PostureHold:
    """Joint impedance around the standing posture plus its static torques: the benchmark's naive baseline
    (docs/protocol.md)."""

    def __init__(self, sim: Simulation):
        robot = sim.robot
        self.sim, self.q_ref = sim, robot.q_standing[7:]
        self.feed_forward = static_torques(robot, robot.q_standing)
        kp = KP_PER_EFFORT * sim.mujoco_humanoid.effort_limits_nm
        sim.set_joint_gains(kp, KD_PER_KP_S * kp)

    def run(self, duration_s: float, on_step=None) -> None:
        sim = self.sim
        for _ in range(round(duration_s / sim.timestep_s)):
            sim.step(self.feed_forward, self.q_ref)
            if on_step is not None:
                on_step()


def linear_momentum(robot: dipmpc.Humanoid, sim: Simulation) -> np.ndarray:
    """The robot's linear momentum (kg m/s), from Pinocchio at the simulation's state."""
    pin.centerOfMass(robot.model, robot.data, sim.q, sim.v)
    return robot.total_mass_kg * robot.data.vcom[0].copy()


def push_outcome(name: str, force_n: float, settle_s: float = 0.5, after_s: float = 2.4) -> Simulation:
    """Settle, push forward for 0.1 s, and hold the posture for ``after_s`` seconds."""
    sim = simulation(cached_robot(name))
    hold = PostureHold(sim)
    hold.run(settle_s)
    sim.anchor_feet()
    sim.push([force_n, 0.0, 0.0], 0.1)
    hold.run(0.1 + after_s)
    return sim


# --- the model -----------------------------------------------------------------------------------------------


def test_model_mirrors_the_pinocchio_model(any_robot):
    robot = any_robot
    built = simulation(robot).mujoco_humanoid
    model = built.model
    assert model.nq == robot.model.nq and model.nv == robot.model.nv
    assert built.joint_names == tuple(robot.model.names[2:])
    assert model.nu == 2 * len(built.joint_names)  # a motor and an impedance per joint
    for index, name in enumerate(built.joint_names):
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        for actuator in (built.actuator_ids[index], built.impedance_actuator_ids[index]):
            assert model.actuator_trnid[actuator, 0] == joint
        effort = robot.model.effortLimit[6 + index]
        assert built.effort_limits_nm[index] == effort
        assert model.jnt_actfrclimited[joint] and model.jnt_actfrcrange[joint] == pytest.approx([-effort, effort])
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    for geom, foot in zip(built.sole_geom_ids, built.foot_body_ids):
        assert model.geom_bodyid[geom] == foot and model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_BOX


def test_meshes_mujoco_cannot_read_are_replaced_by_capsules():
    talos, icub = (simulation(cached_robot(name)).mujoco_humanoid for name in ("talos", "icub"))
    assert talos.dropped_meshes == () and talos.generated_geom_bodies == ()
    assert talos.model.nmesh > 0
    assert icub.model.nmesh == 0 and all(path.endswith(".dae") for path in icub.dropped_meshes)
    for body in ("chest", "l_lower_leg", "r_hand"):  # trunk, knees and hands can hit the ground
        assert body in icub.generated_geom_bodies


def test_masses_and_coms_match_pinocchio(any_robot):
    robot = any_robot
    sim = simulation(robot)
    rng = np.random.default_rng(1)
    assert sum(sim.model.body_mass) == pytest.approx(robot.total_mass_kg, abs=1e-9)
    for q in (robot.q_standing, random_configuration(robot, rng), random_configuration(robot, rng)):
        sim.set_state(q)
        assert np.abs(sim.data.subtree_com[0] - robot.com(q)).max() <= 1e-6
        pin.forwardKinematics(robot.model, robot.data, q)
        for body in range(1, sim.model.nbody):  # each body's frame is its joint's frame
            joint_id = robot.model.frames[robot.model.getFrameId(sim.model.body(body).name)].parentJoint
            assert np.abs(sim.data.xpos[body] - robot.data.oMi[joint_id].translation).max() <= 1e-9
            assert np.abs(sim.data.xmat[body] - robot.data.oMi[joint_id].rotation.ravel()).max() <= 1e-9


def test_state_round_trips_and_velocities_agree(robot):
    sim = simulation(robot)
    rng = np.random.default_rng(2)
    q = random_configuration(robot, rng)
    q[2] += 1.0
    v = rng.normal(0.0, 1.0, robot.model.nv)
    sim.set_state(q, v)
    assert np.abs(sim.q - q).max() <= 1e-12 and np.abs(sim.v - v).max() <= 1e-12
    pin.forwardKinematics(robot.model, robot.data, q, v)
    mujoco_velocity = np.empty(6)  # angular then linear, world axes, at the body origin
    for joint_id in (1, robot.ankle_joint_ids[0], robot.model.njoints - 1):
        link = next(f.name for f in robot.model.frames if f.parentJoint == joint_id and f.type == pin.FrameType.BODY)
        body = sim.mujoco_humanoid.link_body_ids[link]
        mujoco.mj_objectVelocity(sim.model, sim.data, mujoco.mjtObj.mjOBJ_XBODY, body, mujoco_velocity, 0)
        velocity = pin.getVelocity(robot.model, robot.data, joint_id, pin.LOCAL_WORLD_ALIGNED)
        assert np.abs(mujoco_velocity - np.r_[velocity.angular, velocity.linear]).max() <= 1e-9


# --- standing, pushing, falling ------------------------------------------------------------------------------


def test_posture_hold_stands_for_2_s(any_robot):
    robot = any_robot
    sim = simulation(robot)
    PostureHold(sim).run(2.0)
    assert not sim.fallen, sim.fall_reason
    assert not sim.stepped and sim.foot_edge_lift_m.max() < 0.002
    assert abs(sim.q[2] - robot.q_standing[2]) < 0.01
    left, right = sim.foot_contacts()
    load = left.force_n + right.force_n
    assert load[2] == pytest.approx(robot.total_mass_kg * 9.81, rel=0.01)
    # At rest the centre of pressure lies under the centre of mass.
    assert np.abs(sim.cop_m()[:2] - robot.com(sim.q)[:2]).max() < 0.003


def test_talos_posture_hold_survives_200_n_and_falls_at_300_n():
    """A plain joint PD holding talos survives 200 N x 0.1 s forward and falls at 300 N."""
    survived = push_outcome("talos", 200.0)
    assert not survived.fallen and not survived.stepped
    fell = push_outcome("talos", 300.0)
    assert fell.fallen and fell.fall_time_s > 0.6


def test_falls_are_seen_by_height_tilt_or_ground_contact():
    robot = cached_robot("talos")
    sim = simulation(robot)
    zero = np.zeros(robot.model.nv - 6)
    for _ in range(1500):  # no torque: the robot collapses
        sim.step(zero)
    assert sim.fallen and "base" in sim.fall_reason
    # A body other than the feet on the ground is a fall even with the base high and upright.
    contact_only = Simulation(cached_robot("icub"), fall_height_ratio=0.0, fall_tilt_rad=math.pi)
    for _ in range(1500):
        contact_only.step(np.zeros(contact_only.robot.model.nv - 6))
    assert contact_only.fallen and "touches the ground" in contact_only.fall_reason
    assert contact_only.fall_time_s < 1.5


def test_push_gives_the_impulse_in_the_air():
    robot = cached_robot("g1")
    sim = simulation(robot)
    q = robot.q_standing.copy()
    q[2] += 1.0
    sim.reset(q)
    hold = PostureHold(sim)
    hold.feed_forward[:] = 0.0  # no weight to carry in the air
    before = linear_momentum(robot, sim)
    sim.push([120.0, -50.0, 0.0], 0.1)
    hold.run(0.099)
    assert sim.pushing  # for exactly 100 steps
    hold.run(0.001)
    assert not sim.pushing and not sim.data.xfrc_applied.any()
    hold.run(0.05)
    assert sim.data.ncon == 0
    change = linear_momentum(robot, sim) - before
    # Semi-implicit Euler in joint coordinates conserves momentum only up to O(dt) terms while the joints move
    # (0.1 % here, 0.01 % at a 0.2 ms step).
    assert change == pytest.approx([12.0, -5.0, -robot.total_mass_kg * 9.81 * 0.15], abs=0.02)


def test_push_on_a_standing_robot_adds_the_impulse_to_the_ground_reaction():
    robot = cached_robot("talos")
    sim = simulation(robot)
    hold = PostureHold(sim)
    hold.run(0.5)
    sim.anchor_feet()
    before = linear_momentum(robot, sim)
    ground_impulse = np.zeros(3)

    def add_ground_reaction():
        left, right = sim.foot_contacts()
        ground_impulse[:] += (left.force_n + right.force_n) * sim.timestep_s

    sim.push([150.0, 0.0, 0.0], 0.1)
    hold.run(0.1, on_step=add_ground_reaction)
    change = linear_momentum(robot, sim) - before
    gravity = np.array([0.0, 0.0, -robot.total_mass_kg * 9.81 * 0.1])
    assert change - ground_impulse - gravity == pytest.approx([15.0, 0.0, 0.0], abs=0.02)
    assert sim.foot_slide_m.max() < 0.001 and sim.foot_lift_m.max() < 0.001


def test_default_push_point_is_the_trunk():
    sim = simulation(cached_robot("talos"))
    assert sim.push_point_body == "torso_2_link"
    assert 1.1 < sim.push_point_m()[2] < 1.4
    with pytest.raises(dipmpc.ConfigurationError, match="not a link of the robot.*torso_2_link"):
        sim.push([10.0, 0.0, 0.0], at="torso")


def test_the_robot_knows_the_push_point_without_the_simulation(any_robot):
    # The push benchmark's references (bounds, template) need the point's height without building MuJoCo.
    sim = simulation(any_robot)
    links = sim.mujoco_humanoid.link_body_ids
    upper_joints = set(any_robot.subtree_joint_ids(any_robot.waist_joint_id))
    upper = {links[f.name] for f in any_robot.model.frames if f.parentJoint in upper_joints and f.name in links}
    body = links[any_robot.push_link]
    assert sim.model.body_mass[body] == max(sim.model.body_mass[b] for b in upper)
    assert mujoco.mj_id2name(sim.model, mujoco.mjtObj.mjOBJ_BODY, body) == any_robot.push_link == sim.push_point_body
    assert any_robot.push_point(any_robot.q_standing) == pytest.approx(sim.push_point_m(), abs=1e-9)


def test_foot_motion_is_recorded():
    robot = cached_robot("g1")
    sim = simulation(robot)
    q = robot.q_standing.copy()
    q[0] += 0.01
    q[2] += 0.003
    sim.set_state(q)
    sim.step(np.zeros(robot.model.nv - 6))  # foot motion is checked every few steps
    for _ in range(10):
        sim.step(np.zeros(robot.model.nv - 6))
    assert sim.foot_slide_m == pytest.approx([0.01, 0.01], abs=1e-3)
    assert sim.foot_lift_m == pytest.approx([0.003, 0.003], abs=1e-3)
    assert sim.stepped


def test_joint_impedance_applies_pd_plus_feed_forward_clipped_to_the_effort_limits():
    robot = cached_robot("g1")
    sim = simulation(robot)
    limits = sim.mujoco_humanoid.effort_limits_nm
    sim.step(np.where(np.arange(len(limits)) % 2, 1e4, -1e4))
    assert np.abs(sim.joint_torques_nm) == pytest.approx(limits)
    rng = np.random.default_rng(3)
    q, v = robot.q_standing.copy(), rng.normal(0.0, 0.5, robot.model.nv)
    sim.set_state(q, v)
    kp, kd = rng.uniform(10.0, 50.0, len(limits)), rng.uniform(0.5, 2.0, len(limits))
    sim.set_joint_gains(kp, kd)
    tau, q_ref, v_ref = rng.normal(0.0, 1.0, (3, len(limits)))
    sim.step(tau, q_ref, v_ref)
    expected = tau + kp * (q_ref - q[7:]) + kd * (v_ref - v[6:])
    assert sim.joint_torques_nm == pytest.approx(np.clip(expected, -limits, limits))
    sim.step(1e4 * np.ones(len(limits)), q_ref)
    assert sim.joint_torques_nm == pytest.approx(limits)
    with pytest.raises(ValueError, match="29 joint torques"):
        sim.step(np.zeros(3), q_ref)
    with pytest.raises(ValueError, match="pass q_ref"):
        sim.step(tau)


def test_continuous_joints_are_refused_with_a_fix(tmp_path):
    path = tmp_path / "continuous.urdf"
    neck = '<joint name="neck" type="{}">'
    path.write_text(humanoid_urdf().replace(neck.format("revolute"), neck.format("continuous")))
    with pytest.raises(dipmpc.RobotDescriptionError, match="'neck'.*revolute with limits"):
        build_mujoco_model(dipmpc.load_robot(path))
