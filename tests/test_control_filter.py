"""Contact filter of the steering loop: tracks, covariance weighting, hold, decay, matching."""

from __future__ import annotations

import numpy as np
import pytest

from observer import Contact, ContactEstimate, EstimateStatus, InputError
from observer.control import ContactSmoothing, ContactTracker

DT = 0.01  # [s]


def _contact(s, force, std=1e-3):
    return Contact(s, np.array([0.0, 0.0, s]), np.asarray(force, float), std**2 * np.eye(3), 1e-4)


def _estimate(contacts, status=EstimateStatus.OK):
    return ContactEstimate(status, contacts, np.zeros(1), np.zeros(4), 0.0, 10, 1, 0.0)


def test_a_steady_contact_is_reached_and_the_noise_is_reduced():
    """A 0.1 N contact with 20 mN frame-to-frame scatter: the track's scatter is much smaller."""
    rng = np.random.default_rng(3)
    tracker = ContactTracker(ContactSmoothing(time_constant=0.05, force_std=0.02), DT)
    true = np.array([0.1, 0.0, 0.0])  # [N]
    tracked = []
    for _ in range(300):
        measured = true + rng.normal(0.0, 0.02, 3)
        contacts = tracker.update(_estimate([_contact(0.02 + rng.normal(0, 5e-4), measured)]))
        assert len(contacts) == 1
        tracked.append(contacts[0].force)
    tracked = np.array(tracked[100:])  # after 20 time constants
    # Unbiased within 3 standard errors of the mean (200 correlated samples: ~20 independent)
    assert np.allclose(tracked.mean(axis=0), true, atol=3 * 0.02 * np.sqrt(0.1 / 2) / 2)
    # A gain of about dt / tau = 0.2: the scatter falls by about sqrt(0.2 / 1.8) = 1/3.
    assert np.all(tracked.std(axis=0) < 0.5 * 0.02), tracked.std(axis=0)
    assert abs(contacts[0].arc_length - 0.02) < 5e-4


def test_a_step_of_the_force_is_followed_within_a_few_time_constants():
    tracker = ContactTracker(ContactSmoothing(time_constant=0.05, force_std=0.02), DT)
    for _ in range(50):
        tracker.update(_estimate([_contact(0.02, [0.05, 0.0, 0.0])]))
    for k in range(40):
        force = tracker.update(_estimate([_contact(0.02, [0.15, 0.0, 0.0])]))[0].force[0]
        if k == 0:
            assert force < 0.08  # low-passed: not the new value at once
    assert force == pytest.approx(0.15, abs=0.005)  # 8 time constants later


def test_a_vague_estimate_barely_moves_the_track():
    """Covariance weighting: a step stated with 1 N of std moves the track 1 % of a plain one."""
    settings = ContactSmoothing(force_std=0.02)
    vague, plain = ContactTracker(settings, DT), ContactTracker(settings, DT)
    for tracker in (vague, plain):
        for _ in range(50):
            tracker.update(_estimate([_contact(0.02, [0.05, 0.0, 0.0])]))
    a = vague.update(_estimate([_contact(0.02, [0.5, 0.0, 0.0], std=1.0)]))[0].force[0]
    b = plain.update(_estimate([_contact(0.02, [0.5, 0.0, 0.0])]))[0].force[0]
    assert a - 0.05 < 0.01 * (b - 0.05), (a, b)


def test_rejected_frames_hold_the_contacts_and_they_decay():
    settings = ContactSmoothing(hold_time=0.2)
    tracker = ContactTracker(settings, DT)
    for _ in range(50):
        tracker.update(_estimate([_contact(0.02, [0.1, 0.0, 0.0])]))
    before = tracker.update(_estimate([_contact(0.02, [0.1, 0.0, 0.0])]))[0].force
    held = tracker.update(None)
    assert len(held) == 1
    assert np.allclose(held[0].force, before * np.exp(-DT / 0.2))
    for _ in range(200):  # 2 s without a used frame: 10 hold times
        held = tracker.update(None)
    assert held == [], "the held contact decays away"


def test_a_contact_missing_from_a_used_frame_is_measured_as_zero():
    tracker = ContactTracker(ContactSmoothing(), DT)
    for _ in range(50):
        tracker.update(_estimate([_contact(0.02, [0.1, 0.0, 0.0])]))
    for _ in range(100):
        contacts = tracker.update(_estimate([]))
    assert contacts == [] or np.linalg.norm(contacts[0].force) < 0.01


def test_contacts_are_matched_by_arc_length_and_close_ones_merged():
    tracker = ContactTracker(ContactSmoothing(gate=4e-3, time_constant=0.01), DT)
    # Two far apart: two tracks; each keeps its own force.
    for _ in range(30):
        contacts = tracker.update(
            _estimate([_contact(0.02, [0.1, 0, 0]), _contact(0.045, [0, -0.05, 0])])
        )
    assert [round(c.arc_length, 3) for c in contacts] == [0.02, 0.045]
    assert np.allclose(contacts[0].force, [0.1, 0, 0], atol=2e-3)
    assert np.allclose(contacts[1].force, [0, -0.05, 0], atol=2e-3)
    # Two 1 mm apart in one frame are one load: their forces summed (a pair that cancels).
    merged = ContactTracker(ContactSmoothing(gate=4e-3, time_constant=0.01, report_force=0.0), DT)
    for _ in range(30):
        contacts = merged.update(
            _estimate([_contact(0.030, [0.2, 0, 0]), _contact(0.031, [-0.19, 0, 0])])
        )
    assert len(contacts) == 1 and np.allclose(contacts[0].force, [0.01, 0, 0], atol=2e-3)


