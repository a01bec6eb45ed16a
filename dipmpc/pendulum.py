"""The reconfigurable double inverted pendulum (RDIP): its parameters.

Planar model (DESIGN §1). Rod 1 pivots at the ankle point, rod 2 at the top of rod 1; point mass ``m1`` slides
along rod 1 at distance ``d1`` from the ankle, ``m2`` along rod 2 at ``d2`` from the top of rod 1. Leans ``θ1``,
``θ2`` are absolute angles from the vertical, positive towards the plane's positive horizontal axis (+x forward
in the sagittal plane, +y to the robot's left in the frontal plane).
"""

from __future__ import annotations

from dataclasses import dataclass

GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class PendulumParameters:
    """Physical parameters of one planar RDIP.

    Attributes:
        m1_kg: Lower-body mass (legs and pelvis).
        m2_kg: Upper-body mass (everything in the waist joint's subtree).
        l1_m: Length of rod 1, ankle point to hip point.
        l2_m: Length of rod 2, hip point to head point.
        inertia1_kgm2: Rotational inertia of the lower body about its CoM, about the axis normal to the plane.
        inertia2_kgm2: The same for the upper body. Both zero for the paper's point-mass model.
        ankle_height_m: Height of the ankle point above the sole (the pivot is not on the ground).
        gravity_m_s2: Gravitational acceleration.
    """

    m1_kg: float
    m2_kg: float
    l1_m: float
    l2_m: float
    inertia1_kgm2: float = 0.0
    inertia2_kgm2: float = 0.0
    ankle_height_m: float = 0.0
    gravity_m_s2: float = GRAVITY_M_S2

    def __post_init__(self) -> None:
        for name in ("m1_kg", "m2_kg", "l1_m", "l2_m"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"PendulumParameters.{name} must be positive, got {getattr(self, name)}")
        for name in ("inertia1_kgm2", "inertia2_kgm2", "ankle_height_m"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"PendulumParameters.{name} must be non-negative, got {getattr(self, name)}")

    @property
    def total_mass_kg(self) -> float:
        return self.m1_kg + self.m2_kg
