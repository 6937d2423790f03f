r"""The axial-force prior of wall contacts: rows of the fit's least-squares problem.

With positions only, the axial force of a wall contact is nearly unobservable: constrained
least squares puts it on an edge of the cone chosen by the noise, and its error leaks into
the lateral force through the small angle between the unobservable direction and the
tangent. The prior takes the axial part as spread over the body's cone (uniform: mean 0,
standard deviation :math:`\mu |f_\perp| / \sqrt{3}`), which puts such an estimate at the
cone's centre, the minimum mean-square error choice. In a stream the prior's mean and width come
from the temporal memory (:mod:`observer.axial_memory`).

A contact at the tip's cap (:mod:`observer.cones`) may be pushed back along the tangent as
hard as the wall likes. Its first hypothesis is still the body's (the side of the tip
touching: the body's cone, this prior); where a fit under it shows that the data see the
axial part or deny the prior (:meth:`AxialPrior.release_cap`), the same contacts are fitted
again with the cap's cone open and no prior at the tip, and that fit is kept if it confirms
the need (:meth:`AxialPrior.open_supported`). Then the axial part is what the data say, with
the variance they give; where they do not see it, the body's prior stays, and its width is in
the covariance. The open cap is kept for the next frames while the data keep needing it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .cones import Cones
from .layout import ParameterLayout

if TYPE_CHECKING:
    from .axial_memory import AxialMemory
    from .fit import Fit

__all__ = ["AXIAL_PRIOR_FLOOR", "CAP_RELEASE", "AxialPrior"]

#: The cap's prior is released where the data see its axial part with this many times the
#: prior's precision [-]: their standard deviation is then half the prior's or less, and the
#: prior would only pull the estimate (by a fifth of its distance from the prior's mean).
CAP_RELEASE = 4.0
#: The innovation test needs the data to see the prior's direction: below this fraction of
#: the prior's own precision [-] they see nothing that could contradict it.
_SEEN = 1e-3

#: Smallest lateral force that scales the axial-force prior [N] (a new contact's force may
#: start near zero; the prior's standard deviation must not).
AXIAL_PRIOR_FLOOR = 1e-3


class AxialPrior:
    """The prior on the axial part of each wall contact's force.

    Args:
        enabled: Whether the prior applies (the observer's ``axial_prior``).
        cones: The friction cones; contacts on a known surface have no axial prior.
        memory: Where a contact's prior mean and width come from.
        tip_cap: The observer's ``tip_cap``: ``"auto"`` (the hypotheses below), ``"open"``
            (the cap always open) or ``"body"`` (never).
    """

    def __init__(
        self, enabled: bool, cones: Cones, memory: AxialMemory, tip_cap: str = "auto"
    ) -> None:
        self.enabled = enabled
        self.cones = cones
        self.memory = memory
        self.tip_cap = tip_cap
        cones.cap_open = False  # every stream starts from the body's hypothesis

    def applies(self, point: np.ndarray, arc_length: float) -> bool:
        """Whether a contact at ``point`` [m], ``arc_length`` [m] has an axial prior row.

        Not on a known surface (its own cone, about its normal), not at the cap once the data
        contradicted the body's prior there, not with the prior off or without friction.
        """
        if not self.enabled or self.cones.friction_coefficient <= 0:
            return False
        if self.cones.surface_of(point) is not None:
            return False
        return not (self.cones.cap_open and self.cones.is_cap(arc_length))

    def rows(
        self,
        layout: ParameterLayout,
        forces: Sequence[np.ndarray],
        tangents: np.ndarray,
        points: np.ndarray,
        arc_lengths: Sequence[float],
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rows (k, p) and residuals (k,) of the axial-force prior of wall contacts.

        A contact of unknown environment may carry any axial part within its friction cone,
        |f . t| <= mu |f_perp|. Where the data cannot tell it (the axial force of a nearly
        straight catheter), the constrained least-squares estimate sits on an edge of the
        cone chosen by the noise; the prior takes the axial part as spread over the cone
        instead (uniform: mean 0, standard deviation mu |f_perp| / sqrt(3)), so that such an
        estimate sits at the cone's centre, the minimum mean-square error choice, and its
        covariance says how wide the cone is. Informative data outweigh it. In a stream the
        ratio's mean m and standard deviation come from the previous frame
        (:meth:`observer.axial_memory.AxialMemory.ratio_prior`); the residual is
        (f . t - m |f_perp|) / sigma. The standard deviation sigma uses the current lateral
        force (at least ``AXIAL_PRIOR_FLOOR``).

        Args:
            layout: The parameter layout of the rows.
            forces: Contact forces [N].
            tangents: Backbone tangents at the contacts (n_c, 3) [-].
            points: Contact positions (n_c, 3) [m].
            arc_lengths: Contact arc lengths [m].
        """
        n_p = layout.size
        rows, values = [], []
        for c, (force, tangent) in enumerate(zip(forces, tangents, strict=True)):
            if not self.applies(points[c], arc_lengths[c]):
                continue
            axial = force @ tangent
            across = force - axial * tangent
            lateral = float(np.linalg.norm(across))
            mean, sd = self.memory.ratio_prior(arc_lengths[c])
            sigma = sd * max(lateral, AXIAL_PRIOR_FLOOR)
            row = np.zeros(n_p)
            direction = tangent
            if mean != 0.0 and lateral > 0.0:
                direction = tangent - mean * across / lateral
            row[layout.force(c)] = direction / sigma
            rows.append(row)
            values.append((axial - mean * lateral) / sigma)
        return (np.array(rows) if rows else np.zeros((0, n_p))), np.array(values)

    def release_cap(self, fit: Fit, threshold: float, poor: bool) -> bool:
        r"""Open the cap if ``fit``, made with the body's hypothesis, asks for it; whether so.

        The caller refits with the cap open and keeps that fit only if
        :meth:`open_supported` confirms it (the test here is linear, and a fit at an active
        cone is not the linear update it assumes); otherwise :meth:`close_cap`.

        The body prior's residual :math:`u` is in units of its standard deviation (its
        precision is 1); the data alone put it at :math:`u_d` with variance :math:`V_d`
        (:func:`observer.covariance.data_view`: from the data's own normal matrix and
        gradient, so that a body cone at its edge, which stops the estimate short of where
        the data want it, does not hide how far they want it; without the fit's
        sensitivities, the linear update's :math:`V_d = V / (1 - V)`, :math:`u_d = u / (1 -
        V)` from the fit's variance :math:`V` of :math:`u`). The cap opens when the data see
        the axial part themselves (precision :math:`1 / V_d \ge` ``CAP_RELEASE``: the prior
        would only pull), when they contradict it (innovation :math:`z^2 = u_d^2 / (1 +
        V_d)` beyond ``threshold``, the chi-square quantile of 1 degree of freedom at the
        observer's confidence), or when the fit is ``poor`` (its residual beyond the
        chi-square test): a head-on push, which the body's prior cannot follow.

        Args:
            fit: A fit of the frame, made with the cap's prior.
            threshold: The innovation test's threshold [-].
            poor: Whether the fit's residual failed its chi-square test.
        """
        if self.cones.cap_open or self.tip_cap == "body":
            return False
        if self.tip_cap == "open":  # the cap wherever a contact is at it
            self.cones.cap_open = any(self.cones.is_cap(s) for s in fit.arc_lengths)
            return self.cones.cap_open
        if not self.enabled:
            return False
        scores = self._data_scores(fit)
        if not scores:
            return False
        if poor or any(
            variance * CAP_RELEASE <= 1.0 or u_data**2 > threshold * (1.0 + variance)
            for u_data, variance in scores
        ):
            self.cones.cap_open = True
            return True
        return False

    def _data_scores(self, fit: Fit) -> list[tuple[float, float]]:
        """Per cap contact with a prior: the data-alone residual u_d and its variance V_d [-]."""
        from .covariance import data_view  # (it imports this module)

        points = fit.contact_positions()
        view = data_view(fit)
        if view is None or points is None:
            return [
                (u / (1.0 - v), v / (1.0 - v)) for u, v in self._cap_scores(fit) if v < 1.0 - _SEEN
            ]
        scores = []
        k = 0
        for c, s in enumerate(fit.arc_lengths):
            if not self.applies(points[c], s):
                continue
            if self.cones.is_cap(s) and k < len(view.rows):
                scores.append((float(view.data_residual[k]), float(view.data_variance[k])))
            k += 1
        return scores

    def close_cap(self) -> None:
        """Back to the first hypothesis at the cap: the body's cone and prior."""
        self.cones.cap_open = False

    def open_supported(self, fit: Fit, threshold: float) -> bool:
        r"""Whether a fit made with the cap open confirms it: the data need the cap.

        With the cap open the fit's variance :math:`V_d` of the body prior's residual
        :math:`u` is the data's alone. The cap stays open if the data see the axial part
        (:math:`1 / V_d \ge` ``CAP_RELEASE`` / 2, the half a hysteresis against flip-flopping
        between frames) or deny the body's prior (:math:`u^2 / (V_d + 1) >` ``threshold``).
        A fit without a cap contact, or a failed one, does not.
        """
        if fit.failed:
            return False
        if self.tip_cap == "open":
            return any(self.cones.is_cap(s) for s in fit.arc_lengths)
        was, self.cones.cap_open = self.cones.cap_open, False  # score the body's prior
        try:
            scores = self._cap_scores(fit)
        finally:
            self.cones.cap_open = was
        return any(v * CAP_RELEASE <= 2.0 or u**2 > threshold * (v + 1.0) for u, v in scores)

    def settle_cap(self, fit: Fit, threshold: float, persistent: bool) -> None:
        """After a frame: keep the cap open for the next one only where the data need it.

        See :meth:`open_supported`; not ``persistent`` (``axial_memory`` 0: each frame on its
        own), the next frame starts from the body's hypothesis again.
        """
        if self.cones.cap_open:
            keep = persistent or self.tip_cap == "open"
            self.cones.cap_open = keep and self.open_supported(fit, threshold)

    def _cap_scores(self, fit: Fit) -> list[tuple[float, float]]:
        """Per cap contact with a prior: its residual u and the fit's variance of u [-]."""
        points = fit.contact_positions()
        if fit.tangents is None or points is None:
            return []
        rows, values = self.rows(fit.layout, fit.forces, fit.tangents, points, fit.arc_lengths)
        covariance = fit.covariance_matrix()
        scores = []
        k = 0
        for c, s in enumerate(fit.arc_lengths):
            if not self.applies(points[c], s):
                continue
            if self.cones.is_cap(s):
                variance = float(rows[k] @ covariance @ rows[k])
                if np.isfinite(variance):
                    scores.append((float(values[k]), variance))
            k += 1
        return scores
