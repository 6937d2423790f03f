r"""The covariance of the reported estimate: where a prior shaped it, how far it can be off.

The Gauss-Newton normal matrix :math:`N = S^T S` of a fit holds the data, the tension prior
and the axial prior of wall contacts (:mod:`observer.axial_prior`); its inverse
:math:`P = N^{-1}` is the estimate's covariance if the prior is right: if the true axial part
of each contact is spread about the prior's mean with the prior's width. Where it is not (a
contact sliding at the edge of its cone, a tip pushed head-on that the body's hypothesis at
the cap, :mod:`observer.cones`, still explains), the prior pulls the estimate by more than
:math:`P` says. The data measure by how much.

In units of each prior row's standard deviation (its residual :math:`u` at the estimate, the
rows :math:`R`, the prior's information :math:`R^T R`), the data alone would put the prior's
residuals at :math:`u_d = u - (I - V)^{-1} R P g_d`, with :math:`V = R P R^T` and
:math:`g_d` the gradient of the data's half chi-square at the estimate (zero but for the
prior's pull and any active cone); their variance from the data is
:math:`V_d = V (I - V)^{-1}` (Woodbury). If the true residual :math:`\beta` has variance
:math:`\sigma^2` (1: the prior is right), :math:`u_d` has :math:`\sigma^2 + V_d`, so the
moment estimate of the prior's actual width is :math:`\hat\sigma^2 = \max(1, u_d^2 -
V_{d})` per row, at most the square of the largest residual that the contact's cone allows
(:math:`(\mu + |m|) |f_\perp| / \sigma` for the body's cone; none at a cap kept on the body's
hypothesis: the wall may push the tip back as hard as it likes). The estimate is the
prior-weighted one, :math:`x = x_d - K u_d` with the gain :math:`K = P R^T`; its error
covariance with the actual width (Joseph's form, Bar-Shalom et al. 2001, Estimation with
Applications to Tracking and Navigation, Eq. 5.2.3-18) is

.. math::

    \Sigma = (I - K R) P_d (I - K R)^T + K \hat\Sigma_\beta K^T
           = P + K (\hat\Sigma_\beta - I) K^T,

the covariance widened along the directions the prior moved the estimate, by the squared
distance the data put between the prior and themselves beyond their own noise. Where the
data agree with the prior (:math:`u_d^2 \le 1 + V_d`) it is :math:`P`.

At the tip's cap kept on the body's hypothesis (``tip_cap="auto"`` with the cap closed: the
data neither saw the axial part well enough nor denied the prior, :mod:`observer.axial_prior`)
the body's cone is a guess, not physics: the wall may push the tip back by any amount the
data cannot see. There the width is at least what the data leave open,
:math:`\hat\sigma^2 \ge 1 / (1 / V_d + \lambda)`, with :math:`\lambda = 1 - 3 sd^2 /
\mu^2` the part of the row's precision that the temporal memory learned from earlier frames
(:mod:`observer.axial_memory` narrows the ratio's standard deviation from the cone's spread
:math:`\mu / \sqrt 3` to :math:`sd`); a row the data do not see (:math:`1 - V <`
``_UNSEEN``) has :math:`V_d \ge 1 / ` ``_UNSEEN``. The axial part is then reported with the
uncertainty the data give it, as with the cap open, while the estimate keeps the prior's
pull (which lowers the lateral error where the hypothesis holds).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .axial_prior import AXIAL_PRIOR_FLOOR
from .cone_posterior import cone_moment, ray_moment
from .cones import Cones
from .fit import Fit

__all__ = ["DataView", "data_view", "on_known_surfaces", "prior_widths", "reported_covariance"]

#: A prior row whose variance in the fit is within this of the prior's own (1) is not seen by
#: the data [-] (their precision is below 1e-3 of the prior's): nothing measures its bias.
_UNSEEN = 1e-3


def reported_covariance(fit: Fit, cones: Cones, open_tip: Sequence[bool]) -> np.ndarray:
    """The covariance of ``fit``'s parameters, widened where its axial prior pulled it.

    The force blocks of contacts on known surfaces then come from their exact cones
    (:func:`on_known_surfaces`).

    Args:
        fit: A fit with its linearization's sensitivities and residuals (otherwise the
            inverse normal matrix is returned as it is).
        cones: The observer's friction cones (the body's coefficient bounds the widths).
        open_tip: Per contact, whether the truth's axial part is unbounded on the push-back
            side: a contact at the tip's cap whose prior is the body's hypothesis
            (``tip_cap="auto"`` with the cap closed).

    Returns:
        The (p, p) covariance [SI units of the parameters, squared].
    """
    covariance = fit.covariance_matrix()
    widths = prior_widths(fit, cones, open_tip)
    if widths is not None and np.any(widths[1] > 1.0):
        rows, variance = widths
        gain = covariance @ rows.T
        covariance = covariance + (gain * (variance - 1.0)) @ gain.T
    return on_known_surfaces(covariance, fit, cones)


def on_known_surfaces(covariance: np.ndarray, fit: Fit, cones: Cones) -> np.ndarray:
    """The covariance with the force blocks of contacts on known surfaces from their cones.

    Each such block becomes the second moment of the data's Gaussian within the surface's
    exact cone about the estimate (:mod:`observer.cone_posterior`); the other entries stay.
    A block whose moment cannot be computed (a singular normal matrix, too few samples in
    the cone) stays as it is.

    Args:
        covariance: The covariance of the parameters (p, p) [SI units, squared].
        fit: The fit (its normal matrix and gradient give the data's view of the forces).
        cones: The observer's cones.

    Returns:
        The (p, p) covariance, ``covariance`` itself where no contact is on a known surface.
    """
    positions = fit.contact_positions()
    S, e0 = fit.sensitivity, fit.augmented_residual
    if positions is None or S is None or e0 is None or not cones.surfaces:
        return covariance
    on = []  # (contact, its surface)
    for c, point in enumerate(positions):
        surface = cones.surface_of(point)
        if surface is not None:
            on.append((c, surface))
    if not on:
        return covariance
    # The unconstrained optimum of the fit's quadratic model, one Newton step away.
    step = fit.covariance_matrix() @ (S.T @ e0)
    if not np.all(np.isfinite(step)):
        return covariance
    covariance = covariance.copy()
    for c, surface in on:
        block = fit.layout.force(c)
        estimate = fit.forces[c]
        data_mean = estimate - step[block]
        normal = cones.surfaces[surface].normal
        mu = cones.surface_friction(surface)
        if mu > 0.0:
            moment = cone_moment(estimate, data_mean, covariance[block, block], normal, mu)
        else:
            moment = ray_moment(estimate, data_mean, covariance[block, block], normal)
        if moment is not None:
            covariance[block, block] = moment
    return covariance


class DataView(NamedTuple):
    """What the data alone say about the axial prior's rows, in the rows' units [-]."""

    rows: np.ndarray  #: the prior rows (k, p) [1/N per force column]
    residual: np.ndarray  #: their residuals u at the estimate (k,)
    data_residual: np.ndarray  #: the data-alone estimate u_d of the same (k,)
    data_variance: np.ndarray  #: its variance from the data, the diagonal of V_d (k,)


def data_view(fit: Fit) -> DataView | None:
    r"""The data-alone view of ``fit``'s axial prior rows (see the module's docstring).

    From the data's normal matrix :math:`N_d = N - R^T R` (the fit's without the prior rows):
    :math:`u_d = u - R N_d^{-1} g_d`, :math:`V_d = R N_d^{-1} R^T`, with :math:`g_d` the
    data's gradient at the estimate, which holds the pull of the prior and of any active
    cone (a cone at its edge stops the estimate short of where the data want it). Rows the
    data do not see at all (a singular :math:`N_d`) get :math:`V_d = 1 /` ``_UNSEEN`` and
    :math:`u_d = u`. ``None`` where the fit has no prior rows or no linearization.
    """
    S, e0, data = fit.sensitivity, fit.augmented_residual, fit.residual
    if S is None or e0 is None or data is None:
        return None
    first = len(data) + len(fit.tensions)  # the data and tension-prior rows come first
    rows, u = S[first:], e0[first:]
    if len(rows) == 0:
        return None
    gradient = S[:first].T @ e0[:first]  # of the data's half chi-square
    normal = fit.normal_matrix - rows.T @ rows
    try:
        solved = np.linalg.solve(normal, np.column_stack([rows.T, gradient]))
    except np.linalg.LinAlgError:
        solved = None
    if solved is None or not np.all(np.isfinite(solved)):
        return DataView(rows, u, u.copy(), np.full(len(rows), 1.0 / _UNSEEN))
    variance = np.einsum("kp,pk->k", rows, solved[:, :-1])
    if np.any(variance <= 0.0):  # N_d not positive definite: a direction not seen
        return DataView(rows, u, u.copy(), np.full(len(rows), 1.0 / _UNSEEN))
    return DataView(rows, u, u - rows @ solved[:, -1], variance)


def prior_widths(
    fit: Fit, cones: Cones, open_tip: Sequence[bool]
) -> tuple[np.ndarray, np.ndarray] | None:
    """The axial prior's rows (k, p) and their measured variances (k,) [-], if it has rows.

    See the module's docstring; ``open_tip`` as for :func:`reported_covariance`. ``None``
    where the fit has no prior rows or no linearization.
    """
    view = data_view(fit)
    if view is None or fit.tangents is None:
        return None
    rows = view.rows
    variance = np.maximum(1.0, view.data_residual**2 - view.data_variance)
    layout = fit.layout
    for k, row in enumerate(rows):
        c = _contact_of(row, layout.n_contacts, layout.force)
        if c is None:
            continue
        if open_tip[c]:
            # The body's hypothesis at the cap, not confirmed by the data (they would have
            # opened the cap): the tip may be pushed back by what they cannot see.
            learned = _learned_precision(row[layout.force(c)], fit, c, cones)
            variance[k] = max(variance[k], 1.0 / (1.0 / view.data_variance[k] + learned))
        else:
            bound = _cone_bound(row[layout.force(c)], fit, c, cones)
            variance[k] = min(variance[k], bound**2)
    return rows, np.maximum(variance, 1.0)


def _contact_of(row: np.ndarray, n_contacts: int, force) -> int | None:  # noqa: ANN001
    """The contact whose force block carries the prior ``row`` (a row touches one contact)."""
    for c in range(n_contacts):
        if np.any(row[force(c)]):
            return c
    return None


def _learned_precision(block: np.ndarray, fit: Fit, c: int, cones: Cones) -> float:
    r"""The precision of a prior row that earlier frames' data gave it, in its own units [-].

    The temporal memory (:mod:`observer.axial_memory`) narrows the ratio's standard deviation
    from the cone's spread :math:`\mu / \sqrt 3` to :math:`sd`: of the row's precision 1, the
    part :math:`1 - 3 sd^2 / \mu^2` was learned from data, the rest is the body's hypothesis.
    """
    assert fit.tangents is not None  # prior_widths checked
    tangent = fit.tangents[c]
    force = fit.forces[c]
    lateral = float(np.linalg.norm(force - (force @ tangent) * tangent))
    sd = 1.0 / (float(block @ tangent) * max(lateral, AXIAL_PRIOR_FLOOR))
    spread = cones.friction_coefficient / np.sqrt(3.0)
    return max(0.0, 1.0 - (sd / spread) ** 2)


def _cone_bound(block: np.ndarray, fit: Fit, c: int, cones: Cones) -> float:
    r"""The largest |residual| of the prior row ``block`` that contact ``c``'s cone allows [-].

    The row is :math:`(t - m \hat n) / \sigma` (:meth:`observer.axial_prior.AxialPrior.rows`);
    on the body's cone :math:`|f \cdot t| \le \mu |f_\perp|`, so the residual
    :math:`(f \cdot t - m |f_\perp|) / \sigma` is at most :math:`(\mu + |m|) |f_\perp| /
    \sigma`.
    """
    assert fit.tangents is not None  # prior_widths checked
    tangent = fit.tangents[c]
    force = fit.forces[c]
    lateral = force - (force @ tangent) * tangent
    size = float(np.linalg.norm(lateral))
    inverse_sigma = float(block @ tangent)  # 1 / sigma [1/N]
    across = abs(float(block @ lateral)) / size if size > 0.0 else 0.0  # |m| / sigma
    return (cones.friction_coefficient * inverse_sigma + across) * size
