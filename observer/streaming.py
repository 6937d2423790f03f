"""Streaming shortcut of the contact observer: frames fitted on reused linearizations.

A streaming frame whose contacts and sensors match a recent linearization (an
:class:`observer.anchor.Anchor`) is fitted on it: one small QP, no equilibrium solve. Each such
fit is checked a posteriori against the true model at its parameters
(:class:`observer.model_check.ModelCheck`), and kept only if the affine model's error would
move the estimate by at most ``linearization_tolerance`` standard deviations, if its
sensitivities are still those of the fit (the loads within 5 % of where they were computed,
:func:`observer.anchor.loads_close`) and if the fit explains the data. A failed check gives a
secant model through the true predictions (same sensitivities) for a second fit, then a
relinearization, then the full Gauss-Newton fit.
"""

from __future__ import annotations

import numpy as np

from models import PRBChain

from .affine_system import AffineSystems, System
from .anchor import Anchor, RecentAnchors, Truth, loads_close, make_anchor, secant_anchor
from .budget import FrameBudget
from .contact_search import ContactSearch
from .fit import Fit, FrameData, WarmStart
from .linearization import Linearization, Linearizer
from .measurement import MeasurementModel
from .model_check import ModelCheck

__all__ = ["LinearizationReuse"]

#: Relinearizations of a frame's shortcut before the full fit takes over, for contacts of
#: unknown place [-]: after a jump of the loads the first refit may move them beyond its
#: sensitivities, or a location onto the next link; a Gauss-Newton step or two more, each
#: checked, usually settle it (the full fit costs its contact search on top).
_RELINEARIZATIONS = 3


