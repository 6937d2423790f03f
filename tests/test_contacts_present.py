"""Known contact places that are known to be in contact (``contacts_present``)."""

from __future__ import annotations

import numpy as np
import pytest

from models import presets
from observer import ContactObserver, InputError
from tests import scenarios

CATHETER = presets.khan()
PLACES = [0.15, 0.26]  # [m]


def _frame(weak: float, seed: int = 0) -> scenarios.Frame:
    contacts = [(0.15, np.array([0.0, -0.08, 0.0])), (0.26, np.array([weak, 0.0, 0.0]))]
    rng = np.random.default_rng(seed)
    return scenarios.simulate(CATHETER, [], contacts, rng, positions=False, curvatures=True)


def test_every_known_place_is_kept_even_with_a_force_the_data_barely_see():
    frame = _frame(weak=0.004)  # 4 mN: below what the Wald test keeps at these noises
    present = ContactObserver(
        CATHETER, max_contacts=2, contact_locations=PLACES, contacts_present=True
    ).estimate(frame.tensions, frame.shape)
    assert present.status == "ok"
    assert sorted(c.arc_length for c in present.contacts) == pytest.approx(PLACES)
    strong = min(present.contacts, key=lambda c: abs(c.arc_length - 0.15))
    assert np.linalg.norm(strong.force - frame.contacts[0][1]) < 0.015  # [N]
    weak = min(present.contacts, key=lambda c: abs(c.arc_length - 0.26))
    # Its force is what the data say (near zero here), with the covariance of a kept contact.
    assert np.linalg.norm(weak.force) < 0.03
    assert np.all(np.isfinite(weak.force_covariance))


def test_default_lets_the_data_decide_and_present_matches_it_when_both_are_seen():
    frame = _frame(weak=0.05)
    options = dict(max_contacts=2, contact_locations=PLACES)
    default = ContactObserver(CATHETER, **options).estimate(frame.tensions, frame.shape)
    present = ContactObserver(CATHETER, contacts_present=True, **options).estimate(
        frame.tensions, frame.shape
    )
    assert len(default.contacts) == len(present.contacts) == 2
    for a, b in zip(
        sorted(default.contacts, key=lambda c: c.arc_length),
        sorted(present.contacts, key=lambda c: c.arc_length),
        strict=True,
    ):
        assert np.allclose(a.force, b.force, atol=1e-6)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (dict(contacts_present=True), "only with known contact_locations"),
        (dict(contacts_present=True, contact_locations=PLACES, max_contacts=1), "max_contacts"),
        (dict(contacts_present="yes", contact_locations=PLACES), "contacts_present"),
    ],
)
def test_bad_settings_are_refused(options, message):
    with pytest.raises(InputError, match=message):
        ContactObserver(CATHETER, **options)
