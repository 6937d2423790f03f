"""The records handed between the observer's stages: a frame's data, a warm start, a fit."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from models import Configuration, TangentFactor

from .layout import ParameterLayout
from .measurement import MeasurementModel

if TYPE_CHECKING:
    from .introducer import Introducer
    from .linearization import Linearization

__all__ = ["Fit", "FrameData", "WarmStart"]


@dataclass
class FrameData:
    """Per-frame inputs shared by the fits of one estimate.

    Attributes:
        model: The frame's measurement model (predictions, weights, targets).
        tensions: Measured proximal tensions (n_t,) [N].
        tension_std: Their standard deviations (n_t,) [N].
        introducer: The introducer's clamp at this frame's insertion, or ``None`` (the
            chain's base is the base frame, nothing clamped).
    """

    model: MeasurementModel
    tensions: np.ndarray
    tension_std: np.ndarray
    introducer: Introducer | None = None

    @property
    def exit_arc_length(self) -> float:
        """Chain arc length of the introducer's exit [m] (0 without one)."""
        return 0.0 if self.introducer is None else self.introducer.exit_arc_length

    @property
    def lowest_arc_length(self) -> float:
        """Smallest chain arc length a contact may take in this frame [m] (0 without one)."""
        return 0.0 if self.introducer is None else self.introducer.lowest_arc_length

    @property
    def clamped(self) -> bool:
        """Whether part of the chain is inside the introducer in this frame."""
        return self.introducer is not None and self.introducer.clamps


@dataclass
class WarmStart:
    """Streaming state: the previous fit, used as the warm start.

    Attributes:
        q: Joint angles [rad].
        tensions: Tensions [N].
        arc_lengths: Contact arc lengths [m].
        forces: Contact forces, base frame, (3,) each [N].
    """

    q: np.ndarray
    tensions: np.ndarray
    arc_lengths: list[float] = field(default_factory=list)
    forces: list[np.ndarray] = field(default_factory=list)

    @property
    def theta(self) -> np.ndarray:
        """The warm start's parameter vector (:class:`observer.layout.ParameterLayout`)."""
        return ParameterLayout.pack(self.forces, self.arc_lengths, self.tensions)


@dataclass
class Fit:
    """A converged (or not) fit for a fixed set of contacts, and what its tests need.

    Attributes:
        q: Joint angles of the fitted shape [rad].
        tensions: Fitted tensions [N].
        arc_lengths: Contact arc lengths [m].
        forces: Contact forces, base frame [N].
        chi_square: Weighted squared residual of the data and the tension prior [-].
        normal_matrix: Gauss-Newton normal matrix N = S^T S (p, p), its inverse the
            covariance.
        converged: Whether the fit met its convergence test.
        iterations: Linearizations it took.
        failed: A QP or linear solve failed.
        search_incomplete: The contact search stopped before it was done (or, in
            streaming, a location reached a joint).
        refinement_failure: Why the exact-cone NLP failed, if it did.
        stopped: The frame's budget of linearizations ended the fit (or the search) before
            it was done: the next frame goes on from it (status ``searching``).
        restart: The contacts of a ``stopped`` fit are released (their forces vanished):
            the next frame starts from no contact.
        next_contacts: The contact set (arc lengths [m], forces [N]) a ``stopped`` search
            chose for the next frame to start from (a proposal added, a contact merged or
            dropped), or ``None``: this fit's.
        stepped: The fit is the affine optimum one small step beyond its linearization
            (:func:`observer.gauss_newton.fit`, with a frame budget): not an anchor for
            reuse.
        factor: Factorization of the tangent at ``q`` (for contact proposals).
        residual: Weighted measurement residual (m,).
        sensitivity: Weighted sensitivities S of the residual rows to the parameters: data,
            tension prior, axial prior rows.
        augmented_residual: The residual of the same rows.
        predictions: Unweighted affine predictions (m,), of a fit on a reused linearization
            (checked against the true model).
        configuration: The chain at ``q``.
        linearization: The linearization at the solution.
        positions: Contact positions (n_c, 3) [m], cached.
        tangents: Backbone tangents at the contacts (n_c, 3).
        covariance: Inverse of ``normal_matrix``, once computed.
        axial_ratios: Per contact (axial/lateral, its variance), once computed.
        lateral_directions: Per contact (lateral force direction, its angle's sd), once
            computed.
        exit_arc_length: Chain arc length of the introducer's exit [m]: ``positions`` are in
            the base frame at the exit, the chain's frame shifted by it along z.
    """

    q: np.ndarray
    tensions: np.ndarray
    arc_lengths: list[float]
    forces: list[np.ndarray]
    chi_square: float
    normal_matrix: np.ndarray
    converged: bool
    iterations: int
    failed: bool = False
    search_incomplete: bool = False
    refinement_failure: str = ""
    stopped: bool = False
    stepped: bool = False
    restart: bool = False
    next_contacts: tuple[list[float], list[np.ndarray]] | None = None
    factor: TangentFactor | None = None
    residual: np.ndarray | None = None
    sensitivity: np.ndarray | None = None
    augmented_residual: np.ndarray | None = None
    predictions: np.ndarray | None = None
    configuration: Configuration | None = None
    linearization: Linearization | None = None
    positions: np.ndarray | None = None
    tangents: np.ndarray | None = None
    covariance: np.ndarray | None = None
    axial_ratios: list | None = None
    lateral_directions: list | None = None
    exit_arc_length: float = 0.0

    @classmethod
    def failure(
        cls,
        q: np.ndarray,
        tensions: np.ndarray,
        arc_lengths: list[float],
        forces: list[np.ndarray],
        iterations: int,
        chi_square: float = np.inf,
        normal_matrix: np.ndarray | None = None,
    ) -> Fit:
        """A fit whose solve failed at this point (status ``solver_failed``)."""
        normal = np.eye(1) if normal_matrix is None else normal_matrix
        return cls(
            q, tensions, arc_lengths, forces, chi_square, normal, False, iterations, failed=True
        )

    @property
    def jacobian(self) -> np.ndarray | None:
        """Weighted measurement Jacobian C (m, nv) of the linearization, made when asked."""
        return None if self.linearization is None else self.linearization.C_weighted

    @property
    def layout(self) -> ParameterLayout:
        """The layout of this fit's parameters."""
        return ParameterLayout(len(self.arc_lengths), len(self.tensions))

    @property
    def theta(self) -> np.ndarray:
        """The fit's parameter vector (:class:`observer.layout.ParameterLayout`)."""
        return ParameterLayout.pack(self.forces, self.arc_lengths, self.tensions)

    def covariance_matrix(self) -> np.ndarray:
        """The inverse of the normal matrix (inf where singular), computed once."""
        if self.covariance is None:
            try:
                self.covariance = np.linalg.inv(self.normal_matrix)
            except np.linalg.LinAlgError:
                self.covariance = np.full_like(self.normal_matrix, np.inf)
        return self.covariance

    def contact_positions(self) -> np.ndarray | None:
        """The contact positions in the base frame (n_c, 3) [m], if the fit has them; cached."""
        if self.positions is None and self.configuration is not None and self.arc_lengths:
            self.positions = self.configuration.positions(np.array(self.arc_lengths))
            self.positions[:, 2] -= self.exit_arc_length
        return self.positions
