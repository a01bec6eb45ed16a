"""Detect the roles of a humanoid URDF's joints and links from its kinematic tree, for URDFs with no configuration.

What detection decides, in this order (each choice can be overridden by keyword; when one cannot be made, the error
says what was found and which keyword to pass):

1. Which way is up and which forward. Up is the axis of the base along which two chains of joints (the legs) end
   level with each other well below the base, +z first (REP 103); forward is the way the knees do not bend (a knee
   bends the shank back). A URDF whose zero posture stands otherwise is turned to stand x forward, z up.
2. The pelvis: the link where the two legs branch. When it is not the URDF's root (a trunk that carries the legs
   through its waist joints), the tree is re-rooted there.
3. The legs' hip and ankle pitch and roll joints, by their axes.
4. The head (the highest link with mass, preferring links named "head"), the arms (the heaviest pair of
   left-right mirrored branches) and the waist: the first joint on the chain from the pelvis to the head, whatever
   the masses, provided that its subtree carries the arms too.
5. The sole rectangle, from the bottom of the feet's collision (else visual) geometry, meshes included.
6. The standing posture: zero, with each joint brought within its limits. When that leaves a leg joint at a limit
   (a straight knee at its stop), the nearest posture that keeps the legs off their limits with the soles flat and
   the CoM over the middle of the feet.

Every decision is said, one sentence each, in the configuration's ``description``.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from collections import Counter
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from .errors import RobotDescriptionError
from .robot_config import RobotConfig, config_from_mapping
from .urdf import COLLADA_Y_UP_TO_Z_UP, UrdfDescription, collada_is_y_up

# A joint axis within ~25 degrees of a world axis counts as that axis.
_AXIS_ALIGNMENT = 0.9
# Feet are the lowest leaves, at least this fraction of the robot's size below the base ...
_FOOT_DEPTH_FRACTION = 0.3
# ... and level with each other within this distance.
_FEET_LEVEL_TOLERANCE_M = 0.05
# The standing posture keeps the leg joints that level the soles this far from their limits (rad or m).
_LEG_LIMIT_MARGIN = 0.05
# The sole is the bottom of a foot's geometry: the points within this height of its lowest one.
_SOLE_SLAB_M = 0.005
# The knee test bends a knee this far into its range (rad).
_KNEE_TEST_BEND_RAD = 0.3


def _up_candidates() -> list[tuple[np.ndarray, np.ndarray]]:
    """(up axis in the base frame, world-from-base rotation that puts it along z): +z first, then the others."""
    candidates = []
    for axis, sign in ((2, 1.0), (1, 1.0), (0, 1.0), (2, -1.0), (1, -1.0), (0, -1.0)):
        up = sign * np.eye(3)[axis]
        forward = np.eye(3)[(axis + 1) % 3]
        candidates.append((up, np.array([forward, np.cross(up, forward), up])))
    return candidates


class _Tree:
    """The model at its zero configuration (the base turned by ``base_rotation``), with the queries detection needs."""

    def __init__(self, description: UrdfDescription, base_rotation: np.ndarray | None = None):
        self.description = description
        self.model = model = description.model
        self.data = model.createData()
        self.q = pin.neutral(model)
        if base_rotation is not None:
            self.q[3:7] = pin.Quaternion(base_rotation).coeffs()
        pin.framesForwardKinematics(model, self.data, self.q)
        pin.computeJointJacobians(model, self.data, self.q)
        pin.computeSubtreeMasses(model, self.data)

    def name(self, joint_id: int) -> str:
        return self.model.names[joint_id]

    def position(self, joint_id: int) -> np.ndarray:
        return self.data.oMi[joint_id].translation

    def is_leaf(self, joint_id: int) -> bool:
        return len(self.model.subtrees[joint_id]) <= 1

    def subtree(self, joint_id: int) -> set[int]:
        return {joint_id, *self.model.subtrees[joint_id]}

    def chain(self, joint_id: int) -> list[int]:
        """Joints from just below the floating base down to ``joint_id``."""
        chain = []
        while joint_id > 1:
            chain.append(joint_id)
            joint_id = self.model.parents[joint_id]
        return chain[::-1]

    def world_axis(self, joint_id: int) -> np.ndarray | None:
        """The rotation axis of a 1-dof revolute joint in the world frame, ``None`` for other joints."""
        if self.model.nvs[joint_id] != 1:
            return None
        jacobian = pin.getJointJacobian(self.model, self.data, joint_id, pin.LOCAL_WORLD_ALIGNED)
        axis = jacobian[3:, self.model.idx_vs[joint_id]]
        norm = np.linalg.norm(axis)
        return axis / norm if norm > 0.5 else None

    def limits(self, joint_id: int) -> tuple[float, float]:
        index = self.model.idx_qs[joint_id]
        return float(self.model.lowerPositionLimit[index]), float(self.model.upperPositionLimit[index])

    def bodies_of(self, joint_id: int) -> list[int]:
        return [i for i, f in enumerate(self.model.frames) if f.type == pin.FrameType.BODY and f.parentJoint == joint_id]

    def link_of(self, joint_id: int) -> str:
        """The link a joint moves: the body frame placed at the joint itself."""
        for frame in self.bodies_of(joint_id):
            if self.model.frames[self.model.frames[frame].parentFrame].type == pin.FrameType.JOINT:
                return self.model.frames[frame].name
        return self.model.frames[self.bodies_of(joint_id)[0]].name

    def lowest_z(self, joint_id: int) -> float:
        heights = [self.position(joint_id)[2]]
        heights += [self.data.oMf[f].translation[2] for f in self.bodies_of(joint_id)]
        return float(min(heights))

    def size(self) -> float:
        """The robot's largest extent along an axis of the world (m), from its frames."""
        points = np.array([self.data.oMf[i].translation for i in range(len(self.model.frames))])
        return float(np.ptp(points, axis=0).max())


