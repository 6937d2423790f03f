"""Small 3-vector helpers for the contact simulation's per-contact loops."""

from __future__ import annotations

import math

import numpy as np


def norm3(v: np.ndarray) -> float:
    """Length of a 3-vector (math.hypot: a tenth of np.linalg.norm's call overhead)."""
    return math.hypot(v[0], v[1], v[2])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors without np.cross's per-call axis handling."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )
