"""What the steering controller is asked for: a tip position, a contact force, or both."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import numbers
from ..exceptions import InputError

__all__ = ["TipTarget"]


def _vectors(value: object, name: str, unit: str) -> np.ndarray:
    array = numbers(value, name)
    if array.ndim not in (1, 2) or array.shape[-1] != 3:
        raise InputError(f"{name}: expected shape (3,) or (horizon, 3) {unit}, got {array.shape}")
    if array.ndim == 2 and array.shape[0] < 1:
        raise InputError(f"{name}: expected at least one row, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError(f"{name}: entries must be finite, got {array.tolist()}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class TipTarget:
    """A target of the tip: where it should be, and/or the force it should feel.

    Args:
        position: Tip position in the base frame [m]: (3,) held over the horizon, or
            (horizon, 3), row ``i`` for the state that the ``i``-th command of the horizon
            produces (``dt * (i + 1 + delay)`` after the measurement).
        force: Contact force the wall should apply on the tip, base frame [N], (3,) or
            (horizon, 3). Its direction is the direction the force is regulated along (the
            wall's normal, pointing from the wall toward the catheter); its norm the value.
            Without a contact the controller approaches the wall against that direction.
        position_weight: Weight of the tip's position error per axis [1/m^2 relative to the
            controller's ``position_scale``], (3,) of ones by default; zeros free an axis
            (e.g. the depth along a wall while pressing on it).

    Raises:
        InputError: On NaN or infinite entries, a wrong shape, no position and no force, or a
            zero force direction.
    """

    position: np.ndarray | None = None
    force: np.ndarray | None = None
    position_weight: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.position is None and self.force is None:
            raise InputError("TipTarget: give a position [m], a force [N], or both")
        if self.position is not None:
            object.__setattr__(self, "position", _vectors(self.position, "position", "[m]"))
        if self.force is not None:
            force = _vectors(self.force, "force", "[N]")
            if np.any(np.linalg.norm(force, axis=-1) <= 1e-9):  # [N]: no direction left below
                raise InputError(
                    f"force: a force target needs a direction (norm > 1e-9 N), got {force.tolist()}"
                )
            object.__setattr__(self, "force", force)
        weight = np.ones(3) if self.position_weight is None else numbers(self.position_weight, "")
        if weight.shape != (3,) or not np.all(np.isfinite(weight)) or np.any(weight < 0):
            raise InputError(
                f"position_weight: expected 3 finite values >= 0, got {np.asarray(weight).tolist()}"
            )
        weight.setflags(write=False)
        object.__setattr__(self, "position_weight", weight)

    def positions(self, horizon: int) -> np.ndarray | None:
        """The position target over the horizon, (horizon, 3) [m] (the last row held)."""
        return None if self.position is None else _rows(self.position, horizon, "position")

    def forces(self, horizon: int) -> np.ndarray | None:
        """The force target over the horizon, (horizon, 3) [N] (the last row held)."""
        return None if self.force is None else _rows(self.force, horizon, "force")


def _rows(array: np.ndarray, horizon: int, name: str) -> np.ndarray:
    if array.ndim == 1:
        return np.broadcast_to(array, (horizon, 3))
    if array.shape[0] != horizon:
        raise InputError(
            f"{name}: expected (3,) or ({horizon}, 3) rows (one per step of the horizon), "
            f"got {array.shape}"
        )
    return array
