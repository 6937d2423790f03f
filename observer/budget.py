"""The work one frame may do: a number of linearizations of the fit, or a time.

The cost of a frame is its linearizations (one equilibrium evaluation with its tangent
factorized, the kinematics and the measurement Jacobian, then a small QP): about 1-1.5 ms each
at 50 links, the rest of a frame is small beside them. A :class:`FrameBudget` counts them, so
that every frame returns after a bounded amount of work; a linearization at a point whose
geometry is cached (where the previous stage, or the previous frame, ended) costs a QP and is
not counted. What does not fit is carried: the
observer keeps the unfinished fit (its contacts, the proposal under test) as the next frame's
warm start and reports the frame as ``searching``. Counting linearizations instead of
seconds keeps the estimate deterministic (the same data give the same answer on a loaded
machine); a time limit (``frame_time``) bounds the wall time at any discretization, at the
price of answers that depend on the machine's speed.
"""

from __future__ import annotations

import math
import time

__all__ = ["FrameBudget"]

#: Weight of the newest measurement in the running estimate of an iteration's cost [-].
_COST_WEIGHT = 0.3


class FrameBudget:
    """Linearizations, and optionally time, left to one frame.

    Args:
        linearizations: How many the frame may do, >= 2, or ``None`` for no limit.
        seconds: Wall time the frame may take from now [s], or ``None`` for no limit. An
            iteration is started only if it is expected to end in time (its cost estimated
            from the previous iterations, carried across frames in ``iteration_cost``).
        iteration_cost: Estimated wall time of one iteration (a linearization and what
            follows it) [s], from earlier frames; 0 if unknown.
    """

    def __init__(
        self,
        linearizations: int | None,
        seconds: float | None = None,
        iteration_cost: float = 0.0,
    ) -> None:
        self.limit = math.inf if linearizations is None else float(linearizations)
        self.deadline = math.inf if seconds is None else time.perf_counter() + seconds
        self.iteration_cost = iteration_cost
        self.spent = 0
        self._last: float | None = None
        #: Whether some work was cut short by the budget in this frame.
        self.cut = False

    @property
    def limited(self) -> bool:
        """Whether the frame has any limit."""
        return self.limit < math.inf or self.deadline < math.inf

    @property
    def remaining(self) -> float:
        """Linearizations left by count (``inf`` without a limit)."""
        return self.limit - self.spent

    def allows(self, linearizations: int) -> bool:
        """Whether ``linearizations`` more fit (by count, and by time if there is a deadline)."""
        if self.remaining < linearizations:
            return False
        if self.deadline == math.inf:
            return True
        return time.perf_counter() + linearizations * self.iteration_cost <= self.deadline

    def take(self) -> None:
        """Count one linearization (and, with a deadline, time the iteration it ends)."""
        self.spent += 1
        if self.deadline < math.inf:
            self._last = self._measure()

    def skip(self) -> None:
        """A linearization that costs no evaluation (cached): not counted.

        With a deadline, the iteration it ends is timed, the one it starts is not (it is
        not a linearization's cost).
        """
        if self.deadline < math.inf:
            self._measure()
            self._last = None

    def finish(self) -> None:
        """The frame's work ends: time its last iteration (with a deadline), if it is open."""
        if self.deadline < math.inf and self._last is not None:
            self._measure()
            self._last = None

    def _measure(self) -> float:
        """Time the iteration that ends now into ``iteration_cost``; return now [s]."""
        now = time.perf_counter()
        if self._last is not None:
            measured = now - self._last
            if self.iteration_cost > 0.0:
                measured = (1 - _COST_WEIGHT) * self.iteration_cost + _COST_WEIGHT * measured
            self.iteration_cost = measured
        return now
