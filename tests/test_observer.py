"""Contact observer: exactness on its own noise-free model, accuracy on independent data."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from models import Configuration, PointLoad, presets
from observer import (
    ContactObserver,
    EstimateStatus,
    InputError,
    MissingDependencyError,
    ShapeMeasurement,
    Surface,
)
from tests.scenarios import (
    back_tip_frames,
    frictionless,
    lateral,
    long_catheter,
    multi_contact_frames,
    yaftian_tip_frames,
)

SOLVERS = [s for s in ("daqp", "quadprog", "proxqp", "osqp") if s in qpsolvers.available_solvers]


def own_model_measurement(catheter, tensions, contacts, n_links=50, curvatures=False):
    """Noise-free data from the observer's own discretization."""
    eq = catheter.discretize(n_links).solve_statics(
        tensions, [PointLoad(s, f) for s, f in contacts]
    )
    length = catheter.length
    s = np.linspace(length / 32, length, 32)
    kwargs = dict(arc_lengths=s, positions=eq.positions(s), position_std=1e-4)
    if curvatures:
        s_fbg = np.linspace(length / 64, length - length / 64, 32)
        kwargs.update(
            curvature_arc_lengths=s_fbg, curvatures=eq.curvatures(s_fbg)[:, :2], curvature_std=0.05
        )
    return ShapeMeasurement(**kwargs)


@pytest.mark.parametrize("solver", SOLVERS)
def test_noise_free_tip_contact_is_exact(solver):
    catheter = presets.yaftian()
    force = np.array([-0.12, 0.03, -0.01])
    shape = own_model_measurement(catheter, [0.6, 0.0], [(catheter.length, force)])
    # The estimator without its axial-force prior (a prior pulls a weakly observed axial
    # force toward the cone's centre, by design; see test_axial_prior_*).
    observer = ContactObserver(
        catheter, n_links=50, max_contacts=2, qp_solver=solver, axial_prior=False
    )
    estimate = observer.estimate([0.6, 0.0], shape)
    assert estimate.status is EstimateStatus.OK, f"{solver}: {estimate.status} {estimate.message}"
    assert len(estimate.contacts) == 1, f"{solver}: {len(estimate.contacts)} contacts"
    contact = estimate.contacts[0]
    # Solver tolerance: GN stops at chi^2 decrements of 1e-6 with 0.1 mm weights.
    np.testing.assert_allclose(contact.force, force, atol=1e-6, err_msg=solver)
    assert abs(contact.arc_length - catheter.length) < 1e-7, solver


def test_noise_free_two_unknown_contacts_are_exact():
    catheter = long_catheter()
    contacts = [(0.0531, np.array([0.0, -0.1, 0.0])), (0.0923, np.array([0.06, 0.04, 0.0]))]
    shape = own_model_measurement(catheter, [0.5, 0.0], contacts, curvatures=True)
    observer = ContactObserver(catheter, n_links=50, max_contacts=3, axial_prior=False)
    estimate = observer.estimate([0.5, 0.0], shape)
    assert estimate.status is EstimateStatus.OK, estimate.message
    assert len(estimate.contacts) == 2
    for contact, (s, f) in zip(estimate.contacts, contacts, strict=True):
        assert abs(contact.arc_length - s) < 1e-6
        np.testing.assert_allclose(contact.force, f, atol=1e-5)


def test_tip_contact_on_independent_noisy_data():
    # Data from the Cosserat rod (not a PRB chain) with 0.1 mm position noise, 1 % tensions.
    rng = np.random.default_rng(7)
    frames = yaftian_tip_frames(10, rng)
    catheter = presets.yaftian()
    observer = ContactObserver(catheter, max_contacts=1, contact_locations=[catheter.length])
    errors = []
    for frame in frames:
        estimate = observer.estimate(frame.tensions, frame.shape)
        assert estimate.status is EstimateStatus.OK, estimate.message
        (_, force), tangent = frame.contacts[0], frame.tangents[0]
        estimated = estimate.contacts[0].force if estimate.contacts else np.zeros(3)
        errors.append(np.linalg.norm(lateral(estimated - force, tangent)))
    rmse = float(np.sqrt(np.mean(np.square(errors))))
    # Regression bound, not the goal (3 mN; benchmarks/observer.py prints the figure over
    # several noise draws). From positions alone the axial force of a tip contact is nearly
    # unobservable: on these frames it leaks 4.2 mN into the lateral with the axial prior,
    # 6.9 mN without it (on an edge of the cone).
    assert rmse <= 5.5e-3, f"lateral RMSE {rmse * 1e3:.2f} mN exceeds 5.5 mN"


