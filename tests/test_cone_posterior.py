"""The covariance of a force on a known surface's cone (observer.cone_posterior)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from models import presets
from observer import ContactObserver, EstimateStatus, Surface
from observer.cone_posterior import cone_moment, ray_moment
from tests import cap_scenarios

NORMAL = np.array([0.0, 0.0, 1.0])
MU = 0.2  # [-]


def _rejection_moment(
    estimate: np.ndarray, mean: np.ndarray, covariance: np.ndarray, n: int
) -> np.ndarray:
    """The same moment by plain rejection from the Gaussian itself (an independent sampler)."""
    samples = np.random.default_rng(5).multivariate_normal(mean, covariance, size=n)
    along = samples @ NORMAL
    across = np.linalg.norm(samples - np.outer(along, NORMAL), axis=1)
    kept = samples[(along >= 0.0) & (across <= MU * along)] - estimate
    return kept.T @ kept / len(kept)


def test_a_force_the_data_keep_inside_the_cone_has_the_data_covariance():
    # 1 mN sd about 0.15 N normal and 10 mN sideways: the cone (30 mN wide there) cuts
    # nothing; the moment about the mean is the covariance, within the sampling's ~5 %.
    covariance = np.diag([1e-6, 2e-6, 1.5e-6])
    mean = np.array([0.01, 0.0, 0.15])
    moment = cone_moment(mean, mean, covariance, NORMAL, MU)
    assert moment is not None
    np.testing.assert_allclose(np.diag(moment), np.diag(covariance), rtol=0.15)


@pytest.mark.parametrize("tilt", [0.0, 60.0])
def test_the_moment_matches_rejection_sampling_where_the_cone_cuts(tilt):
    # One direction barely seen (sd 0.3 N), ``tilt`` [deg] from the normal; 1 mN across it.
    # Along the normal the cone bounds the force from below only; tilted, the line through
    # the estimate crosses the cone in a chord of about 0.1 N, which bounds it both ways.
    # The estimate at the cone's edge. Reference: 400k rejection draws.
    weak = np.array([np.sin(np.deg2rad(tilt)), 0.0, np.cos(np.deg2rad(tilt))])
    covariance = 1e-6 * np.eye(3) + 0.09 * np.outer(weak, weak)
    estimate = np.array([0.04, 0.0, 0.2])
    mean = estimate - 0.1 * weak
    moment = cone_moment(estimate, mean, covariance, NORMAL, MU)
    reference = _rejection_moment(estimate, mean, covariance, 400_000)
    assert moment is not None
    # 20 %: the importance sampler's 2000 draws; the diagonal carries the claim.
    np.testing.assert_allclose(np.diag(moment), np.diag(reference), rtol=0.2)
    if tilt > 0.0:  # the chord, not the data, bounds the weak direction
        assert weak @ moment @ weak < 0.1**2  # (about 0.05 N rms)


def test_the_frictionless_ray_is_the_gaussian_conditioned_on_the_normal():
    rng = np.random.default_rng(3)
    root = rng.normal(size=(3, 3))
    covariance = root @ root.T + 0.1 * np.eye(3)
    mean = rng.normal(size=3)
    moment = ray_moment(2.0 * NORMAL, mean, covariance, NORMAL)
    assert moment is not None
    # Reference: the Gaussian conditioned on the two directions across the normal.
    across = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    gain = covariance @ across.T @ np.linalg.inv(across @ covariance @ across.T)
    conditioned_mean = mean - gain @ (across @ mean)
    conditioned = covariance - gain @ across @ covariance
    expected = conditioned[2, 2] + (conditioned_mean[2] - 2.0) ** 2
    np.testing.assert_allclose(moment[2, 2], expected, rtol=1e-12)
    np.testing.assert_allclose(moment[:2], 0.0, atol=1e-15)


def test_a_singular_or_non_finite_covariance_gives_no_moment():
    singular = np.diag([1e-6, 1e-6, 0.0])
    assert cone_moment(0.1 * NORMAL, 0.1 * NORMAL, singular, NORMAL, MU) is None
    infinite = np.full((3, 3), np.inf)
    assert cone_moment(0.1 * NORMAL, 0.1 * NORMAL, infinite, NORMAL, MU) is None
    assert ray_moment(0.1 * NORMAL, 0.1 * NORMAL, np.zeros((3, 3)), NORMAL) is None


@pytest.mark.slow
@pytest.mark.parametrize("friction", [0.0, 0.2])
def test_nees_of_a_tip_sliding_on_a_known_oblique_wall_from_positions(friction):
    # Cosserat-rod data; the wall at 60 deg, given as a Surface. The inverse normal matrix
    # claimed 0.4-12 N along the tangent, which the positions do not see, where the cone
    # bounds the force to its chord (NEES 0.2-0.45).
    frames, normals = cap_scenarios.wall_press_frames(
        10, np.random.default_rng(31), friction, np.deg2rad(60.0)
    )
    catheter = presets.yaftian()
    total, dof = 0.0, 0
    for frame, normal in zip(frames, normals, strict=True):
        wall = Surface(np.zeros(3), normal, friction_coefficient=friction, capture_distance=1.0)
        observer = ContactObserver(
            catheter, max_contacts=1, contact_locations=[catheter.length], surfaces=[wall]
        )
        tension_std = np.maximum(0.01 * frame.tensions, 1e-4)  # [N] the data's noise
        estimate = observer.estimate(frame.tensions, frame.shape, tension_std)
        assert estimate.status is EstimateStatus.OK, estimate.message
        error = estimate.contacts[0].force - frame.contacts[0][1]
        values, vectors = np.linalg.eigh(estimate.contacts[0].force_covariance)
        kept = values > 1e-12  # [N^2] rank one on the frictionless wall
        along = vectors.T @ error
        assert np.linalg.norm(along[~kept]) < 1e-6  # [N] nothing off the claimed range
        total += float(np.sum(along[kept] ** 2 / values[kept]))
        dof += int(np.sum(kept))
    nees = total / dof
    low, high = chi2.ppf(0.0005, dof) / dof, chi2.ppf(0.9995, dof) / dof
    assert low <= nees <= high, f"mean NEES {nees:.2f} outside [{low:.2f}, {high:.2f}]"