def detect(urdf: UrdfDescription, /, **overrides: Any) -> tuple[RobotConfig, UrdfDescription]:
    """A :class:`RobotConfig` for the parsed ``urdf`` and the description it refers to: ``urdf`` itself, or the
    same robot turned upright or re-rooted at its pelvis (see the module docstring). ``overrides`` (RobotConfig
    attribute names) take precedence over what is detected."""
    legs: dict[str, dict | None] = {}
    for side in ("left_leg", "right_leg"):
        given = overrides.pop(side, None)
        if given is not None and not isinstance(given, dict):
            given = dict(vars(given))
        legs[side] = given
    legs_given = all(leg is not None and len(leg) >= 5 for leg in legs.values())
    description = urdf
    if not legs_given:
        description = _root_at_pelvis(_stand_upright(description))
    tree = _Tree(description)
    decisions = list(description.notes)
    raw: dict[str, Any] = {
        "name": overrides.pop("name", description.model.name or description.path.stem),
        "urdf": str(description.path),
    }
    if "srdf" in overrides:
        raw["srdf"] = str(overrides.pop("srdf"))
    if not legs_given:
        detected = _detect_legs(tree)
        legs = {side: detected[side] | (legs[side] or {}) for side in legs}
        decisions.append(
            "legs: " + ", ".join(f"{side.split('_')[0]} {legs[side]['hip_pitch_joint']!r} to "
                                 f"{legs[side]['sole_link']!r}" for side in legs)  # fmt: skip
        )
    raw.update(legs)
    leg_joints = _leg_joints(tree, legs)
    raw["head_link"] = overrides.pop("head_link", None) or _detect_head(tree, leg_joints)
    raw["arm_root_joints"] = list(overrides.pop("arm_root_joints", None) or _detect_arms(tree, leg_joints))
    if "waist_joint" in overrides:
        raw["waist_joint"] = overrides.pop("waist_joint")
    else:
        raw["waist_joint"] = _detect_waist(tree, raw["head_link"], raw["arm_root_joints"])
        decisions.append(
            f"waist {raw['waist_joint']!r}: the first joint on the chain from the pelvis "
            f"{tree.link_of(1)!r} to the head {raw['head_link']!r}"
        )
    sole_x, sole_y = overrides.pop("sole_x_m", None), overrides.pop("sole_y_m", None)
    if sole_x is None or sole_y is None or any("sole_offset_m" not in leg for leg in legs.values()):
        detected_x, detected_y, frames, source = _detect_sole(tree, raw["left_leg"], raw["right_leg"])
        sole_x, sole_y = sole_x or detected_x, sole_y or detected_y
        for side, (offset, rpy) in zip(("left_leg", "right_leg"), frames):
            raw[side].setdefault("sole_offset_m", offset)
            raw[side].setdefault("sole_rpy_rad", rpy)
        decisions.append(f"sole {sole_x[1] - sole_x[0]:.3f} x {sole_y[1] - sole_y[0]:.3f} m from {source}")
    raw["sole"] = {"x_m": list(sole_x), "y_m": list(sole_y)}
    standing_joints, posture_note = _standing_joints(tree, raw, leg_joints)
    if posture_note:
        decisions.append(posture_note)
    standing: dict[str, Any] = {"joints": standing_joints | dict(overrides.pop("standing_joints", {}))}
    if "standing_srdf_state" in overrides:
        standing["srdf_state"] = overrides.pop("standing_srdf_state")
    raw["standing"] = standing
    raw["description"] = overrides.pop(
        "description", f"detected from {description.path.name}: " + "; ".join(decisions)
    )
    if overrides:
        raise RobotDescriptionError(f"unknown robot options {sorted(overrides)} for a URDF without configuration")
    return config_from_mapping(raw, f"detected from {description.path}"), description


