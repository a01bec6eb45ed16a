"""A small synthetic humanoid URDF, with switches that break it in the ways the loader must report."""

from __future__ import annotations


def _link(name: str, mass: float, com=(0.0, 0.0, 0.0), box=None) -> str:
    geometry = ""
    if box is not None:
        size, origin = box
        geometry = (
            f'<collision><origin xyz="{origin[0]} {origin[1]} {origin[2]}"/>'
            f'<geometry><box size="{size[0]} {size[1]} {size[2]}"/></geometry></collision>'
        )
    return (
        f'<link name="{name}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/><mass value="{mass}"/>'
        f'<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>{geometry}</link>'
    )


def _joint(name: str, parent: str, child: str, xyz, axis=(0, 1, 0), kind="revolute") -> str:
    limit = '<limit lower="-2" upper="2" effort="100" velocity="5"/>' if kind == "revolute" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/><axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>{limit}</joint>'
    )


def humanoid_urdf(*, legs: int = 2, waist: bool = True, fixed_to_world: bool = False) -> str:
    """A 0.9 m humanoid: pelvis, legs (hip yaw/roll/pitch, knee, ankle pitch/roll, foot box), trunk, arms, head."""
    parts = [_link("pelvis", 5.0)]
    if fixed_to_world:
        parts += ['<link name="world"/>', _joint("world_joint", "world", "pelvis", (0, 0, 0), kind="fixed")]
    for side, y in (("left", 0.08), ("right", -0.08))[:legs]:
        chain = [
            (f"{side}_hip_yaw", (0, y, -0.05), (0, 0, 1)),
            (f"{side}_hip_roll", (0, 0, 0), (1, 0, 0)),
            (f"{side}_hip_pitch", (0, 0, 0), (0, 1, 0)),
            (f"{side}_knee", (0, 0, -0.3), (0, 1, 0)),
            (f"{side}_ankle_pitch", (0, 0, -0.3), (0, 1, 0)),
            (f"{side}_ankle_roll", (0, 0, 0), (1, 0, 0)),
        ]
        parent = "pelvis"
        for index, (name, xyz, axis) in enumerate(chain):
            child = f"{name}_link"
            foot = index == len(chain) - 1
            box = ((0.2, 0.1, 0.02), (0.03, 0, -0.06)) if foot else None
            parts += [_link(child, 0.5 if foot else 2.0, (0, 0, -0.03 if foot else -0.15), box)]
            parts += [_joint(name, parent, child, xyz, axis)]
            parent = child
    if waist:
        parts += [_link("torso", 8.0, (0, 0, 0.15)), _joint("waist", "pelvis", "torso", (0, 0, 0.05), (0, 0, 1))]
        trunk = "torso"
    else:
        parts += [_link("torso", 8.0, (0, 0, 0.15)), _joint("waist_fixed", "pelvis", "torso", (0, 0, 0.05), kind="fixed")]
        trunk = "torso"
    parts += [_link("head", 1.0, (0, 0, 0.08)), _joint("neck", trunk, "head", (0, 0, 0.3), (0, 0, 1))]
    for side, y in (("left", 0.15), ("right", -0.15)):
        parts += [_link(f"{side}_upper_arm", 1.0, (0, 0, -0.1)), _joint(f"{side}_shoulder", trunk, f"{side}_upper_arm", (0, y, 0.25))]
        parts += [_link(f"{side}_forearm", 0.5, (0, 0, -0.1)), _joint(f"{side}_elbow", f"{side}_upper_arm", f"{side}_forearm", (0, 0, -0.2))]
    return '<?xml version="1.0"?>\n<robot name="synthetic">' + "".join(parts) + "</robot>\n"
