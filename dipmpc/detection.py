"""Detect the roles of a humanoid URDF's joints and links from its kinematic tree, for URDFs with no configuration.

Assumes the URDF's zero configuration stands upright with x forward, y left and z up (REP 103). Each detected
choice can be overridden by keyword; when a choice cannot be made the error says what was found and which
keyword to pass.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from .errors import RobotDescriptionError
from .robot_config import RobotConfig, config_from_mapping, example_robot_data_dir
from .urdf import UrdfDescription

# A joint axis within ~25 degrees of a world axis counts as that axis.
_AXIS_ALIGNMENT = 0.9
# Feet are the lowest leaves, at least this fraction of the robot's height below the base ...
_FOOT_DEPTH_FRACTION = 0.3
# ... and level with each other within this distance.
_FEET_LEVEL_TOLERANCE_M = 0.05


class _Tree:
    """The model at its zero configuration, with the tree queries detection needs."""

    def __init__(self, description: UrdfDescription):
        self.description = description
        self.model = model = description.model
        self.data = model.createData()
        self.q = pin.neutral(model)
        pin.framesForwardKinematics(model, self.data, self.q)
        pin.computeJointJacobians(model, self.data, self.q)
        pin.computeSubtreeMasses(model, self.data)
        self.source = f"detected from {description.path}"

    def name(self, joint_id: int) -> str:
        return self.model.names[joint_id]

    def position(self, joint_id: int) -> np.ndarray:
        return self.data.oMi[joint_id].translation

    def is_leaf(self, joint_id: int) -> bool:
        return len(self.model.subtrees[joint_id]) <= 1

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

    def bodies_of(self, joint_id: int) -> list[int]:
        return [i for i, f in enumerate(self.model.frames) if f.type == pin.FrameType.BODY and f.parentJoint == joint_id]

    def lowest_z(self, joint_id: int) -> float:
        heights = [self.position(joint_id)[2]]
        heights += [self.data.oMf[f].translation[2] for f in self.bodies_of(joint_id)]
        return float(min(heights))

    def height_range(self) -> float:
        heights = [self.data.oMf[i].translation[2] for i in range(len(self.model.frames))]
        return float(max(heights) - min(heights))


def detect_config(urdf: UrdfDescription, /, **overrides: Any) -> RobotConfig:
    """A :class:`RobotConfig` for the parsed ``urdf``; ``overrides`` (RobotConfig attribute names) take precedence."""
    description = urdf
    tree = _Tree(description)
    raw: dict[str, Any] = {
        "name": overrides.pop("name", description.model.name or description.path.stem),
        "description": overrides.pop("description", f"detected from {description.path.name}"),
        "urdf": str(description.path),
    }
    if "srdf" in overrides:
        raw["srdf"] = str(overrides.pop("srdf"))
    legs = {}
    for side in ("left_leg", "right_leg"):
        given = overrides.pop(side, None)
        if given is not None and not isinstance(given, dict):
            given = dict(vars(given))
        legs[side] = given
    if any(leg is None or len(leg) < 5 for leg in legs.values()):
        detected = _detect_legs(tree)
        legs = {side: detected[side] | (legs[side] or {}) for side in legs}
    raw.update(legs)
    raw["waist_joint"] = overrides.pop("waist_joint", None) or _detect_waist(tree, legs)
    waist_id = tree.model.getJointId(raw["waist_joint"]) if tree.model.existJointName(raw["waist_joint"]) else None
    raw["head_link"] = overrides.pop("head_link", None) or _detect_head(tree, waist_id)
    raw["arm_root_joints"] = list(overrides.pop("arm_root_joints", None) or _detect_arms(tree, waist_id))
    standing: dict[str, Any] = {"joints": _zero_within_limits(tree) | dict(overrides.pop("standing_joints", {}))}
    if "standing_srdf_state" in overrides:
        standing["srdf_state"] = overrides.pop("standing_srdf_state")
    raw["standing"] = standing
    sole_x, sole_y = overrides.pop("sole_x_m", None), overrides.pop("sole_y_m", None)
    if sole_x is None or sole_y is None or any("sole_offset_m" not in (leg or {}) for leg in legs.values()):
        detected_x, detected_y, offsets = _detect_sole(tree, raw["left_leg"], raw["right_leg"])
        sole_x, sole_y = sole_x or detected_x, sole_y or detected_y
        for side, offset in zip(("left_leg", "right_leg"), offsets):
            raw[side].setdefault("sole_offset_m", offset)
    raw["sole"] = {"x_m": list(sole_x), "y_m": list(sole_y)}
    if overrides:
        raise RobotDescriptionError(f"unknown robot options {sorted(overrides)} for a URDF without configuration")
    return config_from_mapping(raw, tree.source)


def _zero_within_limits(tree: _Tree) -> dict[str, float]:
    """The standing posture is the zero configuration, with joints whose limits exclude zero at the nearest limit."""
    model = tree.model
    joints = {}
    for joint_id in range(2, model.njoints):
        if model.nqs[joint_id] == 1:
            index = model.idx_qs[joint_id]
            low, high = model.lowerPositionLimit[index], model.upperPositionLimit[index]
            if not low <= 0.0 <= high:
                joints[tree.name(joint_id)] = float(np.clip(0.0, low, high))
    return joints


def _detect_legs(tree: _Tree) -> dict[str, dict[str, Any]]:
    model = tree.model
    base_z = tree.position(1)[2]
    depth = _FOOT_DEPTH_FRACTION * tree.height_range()
    leaves = [j for j in range(2, model.njoints) if tree.is_leaf(j)]
    feet = sorted((j for j in leaves if tree.lowest_z(j) < base_z - depth), key=tree.lowest_z)
    found = ", ".join(f"{tree.name(j)} (z = {tree.lowest_z(j):.3f} m)" for j in sorted(leaves, key=tree.lowest_z))
    if len(feet) < 2 or abs(tree.lowest_z(feet[0]) - tree.lowest_z(feet[1])) > _FEET_LEVEL_TOLERANCE_M:
        raise RobotDescriptionError(
            f"{tree.description.path}: cannot find two legs: a leg is a chain of joints ending well below the "
            f"base (z = {base_z:.3f} m) in a foot level with the other. The chain ends are {found or 'none'}. "
            "Pass left_leg={...} and right_leg={...} with hip_pitch_joint, hip_roll_joint, ankle_pitch_joint, "
            "ankle_roll_joint and sole_link."
        )
    feet = sorted(feet[:2], key=lambda j: -tree.position(j)[1])  # left (+y) first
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
    bodies = tree.bodies_of(foot_joint)
    return {
        "hip_pitch_joint": tree.name(pitch[0]),
        "hip_roll_joint": tree.name(roll[0]),
        "ankle_pitch_joint": tree.name(pitch[-1]),
        "ankle_roll_joint": tree.name(roll[-1]),
        "sole_link": tree.model.frames[bodies[0]].name,
    }


def _detect_waist(tree: _Tree, legs: dict[str, dict[str, Any]]) -> str:
    """The branch below the floating base that carries the trunk: most of the non-leg mass, and the highest link."""
    model = tree.model
    leg_joints = {model.getJointId(leg[key]) for leg in legs.values() for key in ("hip_pitch_joint", "ankle_pitch_joint")
                  if model.existJointName(leg[key])}  # fmt: skip
    below_base = [j for j in range(2, model.njoints) if model.parents[j] == 1]
    branches = [j for j in below_base if not leg_joints & set(model.subtrees[j])]
    if branches:
        heaviest = max(branches, key=lambda j: tree.data.mass[j])
        highest = max(
            (j for b in branches for j in model.subtrees[b]),
            key=lambda j: max([tree.position(j)[2]] + [tree.data.oMf[f].translation[2] for f in tree.bodies_of(j)]),
        )
        carries_trunk = 2 * tree.data.mass[heaviest] >= sum(tree.data.mass[j] for j in branches)
        if carries_trunk and highest in model.subtrees[heaviest]:
            return tree.name(heaviest)
    raise RobotDescriptionError(
        f"{tree.description.path}: no waist joint: the joints below the floating base are "
        f"{[tree.name(j) for j in below_base]}, and none of those off the legs carries the trunk (most of the "
        "upper-body mass and the head), so the trunk seems rigid with the pelvis. Pass waist_joint=<joint name> "
        "naming the joint whose subtree is the upper body."
    )


def _detect_head(tree: _Tree, waist_id: int | None) -> str:
    """The highest link of the upper body with mass, preferring links named 'head'."""
    model = tree.model
    upper = set(model.subtrees[waist_id]) if waist_id is not None else set(range(1, model.njoints))
    links = [(f.name, i) for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY and f.parentJoint in upper]
    massive = [(name, i) for name, i in links if tree.description.link_mass(name) > 0.0] or links
    named = [(name, i) for name, i in massive if "head" in name.lower()] or massive

    def com_height(item):
        name, frame = item
        return tree.data.oMf[frame].act(tree.description.link_com_offset(name))[2]

    return max(named, key=com_height)[0]


def _detect_arms(tree: _Tree, waist_id: int | None) -> list[str]:
    """The pair of sibling subtrees of the upper body that mirror each other left-right and weigh the most."""
    if waist_id is None:
        return []
    model = tree.model
    upper = list(model.subtrees[waist_id])
    best: tuple[float, list[str]] = (0.0, [])
    for i, left in enumerate(upper):
        for right in upper[i + 1 :]:
            if model.parents[left] != model.parents[right] or len(model.subtrees[left]) < 2:
                continue
            y_left, y_right = tree.position(left)[1], tree.position(right)[1]
            if y_left * y_right < 0 and min(abs(y_left), abs(y_right)) > 0.03:
                mass = tree.data.mass[left] + tree.data.mass[right]
                pair = sorted([left, right], key=lambda j: -tree.position(j)[1])
                if mass > best[0]:
                    best = (mass, [tree.name(j) for j in pair])
    return best[1]


def _detect_sole(tree: _Tree, left_leg: dict[str, Any], right_leg: dict[str, Any]):
    """Sole rectangle and sole offsets from the collision (else visual) geometry of the foot links."""
    model = tree.model
    path = tree.description.path
    package_dirs = [str(path.parent), str(path.parent.parent), str(example_robot_data_dir().parent)]
    boxes = []
    for leg in (left_leg, right_leg):
        if not model.existBodyName(leg["sole_link"]):
            raise RobotDescriptionError(f"{path}: sole_link {leg['sole_link']!r} is not a link")
        body = model.getBodyId(leg["sole_link"])
        points = _geometry_points(tree, package_dirs, model.frames[body].parentJoint)
        if points is None:
            raise RobotDescriptionError(
                f"{path}: the foot link {leg['sole_link']!r} has no collision or visual geometry to find its sole "
                "from. Pass sole_x_m=(min, max), sole_y_m=(min, max) and a sole_offset_m in each leg."
            )
        boxes.append((body, points.min(axis=0), points.max(axis=0)))
    offsets, x_ranges, y_ranges = [], [], []
    for (body, low, high), leg in zip(boxes, (left_leg, right_leg)):
        ankle = tree.position(model.getJointId(leg["ankle_pitch_joint"]))
        sole_point = np.array([ankle[0], ankle[1], low[2]])
        offsets.append(tuple(float(x) for x in tree.data.oMf[body].actInv(sole_point)))
        x_ranges.append((low[0] - ankle[0], high[0] - ankle[0]))
        y_ranges.append((low[1] - ankle[1], high[1] - ankle[1]))
    # Both feet get the same rectangle, the intersection of the two, mirrored in y.
    x_range = (max(r[0] for r in x_ranges), min(r[1] for r in x_ranges))
    half_width = min(min(-r[0], r[1]) for r in y_ranges)
    return x_range, (-half_width, half_width), offsets


def _geometry_points(tree: _Tree, package_dirs: list[str], joint_id: int) -> np.ndarray | None:
    """World-frame corners of the bounding boxes of the geometries attached to ``joint_id``, at zero configuration."""
    for kind in (pin.GeometryType.COLLISION, pin.GeometryType.VISUAL):
        try:
            geometry = pin.buildGeomFromUrdfString(tree.model, tree.description.text, kind, package_dirs=package_dirs)
        except (ValueError, RuntimeError, OSError):
            continue
        geometry_data = geometry.createData()
        pin.updateGeometryPlacements(tree.model, tree.data, geometry, geometry_data)
        points = []
        for index, item in enumerate(geometry.geometryObjects):
            if item.parentJoint != joint_id:
                continue
            shape = item.geometry
            shape.computeLocalAABB()
            low, high = shape.aabb_local.min_, shape.aabb_local.max_
            for corner in np.array(np.meshgrid(*zip(low, high))).T.reshape(-1, 3):
                points.append(geometry_data.oMg[index].act(corner))
        if points:
            return np.array(points)
    return None