# --- orientation and root ----------------------------------------------------------------------------------------


def _find_feet(tree: _Tree) -> list[int] | None:
    """The two lowest leaves well below the base and level with each other, or ``None``."""
    model = tree.model
    base_z = tree.position(1)[2]
    depth = _FOOT_DEPTH_FRACTION * tree.size()
    leaves = [j for j in range(2, model.njoints) if tree.is_leaf(j)]
    feet = sorted((j for j in leaves if tree.lowest_z(j) < base_z - depth), key=tree.lowest_z)
    if len(feet) < 2 or abs(tree.lowest_z(feet[0]) - tree.lowest_z(feet[1])) > _FEET_LEVEL_TOLERANCE_M:
        return None
    return feet[:2]


def _stand_upright(description: UrdfDescription) -> UrdfDescription:
    """``description`` turned, if need be, so that its zero posture stands z up and x forward."""
    for up, rotation in _up_candidates():
        tree = _Tree(description, rotation)
        feet = _find_feet(tree)
        if feet is not None:
            break
    else:
        return description  # leg detection says what it found
    forward = _forward_from_knees(tree, feet)
    if forward is not None:
        heading = np.array([forward, np.cross([0.0, 0.0, 1.0], forward), [0.0, 0.0, 1.0]])
        rotation = heading @ rotation
    if np.allclose(rotation, np.eye(3)):
        return description
    why = f"at its zero posture the legs hang along its {_axis_text(-up)} axis and "
    if forward is None:
        why += "the knees' limits do not say which way they bend"
    else:
        why += f"the knees bend toward its {_axis_text(-rotation.T[:, 0])} axis"
    return description.turned(rotation.T, why)


def _axis_text(vector: np.ndarray) -> str:
    index = int(np.argmax(np.abs(vector)))
    return ("-" if vector[index] < 0 else "+") + "xyz"[index]


