"""The covariance the observer reports is honest: errors on independent data match it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from models import presets
from observer import ContactObserver, EstimateStatus
from tests import cap_scenarios, scenarios


def _mean_nees(observer: ContactObserver, frames: list) -> tuple[float, int]:
    """Mean normalized squared force error per degree of freedom, and the degrees."""
    total, dof = 0.0, 0
    for frame in frames:
        tension_std = np.maximum(0.01 * frame.tensions, 1e-4)  # [N] the data's noise
        estimate = observer.estimate(frame.tensions, frame.shape, tension_std)
        assert estimate.status is EstimateStatus.OK, estimate.message
        for contact, (_, force) in zip(estimate.contacts, frame.contacts, strict=True):
            error = contact.force - force
            total += float(error @ np.linalg.solve(contact.force_covariance, error))
            dof += 3
    return total / dof, dof


def _bounds(dof: int) -> tuple[float, float]:
    """The 99.9 % two-sided range of a chi-square mean per degree of freedom."""
    return chi2.ppf(0.0005, dof) / dof, chi2.ppf(0.9995, dof) / dof


@pytest.mark.slow
def test_nees_of_tips_pushed_into_random_walls():
    # Cosserat-rod data, 32 FBG gratings and 32 positions, the tip pushed head-on to grazing.
    frames, _, _ = cap_scenarios.back_cap_frames(8, np.random.default_rng(21), curvatures=True)
    catheter = scenarios.frictionless(presets.back2016())
    observer = ContactObserver(
        catheter,
        max_contacts=1,
        contact_locations=[catheter.length],
        friction_coefficient=cap_scenarios.WALL_FRICTION,
    )
    nees, dof = _mean_nees(observer, frames)
    low, high = _bounds(dof)
    assert low <= nees <= high, f"mean NEES {nees:.2f} outside [{low:.2f}, {high:.2f}]"


@pytest.mark.slow
def test_nees_of_a_sideways_tip_contact_from_fbg():
    frames = scenarios.yaftian_tip_frames(
        8, np.random.default_rng(22), positions=False, curvatures=True
    )
    catheter = presets.yaftian()
    observer = ContactObserver(catheter, max_contacts=1, contact_locations=[catheter.length])
    nees, dof = _mean_nees(observer, frames)
    low, high = _bounds(dof)
    assert low <= nees <= high, f"mean NEES {nees:.2f} outside [{low:.2f}, {high:.2f}]"


@pytest.mark.slow
def test_nees_of_tips_pushed_into_random_walls_from_positions_on_the_body_hypothesis():
    # Positions only, tip_cap="auto": the data rarely see a head-on push well enough to open
    # the cap, and the body's prior pulls the axial part toward the side-touching case. The
    # inverse normal matrix claimed 1-2 mN axial sd for 7-10 mN errors there (mean NEES
    # 5.4); the report widens it by what the data leave open (observer.covariance).
    frames, _, _ = cap_scenarios.back_cap_frames(12, np.random.default_rng(23))
    catheter = scenarios.frictionless(presets.back2016())
    observer = ContactObserver(
        catheter,
        max_contacts=1,
        contact_locations=[catheter.length],
        friction_coefficient=cap_scenarios.WALL_FRICTION,
    )
    nees, dof = _mean_nees(observer, frames)
    low, high = _bounds(dof)
    assert low <= nees <= high, f"mean NEES {nees:.2f} outside [{low:.2f}, {high:.2f}]"
