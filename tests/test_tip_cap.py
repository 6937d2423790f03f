"""Tip contacts of any direction: the cap's cone, its prior, and the Cramer-Rao bound."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

from models import Configuration, PointLoad, presets
from observer import (
    ContactObserver,
    EstimateStatus,
    InputError,
    ShapeMeasurement,
    Surface,
    cramer_rao_bound,
)
from observer.cones import ConeKind, Cones
from observer.layout import ParameterLayout
from tests import cap_scenarios, scenarios

ROOT = Path(__file__).resolve().parents[1]


def _cone_rows(kind: str, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The linearized cone at the tip (tangent +z) about ``force`` [N], as G, h."""
    cones = Cones(0.3, (), length=0.05)
    cones.cap_open = kind == "cap"
    G, h = cones.linearized(
        ParameterLayout(1, 0), [force], np.array([[0.0, 0.0, 1.0]]), np.zeros((1, 3)), [0.05]
    )
    assert G is not None and h is not None
    return G, h


def test_cap_cone_lets_the_tip_be_pushed_back_but_not_pulled():
    about = np.array([0.01, 0.0, 0.0])  # [N] a lateral start: the linearization's direction
    for kind, rows in (("body", 2), ("cap", 1)):
        G, h = _cone_rows(kind, about)
        assert len(G) == rows, kind

    def admissible(kind: str, step: np.ndarray) -> bool:
        G, h = _cone_rows(kind, about)
        return bool(np.all(G[:, :3] @ step <= h + 1e-12))

    head_on = np.array([0.0, 0.0, -0.05]) - about  # the tip pushed straight back
    assert admissible("cap", head_on) and not admissible("body", head_on)
    pulled = np.array([0.01, 0.0, 0.005]) - about  # forward pull: 0.5 of the lateral > mu
    assert not admissible("cap", pulled) and not admissible("body", pulled)
    within = np.array([0.01, 0.0, 0.002]) - about  # forward 0.2 of the lateral < mu
    assert admissible("cap", within) and admissible("body", within)
    # A purely axial push has no lateral direction: the cap still bounds it (f . t <= 0).
    G, h = _cone_rows("cap", np.array([0.0, 0.0, -0.01]))
    assert len(G) == 1 and np.allclose(G[0, :3], [0.0, 0.0, 1.0])


def test_a_known_surface_overrides_the_cap():
    wall = Surface(point=[0.0, 0.0, 0.05], normal=[0.0, 0.0, -1.0], friction_coefficient=0.1)
    cones = Cones(0.3, (wall,), length=0.05)
    cones.cap_open = True
    assert cones.kind(np.array([0.0, 0.0, 0.05]), 0.05) == ConeKind.SURFACE
    assert cones.kind(np.array([0.0, 0.0, 0.5]), 0.05) == ConeKind.CAP
    assert cones.kind(np.array([0.0, 0.0, 0.5]), 0.04) == ConeKind.BODY
    assert cones.exact(np.array([[0.0, 0.0, 0.05]]), [0.05])[0].friction_coefficient == 0.1


