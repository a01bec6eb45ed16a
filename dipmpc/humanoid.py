"""A humanoid robot seen as a reconfigurable double inverted pendulum.

:class:`Humanoid` wraps a Pinocchio model and its :class:`~dipmpc.robot_config.RobotConfig`: the upper body is the
subtree of the waist joint, the lower body everything else. It gives the masses and sub-CoMs (with Jacobians), the
standing posture, the sole frames, the pendulum parameters and the per-tick pendulum state (``docs/model.md``).

World frame: x forward, y to the robot's left, z up, the ground at z = 0, and the standing posture puts the
ankle point above the origin.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .errors import ConfigurationError
from .mapping import (
    BOTH_PLANES_VALUES, PendulumState, PlanarState, map_both_planes, map_both_planes_from_jacobians,
    pendulum_state_from_values,
)
from .pendulum import PendulumParameters
from .robot_config import RobotConfig, example_robot_data_dir
from .urdf import UrdfDescription, read_urdf

PLANES = ("sagittal", "frontal")
# Tolerances of the standing posture: soles flat and level to 1e-10 (rad and m), configured within 1 mm.
_FLAT_TOLERANCE = 1e-10
_LEVEL_TOLERANCE_M = 1e-3


class Humanoid:
    """A URDF humanoid with its body split, standing posture and pendulum parameters.

    Args:
        config: Which joints and links play which role (see ``robots/*.toml``).
        description: The parsed URDF; read from ``config.urdf`` when omitted.

    Attributes:
        model: The Pinocchio model (free-flyer base, plus frames ``dipmpc_left_sole``, ``dipmpc_right_sole`` and
            ``dipmpc_head``).
        data: A Pinocchio data this object uses for its own computations; do not share it across threads.
        q_standing: The standing posture: both soles flat on z = 0, ankle point above the world origin.
        total_mass_kg, lower_mass_kg, upper_mass_kg: Masses of the whole robot, of the lower and the upper body.
    """

    def __init__(self, config: RobotConfig, description: UrdfDescription | None = None):
        self.config = config
        self.description = description if description is not None else read_urdf(config.urdf)
        self.model = self.description.model.copy()
        self.name = config.name
        model = self.model
        self.waist_joint_id = self._joint_id(config.waist_joint, "waist_joint")
        if self.waist_joint_id == 1:
            raise ConfigurationError(f"{config.source}: the waist joint cannot be the floating base")
        self.hip_joint_ids = tuple(self._joint_id(leg.hip_pitch_joint, "hip_pitch_joint") for leg in config.legs)
        self.hip_roll_joint_ids = tuple(self._joint_id(leg.hip_roll_joint, "hip_roll_joint") for leg in config.legs)
        self.ankle_joint_ids = tuple(
            self._joint_id(leg.ankle_pitch_joint, "ankle_pitch_joint") for leg in config.legs
        )
        self.ankle_roll_joint_ids = tuple(
            self._joint_id(leg.ankle_roll_joint, "ankle_roll_joint") for leg in config.legs
        )
        upper = set(self.subtree_joint_ids(self.waist_joint_id))
        for leg, hip, ankle in zip(config.legs, self.hip_joint_ids, self.ankle_joint_ids):
            if hip in upper or ankle in upper:
                raise ConfigurationError(
                    f"{config.source}: leg joints {leg.hip_pitch_joint!r}/{leg.ankle_pitch_joint!r} lie in the "
                    f"subtree of the waist joint {config.waist_joint!r}: pick a waist joint above the trunk only"
                )
        self.sole_frame_ids = tuple(
            self._add_frame(f"dipmpc_{side}_sole", leg.sole_link, "sole_link",
                            pin.SE3(pin.rpy.rpyToMatrix(*leg.sole_rpy_rad), np.array(leg.sole_offset_m)))
            for side, leg in zip(("left", "right"), config.legs)
        )  # fmt: skip
        head_offset = self.description.link_com_offset(config.head_link)
        self.head_frame_id = self._add_frame("dipmpc_head", config.head_link, "head_link",
                                             pin.SE3(np.eye(3), head_offset))  # fmt: skip
        self.arm_joint_ids = tuple(
            joint for root in config.arm_root_joints
            for joint in self.subtree_joint_ids(self._joint_id(root, "arm_root_joints"))
        )  # fmt: skip
        self.arm_v_indices = np.array(
            [i for j in self.arm_joint_ids for i in range(model.idx_vs[j], model.idx_vs[j] + model.nvs[j])], dtype=int
        )
        self.data = model.createData()
        self._q_shape, self._v_shape = (model.nq,), (model.nv,)
        self._zero_velocity = np.zeros(model.nv)
        self.total_mass_kg = float(pin.computeTotalMass(model))
        pin.computeSubtreeMasses(model, self.data)
        self.upper_mass_kg = float(self.data.mass[self.waist_joint_id])
        self.lower_mass_kg = self.total_mass_kg - self.upper_mass_kg
        self.q_standing = self._standing_posture()
        self.pendulum_parameters = {plane: self._pendulum_parameters(plane) for plane in PLANES}
        # The map's constants, and the buffer it writes into (read out into a new state at once).
        self._map_constants = (self.total_mass_kg / self.lower_mass_kg, self.upper_mass_kg / self.lower_mass_kg,
                               self.pendulum_parameters["sagittal"].l1_m, self.pendulum_parameters["sagittal"].l2_m)
        self._map_values = np.empty(BOTH_PLANES_VALUES)
        self._ankle_supports = np.zeros((2, model.nv), dtype=bool)
        for side, ankle in enumerate(self.ankle_joint_ids):
            for joint in model.supports[ankle][1:]:
                self._ankle_supports[side, model.idx_vs[joint] : model.idx_vs[joint] + model.nvs[joint]] = True
        self._map_views = self._views_of(self.data)
        self._motion_views = (None, ())

    def _views_of(self, data: pin.Data) -> "_MapViews":
        """What the map reads from ``data`` after a pass over the model, as arrays that view it.

        Pinocchio's accessors (``data.oMi[i].translation``, ``data.com[i]``) cost about 0.6 µs each, a tenth of the
        map; the views stay valid for ``data``'s lifetime, since its vectors never reallocate."""
        (left, right), (hip_left, hip_right) = self.ankle_joint_ids, self.hip_joint_ids
        oMi, com, velocities = data.oMi, data.com, data.v
        return _MapViews(com[0], com[self.waist_joint_id], oMi[left].translation, oMi[right].translation,
                         oMi[hip_left].translation, oMi[hip_right].translation, oMi[left].rotation,
                         oMi[right].rotation, velocities[left].linear, velocities[right].linear, data.J)  # fmt: skip

    def __getstate__(self) -> dict:
        # The views point into this object's Pinocchio data and would not follow a copy of it.
        return {key: value for key, value in self.__dict__.items() if key not in ("_map_views", "_motion_views")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._map_views = self._views_of(self.data)
        self._motion_views = (None, ())

    # --- structure -------------------------------------------------------------------------------------------

    def subtree_joint_ids(self, joint_id: int) -> list[int]:
        """Joint ``joint_id`` and all joints below it."""
        return [joint_id, *self.model.subtrees[joint_id][1:]] if len(self.model.subtrees[joint_id]) else [joint_id]

    @property
    def push_link(self) -> str:
        """The link the push benchmark pushes: the heaviest body of the upper body (a joint's links, those fixed
        to it included), named by the link the joint moves (TALOS: ``torso_2_link``, G1: ``torso_link``). The
        push acts at that body's CoM (:meth:`push_point`)."""
        joint_id = self._push_joint_id
        for frame in self.model.frames:
            at_the_joint = self.model.frames[frame.parentFrame].type == pin.FrameType.JOINT
            if frame.type == pin.FrameType.BODY and frame.parentJoint == joint_id and at_the_joint:
                return frame.name
        return self.model.names[joint_id]

    def push_point(self, q: np.ndarray) -> np.ndarray:
        """World position (m) at ``q`` of the CoM of the body :attr:`push_link` belongs to."""
        pin.forwardKinematics(self.model, self.data, self._check_configuration(q))
        joint_id = self._push_joint_id
        return self.data.oMi[joint_id].act(self.model.inertias[joint_id].lever).copy()

    @property
    def _push_joint_id(self) -> int:
        inertias = self.model.inertias
        return max(self.subtree_joint_ids(self.waist_joint_id), key=lambda joint: inertias[joint].mass)

    def _joint_id(self, name: str, role: str) -> int:
        if not self.model.existJointName(name):
            names = [n for n in self.model.names[1:]]
            close = difflib.get_close_matches(name, names, n=3)
            hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
            raise ConfigurationError(
                f"{self.config.source}: {role} = {name!r} is not a joint of {self.description.path.name}{hint}; "
                f"its joints are {', '.join(names[1:])}"
            )
        return self.model.getJointId(name)

    def _add_frame(self, name: str, link: str, role: str, offset: pin.SE3) -> int:
        if not self.model.existBodyName(link):
            bodies = [f.name for f in self.model.frames if f.type == pin.FrameType.BODY]
            close = difflib.get_close_matches(link, bodies, n=3)
            hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
            raise ConfigurationError(
                f"{self.config.source}: {role} = {link!r} is not a link of {self.description.path.name}{hint}"
            )
        parent = self.model.frames[self.model.getBodyId(link)]
        placement = parent.placement * offset
        frame = pin.Frame(name, parent.parentJoint, self.model.getBodyId(link), placement, pin.FrameType.OP_FRAME)
        return self.model.addFrame(frame, False)

    def _check_configuration(self, q: np.ndarray) -> np.ndarray:
        if type(q) is np.ndarray and q.dtype == np.float64 and q.shape == self._q_shape:
            return q  # the robot loop's fast path
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            raise ValueError(f"q must have shape ({self.model.nq},) for {self.name}, got {q.shape}")
        return q

    def _check_velocity(self, v: np.ndarray) -> np.ndarray:
        if type(v) is np.ndarray and v.dtype == np.float64 and v.shape == self._v_shape:
            return v
        v = np.asarray(v, dtype=float)
        if v.shape != (self.model.nv,):
            raise ValueError(f"v must have shape ({self.model.nv},) for {self.name}, got {v.shape}")
        return v

    # --- standing posture ------------------------------------------------------------------------------------

    def configuration_from_joints(self, joints: dict[str, float], q0: np.ndarray | None = None) -> np.ndarray:
        """``q0`` (neutral by default) with the named 1-dof joints set to the given values (rad or m)."""
        q = pin.neutral(self.model) if q0 is None else np.array(q0, dtype=float)
        for name, value in joints.items():
            joint_id = self._joint_id(name, "standing joint")
            if self.model.nqs[joint_id] != 1:
                raise ConfigurationError(f"{self.config.source}: standing joint {name!r} is not a 1-dof joint")
            q[self.model.idx_qs[joint_id]] = value
        return q

    def _standing_posture(self) -> np.ndarray:
        config, model = self.config, self.model
        q = pin.neutral(model)
        if config.standing_srdf_state is not None:
            if config.srdf is None:
                raise ConfigurationError(f"{config.source}: [standing] srdf_state needs an 'srdf' entry")
            pin.loadReferenceConfigurations(model, str(config.srdf), False)
            if config.standing_srdf_state not in model.referenceConfigurations:
                raise ConfigurationError(
                    f"{config.source}: {config.srdf.name} has no posture {config.standing_srdf_state!r}"
                )
            q = model.referenceConfigurations[config.standing_srdf_state].copy()
        q = self.configuration_from_joints(config.standing_joints, q)
        q[3:7] /= np.linalg.norm(q[3:7])
        self._level_soles(q)
        q = self._place_on_ground(q)
        low, high = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
        outside = np.flatnonzero((q[7:] < low - 1e-9) | (q[7:] > high + 1e-9))
        if outside.size:
            names = [self._joint_name_at_q(7 + i) for i in outside]
            raise ConfigurationError(
                f"{config.source}: the standing posture puts {names} outside their joint limits; change [standing]"
            )
        return q

    def _joint_name_at_q(self, index: int) -> str:
        for joint_id in range(1, self.model.njoints):
            if self.model.idx_qs[joint_id] <= index < self.model.idx_qs[joint_id] + self.model.nqs[joint_id]:
                return self.model.names[joint_id]
        raise IndexError(index)

    def _level_soles(self, q: np.ndarray) -> None:
        """Make both soles flat and level with each other by turning each leg's ankle joints and knee.

        The posture as configured may leave the soles tilted (iCub's SRDF posture by 3.6 degrees) or at slightly
        different heights (an asymmetric posture); this first turns the ankles until the soles are flat, then
        adds the knee to bring both soles to their mean height.
        """
        model, data = self.model, self.data
        for leg_index in range(2):
            self._solve_sole(q, leg_index, target_height=None)
        pin.framesForwardKinematics(model, data, q)
        heights = [data.oMf[f].translation[2] for f in self.sole_frame_ids]
        if abs(heights[0] - heights[1]) > _LEVEL_TOLERANCE_M:
            raise ConfigurationError(
                f"{self.config.source}: the standing posture puts the two soles at different heights "
                f"({heights[0]:.4f} m and {heights[1]:.4f} m); make the legs symmetric in [standing]"
            )
        for leg_index in range(2):
            self._solve_sole(q, leg_index, target_height=0.5 * (heights[0] + heights[1]))

    def _solve_sole(self, q: np.ndarray, leg_index: int, target_height: float | None) -> None:
        """Newton steps on one leg: sole normal vertical, and the sole at ``target_height`` when given."""
        model, data = self.model, self.data
        leg, frame, ankle = self.config.legs[leg_index], self.sole_frame_ids[leg_index], self.ankle_joint_ids[leg_index]
        joints = [ankle, self.ankle_roll_joint_ids[leg_index]]
        if target_height is not None:
            # The knee: the joint above the upper of the two ankle joints (pitch above roll, or roll above pitch).
            upper_ankle = max(joints, key=lambda j: len(model.subtrees[j]))
            joints.append(model.parents[upper_ankle])
        indices = [model.idx_qs[j] for j in joints if model.nqs[j] == 1]

        def error(qq):
            pin.framesForwardKinematics(model, data, qq)
            placement = data.oMf[frame]
            tilt = [placement.rotation[0, 2], placement.rotation[1, 2]]
            return np.array(tilt if target_height is None else tilt + [placement.translation[2] - target_height])

        for _ in range(30):
            residual = error(q)
            if np.abs(residual).max() < _FLAT_TOLERANCE:
                return
            jacobian = np.empty((residual.size, len(indices)))
            for column, index in enumerate(indices):
                moved = q.copy()
                moved[index] += 1e-7
                jacobian[:, column] = (error(moved) - residual) / 1e-7
            q[indices] -= np.linalg.lstsq(jacobian, residual, rcond=None)[0]
        raise ConfigurationError(
            f"{self.config.source}: cannot make the sole of {leg.sole_link!r} flat and level by turning "
            f"{leg.ankle_pitch_joint!r}, {leg.ankle_roll_joint!r} and the knee (left {np.abs(residual).max():.2e}); "
            "check the ankle joints and the standing posture"
        )

    def _place_on_ground(self, q: np.ndarray) -> np.ndarray:
        """Translate the base so that the soles touch z = 0 and the ankle point is above the origin."""
        pin.framesForwardKinematics(self.model, self.data, q)
        height = self.data.oMf[self.sole_frame_ids[0]].translation[2]
        ankle = self.ankle_point(q)
        q = q.copy()
        q[:3] -= np.array([ankle[0], ankle[1], height])
        return q

    # --- kinematics ------------------------------------------------------------------------------------------

    def com(self, q: np.ndarray) -> np.ndarray:
        """Whole-body CoM at ``q`` (m, world frame)."""
        return pin.centerOfMass(self.model, self.data, self._check_configuration(q)).copy()

    def sub_coms(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower- and upper-body CoMs at ``q`` (m, world frame)."""
        data = self.data
        com = pin.centerOfMass(self.model, data, self._check_configuration(q), True)
        # centerOfMass leaves subtree CoMs in their joint's frame.
        upper = data.oMi[self.waist_joint_id].act(data.com[self.waist_joint_id])
        lower = (self.total_mass_kg * com - self.upper_mass_kg * upper) / self.lower_mass_kg
        return lower, upper

    def sub_com_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians (3 x nv, world frame, m per unit of ``v``) of the lower- and upper-body CoMs at ``q``."""
        model, data = self.model, self.data
        jacobian = pin.jacobianCenterOfMass(model, data, self._check_configuration(q), True)
        upper = pin.getJacobianSubtreeCenterOfMass(model, data, self.waist_joint_id)
        lower = (self.total_mass_kg * jacobian - self.upper_mass_kg * upper) / self.lower_mass_kg
        return lower, upper

    def _joint_midpoint(self, joint_ids: tuple[int, int]) -> np.ndarray:
        oMi = self.data.oMi
        return 0.5 * (oMi[joint_ids[0]].translation + oMi[joint_ids[1]].translation)

    def ankle_point(self, q: np.ndarray) -> np.ndarray:
        """Mid-point of the two ankle pitch joint centres (m): the pivot of rod 1."""
        pin.forwardKinematics(self.model, self.data, self._check_configuration(q))
        return self._joint_midpoint(self.ankle_joint_ids)

    def hip_point(self, q: np.ndarray) -> np.ndarray:
        """Mid-point of the two hip pitch joint centres (m): the robot's pivot of rod 2."""
        pin.forwardKinematics(self.model, self.data, self._check_configuration(q))
        return self._joint_midpoint(self.hip_joint_ids)

    def head_point(self, q: np.ndarray) -> np.ndarray:
        """The head link's CoM (m): the top of rod 2."""
        pin.framesForwardKinematics(self.model, self.data, self._check_configuration(q))
        return self.data.oMf[self.head_frame_id].translation.copy()

    def sole_placements(self, q: np.ndarray) -> tuple[pin.SE3, pin.SE3]:
        """World placements of the left and right sole frames."""
        pin.framesForwardKinematics(self.model, self.data, self._check_configuration(q))
        return tuple(self.data.oMf[f].copy() for f in self.sole_frame_ids)

    def support_polygon(self, q: np.ndarray) -> np.ndarray:
        """Corners (k x 2, m) of the convex hull of both sole rectangles projected on the ground, counter-clockwise."""
        (x_low, x_high), (y_low, y_high) = self.config.sole_x_m, self.config.sole_y_m
        corners = [
            placement.act(np.array([x, y, 0.0]))[:2]
            for placement in self.sole_placements(q)
            for x, y in ((x_low, y_low), (x_high, y_low), (x_high, y_high), (x_low, y_high))
        ]
        return convex_hull(np.array(corners))

    def standing_torques_nm(self) -> np.ndarray:
        """Joint torques (N m, in ``v[6:]`` order) that hold the standing posture still, the weight carried by both
        soles with the smallest contact wrenches that balance it."""
        model, data, q = self.model, self.data, self.q_standing
        gravity = pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        contacts = np.vstack([
            pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED) for frame in self.sole_frame_ids
        ])  # fmt: skip
        wrenches = np.linalg.lstsq(contacts[:, :6].T, gravity[:6], rcond=None)[0]
        return gravity[6:] - contacts[:, 6:].T @ wrenches

    def standing_torque_share(self) -> tuple[float, str]:
        """The largest ``|τ| / τ_max`` of :meth:`standing_torques_nm` over the joints with an effort limit, and that
        joint's name (``(0.0, "")`` when no joint has a limit)."""
        limits = self.model.effortLimit[6:]
        shares = np.where(limits > 0.0, np.abs(self.standing_torques_nm()) / np.where(limits > 0.0, limits, 1.0), 0.0)
        if not shares.size or shares.max() == 0.0:
            return 0.0, ""
        index = 6 + int(np.argmax(shares))
        joint = next(j for j in range(2, self.model.njoints) if self.model.idx_vs[j] <= index < self.model.idx_vs[j]
                     + self.model.nvs[j])  # fmt: skip
        return float(shares[index - 6]), self.model.names[joint]

    # --- the pendulum ----------------------------------------------------------------------------------------

    def _pendulum_parameters(self, plane: str) -> PendulumParameters:
        """Pendulum parameters at the standing posture; the inertias are the composite ones about each sub-CoM."""
        q = self.q_standing
        ankle, hip, head = self.ankle_point(q), self.hip_point(q), self.head_point(q)
        pin.ccrba(self.model, self.data, q, np.zeros(self.model.nv))
        upper = self.data.oYcrb[self.waist_joint_id]
        lower = self.data.oYcrb[0] - upper
        # Rotation about the plane's normal: y for the sagittal plane, x for the frontal one.
        normal = 1 if plane == "sagittal" else 0
        return PendulumParameters(
            m1_kg=self.lower_mass_kg,
            m2_kg=self.upper_mass_kg,
            l1_m=float(np.linalg.norm(hip - ankle)),
            l2_m=float(np.linalg.norm(head - hip)),
            inertia1_kgm2=float(lower.inertia[normal, normal]),
            inertia2_kgm2=float(upper.inertia[normal, normal]),
            ankle_height_m=float(ankle[2]),
        )

    def pendulum_state(self, q: np.ndarray, v: np.ndarray | None = None) -> PendulumState:
        """The pendulum state in both planes at configuration ``q`` and velocity ``v`` (zero if omitted).

        Rates are the sub-CoM Jacobians times ``v``, differentiated through the map; the ankle point's own
        velocity (zero while the feet are fixed) is accounted for.
        """
        model, data = self.model, self.data
        q = self._check_configuration(q)
        v = self._zero_velocity if v is None else self._check_velocity(v)
        com_jacobian = pin.jacobianCenterOfMass(model, data, q, True)
        views, values = self._map_views, self._map_values
        map_both_planes_from_jacobians(
            views.com, views.upper_com, com_jacobian,
            pin.getJacobianSubtreeCenterOfMass(model, data, self.waist_joint_id), views.joint_jacobians,
            self._ankle_supports, v, views.ankle_left, views.ankle_right, views.hip_left, views.hip_right,
            *self._map_constants, values,
        )  # fmt: skip
        # Copies: the CoMs are views into Pinocchio's data, which the next pass overwrites.
        return pendulum_state_from_values(values, views.com.copy(), views.upper_com.copy(), self.lower_mass_kg,
                                          self.upper_mass_kg)  # fmt: skip

    def pendulum_state_from_motion(self, data: pin.Data, com: np.ndarray, upper_com: np.ndarray,
                                   com_velocity: np.ndarray, upper_com_velocity: np.ndarray) -> PendulumState:  # fmt: skip
        """The pendulum state from what a torque controller's tick has computed already: a Pinocchio ``data`` of
        this robot's model whose joint placements and velocities a forward pass at ``q, v`` has filled
        (``data.oMi``, ``data.v``), and the whole and upper CoMs' positions (3, m) and velocities (3, m/s), world
        axes. The same map as :meth:`pendulum_state`, without its own pass over the model."""
        if self._motion_views[0] is not data:
            self._motion_views = (data, self._views_of(data))
        views, values = self._motion_views[1], self._map_values
        # The ankle joints' origins' velocities in world axes: their placements' rotations turn the local ones.
        ankle_rate = views.rotation_left @ views.velocity_left + views.rotation_right @ views.velocity_right
        map_both_planes(com, upper_com, com_velocity, upper_com_velocity, views.ankle_left, views.ankle_right,
                        ankle_rate, views.hip_left, views.hip_right, *self._map_constants, values)  # fmt: skip
        return pendulum_state_from_values(values, np.array(com, dtype=float), np.array(upper_com, dtype=float),
                                          self.lower_mass_kg, self.upper_mass_kg)  # fmt: skip

    def sub_coms_from_pendulum(
        self, sagittal: PlanarState, frontal: PlanarState, height_from: str = "mean"
    ) -> tuple[np.ndarray, np.ndarray]:
        """Inverse map: the lower and upper CoM positions (m) that two planar states place.

        x comes from the sagittal plane, y from the frontal one. Each plane also gives a height: by default the
        mean of the two is used (they agree for a state mapped from the robot); ``height_from="sagittal"`` takes
        the sagittal plane's, for a controller whose mass positions are planned in that plane only.
        """
        (lower_x, lower_z), (upper_x, upper_z) = sagittal.sub_coms()
        (lower_y, lower_zf), (upper_y, upper_zf) = frontal.sub_coms()
        if height_from == "mean":
            lower_z, upper_z = 0.5 * (lower_z + lower_zf), 0.5 * (upper_z + upper_zf)
        elif height_from != "sagittal":
            raise ValueError(f"height_from must be 'mean' or 'sagittal', got {height_from!r}")
        return np.array([lower_x, lower_y, lower_z]), np.array([upper_x, upper_y, upper_z])

    def summary(self, q: np.ndarray | None = None) -> dict:
        """Masses, pendulum parameters and pendulum state at ``q`` (standing posture by default), for JSON."""
        q = self.q_standing if q is None else q
        state = self.pendulum_state(q)
        sagittal = self.pendulum_parameters["sagittal"]
        return {
            "robot": self.name,
            "mass_kg": self.total_mass_kg,
            "m1_kg": sagittal.m1_kg,
            "m2_kg": sagittal.m2_kg,
            "l1_m": sagittal.l1_m,
            "l2_m": sagittal.l2_m,
            "ankle_height_m": sagittal.ankle_height_m,
            "inertia1_kgm2": {p: self.pendulum_parameters[p].inertia1_kgm2 for p in PLANES},
            "inertia2_kgm2": {p: self.pendulum_parameters[p].inertia2_kgm2 for p in PLANES},
            "com_m": state.com_m.tolist(),
            "com_error_m": state.com_error_m,
            "sagittal": state.sagittal.as_dict(),
            "frontal": state.frontal.as_dict(),
        }

    def __repr__(self) -> str:
        return (
            f"Humanoid({self.name!r}, {self.total_mass_kg:.2f} kg = {self.lower_mass_kg:.2f} lower "
            f"+ {self.upper_mass_kg:.2f} upper, nq={self.model.nq}, nv={self.model.nv})"
        )


class _MapViews(NamedTuple):
    """Arrays viewing a Pinocchio data's members that the map reads (see :meth:`Humanoid._views_of`): the whole and
    upper CoMs, the ankle and hip joints' origins, the ankle joints' rotations and the linear parts of their
    spatial velocities (their own frames), and the joints' stacked Jacobian (6 x nv)."""

    com: np.ndarray
    upper_com: np.ndarray
    ankle_left: np.ndarray
    ankle_right: np.ndarray
    hip_left: np.ndarray
    hip_right: np.ndarray
    rotation_left: np.ndarray
    rotation_right: np.ndarray
    velocity_left: np.ndarray
    velocity_right: np.ndarray
    joint_jacobians: np.ndarray


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.asarray(points, dtype=float)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def mesh_package_dirs() -> list[str]:
    """Folders where ``package://`` mesh paths resolve (example-robot-data's share folder)."""
    return [str(example_robot_data_dir().parent)]


def load_robot(robot: str | Path, **overrides) -> Humanoid:
    """Load a humanoid by configured name (``"talos"``), robot configuration file (``.toml``) or URDF path.

    A URDF with no configuration is handled by detecting the legs, feet, waist, head and arms from its kinematic
    tree (:func:`dipmpc.detection.detect`), which says what it decided in ``robot.config.description``. Keyword arguments override any entry of the configuration,
    detected or not: ``waist_joint="torso_joint"``, ``left_leg={"sole_link": "l_foot"}``, ``sole_x_m=(-0.1, 0.1)``.
    """
    from .detection import detect
    from .robot_config import config_path, load_config

    text = str(robot)
    if text.endswith(".toml"):
        config = load_config(text)
        return Humanoid(config.replace(**overrides) if overrides else config)
    if text.endswith(".urdf") or text.endswith(".xml") or Path(text).is_file():
        return Humanoid(*detect(read_urdf(text), **overrides))
    config = load_config(config_path(text))
    return Humanoid(config.replace(**overrides) if overrides else config)

