"""A small synthetic humanoid URDF, with switches that break it in the ways the loader must report or repair."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

FOOT_BOX_SIZE_M = (0.2, 0.1, 0.02)
FOOT_BOX_CENTRE_M = (0.03, 0.0, -0.06)


def _link(name: str, mass: float, com=(0.0, 0.0, 0.0), geometry: str = "") -> str:
    return (
        f'<link name="{name}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/><mass value="{mass}"/>'
        f'<inertia ixx="{0.01 if mass else 0}" iyy="{0.01 if mass else 0}" izz="{0.01 if mass else 0}" ixy="0" '
        f'ixz="0" iyz="0"/></inertial>{geometry}</link>'
    )


def _box(size, origin) -> str:
    return (
        f'<collision><origin xyz="{origin[0]} {origin[1]} {origin[2]}"/>'
        f'<geometry><box size="{size[0]} {size[1]} {size[2]}"/></geometry></collision>'
    )


def _joint(name: str, parent: str, child: str, xyz, axis=(0, 1, 0), kind="revolute", limits=(-2.0, 2.0),
           rpy=(0.0, 0.0, 0.0), effort: float = 100.0) -> str:  # fmt: skip
    limit = f'<limit lower="{limits[0]}" upper="{limits[1]}" effort="{effort}" velocity="5"/>' if kind == "revolute" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
        f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>{limit}</joint>'
    )


def humanoid_urdf(
    *,
    legs: int = 2,
    waist: bool = True,
    fixed_to_world: bool = False,
    knee_limits: tuple[float, float] = (-0.1, 2.2),
    foot_geometry: str = "box",
    trunk_as_root: bool = False,
    base_rotation: np.ndarray | None = None,
    fingers: int = 0,
    ankle_effort_nm: float = 100.0,
    finger_effort_nm: float = 100.0,
    name: str = "synthetic",
) -> str:
    """A 0.9 m humanoid: pelvis, legs (hip yaw/roll/pitch, knee, ankle pitch/roll, foot), trunk, arms, head.

    Args:
        legs: 2, or 1 for a robot detection must refuse.
        waist: A revolute waist (``False``: the trunk fixed to the pelvis).
        fixed_to_world: A root link ``world`` holding the pelvis by a fixed joint, as URDFs for Gazebo have.
        knee_limits: The knees' range (rad); zero outside it makes the zero posture one detection must leave.
        foot_geometry: ``"box"`` (a collision box), ``"mesh"`` (``package://synthetic_description/meshes/foot.dae``,
            written by :func:`write_package`) or ``"none"``.
        trunk_as_root: The trunk is the URDF's root and carries the legs through the waist joint (the pelvis
            below it), as some URDFs are written.
        base_rotation: The pelvis frame turned by this rotation (its x, y, z are the columns' axes of the
            upright robot): a zero posture that does not stand z up, x forward.
        fingers: Massless moving links added to each hand.
        ankle_effort_nm: The effort limit of the ankle joints.
        finger_effort_nm: The effort limit of the finger joints (0: none, as URDFs give for joints they do not
            actuate).
        name: The ``<robot name>``.
    """
    rotation = np.eye(3) if base_rotation is None else np.asarray(base_rotation, dtype=float)

    def from_pelvis(xyz):
        """Origin of a joint the pelvis carries: xyz in the upright frame, placed in the turned pelvis frame."""
        return tuple(rotation.T @ np.array(xyz, dtype=float)), tuple(pin.rpy.matrixToRpy(rotation.T))

    pelvis_com = tuple(rotation.T @ np.zeros(3))
    parts = [_link("pelvis", 5.0, pelvis_com)]
    if fixed_to_world:
        parts += ['<link name="world"/>', _joint("world_joint", "world", "pelvis", (0, 0, 0), kind="fixed")]
    for side, y in (("left", 0.08), ("right", -0.08))[:legs]:
        chain = [
            (f"{side}_hip_yaw", (0, y, -0.05), (0, 0, 1), (-2.0, 2.0)),
            (f"{side}_hip_roll", (0, 0, 0), (1, 0, 0), (-2.0, 2.0)),
            (f"{side}_hip_pitch", (0, 0, 0), (0, 1, 0), (-2.0, 2.0)),
            (f"{side}_knee", (0, 0, -0.3), (0, 1, 0), knee_limits),
            (f"{side}_ankle_pitch", (0, 0, -0.3), (0, 1, 0), (-2.0, 2.0)),
            (f"{side}_ankle_roll", (0, 0, 0), (1, 0, 0), (-2.0, 2.0)),
        ]
        parent = "pelvis"
        for index, (joint, xyz, axis, limits) in enumerate(chain):
            child = f"{joint}_link"
            foot = index == len(chain) - 1
            geometry = ""
            if foot and foot_geometry == "box":
                geometry = _box(FOOT_BOX_SIZE_M, FOOT_BOX_CENTRE_M)
            elif foot and foot_geometry == "mesh":
                geometry = ('<collision><origin xyz="0 0 0"/><geometry><mesh '
                            'filename="package://synthetic_description/meshes/foot.dae"/></geometry></collision>')  # fmt: skip
            parts += [_link(child, 0.5 if foot else 2.0, (0, 0, -0.03 if foot else -0.15), geometry)]
            effort = ankle_effort_nm if "ankle" in joint else 100.0
            if parent == "pelvis":
                origin, rpy = from_pelvis(xyz)
                parts += [_joint(joint, parent, child, origin, axis, limits=limits, rpy=rpy, effort=effort)]
            else:
                parts += [_joint(joint, parent, child, xyz, axis, limits=limits, effort=effort)]
            parent = child
    trunk = "torso"
    if trunk_as_root:
        # The torso is the root; the pelvis hangs from it by the waist joint.
        parts += [_link("torso", 8.0, (0, 0, 0.15)), _joint("waist", "torso", "pelvis", (0, 0, -0.05), (0, 0, 1))]
    elif waist:
        origin, rpy = from_pelvis((0, 0, 0.05))
        parts += [_link("torso", 8.0, (0, 0, 0.15)), _joint("waist", "pelvis", "torso", origin, (0, 0, 1), rpy=rpy)]
    else:
        origin, rpy = from_pelvis((0, 0, 0.05))
        parts += [_link("torso", 8.0, (0, 0, 0.15)),
                  _joint("waist_fixed", "pelvis", "torso", origin, kind="fixed", rpy=rpy)]  # fmt: skip
    parts += [_link("head", 1.0, (0, 0, 0.08)), _joint("neck", trunk, "head", (0, 0, 0.3), (0, 0, 1))]
    for side, y in (("left", 0.15), ("right", -0.15)):
        parts += [_link(f"{side}_upper_arm", 1.0, (0, 0, -0.1)), _joint(f"{side}_shoulder", trunk, f"{side}_upper_arm", (0, y, 0.25))]
        parts += [_link(f"{side}_forearm", 0.5, (0, 0, -0.1)), _joint(f"{side}_elbow", f"{side}_upper_arm", f"{side}_forearm", (0, 0, -0.2))]
        for finger in range(fingers):
            link = f"{side}_finger_{finger}"
            parts += [_link(link, 0.0), _joint(f"{link}_joint", f"{side}_forearm", link, (0, 0.01 * finger, -0.2),
                                                       effort=finger_effort_nm)]
    return f'<?xml version="1.0"?>\n<robot name="{name}">' + "".join(parts) + "</robot>\n"


def box_collada(size, centre, y_up: bool = False, says_y_up: bool | None = None) -> str:
    """A Collada file of one box (m); authored y-up when asked, with its vertices turned accordingly. ``says_y_up``:
    what its ``up_axis`` says, when not what it is (a file written z-up that calls itself y-up)."""
    half, centre = np.array(size) / 2.0, np.array(centre, dtype=float)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half + centre
    if y_up:  # the file's y is the world's z, its z the world's -y
        corners = corners[:, [0, 2, 1]] * np.array([1.0, 1.0, -1.0])
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]  # fmt: skip
    up_axis = "Y_UP" if (y_up if says_y_up is None else says_y_up) else "Z_UP"
    positions = " ".join(f"{x:.6f}" for x in corners.ravel())
    indices = " ".join(str(i) for face in faces for i in face)
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>{up_axis}</up_axis></asset>
  <library_geometries><geometry id="box" name="box"><mesh>
    <source id="box-positions"><float_array id="box-array" count="24">{positions}</float_array>
      <technique_common><accessor source="#box-array" count="8" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <vertices id="box-vertices"><input semantic="POSITION" source="#box-positions"/></vertices>
    <triangles count="12"><input semantic="VERTEX" source="#box-vertices" offset="0"/><p>{indices}</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="scene"><node id="node">
    <instance_geometry url="#box"/></node></visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
"""


def write_package(root: Path, urdf_text: str, y_up: bool = False, says_y_up: bool | None = None) -> Path:
    """Lay out a ROS-style package ``synthetic_description`` under ``root`` (``urdf/robot.urdf`` and
    ``meshes/foot.dae``, the foot box as a mesh, see :func:`box_collada`); return the URDF's path."""
    package = root / "synthetic_description"
    (package / "urdf").mkdir(parents=True)
    (package / "meshes").mkdir()
    (package / "meshes" / "foot.dae").write_text(box_collada(FOOT_BOX_SIZE_M, FOOT_BOX_CENTRE_M, y_up, says_y_up))
    urdf = package / "urdf" / "robot.urdf"
    urdf.write_text(urdf_text)
    return urdf
