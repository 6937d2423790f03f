"""Which actuators the controller moves, their bounds and rate limits: the input layout.

The input vector :math:`u` stacks the proximal tensions [N], then the insertion [m] if it is
used, then the roll [rad] if it is used. Every other piece of the controller reads positions
in :math:`u` from this one object (no index arithmetic elsewhere).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models import Catheter

from .._checks import number
from ..exceptions import InputError


def antagonistic_pairs(catheter: Catheter) -> list[tuple[int, int]]:
    """Tendons at opposite angles with the same offset: their common tension bends nothing."""
    pairs = []
    tendons = catheter.tendons
    for i in range(len(tendons)):
        for j in range(i + 1, len(tendons)):
            turn = np.angle(np.exp(1j * (tendons[i].angle - tendons[j].angle)))
            if abs(abs(turn) - np.pi) < 1e-9 and np.isclose(tendons[i].offset, tendons[j].offset):
                pairs.append((i, j))
    return pairs


__all__ = ["ActuatorLayout", "antagonistic_pairs"]


def _bounds(value: object, name: str, unit: str) -> tuple[float, float]:
    pair = list(value) if isinstance(value, tuple | list | np.ndarray) else []
    if len(pair) != 2:
        raise InputError(f"{name}: expected a (lower, upper) pair {unit}, got {value!r}")
    first, second = pair
    low = number(first, f"{name}[0]", unit=unit)
    high = number(second, f"{name}[1]", unit=unit)
    if low > high:
        raise InputError(f"{name}: lower bound {low:g} above upper bound {high:g} {unit}")
    return low, high


@dataclass(frozen=True)
class ActuatorLayout:
    """The inputs of the controller: bounds, rates, and where each sits in the input vector.

    Attributes:
        n_tendons: Number of tendons.
        use_insertion: Whether the insertion is an input.
        use_roll: Whether the roll is an input.
        lower: Lower bound of each input [N, m, rad], (n_u,).
        upper: Upper bound of each input, (n_u,).
        rate: Largest change of each input per second [N/s, m/s, rad/s], (n_u,).
    """

    n_tendons: int
    use_insertion: bool
    use_roll: bool
    lower: np.ndarray
    upper: np.ndarray
    rate: np.ndarray

    @classmethod
    def build(
        cls,
        n_tendons: int,
        tension_bounds: object,
        tension_rate: object,
        insertion_bounds: object,
        insertion_rate: object,
        roll_rate: object,
        roll_bounds: object,
    ) -> ActuatorLayout:
        """Validate the actuator settings of :class:`observer.SteeringMPC` (see there)."""
        t_low, t_high = _bounds(tension_bounds, "tension_bounds", "[N]")
        if t_low < 0.0:
            raise InputError(
                f"tension_bounds: tendons only pull, lower bound must be >= 0 N, got {t_low:g}"
            )
        if t_high <= 0.0:
            raise InputError(f"tension_bounds: upper bound must be > 0 N, got {t_high:g}")
        lower, upper = [t_low] * n_tendons, [t_high] * n_tendons
        rate = [
            number(tension_rate, "tension_rate", low=0.0, low_open=True, unit="[N/s]")
        ] * n_tendons
        use_insertion = insertion_bounds is not None
        if use_insertion:
            low, high = _bounds(insertion_bounds, "insertion_bounds", "[m]")
            lower.append(low)
            upper.append(high)
            rate.append(
                number(insertion_rate, "insertion_rate", low=0.0, low_open=True, unit="[m/s]")
            )
        use_roll = roll_rate is not None
        if use_roll:
            rate_roll = number(roll_rate, "roll_rate", low=0.0, low_open=True, unit="[rad/s]")
            low, high = (
                (-np.inf, np.inf)
                if roll_bounds is None
                else _bounds(roll_bounds, "roll_bounds", "[rad]")
            )
            lower.append(low)
            upper.append(high)
            rate.append(rate_roll)
        arrays = [np.array(x, dtype=float) for x in (lower, upper, rate)]
        for array in arrays:
            array.setflags(write=False)
        return cls(n_tendons, use_insertion, use_roll, *arrays)

    @property
    def size(self) -> int:
        """Number of inputs :math:`n_u`."""
        return self.n_tendons + int(self.use_insertion) + int(self.use_roll)

    @property
    def tensions(self) -> slice:
        """The tensions in the input vector."""
        return slice(0, self.n_tendons)

    @property
    def insertion(self) -> int | None:
        """Index of the insertion, or ``None``."""
        return self.n_tendons if self.use_insertion else None

    @property
    def roll(self) -> int | None:
        """Index of the roll, or ``None``."""
        return self.n_tendons + int(self.use_insertion) if self.use_roll else None

    def stack(self, tensions: np.ndarray, insertion: float, roll: float) -> np.ndarray:
        """The input vector of tensions [N], insertion [m] and roll [rad]."""
        parts = [np.asarray(tensions, dtype=float)]
        if self.use_insertion:
            parts.append(np.array([insertion]))
        if self.use_roll:
            parts.append(np.array([roll]))
        return np.concatenate(parts)

    def split(
        self, u: np.ndarray, insertion: float, roll: float
    ) -> tuple[np.ndarray, float, float]:
        """Tensions, insertion and roll of ``u``; the given values for unused actuators."""
        d = float(u[self.insertion]) if self.insertion is not None else insertion
        phi = float(u[self.roll]) if self.roll is not None else roll
        return np.array(u[self.tensions]), d, phi

    def clip(self, u: np.ndarray) -> np.ndarray:
        """``u`` clipped into the bounds."""
        return np.clip(u, self.lower, self.upper)