def test_back2016_sweep_of_a_mostly_axial_tip_load_is_exact():
    # examples/inspect_sweep.py --preset back2016 --noise-free --tip-known: a fixed 16 mN tip
    # load while the soft tip bends toward 80 deg, so that the load turns from across the
    # tip to mostly along it (axial part -0.77 of the force at the end). Own-model data,
    # exact tensions: every frame ok, and every frame whose load a contact can apply (inside
    # the cap's set, f . t <= mu |f_perp|) is exact. At zero tension the load bends the tip so
    # far that it pulls it forward at 0.39 of its lateral part, beyond mu = 0.3: no wall
    # can do that, and the estimate is the nearest force that one can.
    example = runpy.run_path(str(ROOT / "examples" / "inspect_sweep.py"), run_name="sweep")
    _, results = example["sweep"]("back2016", 50, 11, None, None, noise=False, tip_known=True)
    mu = 0.3  # the observer's default friction coefficient [-]
    axial_parts = []
    for tension, eq, estimate in results:
        assert estimate.status is EstimateStatus.OK, f"T = {tension:.2f} N: {estimate.message}"
        force = eq.loads[0].force
        tangent = eq.rotations([eq.chain.catheter.length])[0][:, 2]
        axial = float(force @ tangent)
        lateral = float(np.linalg.norm(force - axial * tangent))
        axial_parts.append(axial / np.linalg.norm(force))
        error = np.linalg.norm(estimate.contacts[0].force - force)
        if axial <= mu * lateral:
            # Gauss-Newton's stopping test (chi^2 decrement 1e-4 of chi^2, floor 1e-16) ends
            # within 3e-6 N of the truth at the 0.05 1/m and 0.1 mm weights: 1e-5 N is 0.06 %.
            assert error < 1e-5, f"T = {tension:.2f} N: error {error:.2e} N"
        else:
            assert error < 0.1 * np.linalg.norm(force), f"T = {tension:.2f} N"
    assert axial_parts[-1] < -0.7, "the sweep must end with a mostly axial load"


def _weak_tip(axial_prior: bool, tip_cap: str = "auto") -> tuple[float, float, float]:
    """A nearly straight tip pushed sideways at the cap, seen by noisy positions."""
    catheter = presets.yaftian()
    chain = catheter.discretize(50)
    length = catheter.length
    tangent = chain.solve_statics([0.05, 0.0]).tangents([length])[0]
    truth = 0.05 * np.cross([0.0, 1.0, 0.0], tangent)
    eq = chain.solve_statics([0.05, 0.0], [PointLoad(length, truth)])
    s = np.linspace(length / 32, length, 32)
    rng = np.random.default_rng(9)
    shape = ShapeMeasurement(
        arc_lengths=s,
        positions=eq.positions(s) + rng.normal(scale=1e-4, size=(32, 3)),
        position_std=1e-4,
    )
    observer = ContactObserver(
        catheter,
        max_contacts=1,
        contact_locations=[length],
        axial_prior=axial_prior,
        tip_cap=tip_cap,
    )
    estimate = observer.estimate([0.05, 0.0], shape)
    assert estimate.status is EstimateStatus.OK, estimate.message
    contact = estimate.contacts[0]
    tangent = Configuration(chain, estimate.q).tangents([length])[0]  # the prior's tangent
    axial = float(contact.force @ tangent)
    return (
        axial,
        float(np.sqrt(tangent @ contact.force_covariance @ tangent)),
        float(np.linalg.norm(contact.force - axial * tangent)),
    )


def test_cap_keeps_the_body_prior_where_the_data_do_not_see_the_axial_part():
    # Positions of a nearly straight catheter barely see the axial force: the cap keeps the
    # body's hypothesis (its cone and prior) for the estimate. The data do not confirm it,
    # and the wall might push the tip back by any amount they cannot see: the covariance
    # claims what the data leave open (observer.covariance), as without the prior, far
    # wider than the cone.
    axial, axial_sd, lateral = _weak_tip(axial_prior=True)
    assert abs(axial) < 0.1 * lateral
    _, open_sd, _ = _weak_tip(axial_prior=False)
    assert axial_sd > 10 * 0.3 * lateral
    assert 0.95 < axial_sd / open_sd < 1.05, f"claimed {axial_sd:.3f} N, the data's {open_sd:.3f}"
    # Told that the side of the tip touches (tip_cap="body"), the cone is physics: the
    # covariance says how wide the prior is, widened at most to the cone's edge.
    axial, axial_sd, lateral = _weak_tip(axial_prior=True, tip_cap="body")
    assert abs(axial) < 0.1 * lateral
    assert 0.5 < axial_sd / (0.3 / np.sqrt(3) * lateral) <= np.sqrt(3) * (1.0 + 1e-9)
    # Without the prior the body's cone still bounds the axial part (the data never asked
    # for the cap), and its claimed spread is wider than the cone.
    axial, axial_sd, lateral = _weak_tip(axial_prior=False)
    assert abs(axial) <= 0.3 * lateral * (1 + 1e-6) and axial_sd > 0.3 * lateral