class LinearizationReuse:
    """Fits streaming frames on recent linearizations, checked against the true model.

    It holds the streaming state of the shortcut (the recent anchors) and the check
    functions; the observer passes it the pieces of the problem it needs.

    Args:
        chain: The observer's PRB chain.
        linearizer: Relinearizes at a fit whose affine model failed its check.
        systems: Builds and solves a frame's problem on an affine model.
        search: Tells whether the full search would keep a contact set.
        check: Evaluates the true model.
        merge_distance: Contacts farther apart than this are distinct [m].
        tolerance: The observer's ``linearization_tolerance`` [standard deviations].
        fixed_locations: Whether contact locations are known.
        max_contacts: The observer's ``max_contacts``: an unbudgeted frame that needs a check
            function not built yet builds those of every contact count up to it at once
            (:meth:`prepare`), so that a stream pays its builds in one frame, not in a
            spike each time the contact count first changes.
    """

    def __init__(
        self,
        chain: PRBChain,
        linearizer: Linearizer,
        systems: AffineSystems,
        search: ContactSearch,
        check: ModelCheck,
        merge_distance: float,
        tolerance: float,
        fixed_locations: bool,
        max_contacts: int = 0,
    ) -> None:
        self.chain = chain
        self.max_contacts = max_contacts
        self.linearizer = linearizer
        self.systems = systems
        self.search = search
        self.check = check
        self.anchors = RecentAnchors(merge_distance)
        self.tolerance = tolerance
        self.fixed_locations = fixed_locations
        #: Relinearizations one frame's shortcut may do before it gives up for the full fit
        #: (1: as before, for tests that compare). Known locations take one: the further
        #: rounds are for locations that reached a joint, and a refit at a known place that
        #: fails its check moved far, which the full fit's hypotheses (the tip's cap) decide.
        self.relinearizations = 1 if fixed_locations else _RELINEARIZATIONS
        #: Whether a first affine fit whose loads are beyond the anchor's sensitivities is
        #: relinearized at directly, without its consistent axial prior (``False``: as before,
        #: for tests that compare).
        self.predictor_only_far = True
        #: Where the last :meth:`fit` relinearized, if it then gave up: a start for the full
        #: fit closer to this frame's data than the previous frame's fit (its linearization
        #: is the linearizer's cached one).
        self.relinearized_at: WarmStart | None = None
        #: The last fit that passed its check but that the full search would change (its
        #: chi-square, Wald or merge tests): what :meth:`switched` starts from.
        self.rejected: Fit | None = None
        #: Whether :meth:`switched` tries the other contact set of a single known place
        #: (``False``: as before, for tests that compare).
        self.switches = True
        #: Linearizations the last :meth:`fit` evaluated (its relinearizations) [-].
        self.spent = 0

    def reset(self) -> None:
        """Forget the recent linearizations (the check functions stay: they need the chain only)."""
        self.anchors.clear()

    def remember(self, model: MeasurementModel, lin: Linearization, fit: Fit) -> None:
        """Keep the linearization of a full fit for the next frames."""
        self.anchors.keep(make_anchor(model, lin, fit, self.fixed_locations))

    def prepare(self, model: MeasurementModel, max_contacts: int) -> None:
        """Build the check functions of a sensor layout for 0 to ``max_contacts`` contacts."""
        for n_c in range(max_contacts + 1):
            self.check.function(model, n_c)

    def fit(
        self,
        frame: FrameData,
        warm: WarmStart,
        budget: FrameBudget | None = None,
        rounds: int | None = None,
    ) -> tuple[Fit, int] | None:
        """This frame's fit on a recent linearization and its linearizations, or ``None``.

        The frame is fitted on the most recently used linearization of its contacts and sensor
        layout, and the fit is checked a posteriori (:meth:`_check_affine`). If the check
        fails, the frame is refitted on a secant model through the true predictions at the
        fit, then relinearized at the fit (one equilibrium linearization, no iterations; a
        location stopped at a joint goes onto the link beyond it, and one stopped there from
        both sides is at its optimum), each fit checked again. ``None``: the full fit. A
        first fit whose loads moved beyond the anchor's sensitivities (a jump) cannot pass
        the check: it is relinearized at as it is, without repeating it for an axial prior
        consistent with its forces.

        With a frame ``budget``, the relinearization takes one of its linearizations (and is
        skipped if fewer than two are left: a full fit from there gets its first one free,
        cached, and one more), and a check function
        that is not built yet is not built in the frame (the shortcut is skipped; see
        :meth:`prepare`).

        ``rounds``: relinearizations allowed (default :attr:`relinearizations`); given, the
        set is a switched one (:meth:`switched`), whose rounds do not end at a refit that
        does not explain the data.
        """
        self.relinearized_at = None
        self.rejected = None
        self.spent = 0
        s = np.array(warm.arc_lengths)
        anchor = self.anchors.usable(frame.model.structure, s)
        if anchor is None:
            return None
        if not self.check.built(frame.model, len(s)):
            if budget is not None and budget.limited:
                return None
            # The stream's first use of this sensor layout: every count's check at once.
            self.prepare(frame.model, max(self.max_contacts, len(s)))
        system = self.systems.build(frame, anchor, warm)
        first = self.systems.linear_fit(frame, anchor, system)
        if first is None:
            return None
        if (
            self.predictor_only_far
            and not first.search_incomplete
            and not loads_close(first.theta, anchor.sensitivity_theta, len(s))
        ):
            # The loads jumped beyond the anchor's sensitivities: this fit cannot be accepted,
            # it only says where to relinearize, and needs no axial prior consistent with
            # its own forces (the refit on the new linearization gets one).
            fit, truth = first, None
        else:
            fitted = self.systems.consistent_fit(frame, anchor, warm, (first, system))
            if fitted is None:
                return None
            fit, system = fitted
            accepted, truth = self._check_affine(frame, anchor, fit)
            if accepted:
                self.anchors.keep(anchor)
                return self._held(frame, fit, 0)
        if truth is not None:  # (the loads are close: a truth was evaluated)
            # Secant update: the check has just evaluated the true predictions at the fit;
            # an affine model through them, with the same sensitivities, costs no
            # linearization, and the frame's problem only changes its data residual.
            secant = secant_anchor(anchor, truth)
            self.anchors.keep(secant)
            shifted = self.systems.shifted(frame, system, secant)
            refit = self.systems.linear_fit(frame, secant, shifted)
            if refit is not None and self._check_affine(frame, secant, refit)[0]:
                return self._held(frame, refit, 0)
        if budget is not None:
            if not budget.allows(2):
                return None
            budget.take()
        switched = rounds is not None
        rounds = self.relinearizations if rounds is None else rounds
        return self._relinearized(frame, warm, fit, system, budget, rounds, switched)

    def _held(self, frame: FrameData, fit: Fit, linearizations: int) -> tuple[Fit, int] | None:
        """``(fit, linearizations)`` if the full search would keep its contact set, else ``None``.

        A checked fit that the search would change is kept as :attr:`rejected`.
        """
        if self.search.holds(frame, fit):
            return fit, linearizations
        self.rejected = fit
        return None

    def switched(
        self, frame: FrameData, place: float, budget: FrameBudget | None = None
    ) -> tuple[Fit, int] | None:
        """The frame fitted with the other contact set of a single known place, or ``None``.

        After :meth:`fit` rejected a checked fit because the search would change its set,
        and a contact may act at one known place only (a tip contact at ``[L]``), the search
        has one move: with no contact, a fit that does not explain the data gets the contact
        at the place (it is proposed, fitted, and kept if its chi-square gain and its Wald
        test pass); with the contact, one that explains the data but whose force is not
        significant loses it. That set is fitted here on its own recent linearization (the
        contact's, from when it last touched), relinearized and checked like any frame
        (:meth:`fit`), and kept only if the search's tests would keep it: the tests of a
        full fit, without its 5-7 linearizations (the frames where a tip contact appears or
        vanishes). ``None``: the full fit decides.
        """
        rejected = self.rejected
        if not self.switches or rejected is None or not self.fixed_locations:
            return None
        explains = self.search.explains(frame, rejected)
        if rejected.arc_lengths:
            if not explains:
                return None  # more force than the place explains: the full fit decides
            warm = WarmStart(rejected.q, rejected.tensions, [], [])
        else:
            if explains:
                return None
            anchor = self.anchors.usable(frame.model.structure, np.array([place]))
            if anchor is None:
                return None  # the place never touched in this stream: the full fit builds it
            forces, _, _ = anchor.layout.unpack(anchor.theta)
            warm = WarmStart(rejected.q, rejected.tensions, [place], [forces[0]])
        relinearized_at, spent = self.relinearized_at, self.spent
        # The contact's last linearization is frames old: up to the rounds of unknown places.
        found = self.fit(frame, warm, budget, rounds=_RELINEARIZATIONS)
        if found is not None and not rejected.arc_lengths:
            gain = rejected.chi_square - found[0].chi_square
            if gain < self.search.tests.threshold(self.search.tests.per_contact):
                found = None  # the search would not add it
        if found is None:
            self.relinearized_at = relinearized_at  # where the full fit goes on from
            return None
        return found[0], found[1] + spent  # (the rejected set's linearizations too)

    def _relinearized(
        self,
        frame: FrameData,
        warm: WarmStart,
        fit: Fit,
        system: System,
        budget: FrameBudget | None,
        rounds: int,
        switched: bool = False,
    ) -> tuple[Fit, int] | None:
        """Relinearize at ``fit`` and fit the frame again on that, checked; or ``None``.

        A location that stopped at a joint goes onto the link beyond it (a point exactly at a
        joint belongs to the distal link). A refit that fails its check (a location stopped
        at a joint again, the loads moved beyond the new sensitivities, or the affine model's
        error too large) is relinearized at in turn, up to ``rounds`` times in all:
        Gauss-Newton steps, each checked against the true model, with the locations kept on
        their links. With a ``budget``, each round after the first takes one of its
        linearizations and needs three left. A refit that does not explain the data (its
        chi-square beyond the threshold: the contact set must change) ends the rounds, unless
        the set is a switched one (``switched``: its first refit starts from an old
        linearization, and only its converged fit tells). Returns the fit and its
        linearizations.
        """
        for done in range(rounds):
            if done and budget is not None:
                if not budget.allows(3):
                    return None
                budget.take()
            first = self.systems.stops(system, fit.arc_lengths)
            at = [
                float(np.nextafter(s, -np.inf)) if stop < 0 else s
                for s, stop in zip(fit.arc_lengths, first, strict=True)
            ]
            fit.arc_lengths = at
            lin = self.linearizer.linearize(frame, fit.q, fit.tensions, at, fit.forces)
            self.spent += 1
            if lin is None:
                return None
            self.relinearized_at = WarmStart(fit.q, fit.tensions, list(at), list(fit.forces))
            renewed = make_anchor(frame.model, lin, fit, self.fixed_locations)
            self.anchors.keep(renewed)
            fitted = self.systems.consistent_fit(frame, renewed, warm)
            if fitted is None:
                return None
            fit, system = fitted
            if fit.search_incomplete:
                # A location that stopped at a joint from one side and stops there again from
                # the other sits at a kink of the backbone: both links push it into the
                # joint, which is a local optimum. It is taken only in a smooth stream (loads
                # close to the warm start's): after a jump, a better place may lie links away
                # (positions alone leave a body contact's location with several local
                # optima), and the full fit, whose locations travel, decides.
                second = self.systems.stops(system, fit.arc_lengths)
                kinks = (first * second == -1) & np.isclose(at, fit.arc_lengths, rtol=0, atol=1e-9)
                if not loads_close(fit.theta, warm.theta, len(fit.arc_lengths)):
                    kinks[:] = False
                fit.search_incomplete = bool(np.any(second[~kinks]))
            if self._check_affine(frame, renewed, fit)[0]:
                return self._held(frame, fit, done + 1)
            if not switched and not self.search.explains(frame, fit):
                return None  # the contact set must change: the full fit's search decides
        return None

    def _check_affine(
        self, frame: FrameData, anchor: Anchor, fit: Fit
    ) -> tuple[bool, Truth | None]:
        """Does the affine model hold at this fit? If so, correct ``fit`` to the true model.

        The true model at the fit's parameters (:meth:`ModelCheck.truth`) is evaluated by one
        CasADi function of :class:`models.SymbolicChain` (the numeric model's numbers). The
        affine model holds if its prediction error moves the estimate by at most the
        tolerance (:func:`_shift`) and its sensitivities are still those of the fit
        (:func:`observer.anchor.loads_close`): equal values at one point do not make the fit
        a minimum of the true model if its slopes have changed since (a frame far from the
        last). The fit then reports the corrected joint angles and the true chi^2.

        The loads are compared first: a fit whose loads moved too far from the anchor's
        sensitivities fails whatever the true model says, and needs no evaluation of it (the
        usual case after a jump of the tensions or forces).

        Returns:
            Whether it holds, and the true model at the fit, or ``None`` where it could not
            be evaluated or was not needed (the loads moved too far).
        """
        if fit.search_incomplete:  # a location reached a joint, where the affine model ends
            return False, None
        # Set by AffineSystems.linear_fit: the affine predictions, sensitivities and residual.
        assert fit.predictions is not None and fit.sensitivity is not None
        assert fit.augmented_residual is not None
        model = frame.model
        theta = fit.theta
        if not loads_close(theta, anchor.sensitivity_theta, len(anchor.arc_lengths)):
            return False, None
        truth = self.check.truth(model, anchor, theta, fit.q)
        if truth is None:
            return False, None
        h = truth.h + anchor.C_times(truth.dq)
        shift = _shift(model, h - fit.predictions, fit.sensitivity, fit.normal_matrix)
        if not shift <= self.tolerance:
            return False, truth
        n_t = self.chain.catheter.n_tendons
        prior = fit.augmented_residual[model.size : model.size + n_t]
        error = model.weights * (h - model.targets)
        fit.q = fit.q + truth.dq
        fit.chi_square = float(error @ error + prior @ prior)
        fit.predictions = None
        # The true model's data residual, with the affine rows of the priors (the report's
        # covariance reads how far the axial prior pulled the fit: observer.covariance).
        fit.residual = error
        fit.augmented_residual = np.concatenate([error, fit.augmented_residual[model.size :]])
        return True, truth


def _shift(model: MeasurementModel, mismatch: np.ndarray, S: np.ndarray, N: np.ndarray) -> float:
    """Shift of a fit [standard deviations] that an error of its predictions causes.

    An error m of the (unweighted) predictions moves the least-squares estimate by
    N^-1 S^T W m, which is sqrt(m^T W S N^-1 S^T W m) standard deviations in the metric of
    its covariance N^-1.
    """
    b = S[: model.size].T @ (model.weights * mismatch)
    try:
        return float(np.sqrt(max(b @ np.linalg.solve(N, b), 0.0)))
    except np.linalg.LinAlgError:
        return np.inf
