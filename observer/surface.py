"""A known environment surface, given to the observer with its friction coefficient."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import float_array, number
from .exceptions import InputError

__all__ = ["Surface"]


@dataclass(frozen=True)
class Surface:
    """A known environment surface: a plane through ``point`` with outward ``normal``.

    Contacts within ``capture_distance`` of the plane use its classical friction cone.

    Args:
        point: A point of the plane, base frame (3,) [m].
        normal: Normal pointing from the surface toward the catheter (3,) [-].
        friction_coefficient: Coulomb coefficient of the catheter on this surface [-], >= 0;
            ``None`` uses the observer's.
        capture_distance: Distance from the plane within which a contact is on it [m], > 0.

    Raises:
        InputError: On a point or normal that is not a finite 3-vector, a zero normal, or a
            coefficient or distance out of range or not a number.
    """

    point: np.ndarray
    normal: np.ndarray
    friction_coefficient: float | None = None
    capture_distance: float = 2e-3

    def __post_init__(self) -> None:
        point = float_array(self.point, "Surface.point", [3])
        normal = float_array(self.normal, "Surface.normal", [3])
        norm = float(np.linalg.norm(normal))
        if not norm > 1e-12:  # [-] a normal has length ~1; below this no direction is left
            raise InputError(f"Surface.normal: must be a nonzero vector, got {normal.tolist()}")
        normal = normal / norm
        point.setflags(write=False)
        normal.setflags(write=False)
        mu = self.friction_coefficient
        object.__setattr__(self, "point", point)
        object.__setattr__(self, "normal", normal)
        object.__setattr__(
            self,
            "friction_coefficient",
            None if mu is None else number(mu, "Surface.friction_coefficient", low=0.0),
        )
        object.__setattr__(
            self,
            "capture_distance",
            number(
                self.capture_distance, "Surface.capture_distance", low=0.0, low_open=True, unit="m"
            ),
        )
