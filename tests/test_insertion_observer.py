"""The observer's insertion input: the catheter advanced out of an introducer at the base.

Data from :class:`models.ContactSimulator` (its own introducer model, contact forces found by
its contact QP, not given), read by :func:`models.sensors.read_state` with the gratings and
tracked points fixed in the material.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import ContactSimulator, Plane, presets, sensors
from observer import ContactObserver, EstimateStatus, InputError, ShapeMeasurement
from observer.introducer import Introducer

RANGE = (-0.005, 0.02)  # insertion range [m]: pulled back 5 mm to advanced 20 mm


@pytest.fixture(scope="module")
def catheter():
    return presets.yaftian()


def _wall(catheter, distance=3e-3):
    """A rigid plane parallel to the straight catheter, ``distance`` [m] from its surface."""
    radius = 0.5 * catheter.outer_diameter
    return Plane(point=[distance + radius, 0.0, 0.0], normal=[-1.0, 0.0, 0.0])


def _material_sensors(catheter, insertion):
    """32 tracked points and 32 gratings fixed in the material, at zero insertion [m].

    Only those out of the introducer at ``insertion`` [m] are read.
    """
    length = catheter.length
    points = np.linspace(length / 32, length, 32)
    gratings = np.linspace(length / 64, length * 63 / 64, 32)
    return points[points + insertion > 0.0], gratings[gratings + insertion > 0.0]


def _shape(state, catheter, rng, **noise):
    points, gratings = _material_sensors(catheter, state.insertion)
    readings = sensors.read_state(state, points, gratings, rng=rng, material=True, **noise)
    return readings.tensions, ShapeMeasurement(**readings.shape_measurement(tip=False))


@pytest.mark.parametrize("insertion", [RANGE[0], 0.0, 0.007, RANGE[1]])
def test_clamp_is_the_simulators(catheter, insertion):
    # The observer's introducer must clamp the same joints and stiffen the same joint as the
    # plant's: the same chain, the same rule.
    simulator = ContactSimulator(catheter, [], n_links=50, insertion_range=RANGE)
    observer = ContactObserver(catheter, n_links=50, insertion_range=RANGE)
    assert observer.chain.nv == simulator.chain.nv
    setup = simulator._setup([0.0, 0.0], insertion, 0.0, ())
    clamp = Introducer.at(observer.chain, insertion, RANGE[1])
    assert clamp.exit_arc_length == pytest.approx(setup.exit_arc_length, abs=1e-15)
    assert clamp.first_coordinate == setup.first_coordinate
    stiffness = observer.chain.joint_stiffness if clamp.joint_stiffness is None else None
    np.testing.assert_allclose(
        clamp.joint_stiffness if stiffness is None else stiffness, setup.stiffness, rtol=1e-12
    )


@pytest.mark.parametrize("insertion", [RANGE[0], 0.0, 0.01, RANGE[1]])
def test_noise_free_wall_contact_at_insertions_is_exact(catheter, insertion):
    # Noise-free data of the same discretization, no axial prior: the estimate must be the
    # simulator's contact force up to the solvers' tolerances (the simulator converges to
    # 1e-9 relative; Gauss-Newton stops at chi^2 decrements of 1e-4 of 1e-10-std data).
    simulator = ContactSimulator(catheter, [_wall(catheter)], n_links=50, insertion_range=RANGE)
    observer = ContactObserver(
        catheter, n_links=50, max_contacts=2, insertion_range=RANGE, axial_prior=False
    )
    state = simulator.solve([2.5, 0.0], insertion=insertion)
    assert len(state.contacts) == 1, f"insertion {insertion}: {len(state.contacts)} contacts"
    truth = state.contacts[0]
    points, gratings = _material_sensors(catheter, insertion)
    shape = state.equilibrium
    s = sensors.material_arc_lengths(points, insertion)
    g = sensors.material_arc_lengths(gratings, insertion)
    measurement = ShapeMeasurement(
        arc_lengths=s,
        positions=shape.positions(s),
        position_std=1e-6,
        curvature_arc_lengths=g,
        curvatures=shape.curvatures(g)[:, :2],
        curvature_std=1e-3,
    )
    estimate = observer.estimate(state.tensions, measurement, tension_std=1e-4, insertion=insertion)
    assert estimate.status is EstimateStatus.OK, f"{insertion}: {estimate.message}"
    assert estimate.insertion == insertion
    assert len(estimate.contacts) == 1
    contact = estimate.contacts[0]
    # 0.1 mN of a 10-60 mN force, 0.1 mm of place: the data carry 1 um and 1e-3 1/m noise-free.
    np.testing.assert_allclose(contact.force, truth.force, atol=1e-4, err_msg=f"{insertion}")
    assert contact.arc_length == pytest.approx(truth.arc_length, abs=1e-4)
    np.testing.assert_allclose(contact.position, truth.position, atol=1e-4)


def test_stream_with_changing_insertion_tracks_the_plant(catheter):
    # The catheter advances 1 mm per frame along a wall while its tension swings: it touches,
    # presses, releases and touches again. The plant has twice the observer's links (a finer
    # model) and realistic noise (0.1 mm, 0.05 1/m, 1 % tension).
    rng = np.random.default_rng(3)
    wall = _wall(catheter)
    simulator = ContactSimulator(catheter, [wall], n_links=100, insertion_range=(0.0, 0.02))
    for locations in (None, [catheter.length]):
        simulator.reset()
        observer = ContactObserver(
            catheter,
            n_links=50,
            max_contacts=2,
            insertion_range=(0.0, 0.02),
            contact_locations=locations,
        )
        for k, insertion in enumerate(np.linspace(0.0, 0.02, 21)):
            state = simulator.solve([1.5 + np.sin(k / 3), 0.0], insertion=insertion)
            tensions, shape = _shape(state, catheter, rng)
            estimate = observer.estimate(tensions, shape, insertion=insertion)
            truth = state.total_contact_force
            where = f"{locations}, frame {k}, insertion {insertion:.3f} m"
            if not state.contacts:
                assert estimate.status is EstimateStatus.NO_CONTACT, f"{where}: {estimate.status}"
            elif abs(truth[0]) > 0.01:  # detectable: 10 mN is ~20 sigma of these data
                assert estimate.status is EstimateStatus.OK, f"{where}: {estimate.message}"
                found = np.sum([c.force for c in estimate.contacts], axis=0)
                # The wall-normal force within 3 mN (its std is about 0.5 mN here; the
                # 2x finer plant adds a discretization error of about 1 mN).
                assert abs(found[0] - truth[0]) < 3e-3, f"{where}: {found} vs {truth}"
                place = estimate.contacts[0].arc_length
                assert abs(place - state.contacts[0].arc_length) < 2e-3, f"{where}: {place}"


def test_tip_place_is_material(catheter):
    # contact_locations count at zero insertion: [L] stays the tip at any insertion.
    simulator = ContactSimulator(catheter, [_wall(catheter)], n_links=50, insertion_range=RANGE)
    observer = ContactObserver(
        catheter,
        n_links=50,
        max_contacts=1,
        insertion_range=RANGE,
        contact_locations=[catheter.length],
    )
    rng = np.random.default_rng(4)
    for insertion in (0.01, 0.02):
        state = simulator.solve([2.5, 0.0], insertion=insertion)
        tensions, shape = _shape(state, catheter, rng)
        estimate = observer.estimate(tensions, shape, insertion=insertion)
        assert estimate.status is EstimateStatus.OK, estimate.message
        assert estimate.contacts[0].arc_length == pytest.approx(catheter.length + insertion)
        np.testing.assert_allclose(
            estimate.contacts[0].position, state.equilibrium.tip_position, atol=5e-4
        )


def test_default_observer_is_unchanged_by_the_insertion_argument(catheter):
    # insertion=0.0 on a fixed-length observer is today's estimate, bit for bit.
    simulator = ContactSimulator(catheter, [_wall(catheter)], n_links=50)
    state = simulator.solve([2.5, 0.0])
    tensions, shape = _shape(state, catheter, np.random.default_rng(5))
    first = ContactObserver(catheter, n_links=50).estimate(tensions, shape)
    second = ContactObserver(catheter, n_links=50).estimate(tensions, shape, insertion=0.0)
    assert first.status == second.status
    np.testing.assert_array_equal(first.contacts[0].force, second.contacts[0].force)


@pytest.mark.parametrize(
    ("insertion", "match"),
    [
        (0.03, "insertion_range"),
        (-0.006, "insertion_range"),
        (float("nan"), "insertion"),
        (np.inf, "insertion"),
        ("1 cm", "insertion"),
        (True, "insertion"),
    ],
)
def test_bad_insertion_is_refused(catheter, insertion, match):
    observer = ContactObserver(catheter, n_links=20, insertion_range=RANGE)
    shape = ShapeMeasurement(
        arc_lengths=np.linspace(0.005, 0.035, 8), positions=np.zeros((8, 3)), position_std=1e-4
    )
    with pytest.raises(InputError, match=match):
        observer.estimate([0.0, 0.0], shape, insertion=insertion)


def test_insertion_needs_a_range(catheter):
    observer = ContactObserver(catheter, n_links=20)
    shape = ShapeMeasurement(
        arc_lengths=np.linspace(0.005, 0.04, 8), positions=np.zeros((8, 3)), position_std=1e-4
    )
    with pytest.raises(InputError, match="insertion_range=\\(lower, upper\\)"):
        observer.estimate([0.0, 0.0], shape, insertion=0.01)


def test_sensor_beyond_the_free_length_is_refused(catheter):
    observer = ContactObserver(catheter, n_links=20, insertion_range=RANGE)
    shape = ShapeMeasurement(
        arc_lengths=np.linspace(0.005, 0.04, 8), positions=np.zeros((8, 3)), position_std=1e-4
    )
    with pytest.raises(InputError, match="free length"):
        observer.estimate([0.0, 0.0], shape, insertion=-0.002)  # free length 38 mm


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"insertion_range": (0.02, 0.0)}, "lower"),
        ({"insertion_range": (0.0,)}, "insertion_range"),
        ({"insertion_range": 0.01}, "insertion_range"),
        ({"insertion_range": (np.nan, 0.01)}, "insertion_range"),
        ({"insertion_range": (-0.05, 0.0)}, "free length"),
        ({"insertion_range": (0.0, 0.01), "refinement": "nlp"}, "introducer"),
        ({"insertion_range": (-0.01, 0.0), "contact_locations": [0.005]}, "contact_locations"),
    ],
)
def test_bad_insertion_settings_are_refused(catheter, kwargs, match):
    with pytest.raises(InputError, match=match):
        ContactObserver(catheter, n_links=20, **kwargs)