def _knee(tree: _Tree, foot: int) -> int | None:
    """The joint of a leg that bends across the leg: a horizontal axis, farthest from the hip and from the foot."""
    chain = tree.chain(foot)
    top, bottom = tree.position(chain[0]), tree.position(foot)
    horizontal = [j for j in chain if (a := tree.world_axis(j)) is not None and abs(a[2]) < 0.5]
    if not horizontal:
        return None
    distance = lambda j: min(np.linalg.norm(tree.position(j) - top), np.linalg.norm(tree.position(j) - bottom))  # noqa: E731
    return max(horizontal, key=distance)


def _forward_from_knees(tree: _Tree, feet: list[int]) -> np.ndarray | None:
    """The horizontal world axis the feet do not move along when the knees bend into their ranges, or ``None``
    when the knees' limits do not say which way they bend."""
    model = tree.model
    directions = []
    for foot in feet:
        knee = _knee(tree, foot)
        if knee is None:
            continue
        low, high = tree.limits(knee)
        if not (np.isfinite(low) and np.isfinite(high)) or abs(low + high) < 0.1 * (high - low):
            continue
        q = tree.q.copy()
        q[model.idx_qs[knee]] = np.clip(np.sign(low + high) * _KNEE_TEST_BEND_RAD, low, high)
        data = model.createData()
        pin.forwardKinematics(model, data, q)
        motion = data.oMi[foot].translation - tree.position(foot)
        if np.linalg.norm(motion[:2]) > 1e-3:
            directions.append(-motion[:2] / np.linalg.norm(motion[:2]))
    if not directions:
        return None
    mean = np.mean(directions, axis=0)
    index = int(np.argmax(np.abs(mean)))
    # Knees that disagree (one URDF's limits let its left knee bend forward) or a slanted bend say nothing.
    if np.linalg.norm(mean) < 0.5 or abs(mean[index]) < _AXIS_ALIGNMENT * np.linalg.norm(mean):
        return None
    forward = np.zeros(3)
    forward[index] = np.sign(mean[index])
    return forward


def _root_at_pelvis(description: UrdfDescription) -> UrdfDescription:
    """``description`` re-rooted at the link where its legs branch, when that is not its root."""
    tree = _Tree(description)
    feet = _find_feet(tree)
    if feet is None:
        return description
    ancestors = set(tree.chain(feet[0]))
    branch = next((j for j in reversed(tree.chain(feet[1])) if j in ancestors), 1)
    if branch == 1:
        return description
    pelvis = tree.link_of(branch)
    root = description.root_link
    return description.rerooted(pelvis, f"the legs branch there, below the root link {root!r}")


# --- legs, head, arms, waist -------------------------------------------------------------------------------------


def _detect_legs(tree: _Tree) -> dict[str, dict[str, Any]]:
    feet = _find_feet(tree)
    if feet is None:
        model = tree.model
        base_z = tree.position(1)[2]
        leaves = [j for j in range(2, model.njoints) if tree.is_leaf(j)]
        found = ", ".join(f"{tree.name(j)} (z = {tree.lowest_z(j):.3f} m)" for j in sorted(leaves, key=tree.lowest_z))
        raise RobotDescriptionError(
            f"{tree.description.path}: cannot find two legs: a leg is a chain of joints ending well below the "
            f"base (z = {base_z:.3f} m) in a foot level with the other, with any axis of the base as up (z tried "
            f"first). At the zero posture, z up, the chain ends are {found or 'none'}. Pass left_leg={{...}} and "
            "right_leg={...} with hip_pitch_joint, hip_roll_joint, ankle_pitch_joint, ankle_roll_joint and "
            "sole_link (the URDF must then stand z up, x forward at its zero posture)."
        )
    feet = sorted(feet, key=lambda j: -tree.position(j)[1])  # left (+y) first
    return {side: _leg_roles(tree, foot) for side, foot in zip(("left_leg", "right_leg"), feet)}


