"""The pendulum drawn over the robot: rods, masses, pivots, CoP, capture point, support polygon and push arrow.

The pendulum lives in two vertical planes (sagittal x–z, frontal y–z, ``docs/model.md``); the overlay draws both in
one 3-D picture (:func:`pendulum_points`):

- each rod points along the direction whose sagittal and frontal projections lean by the plane's ``θ`` from the
  vertical, ``u ∝ (sin θs cos θf, cos θs sin θf, cos θs cos θf)``; rod 1 starts at the ankle point and is ``l1``
  long, rod 2 starts at its top (the pendulum's pelvis point) and is ``l2`` long;
- the masses sit where the inverse map places the sub-CoMs (:meth:`dipmpc.Humanoid.sub_coms_from_pendulum`):
  exactly on rod 1 for the lower mass; the upper mass is off rod 2 by the small amount the two planar models
  disagree about the pelvis point when the robot leans in both planes at once.

Everything is drawn in flat, unlit colours (:data:`OVERLAY_COLORS`) over the robot's meshes (no depth test), so
that the sub-CoMs inside the body and the support polygon under the feet stay visible, and a screenshot can be
checked pixel by pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

from ..humanoid import Humanoid
from ..mapping import PendulumState
from ..pendulum import GRAVITY_M_S2

#: Colour (0xRRGGBB) of each overlay element. The overlay uses unlit materials, so a screenshot shows exactly these
#: values away from the edges; none of them is grey, sky blue or orange like the robots (TALOS's grippers are
#: orange) and meshcat's background.
OVERLAY_COLORS: dict[str, int] = {
    "rod1": 0x80FF00,  # chartreuse: ankle point to pelvis point
    "rod2": 0xFFFF00,  # yellow: pelvis point to the top of rod 2
    "lower_mass": 0xFF00FF,  # magenta: m1 at the lower-body CoM
    "upper_mass": 0x00FFFF,  # cyan: m2 at the upper-body CoM
    "pivots": 0x8000FF,  # violet: the ankle point (pivot of rod 1) and the pelvis point (top of rod 1)
    "support_polygon": 0xFF80FF,  # orchid: the outline of the convex hull of the soles, on the ground
    "cop": 0xFF0000,  # red: centre of pressure, on the ground
    "capture_point": 0x00FF00,  # green: instantaneous capture point, on the ground
    "push": 0xFF0080,  # rose: the push force, an arrow whose tip touches the pushed point
}

# Heights of the ground marks above z = 0 (m): above meshcat's grid, the capture point's wider disc under the CoP's.
_POLYGON_HEIGHT_M = 0.001
_CAPTURE_POINT_HEIGHT_M = 0.002
_COP_HEIGHT_M = 0.003
_Y_AXIS = np.array([0.0, 1.0, 0.0])  # three.js cylinders and cones run along their local y axis


@dataclass(frozen=True)
class Push:
    """A push acting on the robot: ``force_n`` (N, world frame) applied at ``point_m`` (m, world frame)."""

    point_m: np.ndarray
    force_n: np.ndarray

    def __post_init__(self) -> None:
        for name in ("point_m", "force_n"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,):
                raise ValueError(f"Push.{name} must be a 3-vector (world frame), got shape {value.shape}")
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class OverlayState:
    """What the overlay shows at one instant.

    Attributes:
        pendulum: The pendulum state of both planes (the rods and masses are drawn from it).
        support_polygon_m: Corners (k x 2, m) of the support polygon on the ground.
        cop_m: Centre of pressure ``(x, y)`` (m) on the ground; not drawn when None.
        capture_point_m: Instantaneous capture point ``(x, y)`` (m); not drawn when None.
        push: The push acting now; no arrow when None.
    """

    pendulum: PendulumState
    support_polygon_m: np.ndarray
    cop_m: np.ndarray | None = None
    capture_point_m: np.ndarray | None = None
    push: Push | None = None

    @classmethod
    def from_robot(
        cls,
        robot: Humanoid,
        q: np.ndarray,
        v: np.ndarray | None = None,
        *,
        cop_m: np.ndarray | None = None,
        push: Push | None = None,
        pendulum: PendulumState | None = None,
        capture_point_m: np.ndarray | None = None,
    ) -> "OverlayState":
        """The overlay of ``robot`` at configuration ``q`` and velocity ``v`` (rad, m, rad/s, m/s; at rest if None).

        The pendulum state and the capture point are computed from ``q`` and ``v`` unless given (a controller that
        has them already passes them in). The CoP cannot be known from the kinematics: pass it (measured or
        commanded), or it is not drawn.
        """
        if pendulum is None:
            pendulum = robot.pendulum_state(q, v)
        if capture_point_m is None:
            com_velocity = np.zeros(3) if v is None else _com_velocity(robot, q, v)
            capture_point_m = capture_point(pendulum.com_m, com_velocity)
        return cls(
            pendulum=pendulum,
            support_polygon_m=robot.support_polygon(q),
            cop_m=None if cop_m is None else np.asarray(cop_m, dtype=float)[:2],
            capture_point_m=np.asarray(capture_point_m, dtype=float)[:2],
            push=push,
        )


def _com_velocity(robot: Humanoid, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    pin.centerOfMass(robot.model, robot.data, q, v)
    return robot.data.vcom[0].copy()


def capture_point(com_m: np.ndarray, com_velocity_m_s: np.ndarray, gravity_m_s2: float = GRAVITY_M_S2) -> np.ndarray:
    """Instantaneous capture point ``(x, y)`` (m) of the linear inverted pendulum at the CoM, ground at z = 0.

    .. math:: \\xi = c_{xy} + \\dot c_{xy} / \\omega, \\qquad \\omega = \\sqrt{g / c_z}
    """
    com, velocity = np.asarray(com_m, dtype=float), np.asarray(com_velocity_m_s, dtype=float)
    omega = math.sqrt(gravity_m_s2 / com[2])
    return com[:2] + velocity[:2] / omega


@dataclass(frozen=True)
class PendulumPoints:
    """The pendulum of both planes as 3-D points (m, world frame); see the module docstring."""

    ankle_m: np.ndarray
    pelvis_m: np.ndarray
    top_m: np.ndarray
    lower_mass_m: np.ndarray
    upper_mass_m: np.ndarray


def rod_direction(theta_sagittal_rad: float, theta_frontal_rad: float) -> np.ndarray:
    """Unit vector whose sagittal and frontal projections lean by the given angles from the vertical (rad)."""
    sin_s, cos_s = math.sin(theta_sagittal_rad), math.cos(theta_sagittal_rad)
    sin_f, cos_f = math.sin(theta_frontal_rad), math.cos(theta_frontal_rad)
    direction = np.array([sin_s * cos_f, cos_s * sin_f, cos_s * cos_f])
    norm = np.linalg.norm(direction)
    if norm < 1e-12:  # lying flat in both planes at once: only the horizontal components are left
        direction = np.array([sin_s, sin_f, 0.0])
        norm = np.linalg.norm(direction)
    return direction / norm


def pendulum_points(robot: Humanoid, state: PendulumState) -> PendulumPoints:
    """Where the overlay draws the pendulum of ``state`` (both planes combined, see the module docstring)."""
    sagittal, frontal = state.sagittal, state.frontal
    ankle = np.array([
        sagittal.ankle_horizontal_m,
        frontal.ankle_horizontal_m,
        0.5 * (sagittal.ankle_vertical_m + frontal.ankle_vertical_m),
    ])  # fmt: skip
    pelvis = ankle + sagittal.l1_m * rod_direction(sagittal.theta1_rad, frontal.theta1_rad)
    top = pelvis + sagittal.l2_m * rod_direction(sagittal.theta2_rad, frontal.theta2_rad)
    lower, upper = robot.sub_coms_from_pendulum(sagittal, frontal)
    return PendulumPoints(ankle, pelvis, top, lower, upper)


@dataclass(frozen=True)
class OverlaySizes:
    """Sizes of the overlay's shapes (m), in proportion to the robot's pendulum length ``L = l1 + l2``.

    The masses are spheres whose volumes are proportional to their masses (together, the volume of a sphere of
    radius ``0.09 L``). The push arrow is ``0.75 L`` long for a force equal to the robot's weight.
    """

    rod_radius_m: float
    marker_radius_m: float
    polygon_band_m: float
    lower_mass_radius_m: float
    upper_mass_radius_m: float
    cop_radius_m: float
    capture_point_radius_m: float
    arrow_radius_m: float
    arrow_head_length_m: float
    arrow_length_m_per_n: float

    @classmethod
    def for_robot(cls, robot: Humanoid) -> "OverlaySizes":
        parameters = robot.pendulum_parameters["sagittal"]
        length = parameters.l1_m + parameters.l2_m
        total = parameters.m1_kg + parameters.m2_kg
        return cls(
            rod_radius_m=0.008 * length,
            marker_radius_m=0.02 * length,
            polygon_band_m=0.012 * length,
            lower_mass_radius_m=0.09 * length * (parameters.m1_kg / total) ** (1 / 3),
            upper_mass_radius_m=0.09 * length * (parameters.m2_kg / total) ** (1 / 3),
            cop_radius_m=0.025 * length,
            capture_point_radius_m=0.045 * length,
            arrow_radius_m=0.012 * length,
            arrow_head_length_m=0.06 * length,
            arrow_length_m_per_n=0.75 * length / (total * parameters.gravity_m_s2),
        )


class _OverlayMesh(mg.Mesh):
    """A flat-coloured mesh drawn after the robot (``renderOrder``) and through it (no depth test)."""

    def __init__(self, geometry: mg.Geometry, color: int, render_order: int):
        super().__init__(geometry, mg.MeshBasicMaterial(color=color, depthTest=False))
        self.render_order = render_order

    def lower(self) -> dict:
        data = super().lower()
        data["object"]["renderOrder"] = self.render_order
        return data


# The overlay's moving nodes, in the order of the pose arrays; later entries are drawn over earlier ones, all of
# them over the robot and the support polygon.
OVERLAY_NODES: tuple[str, ...] = (
    "capture_point",
    "cop",
    "rod1",
    "rod2",
    "ankle",
    "pelvis",
    "lower_mass",
    "upper_mass",
    "push_shaft",
    "push_head",
)
SUPPORT_POLYGON_NODE = "support_polygon"


class Overlay:
    """The overlay's meshcat objects and their poses, for one robot.

    Attributes:
        sizes: The shapes' sizes.
        root: meshcat path (relative to the visualizer) under which the overlay's nodes live.
    """

    def __init__(self, robot: Humanoid, root: str = "dipmpc"):
        self.robot = robot
        self.root = root
        self.sizes = OverlaySizes.for_robot(robot)
        parameters = robot.pendulum_parameters["sagittal"]
        self._rod_lengths_m = {"rod1": parameters.l1_m, "rod2": parameters.l2_m}

    def path(self, node: str) -> str:
        """The meshcat path of an overlay node (one of :data:`OVERLAY_NODES` or ``"support_polygon"``)."""
        return f"{self.root}/{node}"

    def objects(self) -> dict[str, mg.Mesh]:
        """The moving objects, by node name; each is drawn at the origin and placed by :meth:`poses`."""
        sizes = self.sizes
        rod1, rod2 = self._rod_lengths_m["rod1"], self._rod_lengths_m["rod2"]
        shapes = {
            "capture_point": (mg.Cylinder(0.001, sizes.capture_point_radius_m), "capture_point"),
            "cop": (mg.Cylinder(0.001, sizes.cop_radius_m), "cop"),
            "rod1": (mg.Cylinder(rod1, sizes.rod_radius_m), "rod1"),
            "rod2": (mg.Cylinder(rod2, sizes.rod_radius_m), "rod2"),
            "ankle": (mg.Sphere(sizes.marker_radius_m), "pivots"),
            "pelvis": (mg.Sphere(sizes.marker_radius_m), "pivots"),
            "lower_mass": (mg.Sphere(sizes.lower_mass_radius_m), "lower_mass"),
            "upper_mass": (mg.Sphere(sizes.upper_mass_radius_m), "upper_mass"),
            # A unit-length shaft, stretched to the force's length by the node's scale.
            "push_shaft": (mg.Cylinder(1.0, sizes.arrow_radius_m), "push"),
            "push_head": (
                mg.Cylinder(sizes.arrow_head_length_m, radiusTop=0.0, radiusBottom=2.2 * sizes.arrow_radius_m),
                "push",
            ),
        }
        # Drawn in the order of OVERLAY_NODES, after the robot (0) and the support polygon (1).
        return {
            node: _OverlayMesh(shapes[node][0], OVERLAY_COLORS[shapes[node][1]], order)
            for order, node in enumerate(OVERLAY_NODES, start=2)
        }

    def support_polygon_object(self, corners_m: np.ndarray) -> _OverlayMesh:
        """The outline of the support polygon (corners k x 2, m, counter-clockwise): a flat band along its edges,
        inside it, just above the ground, drawn over the feet so that it shows where they stand on it."""
        corners = np.asarray(corners_m, dtype=float)
        following = np.roll(corners, -1, axis=0)
        edges = following - corners
        inward = np.column_stack([-edges[:, 1], edges[:, 0]]) / np.linalg.norm(edges, axis=1, keepdims=True)
        width = self.sizes.polygon_band_m
        quads = np.stack([corners, following, following + width * inward, corners + width * inward], axis=1)
        vertices = np.column_stack([quads.reshape(-1, 2), np.full(4 * len(corners), _POLYGON_HEIGHT_M)])
        faces = np.array([[4 * i, 4 * i + 1, 4 * i + 2] for i in range(len(corners))]
                         + [[4 * i, 4 * i + 2, 4 * i + 3] for i in range(len(corners))], dtype=np.uint32)  # fmt: skip
        return _OverlayMesh(mg.TriangularMeshGeometry(vertices, faces), OVERLAY_COLORS["support_polygon"], 1)

    def poses(self, state: OverlayState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Positions (n x 3, m), quaternions (n x 4, x y z w), scales (n x 3) and visibility (n) of the nodes
        of :data:`OVERLAY_NODES`, in that order."""
        points = pendulum_points(self.robot, state.pendulum)
        count = len(OVERLAY_NODES)
        positions, quaternions = np.zeros((count, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (count, 1))
        scales, visible = np.ones((count, 3)), np.ones(count, dtype=bool)
        index = {node: i for i, node in enumerate(OVERLAY_NODES)}
        flat = _rotation_from_y(np.array([0.0, 0.0, 1.0]))

        for node, point, height in (
            ("capture_point", state.capture_point_m, _CAPTURE_POINT_HEIGHT_M),
            ("cop", state.cop_m, _COP_HEIGHT_M),
        ):
            i = index[node]
            quaternions[i] = flat
            if point is None or not np.all(np.isfinite(point)):
                visible[i] = False
            else:
                positions[i] = [point[0], point[1], height]
        for node, start, end in (("rod1", points.ankle_m, points.pelvis_m), ("rod2", points.pelvis_m, points.top_m)):
            i = index[node]
            positions[i] = 0.5 * (start + end)
            quaternions[i] = _rotation_from_y(end - start)
        for node, point in (
            ("ankle", points.ankle_m),
            ("pelvis", points.pelvis_m),
            ("lower_mass", points.lower_mass_m),
            ("upper_mass", points.upper_mass_m),
        ):
            positions[index[node]] = point
        shaft, head = index["push_shaft"], index["push_head"]
        push = state.push
        magnitude = 0.0 if push is None else float(np.linalg.norm(push.force_n))
        if magnitude == 0.0:
            visible[[shaft, head]] = False
        else:
            direction = push.force_n / magnitude
            head_length = self.sizes.arrow_head_length_m
            shaft_length = max(magnitude * self.sizes.arrow_length_m_per_n - head_length, 1e-3)
            quaternions[[shaft, head]] = _rotation_from_y(direction)
            positions[head] = push.point_m - 0.5 * head_length * direction
            positions[shaft] = push.point_m - (head_length + 0.5 * shaft_length) * direction
            scales[shaft, 1] = shaft_length
        return positions, quaternions, scales, visible


def _rotation_from_y(direction: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) turning the y axis onto ``direction``."""
    return pin.Quaternion.FromTwoVectors(_Y_AXIS, np.asarray(direction, dtype=float)).coeffs().copy()
