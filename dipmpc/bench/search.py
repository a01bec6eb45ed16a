"""The search for the largest impulse a robot survives (J_max), by bracketing and bisection on a grid.

Impulses are whole multiples of the resolution, so every trial's impulse is exact and journals match across
runs. :class:`ImpulseSearch` is a state machine, blind to how trials run: ask :meth:`~ImpulseSearch.next_impulse_ns`,
run that trial, :meth:`~ImpulseSearch.record` its outcome, until the next impulse is ``None``. Its answer depends
only on the outcomes, never on when they arrive.

1. Bracket: try the first guesses (the analytic bounds) in increasing order, then double, until a trial fails or
   ``max_impulse_ns`` survives (then J_max is censored: at least that much). A zero impulse is taken as survived.
2. Bisect between the largest survived and the smallest failed impulse until they are one resolution step apart.
3. Check: survival need not be monotone in the impulse (a push can tip the robot into a lucky recovery, contacts are
   chaotic near the threshold). Trials at fractions of the J_max found (``check_fractions``) must survive too; one
   that fails becomes the new upper end and the bisection goes on below it.

The answer: J_max is the largest impulse such that every tried impulse up to it survived and the one a resolution
step above it failed. Survived impulses above that failure are kept as the evidence of a non-monotone outcome
(:attr:`~ImpulseSearch.survived_above_ns`).
"""

from __future__ import annotations

import math
from typing import Iterable

DEFAULT_CHECK_FRACTIONS = (0.5, 0.8)
# Without a bound given, the bracketing stops at this multiple of the largest guess.
DEFAULT_MAX_GUESS_MULTIPLE = 4.0


class ImpulseSearch:
    """Bisection for J_max (N s) on a grid of ``resolution_ns``.

    Args:
        guesses_ns: Impulses to bracket with first (N s), e.g. the analytic ankle and ankle + hip bounds.
        resolution_ns: Grid step and final bracket width (N s).
        max_impulse_ns: Largest impulse to try (N s); ``DEFAULT_MAX_GUESS_MULTIPLE`` x the largest guess by default.
        check_fractions: Fractions of J_max that are tried once the bisection has converged (each in (0, 1)).
    """

    def __init__(
        self,
        guesses_ns: Iterable[float],
        resolution_ns: float = 1.0,
        max_impulse_ns: float | None = None,
        check_fractions: Iterable[float] = DEFAULT_CHECK_FRACTIONS,
    ):
        if not (math.isfinite(resolution_ns) and resolution_ns > 0.0):
            raise ValueError(f"resolution_ns must be a positive impulse in N s, got {resolution_ns!r}")
        guesses = [float(g) for g in guesses_ns]
        if not guesses or not all(math.isfinite(g) and g > 0.0 for g in guesses):
            raise ValueError(f"guesses_ns must hold at least one positive impulse in N s, got {guesses}")
        self.check_fractions = tuple(float(f) for f in check_fractions)
        if not all(0.0 < f < 1.0 for f in self.check_fractions):
            raise ValueError(f"check_fractions must lie strictly between 0 and 1, got {self.check_fractions}")
        self.resolution_ns = float(resolution_ns)
        self._guesses = sorted({max(1, round(g / self.resolution_ns)) for g in guesses})
        largest = DEFAULT_MAX_GUESS_MULTIPLE * max(guesses) if max_impulse_ns is None else float(max_impulse_ns)
        self._max_steps = max(self._guesses[-1], math.ceil(largest / self.resolution_ns))
        self._outcomes: dict[int, bool] = {}

    # --- the grid --------------------------------------------------------------------------------------------

    def _steps(self, impulse_ns: float) -> int:
        steps = round(impulse_ns / self.resolution_ns)
        if abs(steps * self.resolution_ns - impulse_ns) > 1e-9 * max(1.0, abs(impulse_ns)):
            raise ValueError(f"{impulse_ns} N s is not on the search's grid of {self.resolution_ns} N s")
        return steps

    def _impulse(self, steps: int) -> float:
        return steps * self.resolution_ns

    @property
    def _failed(self) -> int | None:
        failed = [n for n, survived in self._outcomes.items() if not survived]
        return min(failed) if failed else None

    @property
    def _survived(self) -> int:
        failed = self._failed
        below = [n for n, survived in self._outcomes.items() if survived and (failed is None or n < failed)]
        return max(below, default=0)

    # --- the search ------------------------------------------------------------------------------------------

    def next_impulse_ns(self) -> float | None:
        """The impulse to try next (N s), or ``None`` when the search is over."""
        steps = self._next_steps()
        return None if steps is None else self._impulse(steps)

    def _next_steps(self) -> int | None:
        low, high = self._survived, self._failed
        if high is None:
            guesses = [n for n in self._guesses if n > low]
            if guesses:
                return guesses[0]
            return None if low >= self._max_steps else min(2 * low, self._max_steps)
        if high - low > 1:
            return (low + high) // 2
        for fraction in self.check_fractions:
            steps = round(fraction * low)
            if 0 < steps < low and steps not in self._outcomes:
                return steps
        return None

    def record(self, impulse_ns: float, survived: bool) -> None:
        """The outcome of a trial at ``impulse_ns`` (N s, on the grid)."""
        self._outcomes[self._steps(impulse_ns)] = bool(survived)

    # --- the answer ------------------------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        return self._next_steps() is None

    @property
    def outcomes(self) -> dict[float, bool]:
        """Every tried impulse (N s) and whether it survived, in increasing impulse."""
        return {self._impulse(n): self._outcomes[n] for n in sorted(self._outcomes)}

    @property
    def j_max_ns(self) -> float:
        """The largest impulse survived (N s): every tried impulse up to it survived (0 if none did)."""
        return self._impulse(self._survived)

    @property
    def first_failure_ns(self) -> float | None:
        """The smallest impulse that failed (N s); ``None`` if none did (J_max is censored)."""
        failed = self._failed
        return None if failed is None else self._impulse(failed)

    @property
    def censored(self) -> bool:
        """Whether no trial failed: J_max is only a lower bound (``max_impulse_ns`` survived)."""
        return self._failed is None

    @property
    def survived_above_ns(self) -> list[float]:
        """Survived impulses above the first failure (N s): the evidence that survival was not monotone."""
        failed = self._failed
        if failed is None:
            return []
        return [self._impulse(n) for n in sorted(self._outcomes) if self._outcomes[n] and n > failed]