def _leg_roles(tree: _Tree, foot_joint: int) -> dict[str, Any]:
    chain = tree.chain(foot_joint)
    pitch = [j for j in chain if (a := tree.world_axis(j)) is not None and abs(a[1]) > _AXIS_ALIGNMENT]
    roll = [j for j in chain if (a := tree.world_axis(j)) is not None and abs(a[0]) > _AXIS_ALIGNMENT]
    names = [tree.name(j) for j in chain]
    if len(pitch) < 2 or not roll:
        raise RobotDescriptionError(
            f"{tree.description.path}: the leg {names} needs a hip and an ankle pitch joint (axis along y) and a "
            f"roll joint (axis along x); found pitch {[tree.name(j) for j in pitch]}, roll "
            f"{[tree.name(j) for j in roll]}. Pass left_leg={{...}} / right_leg={{...}} to name them."
        )
    return {
        "hip_pitch_joint": tree.name(pitch[0]),
        "hip_roll_joint": tree.name(roll[0]),
        "ankle_pitch_joint": tree.name(pitch[-1]),
        "ankle_roll_joint": tree.name(roll[-1]),
        "sole_link": tree.link_of(foot_joint),
    }


def _leg_joints(tree: _Tree, legs: dict[str, dict[str, Any]]) -> set[int]:
    """Every joint of both legs: the subtrees of the first joints on the chains to the ankles."""
    model = tree.model
    joints: set[int] = set()
    for leg in legs.values():
        name = leg.get("ankle_pitch_joint")
        if name and model.existJointName(name):
            chain = tree.chain(model.getJointId(name))
            if chain:
                joints |= tree.subtree(chain[0])
    return joints


def _detect_head(tree: _Tree, leg_joints: set[int]) -> str:
    """The highest link off the legs with mass, preferring links named 'head'."""
    model = tree.model
    links = [(f.name, i) for i, f in enumerate(model.frames)
             if f.type == pin.FrameType.BODY and f.parentJoint not in leg_joints]  # fmt: skip
    massive = [(name, i) for name, i in links if tree.description.link_mass(name) > 0.0] or links
    named = [(name, i) for name, i in massive if "head" in name.lower()] or massive

    def com_height(item):
        name, frame = item
        return tree.data.oMf[frame].act(tree.description.link_com_offset(name))[2]

    return max(named, key=com_height)[0]


def _detect_arms(tree: _Tree, leg_joints: set[int]) -> list[str]:
    """The pair of sibling subtrees off the legs that mirror each other left-right and weigh the most."""
    model = tree.model
    joints = [j for j in range(2, model.njoints) if j not in leg_joints]
    best: tuple[float, list[str]] = (0.0, [])
    for i, left in enumerate(joints):
        for right in joints[i + 1 :]:
            if model.parents[left] != model.parents[right] or len(model.subtrees[left]) < 2:
                continue
            y_left, y_right = tree.position(left)[1], tree.position(right)[1]
            if y_left * y_right < 0 and min(abs(y_left), abs(y_right)) > 0.03:
                mass = tree.data.mass[left] + tree.data.mass[right]
                pair = sorted([left, right], key=lambda j: -tree.position(j)[1])
                if mass > best[0]:
                    best = (mass, [tree.name(j) for j in pair])
    return best[1]


def _detect_waist(tree: _Tree, head_link: str, arm_roots: list[str]) -> str:
    """The first joint on the chain from the pelvis to the head, if its subtree carries the arms too."""
    model = tree.model
    chain = tree.chain(model.frames[model.getBodyId(head_link)].parentJoint) if model.existBodyName(head_link) else []
    arms = {model.getJointId(name) for name in arm_roots if model.existJointName(name)}
    if chain and arms <= tree.subtree(chain[0]):
        return tree.name(chain[0])
    below_base = [tree.name(j) for j in range(2, model.njoints) if model.parents[j] == 1]
    raise RobotDescriptionError(
        f"{tree.description.path}: no waist joint: the joints below the floating base are {below_base}, and none "
        f"of them leads to the head {head_link!r} with the arms {arm_roots} below it, so the trunk seems rigid with "
        "the pelvis. Pass waist_joint=<joint name> naming the joint whose subtree is the upper body."
    )


