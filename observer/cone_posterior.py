r"""The covariance of a force on a known surface: the data's Gaussian within the exact cone.

The fit's normal matrix :math:`N` and gradient :math:`g` give the data's own view of a
contact's force (the tension prior included, the cone left out): a Gaussian about the
unconstrained optimum :math:`f_d = f - [N^{-1} g]_f` with the force block of :math:`N^{-1}`
as its covariance :math:`C`. A known surface's cone (:class:`observer.Surface`: the force
pushes, :math:`f \cdot n \ge 0`, and :math:`|f - (f \cdot n) n| \le \mu f \cdot n`) is
physics, not a guess: the truth is inside it. With no other knowledge (a flat prior on the
cone) the force is distributed as that Gaussian truncated to the cone, and the error of the
estimate :math:`\hat f` (the fit's force, on the inscribed pyramid's faces where the data
push it out) has the second moment

.. math::

    \Sigma_f = E[(f - \hat f)(f - \hat f)^T \mid f \in \text{cone}],

the reported force covariance. Where the data see every direction and keep the force inside
the cone it is :math:`C`; where the force slides (the data push it against the cone) it
shrinks across the cone's edge and keeps what the data leave along it; where the data do not
see a direction (the axial part of a catheter pushed head-on, seen by positions) it is as
wide as the cone's chord along it, not as the data's variance: the truth may be anywhere on
that chord, the estimate sits at one of its ends. On a frictionless surface the cone is the
normal's ray and :math:`\Sigma_f` the Gaussian conditioned on it (rank one).

The moment is computed by importance sampling (Robert & Casella 2004, Monte Carlo
Statistical Methods, Sec. 3.3): samples about :math:`\hat f` from :math:`C` with its
variances capped at the scale of the force, weighted by the Gaussian over the proposal and
kept inside the cone. Fixed draws make the report reproducible.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SAMPLES", "cone_moment", "ray_moment"]

#: Importance samples per contact [-]: the moment's relative sampling error is about
#: sqrt(2 / effective samples), about 5 % at the benchmark's walls.
SAMPLES = 2000

#: The proposal's standard normal draws, fixed (read-only): the report is reproducible and
#: a frame does not pay for drawing them.
_UNIT = np.random.default_rng(0).standard_normal((SAMPLES, 3))
_UNIT.setflags(write=False)

#: Below this many effective samples the moment is not trusted [-] (``None`` is returned).
_MIN_EFFECTIVE = 50.0


def cone_moment(
    estimate: np.ndarray,
    data_mean: np.ndarray,
    data_covariance: np.ndarray,
    normal: np.ndarray,
    friction_coefficient: float,
) -> np.ndarray | None:
    r"""The second moment about ``estimate`` of the data's Gaussian within a surface's cone.

    Args:
        estimate: The reported force, base frame (3,) [N].
        data_mean: The data's unconstrained optimum of the force (3,) [N].
        data_covariance: Its covariance from the data (3, 3) [N^2].
        normal: The surface's unit normal, toward the catheter (3,) [-].
        friction_coefficient: The surface's coefficient [-], > 0.

    Returns:
        The (3, 3) moment [N^2], or ``None`` where the covariance is not finite and positive
        definite or too few samples land in the cone to trust it.
    """
    if not np.all(np.isfinite(data_covariance)) or not np.all(np.isfinite(data_mean)):
        return None
    values, vectors = np.linalg.eigh(0.5 * (data_covariance + data_covariance.T))
    if not values[0] > 0.0:
        return None
    # The proposal's spread: the data's, capped at a few times the force's scale, where the
    # cone (not the data) bounds the force.
    scale = 3.0 * float(np.linalg.norm(estimate)) + 3.0 * float(np.sqrt(values[0]))
    proposal = np.minimum(values, scale**2)
    unit = _UNIT
    samples = estimate + (unit * np.sqrt(proposal)) @ vectors.T
    along = samples @ normal
    across = np.linalg.norm(samples - np.outer(along, normal), axis=1)
    inside = (along >= 0.0) & (across <= friction_coefficient * along)
    if not np.any(inside):
        return None
    # log of (data density / proposal density), up to a constant
    off_data = ((samples[inside] - data_mean) @ vectors) ** 2 / values
    off_proposal = unit[inside] ** 2
    log_weight = -0.5 * (off_data.sum(axis=1) - off_proposal.sum(axis=1))
    weight = np.exp(log_weight - log_weight.max())
    effective = weight.sum() ** 2 / (weight**2).sum()
    if effective < _MIN_EFFECTIVE:
        return None
    error = samples[inside] - estimate
    moment = (error * weight[:, None]).T @ error / weight.sum()
    return 0.5 * (moment + moment.T)


def ray_moment(
    estimate: np.ndarray, data_mean: np.ndarray, data_covariance: np.ndarray, normal: np.ndarray
) -> np.ndarray | None:
    r"""The moment of a frictionless surface's force: the data's Gaussian on its normal ray.

    Conditioned on :math:`f = a n` the Gaussian of :math:`a` has the precision
    :math:`n^T C^{-1} n` and mean :math:`n^T C^{-1} f_d / n^T C^{-1} n`; its second moment
    about the estimate's :math:`\hat a = \hat f \cdot n` (the bound :math:`a \ge 0` is left
    out: a force that vanishes is no contact) is along :math:`n n^T`. Arguments as for
    :func:`cone_moment`; ``None`` where the covariance is not positive definite.
    """
    try:
        information = np.linalg.solve(data_covariance, np.column_stack([normal, data_mean]))
    except np.linalg.LinAlgError:
        return None
    precision = float(normal @ information[:, 0])
    if not precision > 0.0 or not np.isfinite(precision):
        return None
    mean = float(normal @ information[:, 1]) / precision
    offset = mean - float(estimate @ normal)
    return (1.0 / precision + offset**2) * np.outer(normal, normal)