def test_back_3d_tip_contact_meets_the_goal():
    # Four tendons, the force direction turning in 3D; Cosserat data with 0.1 mm noise.
    rng = np.random.default_rng(3)
    frames = back_tip_frames(6, rng)
    catheter = frictionless(presets.back2016())
    observer = ContactObserver(catheter, max_contacts=1, contact_locations=[catheter.length])
    errors = []
    for frame in frames:
        estimate = observer.estimate(frame.tensions, frame.shape)
        assert estimate.status is EstimateStatus.OK, estimate.message
        (_, force), tangent = frame.contacts[0], frame.tangents[0]
        errors.append(np.linalg.norm(lateral(estimate.contacts[0].force - force, tangent)))
    rmse = float(np.sqrt(np.mean(np.square(errors))))
    # The goal; measured about 0.6 mN (the covariance predicts about 1 mN).
    assert rmse <= 3e-3, f"lateral RMSE {rmse * 1e3:.2f} mN exceeds 3 mN"


@pytest.mark.parametrize("make", [yaftian_tip_frames, back_tip_frames, multi_contact_frames])
def test_scenario_forces_enter_through_the_wall(make):
    # Test data must be physically possible: with the true (loaded) tangent, every contact
    # force lies in the friction cone |f.t| <= mu |f_perp| (mu = 0.3) that the observer assumes.
    frames = make(4, np.random.default_rng(0))
    for frame in frames:
        for (s, force), tangent in zip(frame.contacts, frame.tangents, strict=True):
            axial = abs(force @ tangent)
            assert axial <= 0.3 * np.linalg.norm(lateral(force, tangent)), (make.__name__, s)


def test_free_space_reports_no_contact():
    rng = np.random.default_rng(11)
    catheter = long_catheter()
    observer = ContactObserver(catheter, max_contacts=3)
    from tests.scenarios import simulate

    false_alarms = 0
    for i in range(8):
        tensions = [0.2 + 0.6 * i / 7, 0.0]
        frame = simulate(catheter, tensions, [], rng, curvatures=True)
        estimate = observer.estimate(frame.tensions, frame.shape)
        assert estimate.status in (EstimateStatus.NO_CONTACT, EstimateStatus.OK)
        false_alarms += any(np.linalg.norm(c.force) > 0.01 for c in estimate.contacts)
    assert false_alarms == 0, f"{false_alarms} of 8 free-space frames report a contact > 10 mN"


def test_multi_contact_count_and_location():
    rng = np.random.default_rng(5)
    frames = multi_contact_frames(6, rng, curvatures=True)
    observer = ContactObserver(long_catheter(), max_contacts=3)
    right, location_errors, lateral_errors = 0, [], []
    for frame in frames:
        estimate = observer.estimate(frame.tensions, frame.shape)
        right += len(estimate.contacts) == len(frame.contacts)
        for (s, f), t in zip(frame.contacts, frame.tangents, strict=True):
            nearest = min(estimate.contacts, key=lambda c: abs(c.arc_length - s))
            location_errors.append(abs(nearest.arc_length - s))
            lateral_errors.append(np.linalg.norm(lateral(nearest.force - f, t)))
    assert right == len(frames), f"contact count right in {right} of {len(frames)} frames"
    assert np.median(location_errors) <= 1e-3, f"median location error {np.median(location_errors)}"
    rmse = float(np.sqrt(np.mean(np.square(lateral_errors))))
    assert rmse <= 10e-3, f"lateral RMSE {rmse * 1e3:.1f} mN"


