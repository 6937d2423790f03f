"""Small helpers that validate user input at the API boundary.

Numbers must be numbers: a string such as ``"0.5"`` or a bool where a number is expected is
refused, not converted (``float("0.5")`` and ``True == 1`` would hide a caller's mistake).
Messages echo the offending value through :func:`brief`, so that a huge input never becomes a
huge message.
"""

from __future__ import annotations

import math
import numbers
import reprlib
from collections.abc import Sequence

import numpy as np

from .exceptions import ParameterError

#: Longest echo of a user value in an error message [characters].
_BRIEF_CHARACTERS = 120

_BRIEF = reprlib.Repr()
_BRIEF.maxlevel = 3
_BRIEF.maxlist = _BRIEF.maxtuple = _BRIEF.maxdict = _BRIEF.maxset = 6
_BRIEF.maxstring = _BRIEF.maxother = 60


def brief(value: object) -> str:
    """A short ``repr`` of ``value`` for error messages (nested and long values truncated)."""
    if isinstance(value, np.ndarray):
        with np.printoptions(threshold=12, edgeitems=2):
            text = repr(value)
    else:
        try:
            text = _BRIEF.repr(value)
        except Exception:  # noqa: BLE001 - a broken __repr__ must not hide the real error
            text = f"<{type(value).__name__}>"
    return brief_text(text)


def brief_text(text: str, limit: int = _BRIEF_CHARACTERS) -> str:
    """``text`` cut to ``limit`` characters (with ``...``) for an error message."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def positive_float(value: object, name: str, error: type[Exception] = ParameterError) -> float:
    """Return ``value`` as a finite float > 0 or raise ``error`` (:class:`ParameterError`)."""
    number = finite_float(value, name, error)
    if number <= 0.0:
        raise error(f"{name}: must be > 0, got {number!r}")
    return number


def nonnegative_float(value: object, name: str, error: type[Exception] = ParameterError) -> float:
    """Return ``value`` as a finite float >= 0 or raise ``error`` (:class:`ParameterError`)."""
    number = finite_float(value, name, error)
    if number < 0.0:
        raise error(f"{name}: must be >= 0, got {number!r}")
    return number


def real_number(value: object, name: str, error: type[Exception] = ParameterError) -> float:
    """Return ``value`` as a float, NaN refused, infinities allowed.

    Accepts Python and numpy integers and floats; refuses bools, strings and everything else.

    Raises:
        ParameterError: (or ``error``) If ``value`` is not a real number or is NaN.
    """
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise error(f"{name}: expected a number, got {type(value).__name__} {brief(value)}")
    number = float(value)
    if math.isnan(number):
        raise error(f"{name}: expected a number, got NaN")
    return number


def finite_float(value: object, name: str, error: type[Exception] = ParameterError) -> float:
    """Return ``value`` as a finite float or raise ``error`` (:class:`ParameterError`)."""
    number = real_number(value, name, error)
    if not math.isfinite(number):
        raise error(f"{name}: must be finite, got {number!r}")
    return number


def boolean(value: object, name: str, error: type[Exception] = ParameterError) -> bool:
    """Return ``value`` if it is a bool (Python or numpy), else raise ``error``.

    A string such as ``"no"`` is truthy: taking it for ``True`` would do the opposite of what
    was meant, so only real bools pass.
    """
    if not isinstance(value, bool | np.bool_):
        raise error(f"{name}: expected True or False, got {type(value).__name__} {brief(value)}")
    return bool(value)


def real_array(value: object, name: str, error: type[Exception] = ParameterError) -> np.ndarray:
    """Return ``value`` as a new float array; refuse strings, bools and other non-numbers.

    Lists, tuples, numpy arrays and scalars of integers or floats pass, in any shape; NaN and
    infinities are left to the caller.

    Raises:
        ParameterError: (or ``error``) If an entry is not a real number, or the nesting is
            ragged.
    """
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as failure:
        raise error(f"{name}: expected a numeric array, got {brief(value)}") from failure
    kind = array.dtype.kind
    if kind == "O":
        for entry in array.flat:
            if isinstance(entry, bool | np.bool_) or not isinstance(entry, numbers.Real):
                raise error(
                    f"{name}: expected a numeric array, got an entry {type(entry).__name__} "
                    f"{brief(entry)}"
                )
    elif kind not in "iuf":
        what = {"b": "bools", "U": "strings", "S": "bytes", "c": "complex numbers"}.get(
            kind, f"dtype {array.dtype}"
        )
        raise error(f"{name}: expected a numeric array, got {what}: {brief(value)}")
    elif not isinstance(value, np.ndarray) and array.size:
        # A bool among numbers is upcast silently ([True, 0, 0] gives int64).
        for entry in np.asarray(value, dtype=object).flat:
            if isinstance(entry, bool | np.bool_):
                raise error(f"{name}: expected a numeric array, got a bool entry in {brief(value)}")
    return np.array(array, dtype=float)


def finite_array(
    value: object,
    name: str,
    shape: Sequence[int | None],
    error: type[Exception] = ParameterError,
) -> np.ndarray:
    """Return ``value`` as a new float array of the given shape (``None`` = any size).

    Args:
        value: The input: numbers (not strings or bools) in a list, tuple or numpy array.
        name: Its name in error messages.
        shape: Expected shape; ``None`` for a dimension of any size.
        error: Exception class to raise (the calling package's own input error).

    Raises:
        ParameterError: (or ``error``) If an entry is not a number, the shape does not match
            or an entry is NaN or infinite.
    """
    array = real_array(value, name, error)
    expected = tuple(shape)
    if array.ndim != len(expected) or any(
        want is not None and got != want for got, want in zip(array.shape, expected, strict=True)
    ):
        pretty = "(" + ", ".join("N" if s is None else str(s) for s in expected) + ")"
        raise error(f"{name}: expected shape {pretty}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise error(f"{name}: entries must be finite, got {brief(array)}")
    return array
