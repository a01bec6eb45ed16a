"""A MuJoCo model of a :class:`~dipmpc.humanoid.Humanoid`, built from the robot's Pinocchio model and URDF.

The model is assembled with ``mujoco.MjSpec`` from Pinocchio's kinematic tree rather than by MuJoCo's own URDF
importer, so that both simulators see the same robot: one MuJoCo body per Pinocchio joint, carrying that joint's
inertia (Pinocchio has already merged the links attached by fixed joints into it), the same joint axes, limits,
names and order. The MuJoCo body of a joint is named after the URDF link the joint moves. What MuJoCo adds:

- a free joint on the base (``body.add_freejoint()``) and a ground plane at z = 0, friction 1;
- two actuators per joint: a torque motor, and a joint impedance (PD) whose gains the simulation sets; the
  joint's total actuator torque is clipped to the URDF effort limit (``actuatorfrcrange``), as a drive
  saturates its total command;
- foot contact boxes: the sole rectangle of the robot configuration, 20 mm thick, its bottom face on the sole
  plane; they replace whatever collision geometry the URDF gives the foot bodies, so the feet touch the ground
  exactly where the controller's support polygon says;
- collision geometry for the other bodies, so that a fall is seen: the URDF's collision boxes, cylinders,
  spheres and meshes that MuJoCo can read (STL, OBJ), and for bodies left with none (the ``.dae`` meshes of
  iCub, or a URDF without collision elements) capsules from the body's origin to its child joints and to the
  centres of mass of its links, as thick as a limb of density 1000 kg/m³ and that mass would be;
- joint damping and dry friction from the URDF's ``<dynamics>``, plus a rotor inertia (armature) on every joint.
  The armature keeps light links (wrists, grippers: 1e-4 kg m² and less) from being stiffer numerically than a
  1 ms step can integrate; 0.01 kg m² is the order of the reflected inertias of Unitree G1's actuators (0.004 to
  0.025 kg m²). Pinocchio's model does not know it: it changes no mass, CoM or static torque;
- where a URDF inertia is not positive definite (iCub's right leg has zeros), a solid sphere's of the same mass,
  which MuJoCo needs; and where a moving body has no mass at all (Romeo's fingers), a gram at its joint, with a
  sphere's inertia: MuJoCo refuses massless moving bodies. Those grams add at most 0.1 % to the robot's mass, and
  the builder checks that the model's total mass and standing CoM stay within 1 % of Pinocchio's;
  :attr:`MujocoHumanoid.notes` says what was repaired.

Only robot–ground contacts exist (robot geoms have ``contype = 1, conaffinity = 0``, the ground the reverse), so
no self-collision can lock the robot up and every contact in ``data.contact`` involves the ground.

Contacts are stiffer than MuJoCo's default (``solref`` time constant 4 ms instead of 20 ms). MuJoCo's friction
is a soft constraint with no position term: it brakes a sliding contact like a damper whose rate is about
2 / time constant. Under a 20 ms time constant, a foot rolling onto its toe edge in a push crept backwards at
0.1 m/s while it used a tenth of its friction (|f_t| / f_n = 0.1 with mu = 1), 5 mm in 50 ms: a step by the
benchmark's rule that no real sole on a floor would take. At 4 ms (four 1 ms steps; MuJoCo needs at least two)
the same foot moves 0.45 mm. A standing robot then sinks about 0.03 mm into the ground instead of 0.6 mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from ..errors import RobotDescriptionError
from ..humanoid import Humanoid

# Mesh formats MuJoCo reads; the others (COLLADA .dae above all) are dropped.
READABLE_MESH_SUFFIXES = (".stl", ".obj")
GROUND_GEOM_NAME = "ground"
SOLE_GEOM_NAMES = ("left_sole", "right_sole")
IMPEDANCE_SUFFIX = "_impedance"
# Segments shorter than this add nothing to a limb's collision shape (co-located joints, a CoM on the axis).
_MIN_SEGMENT_M = 0.01
_LIMB_RADIUS_RANGE_M = (0.015, 0.08)
_LIMB_GROUND_CLEARANCE_M = 0.01
_MIN_LIMB_RADIUS_M = 0.005
_MIN_PRINCIPAL_INERTIA_KGM2 = 1e-9
# The mass given to a massless moving body, and the share of the robot's mass such bodies may add at most.
_REPAIR_MASS_KG = 1e-3
_REPAIR_MASS_SHARE = 1e-3
# How far the MuJoCo model's total mass and standing CoM may be from Pinocchio's (a share of the mass, of the
# CoM's height).
_MODEL_TOLERANCE = 0.01
_ROBOT_CONTYPE, _ROBOT_CONAFFINITY = 1, 0
_GROUND_CONTYPE, _GROUND_CONAFFINITY = 0, 1


@dataclass(frozen=True)
class ModelOptions:
    """Physical choices the URDF does not make.

    Attributes:
        joint_armature_kgm2: Rotor inertia added to every joint (kg m²), see the module docstring.
        ground_friction: Coulomb friction coefficient between the robot and the ground.
        sole_box_height_m: Thickness of the foot contact boxes (m), above the sole plane.
        limb_density_kg_m3: Density that sizes the capsules of bodies without readable collision geometry.
        contact_time_constant_s: Time constant of the ground contacts (s, MuJoCo ``solref[0]``, damping ratio 1),
            see the module docstring; MuJoCo raises it to two time steps if smaller.
        noslip_iterations: Iterations of MuJoCo's no-slip post-solver (``option.noslip_iterations``; 0: none, as
            MuJoCo's default). A sole under a steady horizontal force creeps at a rate in proportion to that force
            without it (G1 under 38 N, a tenth of its friction: 2.2 mm/s, a "step" of 5 mm in under 3 s), and stays
            within 0.3 mm over 3 s with 5 iterations; a foot pushed beyond its friction still slides.
    """

    joint_armature_kgm2: float = 0.01
    ground_friction: float = 1.0
    sole_box_height_m: float = 0.02
    limb_density_kg_m3: float = 1000.0
    contact_time_constant_s: float = 0.004
    noslip_iterations: int = 0

    def __post_init__(self) -> None:
        for name in ("ground_friction", "sole_box_height_m", "limb_density_kg_m3", "contact_time_constant_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"ModelOptions.{name} must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.joint_armature_kgm2) and self.joint_armature_kgm2 >= 0.0):
            raise ValueError(f"ModelOptions.joint_armature_kgm2 must be >= 0 (kg m^2), got {self.joint_armature_kgm2!r}")
        if not (isinstance(self.noslip_iterations, int) and self.noslip_iterations >= 0):
            raise ValueError(f"ModelOptions.noslip_iterations must be a whole number >= 0, got {self.noslip_iterations!r}")


@dataclass(frozen=True)
class MujocoHumanoid:
    """A compiled MuJoCo model of a humanoid, with the maps between it and the Pinocchio model.

    Attributes:
        robot: The humanoid it was built from.
        model: The compiled MuJoCo model (time step, integrator and contacts set).
        joint_names: The actuated joints in Pinocchio's order (``q[7:]``, ``v[6:]``).
        qpos_indices: MuJoCo ``qpos`` index of each joint of ``joint_names``.
        dof_indices: MuJoCo ``qvel`` index of each joint of ``joint_names``.
        actuator_ids: MuJoCo torque actuator (motor) of each joint of ``joint_names``.
        impedance_actuator_ids: MuJoCo joint-PD actuator of each joint of ``joint_names`` (zero gains at first).
        effort_limits_nm: Torque limit of each joint of ``joint_names`` (N m); ``inf`` when the URDF gives none.
        base_body_id: MuJoCo body of the floating base.
        foot_body_ids: MuJoCo bodies carrying the left and right sole boxes.
        sole_geom_ids: The left and right sole boxes.
        ground_geom_id: The ground plane.
        link_body_ids: MuJoCo body of every URDF link (links attached by fixed joints share their parent's).
        dropped_meshes: Collision mesh files MuJoCo cannot read, left out.
        generated_geom_bodies: Bodies whose collision capsules were generated (no readable URDF geometry).
        completed_inertia_bodies: Bodies whose URDF rotational inertia was not positive definite, completed with
            a solid sphere of the same mass (mass and CoM unchanged).
        massless_bodies: Moving bodies without mass in the URDF, given a small one (see the module docstring).
        notes: What the model changed from the URDF, one sentence each.
    """

    robot: Humanoid
    model: mujoco.MjModel
    joint_names: tuple[str, ...]
    qpos_indices: np.ndarray
    dof_indices: np.ndarray
    actuator_ids: np.ndarray
    impedance_actuator_ids: np.ndarray
    effort_limits_nm: np.ndarray
    base_body_id: int
    foot_body_ids: tuple[int, int]
    sole_geom_ids: tuple[int, int]
    ground_geom_id: int
    link_body_ids: dict[str, int]
    dropped_meshes: tuple[str, ...]
    generated_geom_bodies: tuple[str, ...]
    completed_inertia_bodies: tuple[str, ...]
    massless_bodies: tuple[str, ...]
    notes: tuple[str, ...]


def build_mujoco_model(
    robot: Humanoid, timestep_s: float = 0.001, options: ModelOptions | None = None
) -> MujocoHumanoid:
    """Build and compile the MuJoCo model of ``robot`` (see the module docstring for what goes in it).

    Args:
        robot: The humanoid, from :func:`dipmpc.load_robot`.
        timestep_s: Simulation time step (s).
        options: Armature, friction and geometry choices; the defaults of :class:`ModelOptions` if omitted.

    Raises:
        RobotDescriptionError: The robot has a joint MuJoCo cannot mirror one to one (only revolute and prismatic
            joints below the floating base are supported), or MuJoCo rejects the model.
    """
    if not timestep_s > 0.0:
        raise ValueError(f"timestep_s must be positive, got {timestep_s}")
    return _Builder(robot, options or ModelOptions()).build(timestep_s)


class _Builder:
    def __init__(self, robot: Humanoid, options: ModelOptions):
        self.robot, self.options = robot, options
        self.model = robot.model
        self.spec = mujoco.MjSpec()
        self.spec.modelname = robot.name
        self.spec.compiler.degree = False
        # Inertias come from Pinocchio, never from the geometry; balanceinertia fixes the URDF inertias that break
        # the triangle inequality, which MuJoCo refuses (it changes no mass or CoM).
        self.spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
        self.spec.compiler.balanceinertia = True
        self.meshes: dict[tuple[str, tuple[float, ...]], str] = {}
        self.dropped_meshes: list[str] = []
        self.generated: list[str] = []
        self.completed_inertias: list[str] = []
        self.massless: list[str] = []
        moving = [j for j in range(2, self.model.njoints) if self.model.inertias[j].mass <= 0.0]
        total_kg = sum(inertia.mass for inertia in self.model.inertias)
        self.repair_mass_kg = min(_REPAIR_MASS_KG, _REPAIR_MASS_SHARE * total_kg / max(len(moving), 1))
        self.body_names: dict[int, str] = {}
        self.urdf_links = {element.get("name"): element for element in robot.description.tree.iter("link")}
        self._check_joints()
        self.standing_placements = self._joint_placements(robot.q_standing)
        # Each joint's motion subspace in its own frame at the neutral posture: the hinge or slide axis.
        data = self.model.createData()
        pin.computeJointJacobians(self.model, data, pin.neutral(self.model))
        self.joint_motions = {
            j: pin.getJointJacobian(self.model, data, j, pin.LOCAL)[:, self.model.idx_vs[j]]
            for j in range(2, self.model.njoints)
        }

    def _joint_placements(self, q: np.ndarray) -> list[pin.SE3]:
        data = self.model.createData()
        pin.forwardKinematics(self.model, data, q)
        return [placement.copy() for placement in data.oMi]

    def _check_joints(self) -> None:
        model = self.model
        if model.joints[1].shortname() != "JointModelFreeFlyer":
            raise RobotDescriptionError(f"{self.robot.name}: the first joint must be the floating base")
        for joint_id in range(2, model.njoints):
            if model.nqs[joint_id] != 1 or model.nvs[joint_id] != 1:
                raise RobotDescriptionError(
                    f"{self.robot.name}: joint {model.names[joint_id]!r} ({model.joints[joint_id].shortname()}) "
                    "has no one-to-one MuJoCo counterpart; the simulation supports revolute and prismatic joints "
                    "only (make a continuous joint revolute with limits in the URDF)"
                )

    # --- assembly --------------------------------------------------------------------------------------------

    def build(self, timestep_s: float) -> MujocoHumanoid:
        robot, model, spec = self.robot, self.model, self.spec
        spec.option.timestep = timestep_s
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.noslip_iterations = self.options.noslip_iterations
        spec.worldbody.add_geom(
            name=GROUND_GEOM_NAME, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 1.0],
            **{**self._contact_attributes(), "contype": _GROUND_CONTYPE, "conaffinity": _GROUND_CONAFFINITY},
        )  # fmt: skip
        foot_joints = [model.frames[f].parentJoint for f in robot.sole_frame_ids]
        bodies = {0: spec.worldbody}
        for joint_id in range(1, model.njoints):
            body = self._add_body(bodies[model.parents[joint_id]], joint_id)
            bodies[joint_id] = body
            if joint_id == 1:
                body.add_freejoint(name=model.names[1])
            else:
                self._add_joint(body, joint_id)
            if joint_id in foot_joints:
                side = foot_joints.index(joint_id)
                self._add_sole_box(body, robot.sole_frame_ids[side], SOLE_GEOM_NAMES[side])
            elif not self._add_urdf_geoms(body, joint_id):
                self._add_limb_capsules(body, joint_id)
        for joint_id in range(2, model.njoints):
            self._add_motor(joint_id)
        for joint_id in range(2, model.njoints):
            self._add_impedance(joint_id)
        try:
            compiled = spec.compile()
        except ValueError as error:
            raise RobotDescriptionError(f"MuJoCo cannot compile the model of {robot.name}: {error}") from None
        self._check_mass(compiled)
        return self._wrap(compiled)

    def _check_mass(self, compiled: mujoco.MjModel) -> None:
        """The compiled model's total mass and standing CoM against Pinocchio's, within the tolerance."""
        robot = self.robot
        data = mujoco.MjData(compiled)
        free_joint = mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_JOINT, self.model.names[1])
        qpos = compiled.jnt_qposadr[free_joint]
        data.qpos[qpos : qpos + 3] = robot.q_standing[:3]
        data.qpos[qpos + 3 : qpos + 7] = np.roll(robot.q_standing[3:7], 1)
        for joint_id in range(2, self.model.njoints):
            mj_joint = mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_JOINT, self.model.names[joint_id])
            data.qpos[compiled.jnt_qposadr[mj_joint]] = robot.q_standing[self.model.idx_qs[joint_id]]
        mujoco.mj_kinematics(compiled, data)
        mujoco.mj_comPos(compiled, data)
        mass_kg = float(compiled.body_subtreemass[0])
        com_error_m = float(np.linalg.norm(data.subtree_com[0] - robot.com(robot.q_standing)))
        com_height_m = float(robot.com(robot.q_standing)[2])
        if abs(mass_kg - robot.total_mass_kg) > _MODEL_TOLERANCE * robot.total_mass_kg or (
            com_error_m > _MODEL_TOLERANCE * com_height_m
        ):
            raise RobotDescriptionError(
                f"the MuJoCo model of {robot.name} weighs {mass_kg:.3f} kg with its standing CoM {com_error_m:.4f} m "
                f"from the URDF's ({robot.total_mass_kg:.3f} kg): more than {_MODEL_TOLERANCE:.0%} apart; check "
                "the URDF's inertial elements"
            )

    def notes(self) -> tuple[str, ...]:
        notes = []
        if self.massless:
            notes.append(f"gave {len(self.massless)} massless moving bodies {self.repair_mass_kg * 1e3:.3g} g each "
                         f"(MuJoCo needs a mass): {', '.join(self.massless)}")  # fmt: skip
        if self.completed_inertias:
            notes.append(f"completed the inertias of {', '.join(self.completed_inertias)} (not positive definite) "
                         "with a solid sphere's of the same mass")  # fmt: skip
        if self.dropped_meshes:
            notes.append(f"left out {len(self.dropped_meshes)} collision meshes MuJoCo cannot read or find "
                         f"(.dae, or missing), replaced by capsules")  # fmt: skip
        return tuple(notes)

    def _add_body(self, parent, joint_id: int):
        model = self.model
        placement = model.jointPlacements[joint_id]
        inertia = model.inertias[joint_id]
        name = self._body_name(joint_id)
        self.body_names[joint_id] = name
        if joint_id > 1 and inertia.mass <= 0.0:
            inertia = pin.Inertia(self.repair_mass_kg, np.zeros(3), np.zeros((3, 3)))
            self.massless.append(name)
        body = parent.add_body(
            name=name, pos=placement.translation, quat=_wxyz(placement.rotation), mass=inertia.mass,
            ipos=inertia.lever, explicitinertial=True,
        )  # fmt: skip
        rotational = inertia.inertia
        if np.linalg.eigvalsh(rotational)[0] < _MIN_PRINCIPAL_INERTIA_KGM2:
            # MuJoCo needs a positive-definite inertia, and some URDFs give zeros (iCub's right leg): complete
            # it with a solid sphere of that mass at the limb density. Mass and CoM are untouched.
            radius = (3.0 * inertia.mass / (4.0 * math.pi * self.options.limb_density_kg_m3)) ** (1.0 / 3.0)
            rotational = rotational + 0.4 * inertia.mass * radius**2 * np.eye(3)
            if name not in self.massless:
                self.completed_inertias.append(name)
        body.fullinertia = [
            rotational[0, 0], rotational[1, 1], rotational[2, 2], rotational[0, 1], rotational[0, 2], rotational[1, 2],
        ]  # fmt: skip
        return body

    def _body_name(self, joint_id: int) -> str:
        """The URDF link a joint moves: the body frame placed directly at the joint."""
        for frame in self.model.frames:
            if (
                frame.type == pin.FrameType.BODY
                and frame.parentJoint == joint_id
                and self.model.frames[frame.parentFrame].type == pin.FrameType.JOINT
            ):
                return frame.name
        return self.model.names[joint_id]

    def _add_joint(self, body, joint_id: int) -> None:
        model, motion = self.model, self.joint_motions[joint_id]
        index_v = model.idx_vs[joint_id]
        revolute = np.linalg.norm(motion[3:]) > 0.5
        index_q = model.idx_qs[joint_id]
        low, high = model.lowerPositionLimit[index_q], model.upperPositionLimit[index_q]
        limited = bool(np.isfinite(low) and np.isfinite(high) and low < high)
        joint = body.add_joint(
            name=model.names[joint_id],
            type=mujoco.mjtJoint.mjJNT_HINGE if revolute else mujoco.mjtJoint.mjJNT_SLIDE,
            axis=motion[3:] if revolute else motion[:3],
            range=[low, high] if limited else [0.0, 0.0],
            limited=_flag(limited),
            damping=model.damping[index_v],
            frictionloss=model.friction[index_v],
            armature=model.armature[index_v] + self.options.joint_armature_kgm2,
        )
        # A drive saturates its total torque command: the motor's torque plus the impedance's, clipped together.
        limited, effort = self._effort_limit(joint_id)
        if limited:
            joint.actfrclimited = _flag(True)
            joint.actfrcrange = [-effort, effort]

    def _add_motor(self, joint_id: int) -> None:
        # No control range: the effort limit bounds the joint's total torque, motor plus impedance (see _add_joint).
        self.spec.add_actuator(
            name=self.model.names[joint_id], target=self.model.names[joint_id], trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE,
        )

    def _add_impedance(self, joint_id: int) -> None:
        """A joint PD whose gains the simulation sets: force = kp (ctrl - q) - kd q̇, zero until then.

        Inside the physics, the kd term is integrated implicitly (``implicitfast``), as a joint drive's fast
        inner loop would damp, where a PD computed once per millisecond outside goes unstable on light links.
        """
        self.spec.add_actuator(
            name=f"{self.model.names[joint_id]}{IMPEDANCE_SUFFIX}", target=self.model.names[joint_id],
            trntype=mujoco.mjtTrn.mjTRN_JOINT, gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=[0.0] * 10, biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0.0] * 10,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE,
        )  # fmt: skip

    def _effort_limit(self, joint_id: int) -> tuple[bool, float]:
        effort = float(self.model.effortLimit[self.model.idx_vs[joint_id]])
        return bool(np.isfinite(effort) and effort > 0.0), effort

    # --- collision geometry ----------------------------------------------------------------------------------

    def _contact_attributes(self) -> dict:
        """Robot geoms touch the ground only, with the ground's friction (MuJoCo's torsional and rolling) and
        the contact stiffness of the options."""
        return {
            "contype": _ROBOT_CONTYPE, "conaffinity": _ROBOT_CONAFFINITY,
            "friction": [self.options.ground_friction, 0.005, 0.0001],
            "solref": [self.options.contact_time_constant_s, 1.0],
        }  # fmt: skip

    def _collision_geom(self, body, placement: pin.SE3, **attributes) -> None:
        body.add_geom(
            pos=placement.translation, quat=_wxyz(placement.rotation), **attributes, **self._contact_attributes()
        )

    def _add_sole_box(self, body, sole_frame_id: int, name: str) -> None:
        (x_low, x_high), (y_low, y_high) = self.robot.config.sole_x_m, self.robot.config.sole_y_m
        height = self.options.sole_box_height_m
        centre = np.array([0.5 * (x_low + x_high), 0.5 * (y_low + y_high), 0.5 * height])
        placement = self.model.frames[sole_frame_id].placement * pin.SE3(np.eye(3), centre)
        self._collision_geom(
            body, placement, name=name, type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5 * (x_high - x_low), 0.5 * (y_high - y_low), 0.5 * height],
        )  # fmt: skip

    def _links_of(self, joint_id: int) -> list[pin.Frame]:
        return [f for f in self.model.frames if f.type == pin.FrameType.BODY and f.parentJoint == joint_id]

    def _add_urdf_geoms(self, body, joint_id: int) -> bool:
        """Add the collision elements of the links of this body that MuJoCo can read; False if there are none."""
        added = False
        for frame in self._links_of(joint_id):
            for collision in self.urdf_links[frame.name].findall("collision"):
                geometry = collision.find("geometry")
                shape = geometry[0] if geometry is not None and len(geometry) else None
                if shape is None:
                    continue
                attributes = self._shape_attributes(shape)
                if attributes is None:
                    continue
                placement = frame.placement * _urdf_origin(collision.find("origin"))
                self._collision_geom(body, placement, **attributes)
                added = True
        return added

    def _shape_attributes(self, shape) -> dict | None:
        """MuJoCo geom type and size (or mesh) of a URDF ``<geometry>`` child; None when MuJoCo cannot read it."""
        # A shape with no extent (some URDFs give placeholders of size 0) is no geometry: MuJoCo refuses it.
        if shape.tag == "box":
            size = [0.5 * float(x) for x in shape.get("size").split()]
            return {"type": mujoco.mjtGeom.mjGEOM_BOX, "size": size} if min(size) > 0.0 else None
        if shape.tag == "cylinder":
            radius, length = float(shape.get("radius")), float(shape.get("length"))
            usable = radius > 0.0 and length > 0.0
            return {"type": mujoco.mjtGeom.mjGEOM_CYLINDER, "size": [radius, 0.5 * length, 0.0]} if usable else None
        if shape.tag == "sphere":
            radius = float(shape.get("radius"))
            return {"type": mujoco.mjtGeom.mjGEOM_SPHERE, "size": [radius, 0.0, 0.0]} if radius > 0.0 else None
        if shape.tag == "mesh":
            mesh = self._mesh(shape.get("filename"), shape.get("scale", "1 1 1"))
            return None if mesh is None else {"type": mujoco.mjtGeom.mjGEOM_MESH, "meshname": mesh}
        return None

    def _mesh(self, filename: str, scale_text: str) -> str | None:
        path = _resolve_mesh_path(filename)
        if path is None or path.suffix.lower() not in READABLE_MESH_SUFFIXES:
            self.dropped_meshes.append(filename)
            return None
        scale = tuple(float(x) for x in scale_text.split())
        key = (str(path), scale)
        if key not in self.meshes:
            name = f"mesh{len(self.meshes)}"
            self.spec.add_mesh(name=name, file=str(path), scale=list(scale))
            self.meshes[key] = name
        return self.meshes[key]

    def _add_limb_capsules(self, body, joint_id: int) -> None:
        """Capsules from the body's origin to its child joints and link CoMs, thick as a limb of that mass.

        The limb's volume (mass / density) is shared by its segments, as a cylinder, but never thicker than a
        ball of that volume (a short segment is a compact body). Capsules stay at least 1 cm above the ground in
        the standing posture, so that they never carry the robot's weight: near the feet, the sole boxes do.
        """
        model = self.model
        ends = [model.jointPlacements[child].translation for child in model.children[joint_id]]
        for frame in self._links_of(joint_id):
            if self.robot.description.link_mass(frame.name) > 0.0:
                ends.append(frame.placement.act(self.robot.description.link_com_offset(frame.name)))
        ends = [end for end in ends if np.linalg.norm(end) >= _MIN_SEGMENT_M]
        volume = model.inertias[joint_id].mass / self.options.limb_density_kg_m3
        ball_radius = (3.0 * volume / (4.0 * math.pi)) ** (1.0 / 3.0)
        length = sum(float(np.linalg.norm(end)) for end in ends)
        radius = min(math.sqrt(volume / (math.pi * length)), ball_radius) if ends else ball_radius
        radius = float(np.clip(radius, *_LIMB_RADIUS_RANGE_M))
        standing = self.standing_placements[joint_id]
        # A body with no segment (a hand, a head) is a ball at its CoM.
        segments = [(np.zeros(3), end) for end in ends] or [(model.inertias[joint_id].lever,) * 2]
        for start, end in segments:
            lowest_m = min(standing.act(start)[2], standing.act(end)[2])
            segment_radius = min(radius, lowest_m - _LIMB_GROUND_CLEARANCE_M)
            if segment_radius < _MIN_LIMB_RADIUS_M:
                continue
            shape = (
                {"type": mujoco.mjtGeom.mjGEOM_CAPSULE, "fromto": [*start, *end]} if ends
                else {"type": mujoco.mjtGeom.mjGEOM_SPHERE, "pos": start}
            )  # fmt: skip
            body.add_geom(size=[segment_radius, 0.0, 0.0], **shape, **self._contact_attributes())
        self.generated.append(self.body_names[joint_id])

    # --- index maps ------------------------------------------------------------------------------------------

    def _wrap(self, compiled: mujoco.MjModel) -> MujocoHumanoid:
        model, robot = self.model, self.robot
        joint_ids = range(2, model.njoints)
        names = tuple(model.names[j] for j in joint_ids)
        mj_joints = [mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_JOINT, name) for name in names]
        actuators = [mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_ACTUATOR, name) for name in names]
        impedances = [
            mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_ACTUATOR, name + IMPEDANCE_SUFFIX) for name in names
        ]
        body_id = {j: mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_BODY, n) for j, n in self.body_names.items()}
        links = {f.name: body_id[f.parentJoint] for f in model.frames if f.type == pin.FrameType.BODY}
        foot_joints = [model.frames[f].parentJoint for f in robot.sole_frame_ids]
        return MujocoHumanoid(
            robot=robot,
            model=compiled,
            joint_names=names,
            qpos_indices=np.array([compiled.jnt_qposadr[j] for j in mj_joints], dtype=int),
            dof_indices=np.array([compiled.jnt_dofadr[j] for j in mj_joints], dtype=int),
            actuator_ids=np.array(actuators, dtype=int),
            impedance_actuator_ids=np.array(impedances, dtype=int),
            effort_limits_nm=np.array(
                [effort if limited else np.inf for limited, effort in map(self._effort_limit, joint_ids)]
            ),
            base_body_id=body_id[1],
            foot_body_ids=(body_id[foot_joints[0]], body_id[foot_joints[1]]),
            sole_geom_ids=tuple(mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_GEOM, n) for n in SOLE_GEOM_NAMES),
            ground_geom_id=mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_GEOM, GROUND_GEOM_NAME),
            link_body_ids=links,
            dropped_meshes=tuple(self.dropped_meshes),
            generated_geom_bodies=tuple(self.generated),
            completed_inertia_bodies=tuple(self.completed_inertias),
            massless_bodies=tuple(self.massless),
            notes=self.notes(),
        )


def _flag(value: bool) -> mujoco.mjtLimited:
    return mujoco.mjtLimited.mjLIMITED_TRUE if value else mujoco.mjtLimited.mjLIMITED_FALSE


def _wxyz(rotation: np.ndarray) -> list[float]:
    """MuJoCo's w-first quaternion of a rotation matrix (Pinocchio's coefficients are x, y, z, w)."""
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    return [w, x, y, z]


def _urdf_origin(origin) -> pin.SE3:
    if origin is None:
        return pin.SE3.Identity()
    xyz = [float(x) for x in origin.get("xyz", "0 0 0").split()]
    rpy = [float(x) for x in origin.get("rpy", "0 0 0").split()]
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.array(xyz))


def _resolve_mesh_path(filename: str) -> Path | None:
    """The file a URDF mesh ``filename`` names, if it exists: reading the URDF made the names absolute, and left
    ``package://`` only where no folder of the package was found."""
    path = Path(filename)
    return path if path.is_absolute() and path.is_file() else None
