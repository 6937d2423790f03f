"""The reported covariance widens where a prior pulled the estimate (observer.covariance)."""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

from observer.cones import Cones
from observer.covariance import reported_covariance
from observer.fit import Fit

#: The tangent of the linear problem's contact (the prior's direction) [-].
TANGENT = np.array([0.0, 0.0, 1.0])


MU = 0.5  # the friction coefficient of the cones [-]


def _linear_fit(
    rng: np.random.Generator, true_axial: float, axial_scale: float
) -> tuple[Fit, np.ndarray]:
    """A fit of a linear Gaussian problem with one contact and one tendon, and its truth.

    Data: 12 observations of the force (3,) and the tension through a fixed random matrix,
    unit noise, the axial direction seen ``axial_scale`` times as well as the lateral ones;
    the tension prior; the body's axial prior about mean 0, spread over the cone
    (sigma = mu |f_perp| / sqrt(3)). The estimate is the exact
    minimizer (what a converged Gauss-Newton fit of a linear model returns), with the
    prior's width at its own lateral force.
    """
    p = 5  # force (3), location (known: a placeholder), tension
    design = np.random.default_rng(0).normal(size=(12, p))
    design[:, 2] *= axial_scale
    design[:, 3] = 0.0  # the location is known: no sensitivity
    truth = np.array([3.0, -2.0, true_axial, 0.0, 0.5])
    data = design @ truth + rng.normal(size=12)
    tension_measured = truth[4] + 0.1 * rng.normal()
    tension_row = np.zeros(p)
    tension_row[4] = 1.0 / 0.1
    x = truth
    for _ in range(20):  # the prior's width at the estimate's lateral force, as a fit has it
        sigma = MU * np.hypot(x[0], x[1]) / np.sqrt(3.0)
        prior_row = np.zeros(p)
        prior_row[:3] = TANGENT / sigma
        S = np.vstack([design, tension_row, prior_row])
        target = np.concatenate([data, [tension_measured / 0.1], [0.0]])
        N = S.T @ S
        N[3, 3] = 1.0  # the placeholder of a known location
        x = np.linalg.solve(N, S.T @ target)
    e0 = S @ x - target  # residuals at the estimate
    fit = Fit(
        q=np.zeros(1),
        tensions=x[4:],
        arc_lengths=[0.05],
        forces=[x[:3]],
        chi_square=float(e0[:13] @ e0[:13]),
        normal_matrix=N,
        converged=True,
        iterations=1,
        sensitivity=S,
        augmented_residual=e0,
        residual=e0[:12],
        tangents=TANGENT[None, :],
    )
    return fit, truth


def _mean_nees(draw_axial, open_tip: bool, axial_scale: float = 0.3) -> tuple[float, float, int]:  # noqa: ANN001
    """Mean NEES per degree of freedom of the force over 400 draws: reported, plain, dof.

    ``draw_axial(rng, lateral)``: the true axial force [N] of a draw; "plain" is the inverse
    normal matrix.
    """
    rng = np.random.default_rng(1)
    cones = Cones(MU, (), length=0.05)
    widened, plain, dof = 0.0, 0.0, 0
    for _ in range(400):
        fit, truth = _linear_fit(rng, draw_axial(rng, np.hypot(3.0, 2.0)), axial_scale)
        error = fit.forces[0] - truth[:3]
        covariance = reported_covariance(fit, cones, open_tip=[open_tip])
        widened += float(error @ np.linalg.solve(covariance[:3, :3], error))
        plain += float(error @ np.linalg.solve(fit.covariance_matrix()[:3, :3], error))
        dof += 3
    return widened / dof, plain / dof, dof


def _range(dof: int) -> tuple[float, float]:
    """The 99.9 % two-sided range of a chi-square mean per degree of freedom."""
    return chi2.ppf(0.0005, dof) / dof, chi2.ppf(0.9995, dof) / dof


def test_a_right_prior_is_not_widened_beyond_its_chi_square_range():
    # The truth's axial part uniform over the body's cone, as the prior says: the widening
    # (a moment estimate of a spread that is the prior's) keeps the NEES in its range.
    widened, plain, dof = _mean_nees(lambda rng, lateral: rng.uniform(-MU, MU) * lateral, False)
    low, high = _range(dof)
    assert low <= plain <= high, f"inverse normal matrix NEES {plain:.2f}"
    assert low <= widened <= plain, f"widened NEES {widened:.2f} (plain {plain:.2f})"


def test_a_tip_pushed_back_beyond_the_body_cone_is_widened_by_what_the_data_measure():
    # The body's hypothesis at an open tip, the truth pushed back up to 3 times the lateral
    # force (a head-on press): the inverse normal matrix claims far too little; the widened
    # one is within 0.5-2 (the moment estimate of one draw is noisy: not exactly 1).
    widened, plain, _ = _mean_nees(lambda rng, lateral: -rng.uniform(0, 3) * lateral, True)
    assert plain > 3.0, f"inverse normal matrix NEES {plain:.2f}: the prior is not wrong enough"
    assert 0.5 <= widened <= 2.0, f"widened NEES {widened:.2f} (plain {plain:.2f})"


def test_an_open_tip_the_data_barely_see_gets_at_least_their_own_variance():
    # The axial part seen 50 times worse than the lateral: no single frame can measure the
    # prior's bias, so an open tip reports at least the data's own variance along it.
    rng = np.random.default_rng(4)
    fit, _ = _linear_fit(rng, -6.0, axial_scale=0.02)
    cones = Cones(MU, (), length=0.05)
    S = fit.sensitivity
    assert S is not None
    data_only = np.linalg.inv(S[:13].T @ S[:13] + np.diag([0, 0, 0, 1.0, 0]))
    widened = reported_covariance(fit, cones, open_tip=[True])
    assert widened[2, 2] >= 0.9 * data_only[2, 2] > 100 * fit.covariance_matrix()[2, 2]
    assert np.all(np.linalg.eigvalsh(widened - fit.covariance_matrix()) >= -1e-12)


def test_the_body_cone_bounds_the_widening():
    # A body contact (not an open tip): the truth's axial part is within mu |f_perp|, so the
    # measured width is cut at the cone's edge: (mu |f_perp| / sigma)^2 = 3 in prior units.
    rng = np.random.default_rng(3)
    fit, _ = _linear_fit(rng, 30.0, axial_scale=0.3)
    cones = Cones(MU, (), length=0.05)
    free = reported_covariance(fit, cones, open_tip=[True])
    bounded = reported_covariance(fit, cones, open_tip=[False])
    plain = fit.covariance_matrix()
    assert fit.sensitivity is not None
    row = fit.sensitivity[-1]
    lateral = np.linalg.norm(fit.forces[0][:2])
    bound = MU * lateral * row[2]  # mu |f_perp| / sigma [-]
    gain = plain @ row
    expected = plain + np.outer(gain, gain) * (bound**2 - 1.0)
    assert free[2, 2] > bounded[2, 2] > plain[2, 2]
    np.testing.assert_allclose(bounded, expected, rtol=1e-9, atol=1e-12)
