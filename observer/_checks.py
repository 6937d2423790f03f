"""Input checks shared by the observer layer (measurements, settings, viewer).

They are the checks of :mod:`models._validation` raising :class:`observer.InputError`: numbers
must be numbers (a string such as ``"0.3"`` or a bool is refused, not converted) and flags must
be bools.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from models._validation import (
    boolean,
    brief,
    finite_array,
    finite_float,
    real_array,
    real_number,
)

from .exceptions import InputError

__all__ = ["brief", "flag", "float_array", "integer", "number", "numbers"]


def float_array(value: object, name: str, shape: Sequence[int | None]) -> np.ndarray:
    """Return ``value`` as a finite float array of the given shape (``None`` = any size).

    Raises:
        InputError: If the value is not numeric, has another shape, or has a NaN or inf entry.
    """
    return finite_array(value, name, shape, error=InputError)


def numbers(value: object, name: str) -> np.ndarray:
    """Return ``value`` as a new float array of any shape (NaN and inf not checked).

    Raises:
        InputError: If an entry is not a real number (strings and bools included).
    """
    return real_array(value, name, error=InputError)


def number(
    value: object,
    name: str,
    *,
    low: float = -np.inf,
    high: float = np.inf,
    low_open: bool = False,
    high_open: bool = False,
    finite: bool = True,
    unit: str = "",
) -> float:
    """Return ``value`` as a float in the interval from ``low`` to ``high``.

    Args:
        value: The input.
        name: Its name in error messages.
        low: Lower bound, included unless ``low_open``.
        high: Upper bound, included unless ``high_open``.
        low_open: Exclude ``low``.
        high_open: Exclude ``high``.
        finite: Refuse infinities.
        unit: Unit named in the message, e.g. ``"m"``.

    Raises:
        InputError: If ``value`` is not a real number (bools and strings are not), is NaN,
            infinite when ``finite``, or outside the interval.
    """
    result = (
        finite_float(value, name, InputError) if finite else real_number(value, name, InputError)
    )
    below = result <= low if low_open else result < low
    above = result >= high if high_open else result > high
    if below or above:
        suffix = f" {unit}" if unit else ""
        if high == np.inf:
            wanted = f"{'>' if low_open else '>='} {low:g}{suffix}"
        else:
            left, right = "(" if low_open else "[", ")" if high_open else "]"
            wanted = f"in {left}{low:g}, {high:g}{right}{suffix}"
        raise InputError(f"{name}: must be {wanted}, got {result!r}")
    return result


def integer(value: object, name: str, minimum: int) -> int:
    """Return ``value`` as an int >= ``minimum`` (Python or numpy integers, not bools).

    Raises:
        InputError: If ``value`` is not an integer or is below ``minimum``.
    """
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise InputError(f"{name}: expected an integer, got {type(value).__name__} {brief(value)}")
    if value < minimum:
        raise InputError(f"{name}: must be >= {minimum}, got {value}")
    return int(value)


def flag(value: object, name: str) -> bool:
    """Return ``value`` if it is a bool; a string such as ``"no"`` is refused, not truthy.

    Raises:
        InputError: If ``value`` is not a bool.
    """
    return boolean(value, name, InputError)