def test_unconverged_fit_is_reported():
    catheter = presets.yaftian()
    shape = own_model_measurement(catheter, [0.6, 0.0], [(catheter.length, [-0.3, 0.0, 0.0])])
    observer = ContactObserver(catheter, max_contacts=1, max_iterations=1)
    estimate = observer.estimate([0.6, 0.0], shape)
    assert estimate.status is EstimateStatus.NOT_CONVERGED
    assert "did not converge" in estimate.message


def test_passive_catheter_without_tendons():
    # Khan et al.'s catheter has no tendons: no tensions to fit, the same contact estimate.
    catheter = presets.khan()
    force = np.array([0.02, 0.005, -0.002])
    shape = own_model_measurement(catheter, [], [(catheter.length, force)], curvatures=True)
    observer = ContactObserver(catheter, max_contacts=1, axial_prior=False)
    for _ in range(2):  # a full fit, then a streaming frame
        estimate = observer.estimate([], shape)
        assert estimate.status is EstimateStatus.OK, estimate.message
        assert estimate.tensions.shape == (0,)
        (contact,) = estimate.contacts
        np.testing.assert_allclose(contact.force, force, atol=1e-6)
        assert abs(contact.arc_length - catheter.length) < 1e-6
    assert estimate.linearized
    # Free space: nothing to estimate at all (no contact, no tension).
    free = own_model_measurement(catheter, [], [], curvatures=True)
    estimate = ContactObserver(catheter, max_contacts=1).estimate([], free)
    assert estimate.status is EstimateStatus.NO_CONTACT, estimate.message


def test_no_contact_on_the_base_stub():
    # Jumping frames with one mid-body contact on Back's catheter, from positions: a proposed
    # contact once slid onto the base stub (proximal to the first joint, where a force goes
    # into the clamp unseen), took a force of 3.5 N that nothing determined and made every
    # later frame ill-conditioned. Locations stay distal to the first joint, and a force
    # without a finite covariance is not significant.
    from tests.scenarios import fine_solver, frictionless, prb_stream, tip_force

    catheter = frictionless(presets.back2016())
    solver = fine_solver(catheter)
    length, stiffness = catheter.length, catheter.sections[-1].bending_stiffness
    rng = np.random.default_rng(4)
    tensions, contacts = [], []
    for i in range(6):
        tension = np.zeros(4)
        tension[i % 4] = rng.uniform(0.2, 1.0)
        magnitude = 2 * min(rng.uniform(0.3, 1.5) * stiffness / length**2, 0.5)
        s = rng.uniform(0.4, 0.8) * length
        angle = rng.uniform(0, 2 * np.pi)
        direction = np.array([np.cos(angle), np.sin(angle), 0.3 * rng.uniform(-0.8, 0.8)])
        tensions.append(tension)
        contacts.append([(s, tip_force(solver, tension, direction, magnitude, arc_length=s))])
    observer = ContactObserver(catheter, max_contacts=2)
    first_joint = observer.chain.joint_arc_lengths[0]
    for tension, shape in prb_stream(catheter, tensions, contacts, rng):
        estimate = observer.estimate(tension, shape)
        assert estimate.status is not EstimateStatus.ILL_CONDITIONED, estimate.message
        assert all(c.arc_length >= first_joint for c in estimate.contacts)


def test_gauss_newton_survives_coinciding_contacts():
    # Two contacts that meet while a proposal converges share one force: the undamped normal
    # matrix is singular in their difference. The damped step still converges to the sum.
    from observer.fit import FrameData
    from observer.measurement import MeasurementModel

    catheter = presets.yaftian()
    force = np.array([-0.12, 0.03, -0.01])
    shape = own_model_measurement(catheter, [0.6, 0.0], [(0.03, force)])
    observer = ContactObserver(catheter, max_contacts=2, axial_prior=False)
    tension = np.array([0.6, 0.0])
    context = FrameData(MeasurementModel(observer.chain, shape), tension, 0.01 * tension + 1e-3)
    start = observer.chain.neutral()
    fit = observer._solver.fit(context, start, tension, [0.03, 0.03], [force / 2, force / 2])
    assert fit.converged and not fit.failed
    np.testing.assert_allclose(np.sum(fit.forces, axis=0), force, atol=1e-6)


