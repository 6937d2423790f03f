"""Reusable linearizations of the streaming shortcut: affine models of the predictions.

A linearization of the observer's fit (the equilibrium sensitivities at an estimate) makes the
predictions affine in the parameters (an :class:`Anchor`). :class:`RecentAnchors` keeps one
per contact set and sensor layout in use; :class:`Truth` is the true model evaluated about an
anchor, from which a secant anchor follows.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from models import TangentFactor

from .fit import Fit
from .layout import ParameterLayout
from .linearization import Geometry, Linearization
from .measurement import MeasurementModel

__all__ = ["Anchor", "RecentAnchors", "Truth", "loads_close", "make_anchor", "secant_anchor"]

#: Recent linearizations kept for reuse in streaming [-].
_ANCHORS = 4
#: Largest relative change of the loads (forces and tensions, Euclidean) over which a
#: linearization's sensitivities are trusted [-]: it shifts an estimate by about as many
#: standard deviations.
_SECANT_CHANGE = 0.05
#: ... relative to at least this load [N].
_SECANT_FLOOR = 0.01


@dataclass
class Anchor:
    """A linearization reused across streaming frames: predictions affine in the parameters.

    Parameters theta = (f_1, s_1, ..., f_n, s_n, T). At the point (q_b, theta_b), with the
    equilibrium residual correction Z_r = H^-1 r and Z_G = H^-1 dr/dtheta, the equilibrium is
    q(theta) = q_b - Z_r - Z_G (theta - theta_b) and the predictions are
    h(theta) = h(q_b) - C Z_r - C Z_G (theta - theta_b), to first order.

    Attributes:
        structure: :attr:`MeasurementModel.structure` it was made for.
        theta: The point's parameters (p,).
        arc_lengths: Contact arc lengths at the point [m].
        q: q_b - Z_r [rad].
        dq: -Z_G (nv, p) [rad per parameter unit].
        h: h(q_b), unweighted (size,).
        correction: -C Z_r (size,).
        D: -C Z_G (size, p); zero columns for known locations.
        tip_rotation: Tip to base rotation at q_b (3, 3).
        tangents: Contact tangents at the point (n_c, 3) [-].
        points: Contact positions at the point (n_c, 3) [m].
        point_rates: Their derivatives with respect to theta (n_c, 3, p).
        geometry: The linearization's geometry at q_b (its C = dh/dq: :meth:`C_times`).
        factor: Factorization of the tangent H at q_b.
        sensitivity_theta: Parameters where D, dq, C and H were evaluated (p,).
    """

    structure: bytes
    theta: np.ndarray
    arc_lengths: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    h: np.ndarray
    correction: np.ndarray
    D: np.ndarray
    tip_rotation: np.ndarray
    tangents: np.ndarray
    points: np.ndarray
    point_rates: np.ndarray
    geometry: Geometry
    factor: TangentFactor
    sensitivity_theta: np.ndarray

    def C_times(self, v: np.ndarray) -> np.ndarray:
        """dh/dq at q_b times a vector v (nv,) [rad], unweighted (size,)."""
        return self.geometry.C_times(v)

    @property
    def layout(self) -> ParameterLayout:
        """Layout of the anchor's parameters."""
        n_c = len(self.arc_lengths)
        return ParameterLayout(n_c, len(self.theta) - 4 * n_c)

    def predictions(self, model: MeasurementModel) -> np.ndarray:
        """Unweighted predictions at the anchor's point for this frame's measurement."""
        h = self.h.copy()
        rows = model.rotation_rows
        if len(rows):
            h[rows] = model.rotation_residual(self.tip_rotation)
        return h + self.correction


@dataclass
class Truth:
    """The true model at a parameter vector, evaluated about an anchor.

    Attributes:
        theta: The parameters (p,).
        h: Predictions h(q) at the affine model's joint angles, unweighted (size,).
        dq: Equilibrium correction -H^-1 r (nv,) [rad].
        q: The affine model's joint angles (nv,) [rad].
        tip_rotation: Tip to base rotation (3, 3).
        tangents: Contact tangents (n_c, 3) [-].
        points: Contact points (n_c, 3) [m].
    """

    theta: np.ndarray
    h: np.ndarray
    dq: np.ndarray
    q: np.ndarray
    tip_rotation: np.ndarray
    tangents: np.ndarray
    points: np.ndarray


