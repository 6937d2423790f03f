"""Streaming: frames that reuse an earlier linearization agree with full fits of each frame."""

from __future__ import annotations

import numpy as np
import pytest

from models import presets
from observer import ContactObserver, EstimateStatus, InputError, Surface
from observer.axial_memory import RememberedContact
from tests.scenarios import (
    WALL_NORMAL,
    frictionless,
    long_catheter,
    multi_contact_stream,
    prb_stream,
)

TRUSTWORTHY = (EstimateStatus.OK, EstimateStatus.NO_CONTACT)


def _compare(make_observer, frames, tolerance=0.3):  # noqa: ANN001, ANN202
    """Run a reusing and a full-fit observer over the same frames; return both estimates.

    Every reused frame must match the full fit of the same frame to ``tolerance`` standard
    deviations (Mahalanobis, with the full fit's covariance). The full fit itself stops
    within about 0.1 standard deviation of the optimum, so the bound leaves room for both.
    """
    reusing, full = make_observer(), make_observer(linearization_tolerance=0.0)
    pairs = []
    for tensions, shape in frames:
        fast, exact = reusing.estimate(tensions, shape), full.estimate(tensions, shape)
        assert fast.status in TRUSTWORTHY, fast.message
        assert exact.status in TRUSTWORTHY, exact.message
        assert not exact.linearized
        assert len(fast.contacts) == len(exact.contacts)
        for a, b in zip(fast.contacts, exact.contacts, strict=True):
            difference = a.force - b.force
            distance = float(np.sqrt(difference @ np.linalg.solve(b.force_covariance, difference)))
            assert distance <= tolerance, (
                f"reused-linearization force differs from the full fit by {distance:.2f} sd"
            )
            assert abs(a.arc_length - b.arc_length) <= 3 * b.arc_length_std + 1e-9
        pairs.append((fast, exact))
    return pairs


def test_tip_stream_reuses_linearizations_and_matches_full_fits():
    catheter = presets.yaftian()
    rng = np.random.default_rng(3)
    t = np.arange(30) * 1e-3
    contacts = [[(catheter.length, np.array([-0.2 - 0.5 * x, 0.0, -0.02]))] for x in t]
    tensions = [[0.6 + 0.2 * np.sin(2 * np.pi * x), 0.0] for x in t]
    frames = prb_stream(catheter, tensions, contacts, rng)

    def make(**kwargs):  # noqa: ANN003, ANN202
        return ContactObserver(
            catheter, max_contacts=1, contact_locations=[catheter.length], **kwargs
        )

    pairs = _compare(make, frames)
    reused = sum(fast.linearized for fast, _ in pairs)
    assert reused >= len(frames) // 2, f"only {reused} of {len(frames)} frames reused"
    assert any(fast.linearized and fast.iterations == 0 for fast, _ in pairs)


@pytest.mark.parametrize("sensors", ["tip_pose", "positions"])
def test_jumping_frames_match_full_fits(sensors):
    # Frames far apart (the other tendon pulls, the force turns): an earlier frame's affine
    # model may agree with the true one at its own fit and still not have its slopes; such
    # fits must not be kept (they once were, with chi-square in the thousands).
    from tests.scenarios import fine_solver, tip_force

    catheter = frictionless(presets.yaftian())
    solver = fine_solver(catheter)
    tensions, contacts = [], []
    for i in range(8):
        tension = [0.8, 0.0] if i % 2 == 0 else [0.0, 0.5]
        angle = 2.1 * i
        direction = [np.cos(angle), np.sin(angle), 0.1 * np.cos(3 * angle)]
        force = tip_force(solver, tension, np.array(direction), 0.1 + 0.04 * i)
        tensions.append(tension)
        contacts.append([(catheter.length, force)])
    options = {"tip_pose": {"positions": False, "tip_pose": True}, "positions": {}}[sensors]
    frames = prb_stream(catheter, tensions, contacts, np.random.default_rng(8), **options)

    def make(**kwargs):  # noqa: ANN003, ANN202
        return ContactObserver(
            catheter, max_contacts=1, contact_locations=[catheter.length], **kwargs
        )

    for fast, exact in _compare(make, frames):
        assert fast.residual <= 3 * exact.dof + 30, f"chi^2 {fast.residual:.0f}"


