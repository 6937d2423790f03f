"""Small helpers that validate user input at the API boundary."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .exceptions import ParameterError


def positive_float(value: object, name: str) -> float:
    """Return ``value`` as a finite float > 0 or raise :class:`ParameterError`."""
    number = finite_float(value, name)
    if number <= 0.0:
        raise ParameterError(f"{name}: must be > 0, got {number!r}")
    return number


def nonnegative_float(value: object, name: str) -> float:
    """Return ``value`` as a finite float >= 0 or raise :class:`ParameterError`."""
    number = finite_float(value, name)
    if number < 0.0:
        raise ParameterError(f"{name}: must be >= 0, got {number!r}")
    return number


def finite_float(value: object, name: str) -> float:
    """Return ``value`` as a finite float or raise :class:`ParameterError`."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ParameterError(f"{name}: expected a number, got {type(value).__name__} {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ParameterError(f"{name}: must be finite, got {number!r}")
    return number


def finite_array(
    value: object,
    name: str,
    shape: Sequence[int | None],
    error: type[Exception] = ParameterError,
) -> np.ndarray:
    """Return ``value`` as a float array of the given shape (``None`` = any size).

    Args:
        value: The input.
        name: Its name in error messages.
        shape: Expected shape; ``None`` for a dimension of any size.
        error: Exception class to raise (the calling package's own input error).

    Raises:
        ParameterError: (or ``error``) If the shape does not match or an entry is NaN or
            infinite.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as failure:
        raise error(f"{name}: expected a numeric array, got {value!r}") from failure
    expected = tuple(shape)
    if array.ndim != len(expected) or any(
        want is not None and got != want for got, want in zip(array.shape, expected, strict=True)
    ):
        pretty = "(" + ", ".join("N" if s is None else str(s) for s in expected) + ")"
        raise error(f"{name}: expected shape {pretty}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise error(f"{name}: entries must be finite, got {array!r}")
    return array