def make_anchor(
    model: MeasurementModel, lin: Linearization, fit: Fit, fixed_locations: bool
) -> Anchor:
    """The affine model of the predictions around a linearization point."""
    geometry = lin.geometry
    layout = lin.layout
    n_c = layout.n_contacts
    ZG = geometry.ZG
    D = -geometry.CZ[:, 1:]  # -C ZG, made with the geometry
    dq = -ZG
    if fixed_locations:
        D[:, layout.locations] = 0.0
        dq = dq.copy()
        dq[:, layout.locations] = 0.0
    rates = np.einsum("cij,jp->cip", geometry.contact_jacobians, dq)
    for c in range(n_c):
        if not fixed_locations:
            rates[c, :, layout.location(c)] += geometry.tangents[c]
    theta = fit.theta
    return Anchor(
        structure=model.structure,
        theta=theta,
        arc_lengths=np.array(fit.arc_lengths),
        q=fit.q - geometry.Zr,
        dq=dq,
        h=geometry.h,
        correction=-geometry.CZ[:, 0],
        D=D,
        tip_rotation=geometry.configuration.tip_rotation,
        tangents=np.array(geometry.tangents).reshape(n_c, 3),
        points=np.array(geometry.points).reshape(n_c, 3),
        point_rates=rates,
        geometry=geometry,
        factor=geometry.factor,
        sensitivity_theta=theta,
    )


def secant_anchor(anchor: Anchor, truth: Truth) -> Anchor:
    """An affine model through the true predictions ``truth``, sensitivities kept.

    Tangents and points are those of the affine model's joint angles (first order in the
    equilibrium correction, which is small where the secant is used).
    """
    return replace(
        anchor,
        theta=truth.theta,
        arc_lengths=truth.theta[anchor.layout.locations].copy(),
        q=truth.q + truth.dq,
        h=truth.h,
        correction=anchor.C_times(truth.dq),
        tip_rotation=truth.tip_rotation,
        tangents=np.array(truth.tangents),
        points=truth.points,
    )


def loads_close(theta: np.ndarray, reference: np.ndarray, n_contacts: int) -> bool:
    """Whether the loads of ``theta`` (forces, tensions) are close to those of ``reference``.

    Within ``_SECANT_CHANGE`` of them, relative and Euclidean, at least ``_SECANT_FLOOR``.
    They change the sensitivities (the load and tendon stiffness are linear in them): a
    relative change eps shifts an estimate by about eps standard deviations.
    """
    loads = ParameterLayout(n_contacts, len(theta) - 4 * n_contacts).loads()
    change = float(np.linalg.norm(theta[loads] - reference[loads]))
    scale = max(float(np.linalg.norm(reference[loads])), _SECANT_FLOOR)
    return change <= _SECANT_CHANGE * scale


class RecentAnchors:
    """The recent linearizations, most recently used first, one per family.

    Args:
        merge_distance: Contacts farther apart than this are distinct [m].
    """

    def __init__(self, merge_distance: float) -> None:
        self.merge_distance = merge_distance
        self.anchors: list[Anchor] = []

    def clear(self) -> None:
        """Forget every anchor."""
        self.anchors = []

    def usable(self, structure: bytes, arc_lengths: np.ndarray) -> Anchor | None:
        """The most recently used anchor of this family, if any (:meth:`same_family`)."""
        for anchor in self.anchors:
            if self.same_family(anchor, structure, arc_lengths):
                return anchor
        return None

    def same_family(self, anchor: Anchor, structure: bytes, arc_lengths: np.ndarray) -> bool:
        """Is ``anchor`` made for this sensor layout and these contacts, in this order?

        Each contact must lie within the merge distance of its counterpart (contacts are
        farther apart than that).
        """
        return (
            anchor.structure == structure
            and len(anchor.arc_lengths) == len(arc_lengths)
            and bool(np.all(np.abs(anchor.arc_lengths - arc_lengths) < self.merge_distance))
        )

    def keep(self, anchor: Anchor) -> None:
        """Put a linearization first among the recent ones (at most ``_ANCHORS``).

        It replaces the one of its family (:meth:`same_family`): the list keeps one per
        contact set and sensor layout in use, so that a contact that comes and goes, or
        sensors that alternate, find theirs again.
        """
        rest = [
            a for a in self.anchors if not self.same_family(a, anchor.structure, anchor.arc_lengths)
        ]
        self.anchors = [anchor, *rest][:_ANCHORS]