def test_unexplained_residual_is_a_poor_fit():
    # Two contacts seen by FBG, one allowed: the best single contact leaves a residual far
    # beyond the noise, which the status says; with two allowed the same data fit.
    from tests.scenarios import MULTI_CONTACTS, long_catheter

    catheter = long_catheter()
    contacts = list(MULTI_CONTACTS[:2])
    shape = own_model_measurement(catheter, [0.5, 0.0], contacts, curvatures=True)
    estimate = ContactObserver(catheter, max_contacts=1).estimate([0.5, 0.0], shape)
    assert estimate.status is EstimateStatus.POOR_FIT, estimate.status
    assert "max_contacts" in estimate.message
    assert len(estimate.contacts) == 1
    estimate = ContactObserver(catheter, max_contacts=2).estimate([0.5, 0.0], shape)
    assert estimate.status is EstimateStatus.OK, estimate.message


def test_known_surface_bounds_the_force():
    catheter = presets.yaftian()
    force = np.array([-0.1, 0.0, 0.0])
    shape = own_model_measurement(catheter, [0.6, 0.0], [(catheter.length, force)])
    eq = catheter.discretize(50).solve_statics([0.6, 0.0], [PointLoad(catheter.length, force)])
    wall = Surface(point=eq.tip_position, normal=[-1.0, 0.0, 0.0])
    estimate = ContactObserver(catheter, max_contacts=1, surfaces=[wall]).estimate([0.6, 0], shape)
    assert estimate.status is EstimateStatus.OK
    contact = estimate.contacts[0]
    assert contact.surface == 0
    np.testing.assert_allclose(contact.force, force, atol=1e-6)


# ------------------------------------------------------------------ bad inputs
@pytest.fixture(scope="module")
def observer():
    return ContactObserver(presets.yaftian(), max_contacts=2)


def good_shape(**overrides):
    s = np.linspace(0.005, 0.04, 8)
    kwargs = dict(arc_lengths=s, positions=np.column_stack([0 * s, 0 * s, s]), position_std=1e-4)
    kwargs.update(overrides)
    return ShapeMeasurement(**kwargs)


def test_nan_position():
    positions = np.zeros((8, 3))
    positions[2, 1] = np.nan
    with pytest.raises(InputError, match="positions: entries must be finite"):
        good_shape(positions=positions)


def test_infinite_curvature():
    with pytest.raises(InputError, match="curvatures: entries must be finite"):
        good_shape(curvature_arc_lengths=[0.01, 0.02], curvatures=[[0, 0], [np.inf, 0]])


def test_mismatched_lengths():
    with pytest.raises(InputError, match="7 rows for 8 arc_lengths"):
        good_shape(positions=np.zeros((7, 3)))


def test_arc_lengths_not_increasing():
    with pytest.raises(InputError, match="strictly increasing"):
        good_shape(arc_lengths=np.array([0.01, 0.005, 0.02, 0.03, 0.031, 0.032, 0.035, 0.04]))


def test_arc_length_outside_catheter(observer):
    s = np.linspace(0.005, 0.05, 8)
    with pytest.raises(InputError, match=r"must lie in \[0, 0.04\]"):
        observer.estimate([0.1, 0.0], good_shape(arc_lengths=s))


def test_negative_tension(observer):
    with pytest.raises(InputError, match="tensions: must be >= 0"):
        observer.estimate([-0.1, 0.0], good_shape())


def test_nan_tension(observer):
    with pytest.raises(InputError, match="tensions: entries must be finite"):
        observer.estimate([np.nan, 0.0], good_shape())


def test_negative_std():
    with pytest.raises(InputError, match="position_std: standard deviations must be > 0"):
        good_shape(position_std=-1e-4)


def test_negative_tension_std(observer):
    with pytest.raises(InputError, match="tension_std: must be finite and > 0"):
        observer.estimate([0.1, 0.0], good_shape(), tension_std=-0.01)


def test_empty_measurement():
    with pytest.raises(InputError, match="nothing is observed"):
        ShapeMeasurement()


