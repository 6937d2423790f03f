"""Bounded work per frame: the observer's frame budget, the ``searching`` status, prepare().

Streams from a 64-link PRB chain with the sensors' noise (:func:`tests.scenarios.prb_stream`),
finer than the observers' 50 links, whose tensions and contacts jump between frames.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import presets
from observer import ContactObserver, EstimateStatus, InputError, ShapeMeasurement
from observer.linearization import Linearizer
from tests.scenarios import long_catheter, prb_stream


@pytest.fixture
def count_linearizations(monkeypatch):
    """Counts the equilibrium linearizations evaluated (cache hits excluded)."""
    calls = []
    evaluate = Linearizer._evaluate

    def counted(self, *args, **kwargs):
        calls.append(1)
        return evaluate(self, *args, **kwargs)

    monkeypatch.setattr(Linearizer, "_evaluate", counted)
    return calls


def _jumping_stream(rng, n_frames=24):
    """One unknown contact on the 120 mm catheter: off, on from frame 6, off from 18.

    The tension jumps by up to 20 % of its range (0.2-0.8 N) every frame, the force's
    magnitude by up to 20 % of 30-150 mN.
    """
    tension, magnitude = 0.5, 0.09
    tensions, contacts = [], []
    for i in range(n_frames):
        tension = float(np.clip(tension + rng.uniform(-0.12, 0.12), 0.2, 0.8))
        magnitude = float(np.clip(magnitude + rng.uniform(-0.024, 0.024), 0.03, 0.15))
        tensions.append([tension, 0.0])
        contacts.append([(0.086, magnitude * np.array([0.85, 0.53, 0.0]))] if 6 <= i < 18 else [])
    return prb_stream(long_catheter(), tensions, contacts, rng, curvatures=True), contacts


@pytest.mark.parametrize("budget", [2, 3, 5])
def test_no_frame_exceeds_its_budget(count_linearizations, budget):
    rng = np.random.default_rng(31)
    frames, _ = _jumping_stream(rng)
    observer = ContactObserver(long_catheter(), max_contacts=3, frame_budget=budget)
    observer.prepare(frames[0][1])
    for i, (tensions, shape) in enumerate(frames):
        count_linearizations.clear()
        estimate = observer.estimate(tensions, shape)
        assert len(count_linearizations) <= budget, (
            f"frame {i}: {len(count_linearizations)} linearizations for a budget of {budget}"
            f" ({estimate.status})"
        )
        if estimate.status is EstimateStatus.SEARCHING:
            assert "budget" in estimate.message


def test_a_time_limit_cuts_frames_to_two_linearizations(count_linearizations):
    # A frame time far below one linearization's: once an iteration's cost is measured (in
    # the first frame), every frame does the unconditional two (a step and the point it
    # reaches) and reports searching unless they sufficed.
    rng = np.random.default_rng(34)
    frames, _ = _jumping_stream(rng, n_frames=12)
    observer = ContactObserver(long_catheter(), max_contacts=3, frame_time=1e-9)
    observer.prepare(frames[0][1])
    for i, (tensions, shape) in enumerate(frames):
        count_linearizations.clear()
        estimate = observer.estimate(tensions, shape)
        if i >= 1:
            assert len(count_linearizations) <= 2, f"frame {i}: {len(count_linearizations)}"
        assert estimate.status in (
            EstimateStatus.SEARCHING,
            EstimateStatus.OK,
            EstimateStatus.NO_CONTACT,
        ), f"frame {i}: {estimate.status} {estimate.message}"


@pytest.mark.parametrize("budget", [2, 4])
def test_a_new_contact_is_confirmed_within_five_frames(budget):
    # A small budget makes the new contact's search span frames (status searching), and it
    # is confirmed (status ok, the force right) within five frames of its appearance.
    rng = np.random.default_rng(32)
    frames, contacts = _jumping_stream(rng)
    observer = ContactObserver(long_catheter(), max_contacts=3, frame_budget=budget)
    observer.prepare(frames[0][1])
    statuses, confirmed = [], None
    for i, (tensions, shape) in enumerate(frames):
        estimate = observer.estimate(tensions, shape)
        statuses.append(estimate.status)
        near = [c for c in estimate.contacts if abs(c.arc_length - 0.086) < 5e-3]
        if i >= 6 and confirmed is None and estimate.status is EstimateStatus.OK and near:
            confirmed = i
            # Across the catheter (base x-y, the backbone is near the z axis) within 10 mN of
            # a 30-150 mN force: its std is about 2 mN with FBG + positions. Along it (z),
            # weakly observed (std about 10 mN), within 3 of its reported standard deviations.
            error = near[0].force - contacts[i][0][1]
            assert np.linalg.norm(error[:2]) < 0.01, f"frame {i}: force error {error} N"
            std = np.sqrt(near[0].force_covariance[2, 2])
            assert abs(error[2]) < 3 * std, f"frame {i}: axial error {error[2]}, std {std}"
    assert EstimateStatus.SEARCHING in statuses, "the budget never cut a frame short"
    assert confirmed is not None and confirmed - 6 <= 5, f"confirmed at frame {confirmed}"
    for i in range(6):
        assert statuses[i] is not EstimateStatus.OK, f"frame {i} (free): {statuses[i]}"


def test_unbudgeted_observer_is_unchanged():
    # frame_budget=None is the observer as before: never searching, same numbers.
    rng = np.random.default_rng(33)
    frames, _ = _jumping_stream(rng, n_frames=10)
    plain = ContactObserver(long_catheter(), max_contacts=3)
    explicit = ContactObserver(long_catheter(), max_contacts=3, frame_budget=None)
    for tensions, shape in frames:
        first, second = plain.estimate(tensions, shape), explicit.estimate(tensions, shape)
        assert first.status is second.status and first.status is not EstimateStatus.SEARCHING
        np.testing.assert_array_equal(first.tensions, second.tensions)


def test_prepare_builds_what_frames_would_build():
    catheter = presets.yaftian()
    observer = ContactObserver(
        catheter, max_contacts=1, contact_locations=[catheter.length], frame_budget=4
    )
    s = np.linspace(catheter.length / 32, catheter.length, 32)
    shape = ShapeMeasurement(arc_lengths=s, positions=np.zeros((32, 3)), position_std=1e-4)
    model = observer._frame(np.zeros(2), shape, None).model
    checks = observer._reuse.check
    assert not checks.built(model, 1)
    observer.prepare(shape)
    assert checks.built(model, 0) and checks.built(model, 1)


def test_an_unbudgeted_stream_builds_every_check_at_its_first_need():
    # Without a budget the first frame that needs a check function (the second, on the
    # shortcut) builds those of every contact count, so a later change of the contact
    # count costs no build in its frame.
    catheter = presets.yaftian()
    observer = ContactObserver(catheter, max_contacts=2, n_links=20)
    s = np.linspace(catheter.length / 16, catheter.length, 16)
    shape = ShapeMeasurement(arc_lengths=s, positions=np.c_[0 * s, 0 * s, s], position_std=1e-4)
    model = observer._frame(np.zeros(2), shape, None).model
    checks = observer._reuse.check
    observer.estimate([0.0, 0.0], shape)
    assert not any(checks.built(model, n) for n in range(3)), "the first frame built a check"
    observer.estimate([0.0, 0.0], shape)
    assert all(checks.built(model, n) for n in range(3)), "not every count built at once"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"frame_budget": 1}, "frame_budget"),
        ({"frame_budget": 2.5}, "frame_budget"),
        ({"frame_budget": "4"}, "frame_budget"),
        ({"frame_budget": True}, "frame_budget"),
        ({"frame_budget": 4, "refinement": "nlp"}, "not budgeted"),
        ({"frame_time": 0.0}, "frame_time"),
        ({"frame_time": -1e-3}, "frame_time"),
        ({"frame_time": np.nan}, "frame_time"),
        ({"frame_time": "1 ms"}, "frame_time"),
        ({"frame_time": 0.005, "refinement": "nlp"}, "not budgeted"),
    ],
)
def test_bad_frame_budget_is_refused(kwargs, match):
    with pytest.raises(InputError, match=match):
        ContactObserver(presets.yaftian(), n_links=20, **kwargs)


def test_prepare_checks_its_shape():
    observer = ContactObserver(presets.yaftian(), n_links=20)
    with pytest.raises(InputError, match="shape"):
        observer.prepare("not a shape")  # type: ignore[arg-type]


@pytest.mark.parametrize("torsion", [True, False])
def test_candidate_sensitivities_are_the_jacobians_times_x(torsion):
    # The proposal's O(nv m) prefix sums must equal the Jacobians (tested against finite
    # differences in test_derivatives) times X, for points on every link, the base stub and
    # the tip, at a seeded random bent configuration; rounding only (1e-12 of the scale).
    from models import Configuration
    from observer.contact_search import _point_sensitivities

    catheter = presets.yaftian()
    chain = catheter.discretize(30, torsion=torsion)
    rng = np.random.default_rng(35)
    configuration = Configuration(chain, rng.normal(scale=0.2, size=chain.nv))
    s = np.concatenate([[0.0, 0.5 * chain.joint_arc_lengths[0]], chain.link_midpoints, [0.04]])
    X = rng.normal(size=(chain.nv, 7))
    expected = (configuration.position_jacobians(s).reshape(3 * len(s), chain.nv) @ X).T
    found = _point_sensitivities(chain, configuration, s, X)
    np.testing.assert_allclose(found, expected, rtol=0, atol=1e-12 * np.max(np.abs(expected)))


def test_the_budget_counts_evaluated_linearizations_only():
    # A fit that starts where the linearizer's cache stands (the previous stage's last
    # point) gets that linearization free: the budget spent must equal the equilibrium
    # evaluations done, cache hits excluded, on every frame of a jumping stream.
    from observer.budget import FrameBudget

    rng = np.random.default_rng(36)
    frames, _ = _jumping_stream(rng, n_frames=10)
    observer = ContactObserver(long_catheter(), max_contacts=3)
    linearizer, solver = observer._linearizer, observer._solver
    evaluated = []
    evaluate = linearizer._evaluate

    def counted(*args, **kwargs):
        evaluated.append(1)
        return evaluate(*args, **kwargs)

    linearizer._evaluate = counted  # type: ignore[method-assign]
    q, tensions = observer.chain.neutral(), np.array(frames[0][0], dtype=float)
    for i, (measured, shape) in enumerate(frames):
        frame = observer._frame(measured, shape, None)
        linearizer.linearize(frame, q, tensions, [], [])  # the point is cached now
        evaluated.clear()
        budget = FrameBudget(4)
        fit = solver.fit(frame, q, tensions, [], [], budget=budget)
        assert budget.spent == len(evaluated), (
            f"frame {i}: {budget.spent} counted, {len(evaluated)} evaluated"
        )
        assert len(evaluated) <= 4, f"frame {i}: {len(evaluated)} evaluations, budget 4"
        q, tensions = fit.q, fit.tensions


def test_skipping_the_true_model_for_far_loads_changes_no_estimate(monkeypatch):
    # The streaming shortcut compares the loads with the anchor's before it evaluates the
    # true model (a fit whose loads moved too far fails either way). Evaluating the true
    # model first, as before, must give the same estimates on a jumping stream, bit for bit,
    # with more evaluations of the true model.
    from observer import streaming
    from observer.model_check import ModelCheck

    def truth_first(self, frame, anchor, fit):
        if fit.search_incomplete:
            return False, None
        model = frame.model
        theta = fit.theta
        truth = self.check.truth(model, anchor, theta, fit.q)
        if truth is None:
            return False, None
        h = truth.h + anchor.C_times(truth.dq)
        shift = streaming._shift(model, h - fit.predictions, fit.sensitivity, fit.normal_matrix)
        close = streaming.loads_close(theta, anchor.sensitivity_theta, len(anchor.arc_lengths))
        if not shift <= self.tolerance or not close:
            # (The caller made a secant of a truth only where the loads were close.)
            return False, truth if close else None
        n_t = self.chain.catheter.n_tendons
        prior = fit.augmented_residual[model.size : model.size + n_t]
        error = model.weights * (h - model.targets)
        fit.q = fit.q + truth.dq
        fit.chi_square = float(error @ error + prior @ prior)
        fit.predictions = fit.sensitivity = fit.augmented_residual = None
        return True, truth

    rng = np.random.default_rng(37)
    frames, _ = _jumping_stream(rng, n_frames=16)
    truths = []
    truth = ModelCheck.truth

    def counted(self, *args, **kwargs):
        truths.append(1)
        return truth(self, *args, **kwargs)

    monkeypatch.setattr(ModelCheck, "truth", counted)
    runs = []
    for reference in (False, True):
        if reference:
            monkeypatch.setattr(streaming.LinearizationReuse, "_check_affine", truth_first)
        observer = ContactObserver(long_catheter(), max_contacts=3)
        # (Every first fit checked: the far predictor would skip the check of a jump's.)
        observer._reuse.predictor_only_far = False
        observer.prepare(frames[0][1])
        truths.clear()
        runs.append(([observer.estimate(t, shape) for t, shape in frames], len(truths)))
    (fast, n_fast), (reference_run, n_reference) = runs
    for i, (a, b) in enumerate(zip(fast, reference_run, strict=True)):
        assert a.status is b.status, f"frame {i}: {a.status} vs {b.status}"
        assert a.linearized == b.linearized, f"frame {i}"
        np.testing.assert_array_equal(a.tensions, b.tensions, err_msg=f"frame {i}")
        assert len(a.contacts) == len(b.contacts), f"frame {i}"
        for c, d in zip(a.contacts, b.contacts, strict=True):
            np.testing.assert_array_equal(c.force, d.force, err_msg=f"frame {i}")
            assert c.arc_length == d.arc_length, f"frame {i}"
    assert n_fast < n_reference, f"{n_fast} evaluations of the true model, before {n_reference}"


def test_relinearizing_at_a_far_predictor_agrees_with_a_consistent_one():
    # After a jump, the shortcut's first affine fit only says where to relinearize: it is
    # no longer repeated for an axial prior consistent with its forces. The estimates must
    # agree with those of the consistent predictor (the switch off): the same statuses and
    # contacts, forces within 0.3 of their reported standard deviations (each verified fit
    # lies within 0.1 of the model's optimum: linearization_tolerance), on a jumping stream.
    rng = np.random.default_rng(38)
    frames, _ = _jumping_stream(rng, n_frames=20)
    runs = []
    for far in (True, False):
        observer = ContactObserver(long_catheter(), max_contacts=3)
        observer._reuse.predictor_only_far = far
        observer.prepare(frames[0][1])
        runs.append([observer.estimate(t, shape) for t, shape in frames])
    compared = 0
    for i, (a, b) in enumerate(zip(*runs, strict=True)):
        assert a.status is b.status, f"frame {i}: {a.status} vs {b.status}"
        assert len(a.contacts) == len(b.contacts), f"frame {i}"
        for c, d in zip(a.contacts, b.contacts, strict=True):
            difference = c.force - d.force
            distance = np.sqrt(difference @ np.linalg.solve(d.force_covariance, difference))
            assert distance < 0.3, f"frame {i}: forces {distance:.3f} std apart"
            compared += 1
    assert compared >= 8, f"only {compared} contacts compared"


def test_a_time_budget_times_evaluated_iterations_only(monkeypatch):
    # With frame_time, the cost of an iteration is timed between linearizations; a cached
    # linearization (skip) ends the iteration before it but starts none, and the frame's
    # end (finish) times its last one. A fake clock makes the durations exact.
    from observer import budget as budget_module

    clock = [0.0]
    monkeypatch.setattr(budget_module.time, "perf_counter", lambda: clock[0])
    budget = budget_module.FrameBudget(None, seconds=1.0)
    budget.take()  # iteration 1 starts
    clock[0] += 0.004
    budget.take()  # iteration 1 took 4 ms; iteration 2 starts
    assert budget.iteration_cost == pytest.approx(0.004)
    clock[0] += 0.006
    budget.skip()  # iteration 2 took 6 ms; a cached one starts (not timed)
    expected = 0.7 * 0.004 + 0.3 * 0.006  # the running estimate's weights
    assert budget.iteration_cost == pytest.approx(expected)
    clock[0] += 0.0001
    budget.take()  # the cached iteration's 0.1 ms is not an iteration's cost
    assert budget.iteration_cost == pytest.approx(expected)
    assert budget.spent == 3, "three linearizations taken, the cached one not counted"
    clock[0] += 0.005
    budget.finish()
    assert budget.iteration_cost == pytest.approx(0.7 * expected + 0.3 * 0.005)
    # Without a deadline nothing is timed.
    plain = budget_module.FrameBudget(4)
    plain.take()
    plain.skip()
    plain.finish()
    assert plain.iteration_cost == 0.0 and plain.spent == 1


def test_further_relinearizations_agree_with_the_full_fit():
    # A shortcut refit that fails its check is relinearized at again (up to three rounds)
    # before the full Gauss-Newton fit takes over. Where that saves the full fit, the
    # estimate must agree with it (one round only, the switch off): the same statuses and
    # contacts, forces within 0.3 of their reported standard deviations (both within 0.1
    # of the optimum: linearization_tolerance and Gauss-Newton's convergence), on a jumping
    # stream where at least one frame takes the further rounds.
    rng = np.random.default_rng(38)
    frames, _ = _jumping_stream(rng, n_frames=24)
    runs = []
    for rounds in (3, 1):
        observer = ContactObserver(long_catheter(), max_contacts=3)
        observer._reuse.relinearizations = rounds
        observer.prepare(frames[0][1])
        runs.append([observer.estimate(t, shape) for t, shape in frames])
    saved = 0
    for i, (a, b) in enumerate(zip(*runs, strict=True)):
        assert a.status is b.status, f"frame {i}: {a.status} vs {b.status}"
        assert len(a.contacts) == len(b.contacts), f"frame {i}"
        saved += a.linearized and not b.linearized
        for c, d in zip(a.contacts, b.contacts, strict=True):
            difference = c.force - d.force
            distance = np.sqrt(difference @ np.linalg.solve(d.force_covariance, difference))
            assert distance < 0.3, f"frame {i}: forces {distance:.3f} std apart"
    assert saved >= 1, "no frame took the further relinearizations"