def test_cramer_rao_bound_is_the_covariance_of_an_efficient_fit():
    # On noise-free own-model data, with no prior and no active cone, the Gauss-Newton
    # covariance at the estimate is the inverse Fisher information at the truth.
    catheter = presets.back2016()
    length = catheter.length
    force = np.array([0.004, -0.006, -0.012])  # [N] mostly axial once the tip bends
    eq = catheter.discretize(50).solve_statics([0.5, 0.0, 0.2, 0.0], [PointLoad(length, force)])
    s_fbg = np.linspace(length / 64, length - length / 64, 32)
    shape = ShapeMeasurement(
        curvature_arc_lengths=s_fbg, curvatures=eq.curvatures(s_fbg)[:, :2], curvature_std=0.05
    )
    observer = ContactObserver(
        catheter, max_contacts=1, contact_locations=[length], axial_prior=False
    )
    tensions = np.array([0.5, 0.0, 0.2, 0.0])
    bound = cramer_rao_bound(observer, tensions, shape, [(length, force)])[0]
    estimate = observer.estimate(tensions, shape)
    assert estimate.status is EstimateStatus.OK, estimate.message
    np.testing.assert_allclose(estimate.contacts[0].force, force, atol=1e-6)
    # 1e-3: the estimate is 1e-6 N from the truth, where the sensitivities differ by that.
    np.testing.assert_allclose(estimate.contacts[0].force_covariance, bound, rtol=1e-3)
    unknown = cramer_rao_bound(observer, tensions, shape, [(length, force)], locations_known=False)
    assert np.trace(unknown[0]) >= np.trace(bound) * (1 - 1e-9), "a location unknown adds"


def test_cramer_rao_bound_rejects_bad_input():
    catheter = presets.back2016()
    observer = ContactObserver(catheter, max_contacts=1)
    s = np.linspace(0.005, catheter.length, 32)
    shape = ShapeMeasurement(arc_lengths=s, positions=np.zeros((32, 3)), position_std=1e-4)
    with pytest.raises(InputError, match="arc lengths"):
        cramer_rao_bound(observer, [0.1, 0, 0, 0], shape, [(2 * catheter.length, np.zeros(3))])
    with pytest.raises(InputError, match="tensions"):
        cramer_rao_bound(observer, [0.1, 0], shape, [(catheter.length, np.zeros(3))])


@pytest.mark.slow
def test_tip_pushed_into_random_walls_on_independent_data():
    # The Cosserat rod read by 32 FBG gratings, walls of random orientation (mu = 0.5): the
    # error per frame stays within what the covariance claims (99.9 % of a chi-square with
    # 3 degrees of freedom is 16.3), and the RMS within twice the Cramer-Rao bound.
    frames, _, _ = cap_scenarios.back_cap_frames(
        4, np.random.default_rng(11), positions=False, curvatures=True
    )
    catheter = scenarios.frictionless(presets.back2016())
    observer = ContactObserver(
        catheter,
        max_contacts=1,
        contact_locations=[catheter.length],
        friction_coefficient=cap_scenarios.WALL_FRICTION,
    )
    errors, bounds = [], []
    for frame in frames:
        estimate = observer.estimate(frame.tensions, frame.shape)
        assert estimate.status is EstimateStatus.OK, estimate.message
        contact = estimate.contacts[0]
        error = contact.force - frame.contacts[0][1]
        assert error @ np.linalg.solve(contact.force_covariance, error) < 16.3
        errors.append(error @ error)
        bound = cramer_rao_bound(observer, frame.true_tensions, frame.shape, frame.contacts)
        bounds.append(np.trace(bound[0]))
    assert np.sqrt(np.mean(errors)) <= 2.0 * np.sqrt(np.mean(bounds))


def test_tip_cap_setting_is_validated():
    catheter = presets.back2016()
    with pytest.raises(InputError, match="tip_cap"):
        ContactObserver(catheter, tip_cap="cap")
    assert ContactObserver(catheter, tip_cap="open").tip_cap == "open"