def test_all_unobserved():
    with pytest.raises(InputError, match="nothing is observed"):
        good_shape(position_std=np.inf)


def test_too_little_data():
    observer = ContactObserver(presets.yaftian(), max_contacts=3)
    shape = good_shape(arc_lengths=[0.02, 0.04], positions=np.zeros((2, 3)))
    with pytest.raises(InputError, match="cannot determine 3 contacts"):
        observer.estimate([0.1, 0.0], shape)


def test_qp_backend_not_installed():
    missing = next(
        s
        for s in ("clarabel", "piqp", "highs", "ecos", "scs", "cvxopt")
        if s not in qpsolvers.available_solvers
    )
    with pytest.raises(MissingDependencyError, match="pip install"):
        ContactObserver(presets.yaftian(), qp_solver=missing)


def test_unknown_qp_backend():
    with pytest.raises(InputError, match="unknown backend"):
        ContactObserver(presets.yaftian(), qp_solver="nonsense")


def test_invalid_refinement():
    with pytest.raises(InputError, match="refinement"):
        ContactObserver(presets.yaftian(), refinement="sqp")


def _tip_nlp_observer(catheter):  # noqa: ANN001, ANN202
    """A known tip contact, the exact-cone NLP, no axial prior (exact on noise-free data)."""
    return ContactObserver(
        catheter,
        max_contacts=1,
        contact_locations=[catheter.length],
        refinement="nlp",
        axial_prior=False,
    )


def test_nlp_refinement_is_exact_on_noise_free_data():
    catheter = presets.yaftian()
    force = np.array([-0.2, 0.0, -0.02])
    shape = own_model_measurement(catheter, [0.6, 0.0], [(catheter.length, force)])
    observer = _tip_nlp_observer(catheter)
    estimate = observer.estimate([0.6, 0.0], shape)
    assert estimate.status is EstimateStatus.OK, estimate.message
    # IPOPT's tolerance 1e-10 on the scaled KKT conditions: forces to a few 1e-9 N.
    np.testing.assert_allclose(estimate.contacts[0].force, force, atol=1e-7)
    # Noisy independent data: IPOPT ends slightly outside its bounds (tensions of -1e-8 N),
    # which must not turn a good solve into a failure.
    for frame in yaftian_tip_frames(3, np.random.default_rng(2)):
        estimate = observer.estimate(frame.tensions, frame.shape)
        assert estimate.status is EstimateStatus.OK, estimate.message


def test_nlp_refinement_meets_the_exact_wall_cone():
    # The data's tip force has an axial part of 0.6 of its lateral part, outside the friction
    # cone mu = 0.3: the estimate must lie on the exact cone, |f.t| = mu |f_perp| (the QP's
    # linearized cone reaches it only at the lateral direction it was linearized about).
    catheter = presets.yaftian()
    chain = catheter.discretize(50)
    tangent = chain.solve_statics([0.6, 0.0]).tangents([catheter.length])[0]
    normal = np.cross([0.0, 1.0, 0.0], tangent)
    shape = own_model_measurement(
        catheter, [0.6, 0.0], [(catheter.length, 0.2 * normal + 0.12 * tangent)]
    )
    observer = _tip_nlp_observer(catheter)
    estimate = observer.estimate([0.6, 0.0], shape)
    assert estimate.status is EstimateStatus.OK, estimate.message
    force = estimate.contacts[0].force
    t = Configuration(chain, estimate.q).tangents([catheter.length])[0]
    ratio = abs(force @ t) / np.linalg.norm(lateral(force, t))
    # IPOPT meets its constraints to about 1e-10 of their scale.
    assert abs(ratio - 0.3) < 1e-6, f"axial/lateral {ratio:.8f}, expected the cone's 0.3"