# --- soles -------------------------------------------------------------------------------------------------------


def _detect_sole(tree: _Tree, left_leg: dict[str, Any], right_leg: dict[str, Any]):
    """Sole rectangle, each sole frame's offset and turn in its link (x forward, z up at the detection posture)
    and where they came from: the bottom of the foot links' geometry."""
    model = tree.model
    path = tree.description.path
    boxes, sources = [], []
    for leg in (left_leg, right_leg):
        if not model.existBodyName(leg["sole_link"]):
            raise RobotDescriptionError(f"{path}: sole_link {leg['sole_link']!r} is not a link")
        body = model.getBodyId(leg["sole_link"])
        points, source, problems = _foot_points(tree, model.frames[body].parentJoint)
        if points is None:
            why = f" ({'; '.join(problems)})" if problems else ""
            raise RobotDescriptionError(
                f"{path}: the foot link {leg['sole_link']!r} has no collision or visual geometry to find its sole "
                f"from{why}. Pass sole_x_m=(min, max), sole_y_m=(min, max) and a sole_offset_m in each leg."
            )
        sole = points[points[:, 2] <= points[:, 2].min() + _SOLE_SLAB_M]
        boxes.append((body, sole.min(axis=0), sole.max(axis=0)))
        sources.append(source)
    offsets, x_ranges, y_ranges = [], [], []
    for (body, low, high), leg in zip(boxes, (left_leg, right_leg)):
        ankle = tree.position(model.getJointId(leg["ankle_pitch_joint"]))
        sole_point = np.array([ankle[0], ankle[1], low[2]])
        link = tree.data.oMf[body]
        offsets.append((tuple(float(x) for x in link.actInv(sole_point)),
                        tuple(float(x) for x in pin.rpy.matrixToRpy(link.rotation.T))))  # fmt: skip
        x_ranges.append((low[0] - ankle[0], high[0] - ankle[0]))
        y_ranges.append((low[1] - ankle[1], high[1] - ankle[1]))
    # Both feet get the same rectangle, the intersection of the two, mirrored in y.
    x_range = (max(r[0] for r in x_ranges), min(r[1] for r in x_ranges))
    half_width = min(min(-r[0], r[1]) for r in y_ranges)
    return x_range, (-half_width, half_width), offsets, sources[0]


def _foot_points(tree: _Tree, joint_id: int) -> tuple[np.ndarray | None, str, list[str]]:
    """World points of the geometry moved by ``joint_id`` at the detection posture (mesh vertices, the corners of
    primitive shapes' boxes), what they came from, and why a kind of geometry could not be read."""
    links = {tree.model.frames[f].name for f in tree.bodies_of(joint_id)}
    problems = []
    for kind, tag in ((pin.GeometryType.COLLISION, "collision"), (pin.GeometryType.VISUAL, "visual")):
        text = _geometry_of_links(tree.description.tree, links, tag)
        if text is None:
            continue
        try:
            geometry = pin.buildGeomFromUrdfString(tree.model, text, kind, package_dirs=[])
        except (ValueError, RuntimeError, OSError) as error:
            problems.append(f"its {tag} geometry cannot be read: {error}")
            continue
        geometry_data = geometry.createData()
        pin.updateGeometryPlacements(tree.model, tree.data, geometry, geometry_data)
        points, names = [], []
        for index, item in enumerate(geometry.geometryObjects):
            if item.parentJoint != joint_id:
                continue
            placement, shape = geometry_data.oMg[index], item.geometry
            if hasattr(shape, "vertices"):
                vertices = np.asarray(shape.vertices())
                name = f"the {tag} mesh {item.meshPath}"
                if item.meshPath.lower().endswith(".dae") and collada_is_y_up(item.meshPath):
                    placement, name = _foot_mesh_reading(vertices, placement, name)
                names.append(name)
            else:
                shape.computeLocalAABB()
                low, high = shape.aabb_local.min_, shape.aabb_local.max_
                vertices = np.array(np.meshgrid(*zip(low, high))).T.reshape(-1, 3)
                names.append(f"{tag} {type(shape).__name__.lower()}")
            points.append(vertices @ placement.rotation.T + placement.translation)
        if points:
            counts = Counter(names)
            source = " and ".join(name if count == 1 else f"{count} x {name}" for name, count in counts.items())
            return np.vstack(points), source, problems
    return None, "", problems