def test_a_ghost_of_one_frame_barely_enters():
    settings = ContactSmoothing(time_constant=0.05, force_std=0.02, report_force=0.0)
    contacts = ContactTracker(settings, DT).update(_estimate([_contact(0.002, [0.05, 0, 0])]))
    assert np.linalg.norm(contacts[0].force) < 0.3 * 0.05


def test_contacts_below_the_report_force_are_tracked_but_not_reported():
    tracker = ContactTracker(ContactSmoothing(report_force=0.02), DT)
    for _ in range(50):
        contacts = tracker.update(
            _estimate([_contact(0.02, [0.1, 0.0, 0.0]), _contact(0.04, [0.0, 0.008, 0.0])])
        )
    assert len(contacts) == 1 and contacts[0].arc_length == pytest.approx(0.02)
    for _ in range(50):  # the small one grows: its track was kept, it is reported at once
        contacts = tracker.update(
            _estimate([_contact(0.02, [0.1, 0.0, 0.0]), _contact(0.04, [0.0, 0.03, 0.0])])
        )
    assert [round(c.arc_length, 3) for c in contacts] == [0.02, 0.04]


def test_non_finite_estimates_are_ignored():
    tracker = ContactTracker(ContactSmoothing(), DT)
    bad = _contact(0.02, [0.1, 0.0, 0.0])
    bad.force_covariance = np.full((3, 3), np.nan)
    assert tracker.update(_estimate([bad])) == []


@pytest.mark.parametrize(
    "options",
    [
        {"time_constant": 0.0},
        {"force_std": -1.0},
        {"gate": float("nan")},
        {"hold_time": 0.0},
        {"report_force": -0.1},
        {"scatter_time": 0.0},
    ],
)
def test_bad_settings_are_refused(options):
    with pytest.raises(InputError, match=next(iter(options))):
        ContactSmoothing(**options)


def test_the_mpc_refuses_a_wrong_smoothing_and_uses_the_filtered_contacts():
    from models import presets
    from observer import ShapeMeasurement, SteeringMPC, TipTarget

    catheter = presets.back2016()
    with pytest.raises(InputError, match="contact_smoothing"):
        SteeringMPC(catheter, n_links=10, contact_smoothing={"time_constant": 0.1})
    mpc = SteeringMPC(
        catheter, n_links=20, horizon=5, qp_solver="daqp", contact_smoothing=ContactSmoothing()
    )
    shape = ShapeMeasurement(
        arc_lengths=[0.02, catheter.length],
        positions=[[0.0, 0.0, 0.02], [0.0, 0.0, catheter.length]],
        position_std=1e-4,
    )
    target = TipTarget(position=[1e-3, 0.0, catheter.length - 5e-4])
    frame = _estimate([_contact(0.03, [0.05, 0.0, 0.0]), _contact(0.05, [-0.05, 0.0, 0.0])])
    mpc.step(np.zeros(4), shape, target=target, estimate=frame)
    first = mpc.last_linearization.body
    assert first is None or first.forces[0, 0] < 0.3 * 0.05, "a new contact starts at zero"
    for _ in range(10):
        mpc.step(np.zeros(4), shape, target=target, estimate=frame)
    first = mpc.last_linearization.body
    assert first is not None and 0.03 < first.forces[0, 0] < 0.05  # low-passed from zero
    rejected = _estimate([], status=EstimateStatus.NOT_CONVERGED)
    mpc.step(np.zeros(4), shape, target=target, estimate=rejected)
    held = mpc.last_linearization.body
    assert held is not None, "held through a rejected frame"
    assert held.forces[0, 0] < first.forces[0, 0]  # decaying
    mpc.reset()
    mpc.step(np.zeros(4), shape, target=target, estimate=rejected)
    assert mpc.last_linearization.body is None


def test_an_estimate_without_a_finite_misfit_is_held_like_a_rejected_frame():
    tracker = ContactTracker(ContactSmoothing(hold_time=0.2, report_force=0.0), DT)
    for _ in range(50):
        before = tracker.update(_estimate([_contact(0.02, [0.1, 0.0, 0.0])]))[0].force
    broken = _estimate([_contact(0.02, [5.0, 0.0, 0.0])])
    broken.residual = np.inf
    held = tracker.update(broken)
    assert np.allclose(held[0].force, before * np.exp(-DT / 0.2))


def test_the_scatter_of_the_estimates_about_the_track_is_measured():
    """Steady estimates scatter by their noise; a force that swings by +-50 mN by that."""
    settings = ContactSmoothing(force_std=0.02, scatter_time=0.25)
    rng = np.random.default_rng(5)
    steady, swinging = ContactTracker(settings, DT), ContactTracker(settings, DT)
    first = steady.update(_estimate([_contact(0.02, [0.3, 0.0, 0.0])]))[0]
    assert first.force_scatter == pytest.approx(0.02)  # force_std until a second frame
    for k in range(300):
        noisy = [0.3 + rng.normal(0.0, 0.01), 0.0, 0.0]  # 10 mN of noise on the magnitude
        calm = steady.update(_estimate([_contact(0.02, noisy)]))[0]
        swing = [0.3 + (0.05 if k % 2 else -0.05), 0.0, 0.0]
        moving = swinging.update(_estimate([_contact(0.02, swing)]))[0]
    # The innovation of a low-passed track: the noise, and a little of the track's own error.
    assert 0.008 < calm.force_scatter < 0.014, calm.force_scatter
    assert 0.045 < moving.force_scatter < 0.06, moving.force_scatter
    assert calm.force[0] == pytest.approx(0.3, abs=0.01)
    assert moving.force[0] == pytest.approx(0.3, abs=0.02)  # the mean: the scatter is not in it
