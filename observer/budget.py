"""The work one frame may do: a number of linearizations of the fit.

The cost of a frame is its linearizations (one equilibrium evaluation with its tangent
factorized, the kinematics and the measurement Jacobian, then a small QP): about 1-1.5 ms each
at 50 links, the rest of a frame is small beside them. A :class:`FrameBudget` counts them, so
that every frame returns after a bounded amount of work. What does not fit is carried: the
observer keeps the unfinished fit (its contacts, the proposal under test) as the next frame's
warm start and reports the frame as ``searching``. Counting linearizations instead of
seconds keeps the estimate deterministic (the same data give the same answer on a loaded
machine).
"""

from __future__ import annotations

import math

__all__ = ["FrameBudget"]


class FrameBudget:
    """Linearizations left to one frame.

    Args:
        linearizations: How many the frame may do, >= 2, or ``None`` for no limit.
    """

    def __init__(self, linearizations: int | None) -> None:
        self.limit = math.inf if linearizations is None else float(linearizations)
        self.spent = 0
        #: Whether some work was cut short by the budget in this frame.
        self.cut = False

    @property
    def remaining(self) -> float:
        """Linearizations left (``inf`` without a limit)."""
        return self.limit - self.spent

    def allows(self, linearizations: int) -> bool:
        """Whether ``linearizations`` more fit."""
        return self.remaining >= linearizations

    def take(self) -> None:
        """Count one linearization."""
        self.spent += 1
