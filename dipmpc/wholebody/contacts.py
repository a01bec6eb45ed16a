r"""The soles' contact model of the whole-body dynamics: four corner forces per sole under a friction pyramid.

Each sole touches the ground at the four corners of its rectangle (the robot configuration's ``sole_x_m`` and
``sole_y_m``). The ground may push each corner with a force ``f_k`` (N, world axes) inside a linearised friction cone
of the controller's own coefficient μ, the inscribed pyramid with ``facets`` faces,

.. math:: n_j \cdot f_{k,t} \le \mu \cos(\pi / \text{facets})\, f_{k,z}, \qquad j = 1 \dots \text{facets},

which also keeps every ``f_{k,z} >= 0``. Corner forces that are never negative put each sole's centre of pressure
inside its rectangle for free (the convex hull of the corners), and their yaw moments inside what the rectangle's
friction can bear. Each sole carries at least ``min_normal_force_n``, so that neither is planned to lift off (the
benchmark counts a lifted foot as a step). That least load is carried straight down, a quarter at each corner, and
only the force above it gets friction: ``f_k = min_normal_force_n / 4 e_z + (a force inside the pyramid)``. A sole
that a push unloads is then asked for no sideways force. Were it asked for some, the few newtons of its least load
that the ground need not bear would take that sideways force with them, and the torques that counted on it would
swing the foot sideways (measured on G1 pushed left: the trailing sole planned 3.2 N sideways on 6.5 N, lost its
load for a tenth of a second and slid 5 mm).

The controller never knows the ground's friction: μ is its own, 0.7 by default, against the simulated floor's 1.0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..humanoid import Humanoid

DEFAULT_FRICTION_COEFFICIENT = 0.7
"""The controller's friction coefficient: a margin below a dry floor's (about 0.8 to 1.0 for rubber soles)."""

DEFAULT_MIN_NORMAL_SHARE = 0.005
"""Least share of the robot's weight each sole carries: enough to keep it planned on the ground, little enough that
its quarters at the far corners cost the centre of pressure about a millimetre of the sole (a loaded TALOS sole)."""

CORNERS_PER_SOLE = 4


@dataclass(frozen=True)
class SoleContacts:
    """The two soles' contact points, friction pyramid and least normal force.

    Attributes:
        corners_m: The four corners of a sole in its own frame (4 x 3, m), counter-clockwise seen from above.
        friction_coefficient: The controller's μ.
        facets: Faces of the inscribed friction pyramid (4: the square, 8: the octagon).
        cone_rows: One row per face (facets x 3): ``cone_rows @ f <= 0`` is the pyramid for a corner force ``f``.
        generators: The pyramid's edges (3 x facets, each of unit vertical component): a corner force is
            ``generators @ β`` with ``β >= 0``, which the whole-body QP's variables are.
        min_normal_force_n: Least vertical force each sole carries (N).
    """

    corners_m: np.ndarray
    friction_coefficient: float
    facets: int
    cone_rows: np.ndarray
    generators: np.ndarray
    min_normal_force_n: float

    @classmethod
    def for_robot(
        cls,
        robot: Humanoid,
        friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT,
        min_normal_force_n: float | None = None,
        facets: int = 4,
        cop_margin_m: float = 0.0,
    ) -> "SoleContacts":
        """The soles of ``robot``; ``min_normal_force_n`` defaults to :data:`DEFAULT_MIN_NORMAL_SHARE` of its weight.
        The contact points sit ``cop_margin_m`` inside the sole's edges: each sole's centre of pressure keeps that far
        from them, where a real foot (and a simulated one) does not start to roll."""
        if not (math.isfinite(friction_coefficient) and friction_coefficient > 0.0):
            raise ValueError(f"friction_coefficient must be a positive number, got {friction_coefficient!r}")
        if facets not in (4, 8):
            raise ValueError(f"facets must be 4 or 8 (the friction pyramid's faces), got {facets!r}")
        weight_n = robot.total_mass_kg * 9.81
        if min_normal_force_n is None:
            min_normal_force_n = DEFAULT_MIN_NORMAL_SHARE * weight_n
        if not (math.isfinite(min_normal_force_n) and 0.0 <= min_normal_force_n < 0.5 * weight_n):
            raise ValueError(
                f"min_normal_force_n must lie in [0, half the weight = {0.5 * weight_n:.0f} N), got {min_normal_force_n!r}"
            )
        (x_low, x_high), (y_low, y_high) = robot.config.sole_x_m, robot.config.sole_y_m
        if not (math.isfinite(cop_margin_m) and 0.0 <= 2.0 * cop_margin_m < min(x_high - x_low, y_high - y_low)):
            raise ValueError(f"cop_margin_m must be >= 0 and leave some of the sole, got {cop_margin_m!r}")
        x_low, x_high, y_low, y_high = x_low + cop_margin_m, x_high - cop_margin_m, y_low + cop_margin_m, y_high - cop_margin_m
        corners = np.array([[x_low, y_low, 0.0], [x_high, y_low, 0.0], [x_high, y_high, 0.0], [x_low, y_high, 0.0]])
        # Faces of the pyramid inscribed in the cone: normals between its edges, at the edges' half-angle distance.
        angles = 2.0 * math.pi * np.arange(facets) / facets
        cone = np.zeros((facets, 3))
        cone[:, 0], cone[:, 1] = np.cos(angles), np.sin(angles)
        cone[:, 2] = -friction_coefficient * math.cos(math.pi / facets)
        # Its edges lie on the cone, half-way between the faces' normals.
        edges = angles + math.pi / facets
        generators = np.ones((3, facets))
        generators[0], generators[1] = friction_coefficient * np.cos(edges), friction_coefficient * np.sin(edges)
        return cls(corners, float(friction_coefficient), facets, cone, generators, float(min_normal_force_n))

    @property
    def n_forces(self) -> int:
        """Force variables of both soles (two soles, four corners, three components)."""
        return 2 * CORNERS_PER_SOLE * 3

    @property
    def corner_floor_n(self) -> float:
        """Each corner's share of its sole's least load (N), carried straight down with no friction."""
        return self.min_normal_force_n / CORNERS_PER_SOLE

    @property
    def axis_friction_coefficient(self) -> float:
        """The friction the pyramid allows along the ground's x or y axis alone (per unit of normal force)."""
        return float(-self.cone_rows[0, 2])
