"""Reading URDF files into Pinocchio models, with errors that say what is wrong and how to fix it."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import RobotDescriptionError


@dataclass(frozen=True)
class UrdfDescription:
    """A parsed URDF: its text, its XML tree and the Pinocchio model built from it (with a floating base)."""

    path: Path
    text: str
    tree: ET.Element
    model: pin.Model

    def _link(self, link: str) -> ET.Element:
        for element in self.tree.iter("link"):
            if element.get("name") == link:
                return element
        raise RobotDescriptionError(f"{self.path}: there is no link named {link!r}")

    def link_mass(self, link: str) -> float:
        """Mass of ``link`` in the URDF (kg), zero when it has no inertial element."""
        mass = self._link(link).find("inertial/mass")
        return 0.0 if mass is None else float(mass.get("value", 0.0))

    def link_com_offset(self, link: str) -> np.ndarray:
        """Position of ``link``'s centre of mass in the link's own frame (m); its origin if it has no mass.

        Read from the XML because Pinocchio merges the inertia of fixed links into their parent body.
        """
        origin = self._link(link).find("inertial/origin")
        if origin is None:
            return np.zeros(3)
        return np.array([float(x) for x in origin.get("xyz", "0 0 0").split()])


def read_urdf(path: str | Path) -> UrdfDescription:
    """Parse ``path`` and build its Pinocchio model with a free-flyer root joint.

    Raises :class:`RobotDescriptionError` when the file is missing, is not XML, is not a URDF, or describes a
    robot fixed to the world (dipmpc balances free-standing robots).
    """
    path = Path(path)
    if not path.is_file():
        raise RobotDescriptionError(f"no URDF file at {path}: check the path (or the 'urdf' entry of the robot config)")
    text = path.read_text()
    try:
        tree = ET.fromstring(text)
    except ET.ParseError as error:
        raise RobotDescriptionError(f"{path} is not valid XML ({error}): fix the file or pass another URDF") from None
    if tree.tag != "robot":
        raise RobotDescriptionError(f"{path} is XML but not a URDF: its root element is <{tree.tag}>, not <robot>")
    _reject_fixed_base(path, tree)
    floating_root = _has_floating_root_joint(tree)
    try:
        if floating_root:
            model = pin.buildModelFromXML(text)
        else:
            model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    except (ValueError, RuntimeError) as error:
        raise RobotDescriptionError(f"Pinocchio cannot build a model from {path}: {error}") from None
    model.name = tree.get("name", path.stem)
    return UrdfDescription(path=path, text=text, tree=tree, model=model)


def _root_links(tree: ET.Element) -> list[str]:
    children = {child.get("link") for child in tree.iter("child")}
    return [link.get("name") for link in tree.iter("link") if link.get("name") not in children]


def _joints_from(tree: ET.Element, parent_link: str) -> list[ET.Element]:
    return [joint for joint in tree.iter("joint") if joint.find("parent") is not None
            and joint.find("parent").get("link") == parent_link]  # fmt: skip


def _reject_fixed_base(path: Path, tree: ET.Element) -> None:
    roots = _root_links(tree)
    if len(roots) != 1:
        raise RobotDescriptionError(f"{path}: a URDF must have exactly one root link, found {roots}")
    for joint in _joints_from(tree, roots[0]):
        if roots[0] == "world" and joint.get("type") == "fixed":
            raise RobotDescriptionError(
                f"{path}: the robot is fixed to the world by joint {joint.get('name')!r} "
                f"(world -> {joint.find('child').get('link')}); dipmpc balances free-standing robots. "
                "Remove the 'world' link and that joint (dipmpc adds the floating base itself), "
                "or make the joint type=\"floating\"."
            )


def _has_floating_root_joint(tree: ET.Element) -> bool:
    roots = _root_links(tree)
    return any(joint.get("type") == "floating" for joint in _joints_from(tree, roots[0]))