def test_three_contact_stream_matches_full_fits():
    catheter = long_catheter()
    frames = multi_contact_stream(10, np.random.default_rng(4))
    pairs = _compare(lambda **kw: ContactObserver(catheter, max_contacts=3, **kw), frames)
    assert all(len(fast.contacts) == 3 for fast, _ in pairs)
    # With FBG data the affine model rarely holds over a frame's noise: most reused frames
    # are relinearized once (iterations == 1) instead of iterated.
    assert sum(fast.linearized for fast, _ in pairs) >= 3


def test_contact_at_a_joint_is_accepted_there():
    # In this stream the first contact's optimum sits on a joint of the observer's chain (its
    # data come from a finer chain): a fit on either link stops at the joint from its side.
    # The reused fit keeps it there, and it agrees with the full fit of the same frame.
    catheter = long_catheter()
    frames = multi_contact_stream(50, np.random.default_rng(7))
    pairs = _compare(lambda **kw: ContactObserver(catheter, max_contacts=3, **kw), frames)
    joints = ContactObserver(catheter, max_contacts=3).chain.joint_arc_lengths
    at_joint = [
        fast
        for fast, _ in pairs
        if fast.linearized
        and any(np.min(np.abs(joints - c.arc_length)) < 1e-9 for c in fast.contacts)
    ]
    assert at_joint, "no reused frame with a contact on a joint: the test lost its case"


def test_tip_pose_stream_matches_full_fits():
    # The measured tip rotation changes every frame; the reused linearization re-evaluates the
    # orientation residual for it.
    catheter = frictionless(presets.back2016())
    rng = np.random.default_rng(5)
    t = np.arange(12) * 1e-3
    contacts = [[(catheter.length, np.array([0.015 + 0.2 * x, 0.005, -0.002]))] for x in t]
    tensions = [[0.3, 0.0, 0.2, 0.0] for _ in t]
    frames = prb_stream(catheter, tensions, contacts, rng, positions=False, tip_pose=True)

    def make(**kwargs):  # noqa: ANN003, ANN202
        return ContactObserver(
            catheter, max_contacts=1, contact_locations=[catheter.length], **kwargs
        )

    pairs = _compare(make, frames)
    assert sum(fast.linearized for fast, _ in pairs) >= len(frames) // 2


def test_known_surface_stream_matches_full_fits():
    # A contact on a known wall: its cone is the surface's, and it has no axial prior.
    catheter = frictionless(presets.back2016())
    rng = np.random.default_rng(5)
    t = np.arange(12) * 1e-3
    along = np.cross(WALL_NORMAL, [0.0, 0.0, 1.0])
    along /= np.linalg.norm(along)
    force = WALL_NORMAL + 0.1 * along  # inside the wall's friction cone
    contacts = [[(catheter.length, (0.04 + 0.3 * x) * force)] for x in t]
    frames = prb_stream(catheter, [[0.3, 0.0, 0.2, 0.0]] * len(t), contacts, rng)
    wall = Surface(point=np.zeros(3), normal=WALL_NORMAL, capture_distance=1.0)

    def make(**kwargs):  # noqa: ANN003, ANN202
        return ContactObserver(
            catheter,
            max_contacts=1,
            contact_locations=[catheter.length],
            surfaces=[wall],
            **kwargs,
        )

    pairs = _compare(make, frames)
    assert all(fast.contacts[0].surface == 0 for fast, _ in pairs)
    assert sum(fast.linearized for fast, _ in pairs) >= len(frames) // 2


def test_contact_appears_and_vanishes_in_a_stream():
    catheter = long_catheter()
    rng = np.random.default_rng(6)
    force = np.array([0.0, -0.1, 0.0])
    contacts = [[] for _ in range(6)] + [[(0.06, force)] for _ in range(6)] + [[]] * 6
    tensions = [[0.5, 0.0]] * len(contacts)
    frames = prb_stream(catheter, tensions, contacts, rng, curvatures=True)
    observer = ContactObserver(catheter, max_contacts=3)
    counts = []
    for tensions_i, shape in frames:
        estimate = observer.estimate(tensions_i, shape)
        assert estimate.status in TRUSTWORTHY, estimate.message
        counts.append(len(estimate.contacts))
    assert counts[:6] == [0] * 6
    assert counts[6:12] == [1] * 6, f"contact counts {counts}: the contact must appear at once"
    assert counts[13:] == [0] * 5, f"contact counts {counts}: it must vanish within two frames"


