"""Temporal memory of the contacts' friction states, the axial prior of the next frame.

In a stream, the prior of a persisting contact is the previous frame's estimate of its
axial-to-lateral ratio, widened by a random walk back toward the cone's spread
(``axial_memory`` of :class:`observer.ContactObserver`): a contact keeps its friction state
over a few frames, and what each frame sees of its axial force accumulates. A remembered
state that the frame's data contradict (an innovation test) is dropped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

from .axial_prior import AXIAL_PRIOR_FLOOR
from .cones import Cones

if TYPE_CHECKING:
    from .axial_prior import AxialPrior
    from .fit import Fit

__all__ = ["AxialMemory", "RememberedContact", "axial_ratios"]

#: Per contact, the axial-to-lateral force ratio and its variance [-], or ``None``.
Ratios = list[tuple[float, float] | None]


class RememberedContact(NamedTuple):
    """The friction state of a contact, remembered for the next frame."""

    arc_length: float  #: where the contact was [m]
    mean: float  #: prior mean of its axial-to-lateral ratio [-]
    sd: float  #: prior standard deviation of the ratio [-]


class AxialMemory:
    """The remembered friction states of the last ``ok`` frame's contacts.

    Args:
        friction_coefficient: The wall's friction coefficient [-] (the cone's spread).
        merge_distance: Distance over which a contact is the remembered one [m].
        correlation_frames: The observer's ``axial_memory`` [frames]; 0 remembers nothing.
    """

    def __init__(
        self, friction_coefficient: float, merge_distance: float, correlation_frames: float
    ) -> None:
        self.friction_coefficient = friction_coefficient
        self.merge_distance = merge_distance
        self.correlation_frames = correlation_frames
        self.entries: list[RememberedContact] = []

    @property
    def enabled(self) -> bool:
        """Whether frames are remembered at all."""
        return bool(self.correlation_frames)

    def clear(self) -> None:
        """Forget every remembered state."""
        self.entries = []

    def forget(self, indices: set[int]) -> None:
        """Forget the remembered states of these indices."""
        self.entries = [m for k, m in enumerate(self.entries) if k not in indices]

    def remembered(self, arc_length: float) -> tuple[int | None, float, float]:
        """The remembered contact nearest to ``arc_length`` [m] (index), and the prior it gives.

        A contact is the remembered one if it stayed put: the remembered mean and standard
        deviation of its ratio are blended with the cone's spread (mean 0, standard deviation
        mu / sqrt(3)) by a weight w that falls from 1 with the distance d as
        exp(-2 (d / merge_distance)^2), cut to 0 beyond twice the merge distance (w = 3e-4
        there). Smooth in the location, the prior does not jump while a location moves in a
        Gauss-Newton fit. Index ``None``: nothing remembered there, the cone's spread.
        """
        spread = self.friction_coefficient / math.sqrt(3.0)
        best, nearest = 2.0 * self.merge_distance, None
        for k, (s, _, _) in enumerate(self.entries):
            if abs(s - arc_length) < best:
                best, nearest = abs(s - arc_length), k
        if nearest is None:
            return None, 0.0, spread
        weight = math.exp(-2.0 * (best / self.merge_distance) ** 2)
        _, mean, sd = self.entries[nearest]
        return nearest, weight * mean, math.sqrt(weight * sd**2 + (1.0 - weight) * spread**2)

    def ratio_prior(self, arc_length: float) -> tuple[float, float]:
        """Mean and sd of a contact's axial-to-lateral ratio prior [-] (:meth:`remembered`)."""
        _, mean, sd = self.remembered(arc_length)
        return mean, sd

    def stale(self, arc_lengths: Sequence[float], ratios: Ratios, threshold: float) -> set[int]:
        """Remembered friction states that this frame's data contradict (indices).

        The innovation test of a Kalman filter, in the axial-to-lateral ratio r of each
        contact with a remembered prior (mean m, precision P_0): the data alone have
        precision P_d = P - P_0 (P the fit's, by the delta method) and put r at
        m + (r_fit - m) P / P_d, so that z^2 = (r_fit - m)^2 P P_0 / P_d. A state is stale
        when z^2 exceeds ``threshold``, the chi-square quantile of 1 degree of freedom at the
        observer's ``confidence``.

        Args:
            arc_lengths: The fit's contact arc lengths [m].
            ratios: Their ratios and variances (:func:`axial_ratios`).
            threshold: The test's threshold [-].
        """
        stale: set[int] = set()
        for s, ratio in zip(arc_lengths, ratios, strict=True):
            k, mean, sd = self.remembered(s)
            if k is None or ratio is None or not ratio[1] > 0.0:
                continue  # nothing remembered, no axial prior, or nothing known
            precision, prior = 1.0 / ratio[1], 1.0 / sd**2
            data = precision - prior
            if data <= 1e-3 * prior:
                continue  # the data do not see the axial force: nothing to contradict
            if (ratio[0] - mean) ** 2 * precision * prior / data > threshold:
                stale.add(k)
        return stale

    def remember(self, arc_lengths: Sequence[float], ratios: Ratios) -> None:
        """The next frame's axial prior from this frame's estimate (replaces what was kept).

        Each contact's ratio and its variance (:func:`axial_ratios`), one step of the random
        walk on: mean ``a r``, variance ``a^2 var(r) + (1 - a^2) mu^2 / 3``,
        ``a = exp(-1 / correlation_frames)``.
        """
        self.entries = []
        mu = self.friction_coefficient
        spread = mu / math.sqrt(3.0)
        keep = math.exp(-1.0 / self.correlation_frames)
        for s, ratio in zip(arc_lengths, ratios, strict=True):
            if ratio is None or not math.isfinite(ratio[1]):
                continue
            variance = min(ratio[1], spread**2)
            sd = math.sqrt(keep**2 * variance + (1.0 - keep**2) * spread**2)
            self.entries.append(RememberedContact(s, keep * min(max(ratio[0], -mu), mu), sd))


def axial_ratios(fit: Fit, cones: Cones, prior: AxialPrior | None = None) -> Ratios:
    """Per contact, the axial-to-lateral force ratio and its variance [-], [-].

    The ratio r = f . t / |f_perp|; its variance by the delta method with the force
    covariance (dr/df = (t - r n) / |f_perp|, n the lateral direction). ``None`` for a
    contact on a known surface (no axial prior), at a cap whose prior ``prior`` released,
    or with a vanishing lateral force. Computed once per fit.
    """
    if fit.axial_ratios is not None:
        return fit.axial_ratios
    ratios: Ratios = [None] * len(fit.arc_lengths)
    points = fit.contact_positions()
    if fit.tangents is not None and points is not None:
        covariance = fit.covariance_matrix()
        layout = fit.layout
        for c, (force, tangent) in enumerate(zip(fit.forces, fit.tangents, strict=True)):
            if cones.surface_of(points[c]) is not None:
                continue  # a known surface has its own cone, and no axial prior
            if prior is not None and not prior.applies(points[c], fit.arc_lengths[c]):
                continue  # no prior there: nothing to remember
            axial = float(force @ tangent)
            across = force - axial * tangent
            lateral = math.sqrt(float(across @ across))
            if lateral < AXIAL_PRIOR_FLOOR:
                continue
            ratio = axial / lateral
            gradient = (tangent - (ratio / lateral) * across) / lateral
            block = covariance[layout.force(c), layout.force(c)]
            ratios[c] = (ratio, float(gradient @ block @ gradient))
    fit.axial_ratios = ratios
    return ratios