@pytest.mark.parametrize("tip_cap", ["open", "body"])
def test_tip_cap_modes_on_the_back2016_sweep(tip_cap):
    # "open": the cap's cone at once, no prior at the tip: exact wherever the load is a
    # possible contact force. "body": the tip is treated like the body (the behaviour before
    # the cap): the mostly axial loads at the end of the sweep lie outside its cone.
    catheter = presets.back2016()
    length = catheter.length
    chain = catheter.discretize(50)
    force = np.array([-0.015, 0.005, 0.0])  # [N] the example's load
    s = np.linspace(length / 32, length, 32)
    s_fbg = np.linspace(length / 64, length - length / 64, 32)
    observer = ContactObserver(
        catheter, max_contacts=1, contact_locations=[length], tip_cap=tip_cap
    )
    errors = []
    for tension in (0.4, 0.6, 0.8):  # [N] axial part -0.26, -0.55, -0.77 of the load
        eq = chain.solve_statics([tension, 0.0, 0.0, 0.0], [PointLoad(length, force)])
        shape = ShapeMeasurement(
            arc_lengths=s,
            positions=eq.positions(s),
            position_std=1e-4,
            curvature_arc_lengths=s_fbg,
            curvatures=eq.curvatures(s_fbg)[:, :2],
            curvature_std=0.05,
        )
        estimate = observer.estimate([tension, 0.0, 0.0, 0.0], shape)
        if tip_cap == "open":
            assert estimate.status is EstimateStatus.OK, estimate.message
        errors.append(np.linalg.norm(estimate.contacts[0].force - force))
    if tip_cap == "open":
        assert max(errors) < 1e-5, errors  # [N] Gauss-Newton's stopping test, as above
    else:
        assert errors[-1] > 1e-3, "the body's cone cannot hold a mostly axial load"


@pytest.mark.slow
def test_the_exact_cone_refinement_of_open_caps_does_not_fail_at_its_round_off():
    # The benchmark's stream of tips pushed into random walls from 32 positions (its draws:
    # 20 FBG frames first, then these), the cap open, the exact-cone NLP refinement. Its 20th
    # frame converged to a scaled KKT error of 1.0e-10, where the gradient's round-off stops
    # IPOPT short of its 1e-10 tolerance: it ended with Search_Direction_Becomes_Too_Small and
    # the frame was reported solver_failed. Every frame of the stream is a solved NLP now.
    rng = np.random.default_rng(2028)
    cap_scenarios.back_cap_frames(20, rng, positions=False, curvatures=True)
    frames, _, _ = cap_scenarios.back_cap_frames(20, rng)
    catheter = scenarios.frictionless(presets.back2016())
    observer = ContactObserver(
        catheter,
        max_contacts=1,
        contact_locations=[catheter.length],
        friction_coefficient=cap_scenarios.WALL_FRICTION,
        tip_cap="open",
        refinement="nlp",
    )
    for i, frame in enumerate(frames):
        tension_std = np.maximum(0.01 * frame.tensions, 1e-4)  # [N] the data's noise
        estimate = observer.estimate(frame.tensions, frame.shape, tension_std)
        assert estimate.status is EstimateStatus.OK, f"frame {i}: {estimate.message}"


def test_cramer_rao_bound_leaves_the_observers_tip_hypothesis_alone():
    # The bound is computed beside a stream (the benchmark does so every frame): it must not
    # close a cap the stream opened.
    catheter = presets.back2016()
    length = catheter.length
    observer = ContactObserver(catheter, max_contacts=1, contact_locations=[length])
    observer._cones.cap_open = True  # noqa: SLF001 (the state under test)
    s = np.linspace(length / 32, length, 32)
    eq = catheter.discretize(50).solve_statics([0.3, 0.0, 0.0, 0.0])
    shape = ShapeMeasurement(arc_lengths=s, positions=eq.positions(s), position_std=1e-4)
    cramer_rao_bound(observer, [0.3, 0.0, 0.0, 0.0], shape, [(length, [0.0, 0.0, -0.01])])
    assert observer._cones.cap_open  # noqa: SLF001
