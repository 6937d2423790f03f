"""Chi-square thresholds of the observer's tests: add a contact, drop one, judge a fit."""

from __future__ import annotations

from scipy.stats import chi2

from .fit import FrameData

__all__ = ["ChiSquareTests"]


class ChiSquareTests:
    """Quantiles of the chi-square distribution at the observer's confidence, cached.

    Args:
        confidence: Confidence level of the tests [-], in (0.5, 1).
        per_contact: Parameters estimated per contact (3 with known locations, else 4).
    """

    def __init__(self, confidence: float, per_contact: int) -> None:
        self.confidence = confidence
        self.per_contact = per_contact
        self._thresholds: dict[int, float] = {}

    def threshold(self, dof: int) -> float:
        """The ``confidence`` quantile of chi-square with ``dof`` (at least 1) degrees [-]."""
        dof = max(dof, 1)
        if dof not in self._thresholds:
            self._thresholds[dof] = float(chi2.ppf(self.confidence, dof))
        return self._thresholds[dof]

    def dof(self, frame: FrameData, n_contacts: int) -> int:
        """Residual degrees of freedom of a fit with ``n_contacts`` contacts."""
        return frame.model.size - self.per_contact * n_contacts
