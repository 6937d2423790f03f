"""What one estimate reports: its status, the contacts found and their uncertainty."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

__all__ = ["Contact", "ContactEstimate", "EstimateStatus"]


class EstimateStatus(StrEnum):
    """Outcome of one estimate.

    ``poor_fit``: the solve converged, but its residual is beyond what the stated noise
    allows (chi-square above its ``confidence`` quantile) and no further contact explains it:
    more contacts than ``max_contacts``, a load the model does not have (a distributed
    load, a moment), or sensor noise above the stds given. The numbers are the best fit of
    the model, and their covariance does not include the misfit.

    ``searching``: the frame's budget of work (``frame_budget`` of the observer) ran out
    before its fit converged or its contact search finished; the numbers are the current
    iterate (a proposed contact may be in it, unconfirmed), and the next frame goes on from
    it. Not to be used as an estimate.
    """

    OK = "ok"
    NO_CONTACT = "no_contact"
    NOT_CONVERGED = "not_converged"
    ILL_CONDITIONED = "ill_conditioned"
    SOLVER_FAILED = "solver_failed"
    POOR_FIT = "poor_fit"
    SEARCHING = "searching"


@dataclass
class Contact:
    """One estimated contact.

    Attributes:
        arc_length: Where it acts, arc length from the base [m] (from the introducer's exit
            when the observer takes an insertion).
        position: Its position in the base frame (3,) [m].
        force: Force the environment applies, base frame (3,) [N].
        force_covariance: Covariance of ``force`` (3, 3) [N^2]. On a known frictionless
            ``Surface`` it has rank one (the force lies along the surface's normal): use a
            pseudo-inverse, not ``np.linalg.solve``, on it (``docs/covariance.md``).
        arc_length_std: Standard deviation of ``arc_length`` [m].
        surface: Index of the known surface it lies on, or ``None``.
    """

    arc_length: float
    position: np.ndarray
    force: np.ndarray
    force_covariance: np.ndarray
    arc_length_std: float
    surface: int | None = None


@dataclass
class ContactEstimate:
    r"""Result of :meth:`ContactObserver.estimate`.

    Attributes:
        status: See :class:`EstimateStatus`; only ``ok`` and ``no_contact`` are trustworthy.
        contacts: Estimated contacts (empty for ``no_contact``).
        q: Joint angles of the fitted shape [rad], of the observer's chain
            (``ContactObserver.chain``; with an insertion range, the chain of the longest
            free length, its joints inside the introducer 0).
        tensions: Estimated proximal tensions [N].
        residual: Weighted squared residual :math:`\chi^2` of the fit: measurements and
            tension prior, not the axial prior [-].
        dof: Residual degrees of freedom (observations minus parameters).
        iterations: Gauss-Newton linearizations in this call (0 if a reused one sufficed).
        solve_time: Wall time of the call [s].
        message: Why the status is not ``ok``, if it is not.
        linearized: ``True`` if this frame was fitted on a reused linearization (streaming,
            see ``linearization_tolerance`` of :class:`ContactObserver`); ``q`` is then the
            affine prediction of the equilibrium plus one correction step toward it.
        insertion: The insertion of the frame [m] (0 for a fixed free length).
    """

    status: EstimateStatus
    contacts: list[Contact]
    q: np.ndarray
    tensions: np.ndarray
    residual: float
    dof: int
    iterations: int
    solve_time: float
    message: str = ""
    linearized: bool = False
    insertion: float = 0.0