def test_changed_sensor_layout_is_fitted_in_full():
    catheter = presets.yaftian()
    rng = np.random.default_rng(8)
    contacts = [[(catheter.length, np.array([-0.2, 0.0, -0.02]))]] * 3
    frames = prb_stream(catheter, [[0.6, 0.0]] * 3, contacts, rng)
    observer = ContactObserver(catheter, max_contacts=1, contact_locations=[catheter.length])
    observer.estimate(*frames[0])
    assert observer.estimate(*frames[1]).linearized
    tensions, shape = frames[2]
    fewer = type(shape)(
        arc_lengths=shape.arc_lengths[1:], positions=shape.positions[1:], position_std=1e-4
    )
    assert not observer.estimate(tensions, fewer).linearized


@pytest.mark.parametrize("value", [-0.1, np.nan, np.inf])
def test_invalid_linearization_tolerance(value):
    with pytest.raises(InputError, match="linearization_tolerance"):
        ContactObserver(presets.yaftian(), linearization_tolerance=value)


@pytest.mark.parametrize("sensors", ["positions", "fbg", "tip_pose"])
def test_casadi_predictions_equal_the_numeric_ones(sensors):
    # The checks of reused linearizations evaluate the predictions with CasADi: they must be
    # the numeric model's, for every kind of sensor.
    from models import Configuration, SymbolicChain
    from observer.measurement import MeasurementModel

    catheter = long_catheter() if sensors == "fbg" else frictionless(presets.back2016())
    options = {
        "positions": {},
        "fbg": {"curvatures": True},
        "tip_pose": {"positions": False, "tip_pose": True},
    }[sensors]
    tensions = [[0.3] + [0.0] * (catheter.n_tendons - 1)]
    loads = [[(catheter.length, np.array([0.01, 0.02, 0.0]))]]
    _, shape = prb_stream(catheter, tensions, loads, np.random.default_rng(0), **options)[0]
    chain = catheter.discretize(30)
    model = MeasurementModel(chain, shape)
    function = model.prediction_function(SymbolicChain(chain))
    for seed in range(3):
        q = np.random.default_rng(seed).normal(scale=0.05, size=chain.nv)
        numeric = model.predict(Configuration(chain, q))[0]
        casadi = model.values_from(np.array(function(q)).ravel())
        np.testing.assert_allclose(casadi, numeric, rtol=0, atol=1e-14)


def test_check_function_equals_the_numeric_model():
    # The check's one CasADi function (residual, predictions, contact tangents and points,
    # common subexpressions shared; the contacts' links an input) against the numeric
    # statics and kinematics, with two contacts (one on the base stub, then on two other
    # links: the same function) and gravity.
    from models import Configuration, StaticsSolver
    from observer.measurement import MeasurementModel

    catheter = long_catheter()
    gravity = np.array([0.0, -9.81, 0.0])
    observer = ContactObserver(catheter, n_links=30, max_contacts=2, gravity=gravity)
    frames = prb_stream(catheter, [[0.4, 0.0]], [[]], np.random.default_rng(1), curvatures=True)
    model = MeasurementModel(observer.chain, frames[0][1])
    solver = StaticsSolver(observer.chain)
    forces = np.array([[0.0, -0.05, 0.01], [0.03, 0.0, 0.0]])
    for seed, s in enumerate([np.array([0.05, 0.1]), np.array([0.0005, 0.1])]):
        rng = np.random.default_rng(seed)
        q = rng.normal(scale=0.05, size=observer.chain.nv)
        tensions = np.array([0.4, 0.1])
        function = observer._reuse.check.function(model, len(s))  # any links: they are an input
        links = observer._reuse.check.symbolic.link_selection(s)
        residual, raw, tangents, points = function(q, tensions, forces.ravel(), s, links)
        problem = solver.point_force_problem(tensions, s, forces, gravity)
        expected = solver.residual(q, problem, tangent=False)
        scale = np.max(np.abs(expected[0]))
        np.testing.assert_allclose(residual, expected[0], rtol=0, atol=1e-12 * scale)
        configuration = Configuration(observer.chain, q)
        predictions = model.predict(configuration)[0]
        np.testing.assert_allclose(model.values_from(raw), predictions, rtol=0, atol=1e-14)
        np.testing.assert_allclose(tangents.reshape(2, 3), configuration.tangents(s), atol=1e-14)
        np.testing.assert_allclose(points.reshape(2, 3), configuration.positions(s), atol=1e-14)


