"""Temporal memory of the contacts' friction states, the axial prior of the next frame.

In a stream, the prior of a persisting contact is the previous frame's estimate of its
axial-to-lateral ratio, widened by a random walk back toward the cone's spread
(``axial_memory`` of :class:`observer.ContactObserver`): a contact keeps its friction state
over a few frames, and what each frame sees of its axial force accumulates. A remembered
state is dropped when the frame's data contradict it (an innovation test on the ratio), or
when the contact's loading turned: a friction state belongs to one wall pressed one way, and
on a wall that stays put the lateral force can turn only within the friction cone's angular
width, 2 atan(mu), beyond the noise of its direction (:meth:`AxialMemory.stale`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .axial_prior import AXIAL_PRIOR_FLOOR
from .cones import Cones

if TYPE_CHECKING:
    from .axial_prior import AxialPrior
    from .fit import Fit

__all__ = ["AxialMemory", "RememberedContact", "axial_ratios", "lateral_directions"]

#: Per contact, the axial-to-lateral force ratio and its variance [-], or ``None``.
Ratios = list[tuple[float, float] | None]
#: Per contact, the unit direction of the lateral force (base frame) and the standard
#: deviation of its angle [rad], or ``None``.
Directions = list[tuple[np.ndarray, float] | None]


class RememberedContact(NamedTuple):
    """The friction state of a contact, remembered for the next frame."""

    arc_length: float  #: where the contact was [m]
    mean: float  #: prior mean of its axial-to-lateral ratio [-]
    sd: float  #: prior standard deviation of the ratio [-]
    #: Unit direction of its lateral force, base frame, and the sd of that angle [rad]
    #: (``None``: not known, the loading test does not apply).
    direction: tuple[np.ndarray, float] | None = None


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
        for k, (s, *_) in enumerate(self.entries):
            if abs(s - arc_length) < best:
                best, nearest = abs(s - arc_length), k
        if nearest is None:
            return None, 0.0, spread
        weight = math.exp(-2.0 * (best / self.merge_distance) ** 2)
        _, mean, sd, _ = self.entries[nearest]
        return nearest, weight * mean, math.sqrt(weight * sd**2 + (1.0 - weight) * spread**2)

    def ratio_prior(self, arc_length: float) -> tuple[float, float]:
        """Mean and sd of a contact's axial-to-lateral ratio prior [-] (:meth:`remembered`)."""
        _, mean, sd = self.remembered(arc_length)
        return mean, sd

    def stale(
        self,
        arc_lengths: Sequence[float],
        ratios: Ratios,
        threshold: float,
        directions: Directions | None = None,
    ) -> set[int]:
        """Remembered friction states that this frame's data contradict (indices).

        Two tests, each at the chi-square quantile ``threshold`` of 1 degree of freedom (the
        observer's ``confidence``):

        - The ratio's innovation, the test of a Kalman filter in the axial-to-lateral ratio r
          of each contact with a remembered prior (mean m, precision P_0): the data alone have
          precision P_d = P - P_0 (P the fit's, by the delta method) and put r at
          m + (r_fit - m) P / P_d, so that z^2 = (r_fit - m)^2 P P_0 / P_d.
        - The loading's turn: the angle between the remembered and the fitted lateral force
          directions, beyond 2 atan(mu) (how far friction can turn the force on one wall that
          stays put), in units of the two directions' combined standard deviation. A turn the
          cone cannot explain is another wall, or the same one pressed another way: its
          friction state is a new one, which the data may not see (a head-on push explained
          by the remembered ratio would otherwise be reported as certain).

        Args:
            arc_lengths: The fit's contact arc lengths [m].
            ratios: Their ratios and variances (:func:`axial_ratios`).
            threshold: The tests' threshold [-].
            directions: Their lateral force directions (:func:`lateral_directions`);
                ``None``: the ratio's test only.
        """
        stale: set[int] = set()
        turns = directions if directions is not None else [None] * len(arc_lengths)
        width = 2.0 * math.atan(self.friction_coefficient)
        for s, ratio, direction in zip(arc_lengths, ratios, turns, strict=True):
            k, mean, sd = self.remembered(s)
            if k is None:
                continue  # nothing remembered here
            kept = self.entries[k].direction
            if kept is not None and direction is not None:
                cosine = min(max(float(kept[0] @ direction[0]), -1.0), 1.0)
                excess = max(math.acos(cosine) - width, 0.0)
                if excess**2 > threshold * (kept[1] ** 2 + direction[1] ** 2):
                    stale.add(k)
                    continue
            if ratio is None or not ratio[1] > 0.0:
                continue  # no axial prior, or nothing known
            precision, prior = 1.0 / ratio[1], 1.0 / sd**2
            data = precision - prior
            if data <= 1e-3 * prior:
                continue  # the data do not see the axial force: nothing to contradict
            if (ratio[0] - mean) ** 2 * precision * prior / data > threshold:
                stale.add(k)
        return stale

    def remember(
        self,
        arc_lengths: Sequence[float],
        ratios: Ratios,
        directions: Directions | None = None,
    ) -> None:
        """The next frame's axial prior from this frame's estimate (replaces what was kept).

        Each contact's ratio and its variance (:func:`axial_ratios`), one step of the random
        walk on: mean ``a r``, variance ``a^2 var(r) + (1 - a^2) mu^2 / 3``,
        ``a = exp(-1 / correlation_frames)``; with its lateral force's direction
        (:func:`lateral_directions`) for the next frame's loading test.
        """
        self.entries = []
        mu = self.friction_coefficient
        spread = mu / math.sqrt(3.0)
        keep = math.exp(-1.0 / self.correlation_frames)
        turns = directions if directions is not None else [None] * len(arc_lengths)
        for s, ratio, direction in zip(arc_lengths, ratios, turns, strict=True):
            if ratio is None or not math.isfinite(ratio[1]):
                continue
            variance = min(ratio[1], spread**2)
            sd = math.sqrt(keep**2 * variance + (1.0 - keep**2) * spread**2)
            mean = keep * min(max(ratio[0], -mu), mu)
            self.entries.append(RememberedContact(s, mean, sd, direction))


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


def lateral_directions(fit: Fit, cones: Cones, prior: AxialPrior | None = None) -> Directions:
    """Per contact, the unit direction of its lateral force and the sd of its angle [rad].

    The lateral force is the part across the backbone's tangent, f - (f . t) t, in the base
    frame; its angle's variance is that of the lateral force across its own direction (the
    force covariance along b = t x d) over its squared magnitude. ``None`` where
    :func:`axial_ratios` has no ratio (no axial prior there, or a vanishing lateral force).
    Computed once per fit (the memory's test and its update ask for the same).
    """
    if fit.lateral_directions is not None:
        return fit.lateral_directions
    ratios = axial_ratios(fit, cones, prior)
    directions: Directions = [None] * len(ratios)
    fit.lateral_directions = directions
    if fit.tangents is None:
        return directions
    covariance = fit.covariance_matrix()
    for c, ratio in enumerate(ratios):
        if ratio is None:
            continue
        force, tangent = fit.forces[c], fit.tangents[c]
        across = force - float(force @ tangent) * tangent
        lateral = math.sqrt(float(across @ across))
        direction = across / lateral
        turn = np.cross(tangent, direction)
        block = covariance[fit.layout.force(c), fit.layout.force(c)]
        directions[c] = (direction, math.sqrt(max(float(turn @ block @ turn), 0.0)) / lateral)
    return directions