def _foot_mesh_reading(vertices: np.ndarray, placement: pin.SE3, name: str) -> tuple[pin.SE3, str]:
    """Where a y-up Collada foot mesh's vertices go, and what to call the mesh.

    ROS's loaders turn a Collada file that says it is y-up onto the z-up world, and most URDFs place such meshes for
    it. Some turn the mesh in their ``<origin>`` instead: iCub's ``upmc`` feet are placed one way in
    example-robot-data and the other in icub-models. A foot is long (along x, forward) for its height, so the file's
    word is taken unless the foot read as written is longer for its height than turned.
    """
    turned = placement * COLLADA_Y_UP_TO_Z_UP

    def length_over_height(where: pin.SE3) -> float:
        extent = np.ptp(vertices @ where.rotation.T, axis=0)
        return float(extent[0] / max(extent[2], 1e-9))

    if length_over_height(placement) <= length_over_height(turned):
        return turned, name
    why = "turned from y-up to z-up as the file says, the foot would be shorter for its height"
    return placement, f"{name} (read as written: {why})"


def _geometry_of_links(tree: ET.Element, links: set[str], tag: str) -> str | None:
    """The URDF text with the ``tag`` geometry of ``links`` only (``None`` if they have none): one unreadable mesh
    elsewhere in the robot then does not hide the feet's."""
    stripped = copy.deepcopy(tree)
    found = False
    for link in stripped.iter("link"):
        for element in link.findall("visual") + link.findall("collision"):
            if element.tag != tag or link.get("name") not in links:
                link.remove(element)
            else:
                found = True
    return ET.tostring(stripped, encoding="unicode") if found else None


# --- standing posture --------------------------------------------------------------------------------------------


def _standing_joints(tree: _Tree, raw: dict[str, Any], leg_joints: set[int]) -> tuple[dict[str, float], str | None]:
    """The standing posture's joint values (those not zero) and a sentence on how it was chosen (``None`` when it
    is the zero posture)."""
    model = tree.model
    q = tree.q.copy()
    clipped = []
    for joint_id in range(2, model.njoints):
        if model.nqs[joint_id] == 1:
            low, high = tree.limits(joint_id)
            if not low <= 0.0 <= high:
                q[model.idx_qs[joint_id]] = np.clip(0.0, low, high)
                clipped.append(tree.name(joint_id))
    note = f"standing posture: zero, with {clipped} at the limit nearest zero" if clipped else None
    ranges = _pitch_ranges(tree, raw)
    blocked = [j for j, (low, high) in ranges.items() if not low <= q[model.idx_qs[j]] <= high]
    if blocked:
        q = _posture_within(tree, raw, q, ranges)
        moved = ", ".join(f"{tree.name(j)} {q[model.idx_qs[j]]:+.3f}" for j in ranges)
        note = (f"standing posture: {[tree.name(j) for j in blocked]} at zero would be at a limit of their range or "
                f"straight, so the legs stand at {moved} rad, the nearest posture with the knees bent, every leg "
                "joint off its limits, the soles flat and the CoM over the middle of the feet")  # fmt: skip
    joints = {tree.name(j): float(q[model.idx_qs[j]]) for j in range(2, model.njoints)
              if model.nqs[j] == 1 and q[model.idx_qs[j]] != 0.0}  # fmt: skip
    return joints, note