def test_reused_frames_scale_the_axial_prior_with_their_own_force():
    # The axial prior's width is mu / sqrt(3) of the lateral force. A reused linearization
    # starts from the previous frame's force; when the force triples between frames, a prior
    # kept at that width was three times too tight: the axial part was pulled to zero and its
    # claimed standard deviation a third of the cone's.
    from tests.scenarios import fine_solver, tip_force

    catheter = presets.yaftian()
    solver = fine_solver(catheter)
    magnitudes = [0.02, 0.064, 0.107, 0.151, 0.195]
    tensions = [[0.3 + 0.1 * i, 0.0] for i in range(len(magnitudes))]
    contacts = [
        [(catheter.length, tip_force(solver, t, np.array([-1.0, 0.0, -0.14]), m))]
        for t, m in zip(tensions, magnitudes, strict=True)
    ]
    frames = prb_stream(catheter, tensions, contacts, np.random.default_rng(12))

    def make(**kwargs):  # noqa: ANN003, ANN202
        return ContactObserver(
            catheter, max_contacts=1, contact_locations=[catheter.length], **kwargs
        )

    pairs = _compare(make, frames)
    assert sum(fast.linearized for fast, _ in pairs) >= 3
    for fast, exact in pairs:
        (a,), (b,) = fast.contacts, exact.contacts
        tangent = b.force / np.linalg.norm(b.force)  # any direction: both covariances agree
        for direction in (tangent, *np.eye(3)):
            ratio = np.sqrt(
                (direction @ a.force_covariance @ direction)
                / (direction @ b.force_covariance @ direction)
            )
            assert abs(ratio - 1.0) < 0.1, f"reused frame's sd is {ratio:.2f} of the full fit's"


def _persistent_axial_stream(ratio: float, n_frames: int = 12) -> list:
    """Yaftian's tip pushed with a growing force of fixed axial-to-lateral ratio, positions."""
    from tests.scenarios import fine_solver, tip_force

    catheter = presets.yaftian()
    solver = fine_solver(catheter)
    tensions = [[0.2 + 0.01 * i, 0.0] for i in range(n_frames)]
    contacts = [
        [(catheter.length, tip_force(solver, t, np.array([-1.0, 0.0, ratio]), 0.5 - 0.005 * i))]
        for i, t in enumerate(tensions)
    ]
    return prb_stream(catheter, tensions, contacts, np.random.default_rng(21))


def _axial_ratios(observer: ContactObserver, frames: list) -> tuple[np.ndarray, np.ndarray]:
    """Estimated axial-to-lateral ratio per frame, and its claimed standard deviation."""
    from models import Configuration

    ratios, sds = [], []
    for tensions, shape in frames:
        estimate = observer.estimate(tensions, shape)
        assert estimate.status is EstimateStatus.OK, estimate.message
        (contact,) = estimate.contacts
        t = Configuration(observer.chain, estimate.q).tangents([observer.catheter.length])[0]
        lateral = np.linalg.norm(contact.force - (contact.force @ t) * t)
        ratios.append(contact.force @ t / lateral)
        sds.append(np.sqrt(t @ contact.force_covariance @ t) / lateral)
    return np.array(ratios), np.array(sds)


def test_axial_memory_learns_a_persistent_axial_force():
    # From positions one frame barely sees the axial force: the cone's prior holds it near
    # zero. A contact keeps its friction state from frame to frame, and the temporal prior
    # accumulates what the frames see: the estimate moves toward the true ratio, and its
    # claimed standard deviation narrows, without claiming more than it achieves.
    catheter = presets.yaftian()
    frames = _persistent_axial_stream(-0.25)

    def run(memory: float) -> tuple[np.ndarray, np.ndarray]:
        observer = ContactObserver(
            catheter, max_contacts=1, contact_locations=[catheter.length], axial_memory=memory
        )
        return _axial_ratios(observer, frames)

    static, static_sd = run(0.0)
    learned, learned_sd = run(10.0)
    late = slice(6, None)
    assert np.mean(np.abs(learned[late] + 0.25)) < 0.75 * np.mean(np.abs(static[late] + 0.25))
    assert np.all(learned_sd[late] < static_sd[late])
    assert np.mean(((learned + 0.25) / learned_sd) ** 2) < 2.0