def test_nlp_refinement_keeps_the_axial_prior():
    # Both refinements minimize the same objective, prior included: where no cone binds, the
    # exact-cone NLP must land on the Gauss-Newton estimate.
    catheter = presets.yaftian()
    tip = [catheter.length]
    qp = ContactObserver(catheter, max_contacts=1, contact_locations=tip)
    nlp = ContactObserver(catheter, max_contacts=1, contact_locations=tip, refinement="nlp")
    for frame in yaftian_tip_frames(3, np.random.default_rng(4)):
        a, b = qp.estimate(frame.tensions, frame.shape), nlp.estimate(frame.tensions, frame.shape)
        assert a.status is b.status is EstimateStatus.OK, (a.message, b.message)
        difference = a.contacts[0].force - b.contacts[0].force
        covariance = a.contacts[0].force_covariance
        assert difference @ np.linalg.solve(covariance, difference) <= 0.01


def _weakly_observed_tip(axial_prior):  # noqa: ANN001, ANN202
    """A nearly straight catheter pushed near the tip, seen by positions: axial unobservable.

    The contact is one link short of the tip: a body contact, whose cone bounds the axial
    part both ways (the cap's: tests/test_tip_cap.py).
    """
    catheter = presets.yaftian()
    chain = catheter.discretize(50)
    s = catheter.length - catheter.length / 50
    tangent = chain.solve_statics([0.05, 0.0]).tangents([s])[0]
    normal = np.cross([0.0, 1.0, 0.0], tangent)
    truth = 0.05 * normal
    shape = own_model_measurement(catheter, [0.05, 0.0], [(s, truth)])
    rng = np.random.default_rng(9)
    noisy = ShapeMeasurement(
        arc_lengths=shape.arc_lengths,
        positions=shape.positions + rng.normal(scale=1e-4, size=shape.positions.shape),
        position_std=1e-4,
    )
    observer = ContactObserver(
        catheter, max_contacts=1, contact_locations=[s], axial_prior=axial_prior
    )
    estimate = observer.estimate([0.05, 0.0], noisy)
    assert estimate.status is EstimateStatus.OK, estimate.message
    contact = estimate.contacts[0]
    t = Configuration(chain, estimate.q).tangents([s])[0]
    ratio = (contact.force @ t) / np.linalg.norm(lateral(contact.force, t))
    axial_sd = float(np.sqrt(t @ contact.force_covariance @ t))
    return ratio, axial_sd, np.linalg.norm(lateral(contact.force, t))


def test_axial_prior_centres_an_unobservable_axial_force():
    # Without the prior, the axial part sits on an edge of the cone (axial/lateral = +-0.3),
    # picked by the noise, and its claimed standard deviation is far wider than the cone;
    # with it, the axial part sits near the cone's centre and the claimed standard
    # deviation is the cone's (mu / sqrt(3) of the lateral force).
    ratio, axial_sd, lateral_force = _weakly_observed_tip(axial_prior=False)
    assert abs(abs(ratio) - 0.3) < 1e-3, f"axial/lateral {ratio:.4f}: expected a cone edge"
    assert axial_sd > lateral_force
    ratio, axial_sd, lateral_force = _weakly_observed_tip(axial_prior=True)
    assert abs(ratio) < 0.1, f"axial/lateral {ratio:.4f}: expected near the cone's centre"
    assert 0.5 < axial_sd / (0.3 / np.sqrt(3) * lateral_force) <= 1.0 + 1e-9


def test_axial_prior_bias_on_noise_free_data_stays_within_the_claimed_covariance():
    # The prior's price: on noise-free data the axial part is pulled toward the cone's
    # centre; the pull stays inside what the covariance claims.
    catheter = long_catheter()
    contacts = [(0.0531, np.array([0.0, -0.1, 0.0])), (0.0923, np.array([0.06, 0.04, 0.0]))]
    shape = own_model_measurement(catheter, [0.5, 0.0], contacts, curvatures=True)
    estimate = ContactObserver(catheter, max_contacts=3).estimate([0.5, 0.0], shape)
    assert estimate.status is EstimateStatus.OK, estimate.message
    assert len(estimate.contacts) == 2
    for contact, (s, f) in zip(estimate.contacts, contacts, strict=True):
        error = contact.force - f
        assert error @ np.linalg.solve(contact.force_covariance, error) <= 3.0
        assert abs(contact.arc_length - s) < 1e-3
