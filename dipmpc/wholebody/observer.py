r"""An observer of the external force on the body, from what a torque-controlled robot has: ``q``, ``v`` and the
contact forces its own whole-body QP commanded.

The body's centroidal momentum changes only by the external wrenches: gravity, the ground, and anything else,

.. math:: \dot p = m g + \textstyle\sum_k f_k + F_e, \qquad \dot L = \textstyle\sum_k (p_k - c) \times f_k + \tau_e.

The ground's forces are the ones the QP commanded in the previous tick (torque control realises them, to the model's
accuracy); the momentum ``(p, L)`` is measured from ``q, v``. What the commanded forces do not explain is the external
wrench ``(F_e, τ_e)`` about the CoM. A first-order low-pass filter of bandwidth ``bandwidth_hz`` smooths the
finite difference, and an estimate below ``threshold_n`` counts as none (model errors, contact transients).

For a horizontal push, ``τ_e = (p_e - c) x F_e`` gives the height of its line of action above the CoM, which the MPC
needs: a push on the trunk turns the body much more than one at the CoM.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import njit
from .dynamics import GRAVITY_M_S2, DynamicsState

DEFAULT_BANDWIDTH_HZ = 40.0
"""Cut-off of the estimate's filter: a 0.1 s push is seen within about 10 ms, a tick's noise is smoothed."""

DEFAULT_THRESHOLD_N = 15.0
"""Horizontal force below which nothing is pushing: standing, the estimate's noise stays below a few newtons."""

# Heights (m) of the push's line of action relative to the CoM beyond which the estimate is not believed.
_HEIGHT_RANGE_M = (-0.6, 0.9)


class ExternalWrenchObserver:
    """Estimate the external wrench on a robot's body from its momentum and its commanded contact forces.

    Args:
        mass_kg: The robot's mass.
        tick_s: The period (s) between :meth:`update` calls.
        bandwidth_hz: The estimate's low-pass cut-off (Hz).
        threshold_n: A horizontal force below this (N) counts as no push.

    Attributes:
        force_n: The estimated external force (3, N, world axes), filtered.
        moment_nm: Its moment about the CoM (3, N m).
        pushing: Whether a horizontal push is seen now.
        push_age_s: How long (s) the push seen now has been seen.
    """

    def __init__(
        self,
        mass_kg: float,
        tick_s: float,
        bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ,
        threshold_n: float = DEFAULT_THRESHOLD_N,
    ):
        if not (math.isfinite(bandwidth_hz) and bandwidth_hz > 0.0):
            raise ValueError(f"bandwidth_hz must be a positive frequency, got {bandwidth_hz!r}")
        self.mass_kg = float(mass_kg)
        self.tick_s = float(tick_s)
        self.bandwidth_hz = float(bandwidth_hz)
        self.threshold_n = float(threshold_n)
        self._blend = 1.0 - math.exp(-2.0 * math.pi * bandwidth_hz * tick_s)
        self.reset()

    def reset(self) -> None:
        """Forget the past: no estimate, no previous momentum."""
        self.force_n = np.zeros(3)
        self.moment_nm = np.zeros(3)
        self.pushing = False
        self.push_age_s = 0.0
        self._momentum = np.zeros(6)
        self._measured = False
        self._expected_rate: np.ndarray | None = None

    def update(self, state: DynamicsState) -> bool:
        """Take the measured momentum of this tick's ``state`` (after :meth:`InverseDynamics.update`); returns
        :attr:`pushing`. Call :meth:`commanded` with the forces sent this tick before the next update."""
        expected = self._measured and self._expected_rate is not None
        horizontal_n = _filter_momentum_rate(
            self._momentum, state.com_velocity, state.angular_momentum, self._expected_rate if expected else
            self._momentum, expected, self.mass_kg, self.tick_s, self._blend, self.force_n, self.moment_nm,
        )  # fmt: skip
        self._measured = True
        self.pushing = horizontal_n > self.threshold_n
        self.push_age_s = self.push_age_s + self.tick_s if self.pushing else 0.0
        return self.pushing

    def commanded(self, contact_momentum_rate: np.ndarray) -> None:
        """Record the momentum's rate the contact forces commanded this tick give (6,: their sum, N, and moment about
        the CoM, N m; :attr:`DynamicsResult.contact_momentum_rate`): with gravity, the rate the next update expects."""
        rate = contact_momentum_rate.copy()
        rate[2] -= self.mass_kg * GRAVITY_M_S2
        self._expected_rate = rate

    def lost_track(self) -> None:
        """No forces were commanded this tick (a held command): the next update cannot explain the momentum."""
        self._expected_rate = None

    def push_height_above_com_m(self) -> float:
        """Height (m) of the horizontal push's line of action above the CoM, from its moment; 0 when none is seen."""
        fx, fy = self.force_n[0], self.force_n[1]
        horizontal_sq = fx * fx + fy * fy
        if not self.pushing or horizontal_sq <= 0.0:
            return 0.0
        # τ = r x F with r = (0, 0, dz) and F horizontal: τ_x = -dz F_y, τ_y = dz F_x.
        height = (self.moment_nm[1] * fx - self.moment_nm[0] * fy) / horizontal_sq
        return float(min(max(height, _HEIGHT_RANGE_M[0]), _HEIGHT_RANGE_M[1]))

    def push_point_m(self, state: DynamicsState) -> np.ndarray:
        """A point of the push's line of action: above the CoM at the estimated height (3, m)."""
        point = state.com.copy()
        point[2] += self.push_height_above_com_m()
        return point


@njit
def _filter_momentum_rate(momentum, com_velocity, angular_momentum, expected_rate, expected, mass_kg, tick_s, blend,
                          force, moment):  # fmt: skip
    """One step of the estimate, in place: when the previous tick's commanded rate is known (``expected``), the
    momentum's measured rate less it, low-pass filtered into ``force`` and ``moment``; then ``momentum`` (6,: linear,
    angular) becomes this tick's. Returns the estimate's horizontal magnitude (N)."""
    for axis in range(3):
        linear = mass_kg * com_velocity[axis]
        if expected:
            force[axis] += blend * ((linear - momentum[axis]) / tick_s - expected_rate[axis] - force[axis])
            moment[axis] += blend * ((angular_momentum[axis] - momentum[3 + axis]) / tick_s - expected_rate[3 + axis]
                                     - moment[axis])  # fmt: skip
        momentum[axis] = linear
        momentum[3 + axis] = angular_momentum[axis]
    return math.sqrt(force[0] * force[0] + force[1] * force[1])