def test_axial_memory_is_forgotten():
    # reset() and a frame without contact forget the friction state: the next frame's
    # estimate is that of a fresh observer.
    catheter = presets.yaftian()
    frames = _persistent_axial_stream(-0.25, n_frames=4)

    def make() -> ContactObserver:
        return ContactObserver(catheter, max_contacts=1, contact_locations=[catheter.length])

    observer = make()
    for tensions, shape in frames[:3]:
        observer.estimate(tensions, shape)
    assert observer._memory.entries  # noqa: SLF001 (the state under test)
    observer.reset()
    tensions, shape = frames[3]
    again, fresh = observer.estimate(tensions, shape), make().estimate(tensions, shape)
    np.testing.assert_allclose(again.contacts[0].force, fresh.contacts[0].force, atol=1e-9)
    free = make()
    free.estimate(*frames[2])
    free_space = prb_stream(catheter, [[0.5, 0.0]], [[]], np.random.default_rng(5))[0]
    assert free.estimate(*free_space).status is EstimateStatus.NO_CONTACT
    assert not free._memory.entries  # noqa: SLF001


@pytest.mark.parametrize("value", [-1.0, np.nan, np.inf])
def test_invalid_axial_memory(value):
    with pytest.raises(InputError, match="axial_memory"):
        ContactObserver(presets.yaftian(), axial_memory=value)


def test_nlp_refinement_keeps_the_temporal_prior():
    # With the friction state remembered, the prior's mean is no longer zero; the exact-cone
    # NLP minimizes the same objective and lands on the Gauss-Newton estimate.
    catheter = presets.yaftian()
    tip = [catheter.length]
    qp = ContactObserver(catheter, max_contacts=1, contact_locations=tip)
    nlp = ContactObserver(catheter, max_contacts=1, contact_locations=tip, refinement="nlp")
    for tensions, shape in _persistent_axial_stream(-0.25, n_frames=6):
        a, b = qp.estimate(tensions, shape), nlp.estimate(tensions, shape)
        assert a.status is b.status is EstimateStatus.OK, (a.message, b.message)
        difference = a.contacts[0].force - b.contacts[0].force
        assert difference @ np.linalg.solve(a.contacts[0].force_covariance, difference) <= 0.01
    assert abs(qp._memory.ratio_prior(catheter.length)[0]) > 0.05  # noqa: SLF001 (a real offset)


@pytest.mark.parametrize("seed", [1, 3, 4])
def test_kink_is_not_taken_after_a_jump(seed):
    # A body contact seen by positions has local optima in its location. After a jump (the
    # tendon and the force change, the contact moves 7 mm), the reused linearization found a
    # joint that both neighbouring links push the location into, a local optimum 10 mm from
    # the contact, and took it: status ok, force errors of 20-30 sd. Kinks are now accepted
    # only in smooth streams; after a jump the full fit moves the contact where it belongs.
    catheter = frictionless(presets.yu_ablation())
    tensions = [[0.9422], [0.4518], [0.7283]]
    contacts = [
        [(0.11017, np.array([-0.03253, 0.05015, -0.01583]))],
        [(0.11959, np.array([-0.00618, 0.01499, -0.00069]))],
        [(0.11242, np.array([-0.02526, -0.02458, -0.01016]))],
    ]
    frames = prb_stream(catheter, tensions, contacts, np.random.default_rng(seed))
    observer = ContactObserver(catheter, max_contacts=2)
    for tension, shape in frames:
        estimate = observer.estimate(tension, shape)
        assert estimate.status is EstimateStatus.OK, estimate.message
    (contact,) = estimate.contacts
    assert abs(contact.arc_length - 0.11242) < 5e-3, f"contact at {1e3 * contact.arc_length} mm"


def test_changed_friction_state_is_forgotten():
    # A contact that starts to slide the other way flips its axial part. Where the data see
    # it (FBG), the remembered ratio fails the innovation test and is dropped: the frame is
    # estimated as if nothing were remembered (without the test, half the flip was lost).
    catheter = presets.yaftian()
    from tests.scenarios import fine_solver, tip_force

    solver = fine_solver(catheter)
    ratios = [0.2, 0.2, 0.2, 0.2, -0.25]
    tensions = [[0.5, 0.0]] * len(ratios)
    contacts = [
        [(catheter.length, tip_force(solver, t, np.array([-1.0, 0.0, r]), 0.3))]
        for t, r in zip(tensions, ratios, strict=True)
    ]
    frames = prb_stream(
        catheter, tensions, contacts, np.random.default_rng(2), positions=False, curvatures=True
    )

    def run(memory: float) -> tuple[np.ndarray, np.ndarray]:
        observer = ContactObserver(
            catheter, max_contacts=1, contact_locations=[catheter.length], axial_memory=memory
        )
        return _axial_ratios(observer, frames)

    (static, static_sd), (remembered, remembered_sd) = run(0.0), run(10.0)
    assert remembered_sd[3] < static_sd[3]  # the memory was in use before the flip
    assert abs(static[4] + 0.25) < 3 * static_sd[4]
    assert abs(remembered[4] - static[4]) < 0.25 * static_sd[4]


