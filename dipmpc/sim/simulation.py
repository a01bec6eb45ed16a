"""A humanoid in MuJoCo, stepped with joint torques, with state in and out in Pinocchio's conventions.

Pinocchio and MuJoCo describe the floating base differently; this class converts exactly:

- position: Pinocchio ``q[:7] = [x, y, z, qx, qy, qz, qw]``, MuJoCo ``qpos[:7] = [x, y, z, qw, qx, qy, qz]``;
- velocity: Pinocchio's ``v[:6]`` is the base's linear and angular velocity, both expressed in the base frame;
  MuJoCo's free joint ``qvel[:6]`` is the linear velocity of the base origin in the world frame followed by the
  angular velocity in the base frame. So ``v[:3] = Rᵀ qvel[:3]`` and ``v[3:6] = qvel[3:6]``.

Joint coordinates are mapped by name (:class:`~dipmpc.sim.model.MujocoHumanoid`).

Contact forces are those of the last :meth:`Simulation.step`, solved at the state the step started from (one
time step old). Falls and foot motion are checked every 10 ms (:data:`MONITOR_PERIOD_S`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ..errors import ConfigurationError
from ..humanoid import Humanoid
from .model import ModelOptions, build_mujoco_model

# Falls and foot motion are checked every 10 ms: often enough for motions that take tenths of a second, and it
# keeps their cost (a dozen µs) out of most steps.
MONITOR_PERIOD_S = 0.01
# Defaults of the fall and stepping criteria (the benchmark protocol, docs/protocol.md).
DEFAULT_FALL_HEIGHT_RATIO = 0.5
DEFAULT_FALL_TILT_RAD = math.pi / 3.0
DEFAULT_STEPPING_TOLERANCE_M = 0.005


@dataclass(frozen=True)
class FootContact:
    """The ground's action on one foot, summed over its contact points.

    Attributes:
        force_n: Total contact force on the foot (N, world frame).
        cop_m: Centre of pressure on the ground plane (m, world frame); ``None`` when the foot bears no load.
    """

    force_n: np.ndarray
    cop_m: np.ndarray | None


class Simulation:
    """A humanoid standing on flat ground in MuJoCo, driven by joint torques.

    Args:
        robot: The humanoid, from :func:`dipmpc.load_robot`.
        timestep_s: Simulation time step (s).
        push_body: URDF link pushed by :meth:`push` by default, at the CoM of the body carrying it. Default: the
            heaviest body of the upper body (TALOS: ``torso_2_link``, G1: ``torso_link``, iCub: ``chest``).
        fall_height_ratio: The robot has fallen when its base is lower than this fraction of its standing height.
        fall_tilt_rad: The robot has fallen when its base's z axis tilts more than this from the vertical (rad).
        stepping_tolerance_m: The robot has stepped when a sole has slid on the ground further than this, or
            lifted off as a whole by more than this, since :meth:`reset` or :meth:`anchor_feet` (m).
        options: Physical choices of the MuJoCo model (armature, friction, ...).

    Attributes:
        robot: The humanoid.
        mujoco_humanoid: The MuJoCo model and its index maps.
        model, data: MuJoCo's model and data (read them freely; write through this class).
        push_point_body: Name of the body :meth:`push` pushes by default.
        fallen, fall_reason, fall_time_s: Whether the robot has fallen since :meth:`reset`, why and when (s): its
            base below ``fall_height_ratio`` of its standing height, tilted beyond ``fall_tilt_rad``, or a body
            other than the feet touching the ground. Latched until the next reset.
        foot_slide_m, foot_lift_m, foot_edge_lift_m: Per foot (left, right), since the feet were anchored, the
            largest horizontal displacement of the lowest sole corner (where the foot touches the ground), rise
            of the lowest sole corner (the whole foot off the ground) and rise of the highest sole corner (heel
            or toe lifted), in metres.
    """

    def __init__(
        self,
        robot: Humanoid,
        timestep_s: float = 0.001,
        *,
        push_body: str | None = None,
        fall_height_ratio: float = DEFAULT_FALL_HEIGHT_RATIO,
        fall_tilt_rad: float = DEFAULT_FALL_TILT_RAD,
        stepping_tolerance_m: float = DEFAULT_STEPPING_TOLERANCE_M,
        options: ModelOptions | None = None,
    ):
        self.robot = robot
        self.mujoco_humanoid = build_mujoco_model(robot, timestep_s, options)
        sim = self.mujoco_humanoid
        self.model = sim.model
        self.data = mujoco.MjData(self.model)
        self.timestep_s = float(self.model.opt.timestep)
        self._qpos_indices, self._dof_indices = _as_slice(sim.qpos_indices), _as_slice(sim.dof_indices)
        self._ctrl, self._actuator_indices = self.data.ctrl, _as_slice(sim.actuator_ids)
        self._impedance_indices = _as_slice(sim.impedance_actuator_ids)
        self._kd = np.zeros(len(sim.joint_names))
        self._impedance_on = False
        self._monitor_period_steps = max(1, round(MONITOR_PERIOD_S / self.timestep_s))
        self._steps_to_monitor = self._monitor_period_steps
        self._num_joints = len(sim.joint_names)
        self._base_quat_inverse = np.empty(4)
        self.fall_height_m = fall_height_ratio * float(robot.q_standing[2])
        self._min_base_z_axis_height = math.cos(fall_tilt_rad)
        self.stepping_tolerance_m = float(stepping_tolerance_m)
        # Which geoms may touch the ground without the robot having fallen: the ground itself and the soles.
        self._may_touch_ground = np.zeros(self.model.ngeom, dtype=bool)
        self._may_touch_ground[[sim.ground_geom_id, *sim.sole_geom_ids]] = True
        self._sole_geom_ids = np.array(sim.sole_geom_ids)
        (x_low, x_high), (y_low, y_high) = robot.config.sole_x_m, robot.config.sole_y_m
        # Sole corners in each sole box's frame (the box centre sits half its height above the sole plane).
        half_height = float(self.model.geom_size[sim.sole_geom_ids[0], 2])
        centre_x, centre_y = 0.5 * (x_low + x_high), 0.5 * (y_low + y_high)
        self._sole_corners = np.array(
            [[x - centre_x, y - centre_y, -half_height] for x in (x_low, x_high) for y in (y_low, y_high)]
        )
        self._anchored_corners = np.zeros((2, 4, 3))
        self._feet = np.arange(2)
        self._push_steps_left = 0
        self.push_point_body = robot.push_link if push_body is None else push_body
        self._push_body_id = self._body_id(self.push_point_body)
        self.reset()

    # --- state -----------------------------------------------------------------------------------------------

    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        """Put the robot at ``q`` (standing posture by default) with velocity ``v`` (zero by default), at time 0.

        Clears torques, pushes and the fall and foot-motion records, keeps the joint gains; the feet are anchored
        where ``q`` puts them.
        """
        mujoco.mj_resetData(self.model, self.data)
        self.set_state(self.robot.q_standing if q is None else q, v)
        self._push_steps_left = 0
        self._steps_to_monitor = self._monitor_period_steps
        self.fallen = False
        self.fall_reason: str | None = None
        self.fall_time_s: float | None = None
        self.anchor_feet()

    def set_state(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Set configuration ``q`` (Pinocchio's, nq) and velocity ``v`` (Pinocchio's, nv; zero if omitted)."""
        model = self.robot.model
        q = np.asarray(q, dtype=float)
        if q.shape != (model.nq,):
            raise ValueError(f"q must have shape ({model.nq},) for {self.robot.name}, got {q.shape}")
        v = np.zeros(model.nv) if v is None else np.asarray(v, dtype=float)
        if v.shape != (model.nv,):
            raise ValueError(f"v must have shape ({model.nv},) for {self.robot.name}, got {v.shape}")
        qpos, qvel = self.data.qpos, self.data.qvel
        quaternion = q[[6, 3, 4, 5]]
        qpos[:3] = q[:3]
        qpos[3:7] = quaternion / np.linalg.norm(quaternion)
        qpos[self._qpos_indices] = q[7:]
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, qpos[3:7])
        qvel[:3] = rotation.reshape(3, 3) @ v[:3]
        qvel[3:6] = v[3:6]
        qvel[self._dof_indices] = v[6:]
        mujoco.mj_forward(self.model, self.data)

    @property
    def q(self) -> np.ndarray:
        """Configuration in Pinocchio's convention (a new array, nq)."""
        qpos = self.data.qpos
        q = np.empty(self.robot.model.nq)
        q[:3] = qpos[:3]
        q[3:6] = qpos[4:7]
        q[6] = qpos[3]
        q[7:] = qpos[self._qpos_indices]
        return q

    @property
    def v(self) -> np.ndarray:
        """Velocity in Pinocchio's convention (a new array, nv): base twist in the base frame, then joints."""
        qvel = self.data.qvel
        v = np.empty(self.robot.model.nv)
        mujoco.mju_negQuat(self._base_quat_inverse, self.data.qpos[3:7])
        mujoco.mju_rotVecQuat(v[:3], qvel[:3], self._base_quat_inverse)
        v[3:6] = qvel[3:6]
        v[6:] = qvel[self._dof_indices]
        return v

    @property
    def time_s(self) -> float:
        """Simulated time since :meth:`reset` (s)."""
        return float(self.data.time)

    # --- stepping --------------------------------------------------------------------------------------------

    def set_joint_gains(self, kp: np.ndarray, kd: np.ndarray) -> None:
        """Gains of the joint impedance that :meth:`step` runs inside the physics (zero after construction).

        Args:
            kp: Stiffness of each joint (N m/rad, Pinocchio's joint order), or one value for all.
            kd: Damping of each joint (N m s/rad), or one value for all.
        """
        kp = np.broadcast_to(np.asarray(kp, dtype=float), (self._num_joints,))
        kd = np.broadcast_to(np.asarray(kd, dtype=float), (self._num_joints,))
        if (kp < 0.0).any() or (kd < 0.0).any():
            raise ValueError("joint gains kp and kd must be non-negative")
        impedances = self.mujoco_humanoid.impedance_actuator_ids
        self.model.actuator_gainprm[impedances, 0] = kp
        self.model.actuator_biasprm[impedances, 1] = -kp
        self.model.actuator_biasprm[impedances, 2] = -kd
        self._kd = kd.copy()
        self._impedance_on = bool(kp.any() or kd.any())

    def step(self, tau: np.ndarray, q_ref: np.ndarray | None = None, v_ref: np.ndarray | None = None) -> None:
        """Advance one time step with joint torques ``tau`` and, once gains are set, a joint impedance.

        The joints receive ``tau + kp (q_ref - q) + kd (v_ref - q̇)`` (N m, Pinocchio's joint order, nv - 6
        values each), clipped to the URDF effort limits (:attr:`joint_torques_nm` shows what acted). MuJoCo
        evaluates the impedance within the step, its damping implicitly, as a joint drive's fast inner loop
        would: it stays stable with damping that a PD computed outside, once per step, could not afford.

        Args:
            tau: Feed-forward joint torques (N m).
            q_ref: Joint position references (rad or m); required once :meth:`set_joint_gains` set gains.
            v_ref: Joint velocity references (rad/s or m/s); zero if omitted.
        """
        if len(tau) != self._num_joints:
            raise ValueError(f"tau must have {self._num_joints} joint torques for {self.robot.name}, got {len(tau)}")
        if self._impedance_on:
            if q_ref is None:
                raise ValueError("joint gains are set: pass q_ref, or call set_joint_gains(0, 0) to drive torques only")
            self._ctrl[self._impedance_indices] = q_ref
            if v_ref is not None:
                tau = tau + self._kd * v_ref
        self._ctrl[self._actuator_indices] = tau
        mujoco.mj_step(self.model, self.data)
        if self._push_steps_left:
            self._push_steps_left -= 1
            if not self._push_steps_left:
                self.data.xfrc_applied[self._push_body_id, :3] = 0.0
        self._steps_to_monitor -= 1
        if not self._steps_to_monitor:
            self._steps_to_monitor = self._monitor_period_steps
            if not self.fallen:
                self._detect_fall()
            self._track_feet()

    @property
    def joint_torques_nm(self) -> np.ndarray:
        """Joint torques applied in the last step, motor and impedance, after clipping (N m, Pinocchio's order)."""
        return self.data.qfrc_actuator[self._dof_indices].copy()

    def push(self, force_n: np.ndarray, duration_s: float = 0.1, at: str | None = None) -> None:
        """Push the robot from the next step on with a constant force, for ``duration_s`` seconds.

        The force acts at the centre of mass of the body carrying link ``at`` (default :attr:`push_point_body`)
        and follows that point as the robot moves; the impulse is ``force_n · duration_s`` rounded to whole time
        steps. A new push replaces one in progress.

        Args:
            force_n: Force in the world frame (N), e.g. ``[200, 0, 0]`` to push forward (the benchmark pushes
                horizontally).
            duration_s: How long the force acts (s).
            at: URDF link whose body is pushed.
        """
        force = np.asarray(force_n, dtype=float)
        if force.shape != (3,):
            raise ValueError(f"force_n must be a 3-vector in newtons (world frame), got shape {force.shape}")
        steps = round(duration_s / self.timestep_s)
        if steps < 1:
            raise ValueError(f"duration_s = {duration_s} is shorter than one time step ({self.timestep_s} s)")
        self.data.xfrc_applied[self._push_body_id, :3] = 0.0
        self._push_body_id = self._body_id(self.push_point_body if at is None else at)
        self.data.xfrc_applied[self._push_body_id, :3] = force
        self._push_steps_left = steps

    @property
    def pushing(self) -> bool:
        """Whether a push is in progress."""
        return self._push_steps_left > 0

    def push_point_m(self, at: str | None = None) -> np.ndarray:
        """World position (m) of the point :meth:`push` pushes: the CoM of the body carrying link ``at``."""
        return self.data.xipos[self._body_id(self.push_point_body if at is None else at)].copy()

    def _body_id(self, link: str) -> int:
        try:
            return self.mujoco_humanoid.link_body_ids[link]
        except KeyError:
            raise ConfigurationError(
                f"cannot push {self.robot.name} at {link!r}: it is not a link of the robot. "
                f"Pass one of {', '.join(sorted(self.mujoco_humanoid.link_body_ids))}"
            ) from None

    # --- monitoring ------------------------------------------------------------------------------------------

    def _detect_fall(self) -> None:
        qpos, data = self.data.qpos, self.data
        x, y = qpos[4], qpos[5]
        reason = None
        if qpos[2] < self.fall_height_m:
            reason = f"base height {qpos[2]:.3f} m below {self.fall_height_m:.3f} m"
        elif 1.0 - 2.0 * (x * x + y * y) < self._min_base_z_axis_height:  # the base z axis' vertical component
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))
            reason = f"base tilted {tilt:.0f} degrees"
        elif data.ncon and not self._may_touch_ground[data.contact.geom[: data.ncon]].all():
            geoms = data.contact.geom[: data.ncon].ravel()
            body = self.model.geom_bodyid[geoms[~self._may_touch_ground[geoms]][0]]
            reason = f"{mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, body)} touches the ground"
        if reason is not None:
            self.fallen, self.fall_reason, self.fall_time_s = True, reason, self.time_s

    def _sole_corners_world(self) -> np.ndarray:
        """Corners of both sole rectangles (2 x 4 x 3, m, world frame)."""
        data = self.data
        rotations = data.geom_xmat[self._sole_geom_ids].reshape(2, 3, 3)
        return data.geom_xpos[self._sole_geom_ids][:, None, :] + self._sole_corners @ rotations.transpose(0, 2, 1)

    def anchor_feet(self) -> None:
        """Take the feet's current placement as the reference of the foot motion records, and clear them."""
        self._anchored_corners = self._sole_corners_world()
        self.foot_slide_m = np.zeros(2)
        self.foot_lift_m = np.zeros(2)
        self.foot_edge_lift_m = np.zeros(2)

    def _track_feet(self) -> None:
        corners = self._sole_corners_world()
        moved = corners - self._anchored_corners
        # A foot slides where it touches the ground: at its lowest corner. The others also move when it tips.
        lowest = corners[:, :, 2].argmin(axis=1)
        slide = np.hypot(moved[self._feet, lowest, 0], moved[self._feet, lowest, 1])
        rise = moved[:, :, 2]
        np.maximum(self.foot_slide_m, slide, out=self.foot_slide_m)
        np.maximum(self.foot_lift_m, rise.min(axis=1), out=self.foot_lift_m)
        np.maximum(self.foot_edge_lift_m, rise.max(axis=1), out=self.foot_edge_lift_m)

    @property
    def stepped(self) -> bool:
        """Whether a foot has slid, or lifted off as a whole, by more than ``stepping_tolerance_m`` since anchored.

        A foot tipping onto an edge (heel or toe up) is not a step; :attr:`foot_edge_lift_m` records it.
        """
        return bool(max(self.foot_slide_m.max(), self.foot_lift_m.max()) > self.stepping_tolerance_m)

    def foot_contacts(self) -> tuple[FootContact, FootContact]:
        """The ground's action on the left and right foot in the last step (from MuJoCo's contact solution).

        A push applied at a foot body would be counted in; :meth:`push` pushes the trunk by default.
        """
        model, data = self.model, self.data
        # cfrc_ext: each body's external wrench (torque, force) in world axes, about its tree's subtree CoM.
        mujoco.mj_rnePostConstraint(model, data)
        reference = data.subtree_com[model.body_rootid[self.mujoco_humanoid.base_body_id]]
        contacts = []
        for body in self.mujoco_humanoid.foot_body_ids:
            torque, force = data.cfrc_ext[body, :3], data.cfrc_ext[body, 3:].copy()
            cop = None
            if force[2] > 0.0:
                # The point of the ground (z = 0) about which the wrench has no horizontal moment.
                height = reference[2]
                cop = np.array([
                    reference[0] - (torque[1] + height * force[0]) / force[2],
                    reference[1] - (height * force[1] - torque[0]) / force[2],
                    0.0,
                ])  # fmt: skip
            contacts.append(FootContact(force, cop))
        return tuple(contacts)

    def cop_m(self) -> np.ndarray | None:
        """Centre of pressure of both feet together (m, world frame, on the ground); ``None`` in the air."""
        left, right = self.foot_contacts()
        load = left.force_n[2] + right.force_n[2]
        if load <= 0.0:
            return None
        return sum(c.force_n[2] * c.cop_m for c in (left, right) if c.cop_m is not None) / load


def _as_slice(indices: np.ndarray) -> slice | np.ndarray:
    """A slice when the indices are consecutive (the usual case, and a faster copy), else the index array."""
    if len(indices) and np.array_equal(indices, np.arange(indices[0], indices[0] + len(indices))):
        return slice(int(indices[0]), int(indices[0]) + len(indices))
    return indices
