"""The report of a fit: its status, the contacts with their covariance, the estimate.

The covariance of the parameters is the inverse of the Gauss-Newton normal matrix at the
solution, widened where the axial prior pulled the estimate further than it says
(:mod:`observer.covariance`); directions the data do not determine (the axial force of a
nearly straight catheter, two contacts too close to separate) show up as large variances,
and a normal matrix whose condition number exceeds ``max_condition`` sets the status
``ill_conditioned``. A residual that the contacts cannot explain (chi-square beyond its
threshold with no further contact significant) sets ``poor_fit``.
"""

from __future__ import annotations

import numpy as np

from .chi_square import ChiSquareTests
from .cones import Cones
from .covariance import reported_covariance
from .estimate import Contact, ContactEstimate, EstimateStatus
from .fit import Fit, FrameData
from .settings import ObserverSettings

__all__ = ["Reporter", "condition_number"]


class Reporter:
    """Turns a frame's final fit into a :class:`observer.ContactEstimate`.

    Args:
        settings: The observer's settings (iterations, condition and contact limits).
        tests: The chi-square thresholds.
        cones: The friction cones (which surface a contact lies on).
        fixed_locations: Whether contact locations are known (then their std is 0).
    """

    def __init__(
        self,
        settings: ObserverSettings,
        tests: ChiSquareTests,
        cones: Cones,
        fixed_locations: bool,
    ) -> None:
        self.settings = settings
        self.tests = tests
        self.cones = cones
        self.fixed_locations = fixed_locations

    def report(
        self, frame: FrameData, fit: Fit, iterations: int, elapsed: float
    ) -> ContactEstimate:
        """The estimate of ``fit`` after ``iterations`` linearizations and ``elapsed`` [s]."""
        dof = self.tests.dof(frame, len(fit.arc_lengths))
        status, message = self.status(fit, dof)
        return ContactEstimate(
            status=status,
            contacts=self.contacts(fit),
            q=fit.q,
            tensions=fit.tensions,
            residual=fit.chi_square,
            dof=dof,
            iterations=iterations,
            solve_time=elapsed,
            message=message,
        )

    def status(self, fit: Fit, dof: int) -> tuple[EstimateStatus, str]:
        """The fit's status, and why it is not ``ok`` if it is not."""
        max_iterations = self.settings.max_iterations
        if fit.failed:
            return EstimateStatus.SOLVER_FAILED, "a QP or linear solve failed"
        if fit.stopped:
            return EstimateStatus.SEARCHING, (
                "the frame's budget of linearizations ran out before the fit converged or the "
                "contact search finished; the next frame goes on from here"
            )
        if not fit.converged:
            message = f"Gauss-Newton did not converge in {max_iterations} iterations"
            return EstimateStatus.NOT_CONVERGED, message
        if fit.refinement_failure:
            return EstimateStatus.SOLVER_FAILED, fit.refinement_failure
        if fit.search_incomplete:
            return EstimateStatus.NOT_CONVERGED, (
                "the residual asks for another contact, but its fit did not converge in "
                f"{max_iterations} iterations"
            )
        if fit.linearization is not None and not fit.linearization.geometry.stable:
            return EstimateStatus.NOT_CONVERGED, (
                "the fitted shape is not a stable equilibrium within the joints' range (its "
                "stiffness is not positive definite, a joint bends beyond +-pi/2, or a bend is "
                "tighter than one over a tendon's offset): the data ask for loads the model "
                "cannot hold"
            )
        return self._statistical_status(fit, dof)

    def _statistical_status(self, fit: Fit, dof: int) -> tuple[EstimateStatus, str]:
        """The status of a converged, stable fit: its conditioning and its residual."""
        n_c = len(fit.arc_lengths)
        condition = condition_number(fit.normal_matrix)
        threshold = self.tests.threshold(dof)
        if not np.isfinite(condition) or condition > self.settings.max_condition:
            return EstimateStatus.ILL_CONDITIONED, f"normal matrix condition number {condition:.2e}"
        if fit.chi_square > threshold:
            return EstimateStatus.POOR_FIT, (
                f"chi-square {fit.chi_square:.1f} on {dof} degrees of freedom is beyond "
                f"its {self.settings.confidence} quantile {threshold:.1f}, with {n_c} of at "
                f"most {self.settings.max_contacts} contacts: raise max_contacts, or check "
                "the sensor stds and the catheter model"
            )
        if n_c == 0:
            return EstimateStatus.NO_CONTACT, ""
        return EstimateStatus.OK, ""

    def contacts(self, fit: Fit) -> list[Contact]:
        """The fit's contacts with their covariance, sorted by arc length."""
        covariance = self.covariance(fit)
        layout = fit.layout
        contacts = []
        positions = fit.contact_positions()
        if positions is not None and layout.n_contacts:
            for c in range(layout.n_contacts):
                f, k = layout.force(c), layout.location(c)
                contacts.append(
                    Contact(
                        arc_length=fit.arc_lengths[c],
                        position=positions[c],
                        force=fit.forces[c].copy(),
                        force_covariance=covariance[f, f].copy(),
                        arc_length_std=0.0
                        if self.fixed_locations
                        else float(np.sqrt(max(covariance[k, k], 0.0))),
                        surface=self.cones.surface_of(positions[c]),
                    )
                )
            contacts.sort(key=lambda contact: contact.arc_length)
        return contacts

    def covariance(self, fit: Fit) -> np.ndarray:
        """The covariance the report gives: widened where the axial prior pulled the fit.

        See :mod:`observer.covariance`. A contact at the tip's cap kept on the body's
        hypothesis (``tip_cap="auto"``, the cap closed) may be pushed back harder than the
        body's cone allows, so the width its data measure is not bounded by that cone.
        """
        auto = self.settings.tip_cap == "auto" and not self.cones.cap_open
        open_tip = [auto and self.cones.is_cap(s) for s in fit.arc_lengths]
        return reported_covariance(fit, self.cones, open_tip)


def condition_number(normal_matrix: np.ndarray) -> float:
    """2-norm condition number of a symmetric positive semidefinite matrix (inf if singular)."""
    if normal_matrix.size == 0:  # nothing to estimate (no contact, no tendon)
        return 1.0
    try:
        eigenvalues = np.linalg.eigvalsh(normal_matrix)
    except np.linalg.LinAlgError:
        return np.inf
    if not np.all(np.isfinite(eigenvalues)) or eigenvalues[0] <= 0.0:
        return np.inf
    return float(eigenvalues[-1] / eigenvalues[0])