def _pitch_ranges(tree: _Tree, raw: dict[str, Any]) -> dict[int, tuple[float, float]]:
    """Each leg's pitch joints from the hip down to the ankle, with the range the standing posture may use: the
    joint's limits less a margin, and for a knee (between hip and ankle) bent at least that margin, the way its
    limits let it bend. A straight knee can move a foot up or down only to second order, which the levelling of
    the soles and the whole-body IK cannot work with."""
    model = tree.model
    ranges: dict[int, tuple[float, float]] = {}
    for side in ("left_leg", "right_leg"):
        leg = raw[side]
        if not (model.existJointName(leg["hip_pitch_joint"]) and model.existJointName(leg["ankle_pitch_joint"])):
            continue
        hip, ankle = model.getJointId(leg["hip_pitch_joint"]), model.getJointId(leg["ankle_pitch_joint"])
        chain = tree.chain(ankle)
        if hip not in chain:
            continue
        for joint_id in chain[chain.index(hip) : chain.index(ankle) + 1]:
            axis = tree.world_axis(joint_id)
            if axis is None or abs(axis[1]) < _AXIS_ALIGNMENT:
                continue
            low, high = tree.limits(joint_id)
            low, high = (low + _LEG_LIMIT_MARGIN, high - _LEG_LIMIT_MARGIN) if np.isfinite(low + high) else (-np.inf, np.inf)
            if joint_id not in (hip, ankle) and np.isfinite(low + high) and abs(low + high) > 1e-9:
                if low + high > 0.0:
                    low = max(low, _LEG_LIMIT_MARGIN)
                else:
                    high = min(high, -_LEG_LIMIT_MARGIN)
            if low > high:  # a range narrower than the margins: its middle
                low = high = 0.5 * sum(tree.limits(joint_id))
            ranges[joint_id] = (low, high)
    return ranges


def _posture_within(tree: _Tree, raw: dict[str, Any], q: np.ndarray,
                    ranges: dict[int, tuple[float, float]]) -> np.ndarray:  # fmt: skip
    """``q`` with the legs' pitch joints moved the least that puts them in ``ranges`` with both soles flat and at
    one height and the CoM above the middle of the soles (base fixed)."""
    model = tree.model
    data = model.createData()
    joints = list(ranges)
    indices = [model.idx_qs[j] for j in joints]
    low = np.array([ranges[j][0] for j in joints])
    high = np.array([ranges[j][1] for j in joints])
    fixed = low >= high
    low, high = np.where(fixed, low - 1e-9, low), np.where(fixed, high + 1e-9, high)
    start = np.clip(q[indices], low, high)
    feet = [model.getBodyId(raw[side]["sole_link"]) for side in ("left_leg", "right_leg")]
    flat = [tree.data.oMf[f].rotation.copy() for f in feet]
    centre_x = 0.5 * sum(raw["sole"]["x_m"])
    sole_centres = [
        pin.SE3(pin.rpy.rpyToMatrix(*raw[side].get("sole_rpy_rad", (0.0, 0.0, 0.0))),
                np.array(raw[side]["sole_offset_m"])).act(np.array([centre_x, 0.0, 0.0]))
        for side in ("left_leg", "right_leg")
    ]  # fmt: skip

    def residuals(values: np.ndarray) -> np.ndarray:
        trial = q.copy()
        trial[indices] = values
        pin.framesForwardKinematics(model, data, trial)
        com = pin.centerOfMass(model, data, trial)
        rows, centres = [], []
        for foot, rotation, centre in zip(feet, flat, sole_centres):
            placement = data.oMf[foot]
            tilt = placement.rotation @ rotation.T
            rows += [tilt[0, 2], tilt[1, 2]]
            centres.append(placement.act(centre))
        rows += [centres[0][2] - centres[1][2], com[0] - 0.5 * (centres[0][0] + centres[1][0])]
        return np.concatenate([10.0 * np.array(rows), 0.1 * (values - start)])

    solution = least_squares(residuals, start, bounds=(low, high), xtol=1e-12, ftol=1e-12, gtol=1e-12)
    q = q.copy()
    q[indices] = solution.x
    return q