def test_remembered_prior_is_continuous_in_the_location():
    # A location moves during a Gauss-Newton fit: a prior that jumped where it leaves the
    # remembered contact made a body-contact fit oscillate until it ran out of iterations.
    observer = ContactObserver(long_catheter(), max_contacts=2)
    observer._memory.entries = [RememberedContact(0.06, 0.2, 0.05)]  # noqa: SLF001 (under test)
    spread = observer.friction_coefficient / np.sqrt(3.0)
    places = 0.06 + np.linspace(0.0, 3.0 * observer.merge_distance, 3001)
    priors = np.array([observer._memory.ratio_prior(s) for s in places])  # noqa: SLF001
    np.testing.assert_allclose(priors[0], [0.2, 0.05])
    np.testing.assert_allclose(priors[-1], [0.0, spread])
    assert np.max(np.abs(np.diff(priors, axis=0))) < 2e-3


def _tip_on_off_stream(rng):
    """A tip contact on Yaftian's catheter: off 4 frames, on 6, off 5, on 6, off 4.

    The tension jumps by up to 20 % of 0-1.2 N every frame, the force's magnitude within
    0.05-0.5 N and its direction turn as in the benchmark's tip stream.
    """
    catheter = presets.yaftian()
    on = [False] * 4 + [True] * 6 + [False] * 5 + [True] * 6 + [False] * 4
    tension, magnitude, angle = 0.6, 0.2, 0.0
    tensions, contacts = [], []
    for touching in on:
        tension = float(np.clip(tension + rng.uniform(-0.24, 0.24), 0.0, 1.2))
        magnitude = float(np.clip(magnitude + rng.uniform(-0.09, 0.09), 0.05, 0.5))
        angle = float(np.clip(angle + rng.uniform(-0.2, 0.2), -0.5, 0.5))
        direction = np.array([-np.cos(angle), np.sin(angle), -0.1])
        force = magnitude * direction / np.linalg.norm(direction)
        tensions.append([tension, 0.0])
        contacts.append([(catheter.length, force)] if touching else [])
    return catheter, prb_stream(catheter, tensions, contacts, rng)


@pytest.mark.parametrize(("tip_cap", "seed", "least"), [("auto", 41, 2), ("open", 43, 1)])
def test_switched_contact_set_matches_the_full_search(tip_cap, seed, least):
    # Where the tip contact appears (its second time) or vanishes, the shortcut fits the
    # other set on its own earlier linearization instead of running the full search. Switched
    # off, those frames get the full fit: the same statuses and contact counts in every
    # frame, and forces within 0.1 of the full fit's standard deviations (each path stops
    # within the shortcut's 0.1-sd tolerance of the optimum, mostly far closer).
    # (With the cap open, a vanishing contact's fit is more often not one the shortcut can
    # check, and the switch is rarer: a seed where it is used.)
    catheter, frames = _tip_on_off_stream(np.random.default_rng(seed))

    def make() -> ContactObserver:
        return ContactObserver(
            catheter, max_contacts=1, contact_locations=[catheter.length], tip_cap=tip_cap
        )

    switching, full = make(), make()
    full._reuse.switches = False
    switched = 0
    for i, (tensions, shape) in enumerate(frames):
        a, b = switching.estimate(tensions, shape), full.estimate(tensions, shape)
        assert a.status is b.status, f"frame {i}: {a.status} vs {b.status} ({tip_cap})"
        assert len(a.contacts) == len(b.contacts), f"frame {i} ({tip_cap})"
        switched += a.linearized and not b.linearized
        if a.linearized and not b.linearized:
            assert a.iterations < b.iterations, f"frame {i}: no linearization saved"
        for x, y in zip(a.contacts, b.contacts, strict=True):
            values, vectors = np.linalg.eigh(y.force_covariance)
            kept = values > 1e-12 * values.max()  # (rank one on a frictionless surface)
            z = vectors[:, kept].T @ (x.force - y.force) / np.sqrt(values[kept])
            assert np.linalg.norm(z) <= 0.1, f"frame {i}: {np.linalg.norm(z):.3f} sd ({tip_cap})"
    # The contact vanishes twice and appears once more after its first time.
    assert switched >= least, f"the switched set was used in {switched} frames ({tip_cap})"
