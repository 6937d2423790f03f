r"""Contact law of a compliant obstacle: the force a wall pushes back with at one contact point.

A rigid wall allows no penetration; a compliant one (tissue) pushes back with a force that
grows with the penetration :math:`\delta` [m] of the catheter's surface into it. Two laws:

.. math::

    f_\text{linear}(\delta) = k\,\delta, \qquad
    f_\text{exponential}(\delta) = \frac{k}{b}\bigl(e^{b\delta} - 1\bigr)
    \qquad (\delta > 0),

and :math:`f = 0` for :math:`\delta \le 0` (no adhesion). :math:`k` [N/m] is the stiffness at
first touch and :math:`b` [1/m] the growth rate of the exponential law, the stiffening of soft
biological tissue under indentation (Fung's exponential law of soft tissue; Fung 1993,
*Biomechanics: Mechanical Properties of Living Tissues*, Ch. 7). The exponential law tends to
the linear one as :math:`b \to 0`. Both are conservative; the stored energy is

.. math::

    E_\text{linear} = \tfrac12 k \delta^2, \qquad
    E_\text{exponential} = \frac{k}{b^2}\bigl(e^{b\delta} - 1 - b\delta\bigr).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validation import nonnegative_float, positive_float, real_array
from .exceptions import ParameterError

__all__ = ["Tissue"]

#: Below this |b * delta| [-] the exponential energy uses its Taylor series: e^x - 1 - x
#: computed directly loses all digits to cancellation as x -> 0, the series (to x^5) is exact
#: to 1e-15 relative there.
_SERIES_BELOW = 1e-3


@dataclass(frozen=True)
class Tissue:
    """Contact law of a compliant obstacle, applied per contact point.

    Build it with :meth:`linear` or :meth:`exponential`. The method :meth:`stiffness` is the
    tangent stiffness at a penetration; the constant :math:`k` is :attr:`initial_stiffness`.

    Attributes:
        initial_stiffness: Stiffness at zero penetration, :math:`k` [N/m], > 0.
        growth: Exponential growth rate :math:`b` [1/m], >= 0; 0 is the linear law.
    """

    initial_stiffness: float
    growth: float = 0.0

    def __post_init__(self) -> None:
        k = positive_float(self.initial_stiffness, "stiffness")
        object.__setattr__(self, "initial_stiffness", k)
        object.__setattr__(self, "growth", nonnegative_float(self.growth, "growth"))

    @classmethod
    def linear(cls, stiffness: float) -> Tissue:
        r"""A linear spring wall, :math:`f = k \delta`.

        Args:
            stiffness: Spring constant :math:`k` [N/m], > 0.

        Raises:
            ParameterError: If ``stiffness`` is not a finite number > 0.
        """
        return cls(stiffness)

    @classmethod
    def exponential(cls, stiffness: float, growth: float) -> Tissue:
        r"""A stiffening wall, :math:`f = k / b\,(e^{b \delta} - 1)` (myocardium-like).

        Args:
            stiffness: Stiffness at zero penetration :math:`k` [N/m], > 0.
            growth: Growth rate :math:`b` [1/m], > 0: the stiffness is multiplied by
                :math:`e` every :math:`1/b` of penetration.

        Raises:
            ParameterError: If ``stiffness`` or ``growth`` is not a finite number > 0.
        """
        return cls(stiffness, positive_float(growth, "growth"))

    @property
    def is_linear(self) -> bool:
        """Whether this is the linear law (``growth == 0``)."""
        return self.growth == 0.0

    def force(self, penetration: object) -> np.ndarray:
        r"""Normal contact force magnitude for each penetration.

        Args:
            penetration: Penetration :math:`\delta` of the catheter's surface into the wall
                [m], any shape; :math:`\delta = -` gap, so free points have
                :math:`\delta \le 0`.

        Returns:
            Force [N], same shape; 0 where :math:`\delta \le 0`. An exponential law whose
            force exceeds the float range gives ``inf``.

        Raises:
            ParameterError: If ``penetration`` is not numeric or holds NaN.
        """
        depth = _depth(penetration)
        k = self.initial_stiffness
        if self.is_linear:
            return k * depth
        b = self.growth
        with np.errstate(over="ignore"):
            return k / b * np.expm1(b * depth)

    def stiffness(self, penetration: object) -> np.ndarray:
        r"""Tangent stiffness :math:`df/d\delta` for each penetration [N/m].

        Args:
            penetration: Penetration [m], any shape.

        Returns:
            Stiffness [N/m], same shape; 0 where :math:`\delta \le 0` (the law has a kink
            at first touch: :math:`k` from the wall side, 0 from the free side).

        Raises:
            ParameterError: If ``penetration`` is not numeric or holds NaN.
        """
        array = _penetration(penetration)
        touching = array > 0.0
        k = self.initial_stiffness
        if self.is_linear:
            return np.where(touching, k, 0.0)
        with np.errstate(over="ignore"):
            grown = k * np.exp(self.growth * np.where(touching, array, 0.0))
        return np.where(touching, grown, 0.0)

    def energy(self, penetration: object) -> np.ndarray:
        r"""Elastic energy stored in the wall, the integral of :meth:`force` from 0 [J].

        Args:
            penetration: Penetration [m], any shape.

        Returns:
            Energy [J], same shape; 0 where :math:`\delta \le 0`.

        Raises:
            ParameterError: If ``penetration`` is not numeric or holds NaN.
        """
        depth = _depth(penetration)
        k = self.initial_stiffness
        if self.is_linear:
            return 0.5 * k * depth**2
        b = self.growth
        x = b * depth
        series = x * x * (0.5 + x * (1.0 / 6.0 + x * (1.0 / 24.0 + x / 120.0)))
        with np.errstate(over="ignore"):
            direct = np.expm1(x) - x
        return k / (b * b) * np.where(np.abs(x) < _SERIES_BELOW, series, direct)


def _depth(penetration: object) -> np.ndarray:
    """The penetration clipped at 0 (no adhesion) [m]."""
    return np.maximum(_penetration(penetration), 0.0)


def _penetration(penetration: object) -> np.ndarray:
    """``penetration`` as a float array; NaN refused (it would read as "no contact")."""
    if isinstance(penetration, np.ndarray) and penetration.dtype.kind == "f":
        array = penetration
    else:
        array = real_array(penetration, "penetration")
    if np.isnan(array).any():
        count = int(np.isnan(array).sum())
        raise ParameterError(
            f"penetration: entries must not be NaN, got {count} NaN of {array.size}"
        )
    return array
