"""Input checks of the baselines: shapes, finiteness, ranges, and what a method cannot do.

Every error is an :class:`observer.InputError`; asking a method for something outside its
model (a planar method given a 3D shape, a method for known contact places given none) raises
:class:`MethodLimitError`, a subclass, whose message names the limit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..exceptions import InputError

__all__ = ["MethodLimitError", "array", "positive", "scalar"]


class MethodLimitError(InputError):
    """The input asks for what the baseline's method cannot do (e.g. a 3D shape to a 2D model)."""


def array(value: object, name: str, shape: Sequence[int | None]) -> np.ndarray:
    """Return ``value`` as a new finite float array of the given shape (``None`` = any size).

    Raises:
        InputError: If it is not numeric, has another shape, or holds NaN or inf.
    """
    if isinstance(value, str | bytes | bool):
        raise InputError(f"{name}: expected numbers, got {type(value).__name__}")
    try:
        out = np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise InputError(f"{name}: expected numbers, got {value!r:.60}") from error
    if out.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(out.shape, shape, strict=True)
    ):
        wanted = "(" + ", ".join("N" if w is None else str(w) for w in shape) + ")"
        raise InputError(f"{name}: expected shape {wanted}, got {out.shape}")
    if not np.all(np.isfinite(out)):
        raise InputError(f"{name}: every entry must be finite, got NaN or inf")
    return out


def scalar(value: object, name: str, low: float = -np.inf, high: float = np.inf) -> float:
    """Return ``value`` as a finite float within [low, high].

    Raises:
        InputError: If it is not a finite number in the range.
    """
    if isinstance(value, str | bytes | bool) or not isinstance(value, int | float | np.number):
        raise InputError(f"{name}: expected a number, got {value!r:.60}")
    out = float(value)
    if not np.isfinite(out) or out < low or out > high:
        raise InputError(f"{name}: expected a finite number in [{low:g}, {high:g}], got {out:g}")
    return out


def positive(value: object, name: str) -> float:
    """Return ``value`` as a finite float > 0.

    Raises:
        InputError: If it is not a finite positive number.
    """
    out = scalar(value, name)
    if out <= 0.0:
        raise InputError(f"{name}: expected a number > 0, got {out:g}")
    return out


def increasing(values: np.ndarray, name: str, length: float) -> np.ndarray:
    """Check arc lengths: strictly increasing, within [0, length] [m]; return them.

    Raises:
        InputError: If they do not increase or leave the catheter.
    """
    if values.size and (np.any(np.diff(values) <= 0.0) or values[0] < 0.0 or values[-1] > length):
        raise InputError(
            f"{name}: expected increasing arc lengths in [0, {length:g}] m, "
            f"got {np.array2string(values, precision=4, threshold=6)}"
        )
    return values
