"""Streaming shortcut of the contact observer: frames fitted on reused linearizations.

A linearization of the observer's fit (the equilibrium sensitivities at an estimate) makes
the predictions affine in the parameters (an :class:`Anchor`). A streaming frame whose
contacts and sensors match a recent anchor is fitted on it: one small QP, no equilibrium
solve. Each such fit is checked a posteriori against the true model at its parameters
(the equilibrium residual and the kinematics, one CasADi function of
:class:`models.SymbolicChain`, evaluated through :class:`observer.buffered.BufferedFunction`),
and kept only if the affine model's error would move the estimate by at most
``linearization_tolerance`` standard deviations, if its sensitivities are still those of the
fit (the loads within ``_SECANT_CHANGE`` of where they were computed) and if the fit explains
the data. A failed check gives a secant model through the true predictions (same
sensitivities) for a second fit, then a relinearization, then the full Gauss-Newton fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from models import Catheter, PRBChain, SymbolicChain, TangentFactor

from ._fit import AXIAL_PRIOR_FLOOR, Fit, State, bounded, pack, unpack
from .buffered import BufferedFunction
from .measurement import MeasurementModel
from .qp import QPSolver

#: Recent linearizations kept for reuse in streaming [-].
_ANCHORS = 4
#: Largest relative change of the loads (forces and tensions, Euclidean) over which a
#: linearization's sensitivities are trusted [-]: it shifts an estimate by about as many
#: standard deviations.
_SECANT_CHANGE = 0.05
#: ... relative to at least this load [N].
_SECANT_FLOOR = 0.01
#: Largest relative change of a contact's lateral force (which scales its axial prior) between
#: the point the prior is linearized about and the fit [-] ...
_PRIOR_TOLERANCE = 0.05
#: ... enforced by this many affine fits at most, each about the previous one's forces [-].
_PRIOR_REPEATS = 3


@dataclass
class Anchor:
    """A linearization reused across streaming frames: predictions affine in the parameters.

    Parameters theta = (f_1, s_1, ..., f_n, s_n, T). At the point (q_b, theta_b), with the
    equilibrium residual correction Z_r = H^-1 r and Z_G = H^-1 dr/dtheta, the equilibrium is
    q(theta) = q_b - Z_r - Z_G (theta - theta_b) and the predictions are
    h(theta) = h(q_b) - C Z_r - C Z_G (theta - theta_b), to first order.
    """

    structure: bytes  # MeasurementModel.structure it was made for
    theta: np.ndarray  # (p,)
    arc_lengths: np.ndarray  # contact arc lengths at the point [m]
    q: np.ndarray  # q_b - Z_r [rad]
    dq: np.ndarray  # -Z_G (nv, p)
    h: np.ndarray  # h(q_b), unweighted (size,)
    correction: np.ndarray  # -C Z_r (size,)
    D: np.ndarray  # -C Z_G (size, p); zero columns for known locations
    tip_rotation: np.ndarray  # at q_b (3, 3)
    tangents: list
    points: np.ndarray  # contact positions at the point (n_c, 3) [m]
    point_rates: np.ndarray  # their derivatives (n_c, 3, p)
    C: np.ndarray  # dh/dq at q_b, unweighted (size, nv)
    factor: TangentFactor  # factorization of the tangent H at q_b
    sensitivity_theta: np.ndarray  # theta where D, dq, C and H were evaluated


@dataclass
class System:
    """A streaming frame's least-squares problem on an affine model, about its warm start.

    Minimize ||e0 + S step||^2 subject to G step <= g and lb <= step <= ub (the normal
    matrix N = S^T S); the locations stay on the links of [low, high] [m].
    """

    theta: np.ndarray  # the warm start's parameters (p,)
    h: np.ndarray  # affine predictions there, unweighted (size,)
    S: np.ndarray  # weighted sensitivities: data, tension prior, axial prior rows
    e0: np.ndarray  # weighted residual at theta, same rows
    N: np.ndarray  # (p, p)
    G: np.ndarray | None  # linearized cones
    g: np.ndarray | None
    lb: np.ndarray  # step bounds (p,)
    ub: np.ndarray
    low: np.ndarray | None  # link spans of the locations [m], None for known locations
    high: np.ndarray | None


@dataclass
class Truth:
    """The true model at a parameter vector, evaluated about an anchor (see ``_truth``)."""

    theta: np.ndarray  # the parameters (p,)
    h: np.ndarray  # predictions h(q) at the affine model's joint angles, unweighted (size,)
    dq: np.ndarray  # equilibrium correction -H^-1 r [rad] (nv,)
    q: np.ndarray  # the affine model's joint angles [rad] (nv,)
    tip_rotation: np.ndarray  # (3, 3), tip to base
    tangents: np.ndarray  # contact tangents (n_c, 3)
    points: np.ndarray  # contact points (n_c, 3) [m]


class LinearizationReuse:
    """The streaming shortcut, mixed into :class:`observer.ContactObserver`.

    It keeps, per observer, the recent anchors (``_anchors``) and the check functions
    (``_check_functions``, built on ``_symbolic``), and uses the observer's settings
    (``chain``, ``catheter``, ``qp``, ``gravity``, ``merge_distance``, ``fixed_locations``,
    ``linearization_tolerance``) and pieces of its fit: ``_linearize``, ``_axial_prior``,
    ``_cone_constraints``, ``_link_span`` and ``_contacts_hold``.
    """

    # The observer's, for the type checker.
    chain: PRBChain
    catheter: Catheter
    qp: QPSolver
    gravity: np.ndarray | None
    merge_distance: float
    fixed_locations: bool
    linearization_tolerance: float

    if TYPE_CHECKING:

        def _linearize(self, context, q, tensions, arc_lengths, forces) -> dict | None: ...  # noqa: ANN001, D102
        def _axial_prior(
            self, forces, tangents, points, arc_lengths
        ) -> tuple[np.ndarray, np.ndarray]: ...  # noqa: ANN001, D102
        def _cone_constraints(self, forces, tangents, points, n_params) -> tuple: ...  # noqa: ANN001, D102
        def _link_span(self, arc_lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...  # noqa: D102
        def _contacts_hold(self, context, fit: Fit) -> bool: ...  # noqa: ANN001, D102

    def __init__(self) -> None:
        self._anchors: list[Anchor] = []  # recent linearizations, most recently used first
        self._symbolic: SymbolicChain | None = None  # for the check functions
        self._check_functions: dict = {}

    def _make_anchor(self, model: MeasurementModel, lin: dict, fit: Fit) -> Anchor:
        """The affine model of the predictions around a linearization point."""
        n_c = len(fit.arc_lengths)
        C, ZG = lin["C"], lin["ZG"]
        D = -C @ ZG
        dq = -ZG
        if self.fixed_locations:
            D[:, 3 : 4 * n_c : 4] = 0.0
            dq = dq.copy()
            dq[:, 3 : 4 * n_c : 4] = 0.0
        rates = np.einsum("cij,jp->cip", lin["contact_jacobians"], dq)
        for c in range(n_c):
            if not self.fixed_locations:
                rates[c, :, 4 * c + 3] += lin["tangents"][c]
        theta = pack(fit.forces, fit.arc_lengths, fit.tensions)
        return Anchor(
            structure=model.structure,
            theta=theta,
            arc_lengths=np.array(fit.arc_lengths),
            q=fit.q - lin["Zr"],
            dq=dq,
            h=lin["h"],
            correction=-C @ lin["Zr"],
            D=D,
            tip_rotation=lin["configuration"].tip_rotation,
            tangents=list(lin["tangents"]),
            points=np.array(lin["points"]).reshape(n_c, 3),
            point_rates=rates,
            C=C,
            factor=lin["factor"],
            sensitivity_theta=theta,
        )

    @staticmethod
    def _anchor_predictions(anchor: Anchor, model: MeasurementModel) -> np.ndarray:
        """Unweighted predictions at the anchor's point for this frame's measurement."""
        h = anchor.h.copy()
        rows = model.rotation_rows
        if len(rows):
            h[rows] = model.rotation_residual(anchor.tip_rotation)
        return h + anchor.correction

    def _reuse_linearization(self, context, state: State) -> tuple[Fit, int] | None:  # noqa: ANN001
        """This frame's fit on a recent linearization, or ``None`` for a full fit.

        The frame is fitted on the most recently used linearization of its contacts and sensor
        layout, and the fit is checked a posteriori (:meth:`_check_affine`). If the check
        fails, the frame is refitted on a secant model through the true predictions at the
        fit, then relinearized at the fit (one equilibrium linearization, no iterations; a
        location stopped at a joint goes onto the link beyond it, and one stopped there from
        both sides is at its optimum), each fit checked again.
        """
        s = np.array(state.arc_lengths)
        usable = [a for a in self._anchors if self._same_family(a, context.model.structure, s)]
        if not usable:
            return None
        anchor = usable[0]
        fitted = self._consistent_fit(context, anchor, state)
        if fitted is None:
            return None
        fit, system = fitted
        accepted, truth = self._check_affine(context, anchor, fit)
        if accepted:
            self._keep_anchor(anchor)
            return (fit, 0) if self._contacts_hold(context, fit) else None
        if truth is not None and self._sensitivities_hold(anchor, truth.theta):
            # Secant update: the check has just evaluated the true predictions at the fit;
            # an affine model through them, with the same sensitivities, costs no
            # linearization, and the frame's problem only changes its data residual.
            secant = self._secant_anchor(anchor, truth)
            self._keep_anchor(secant)
            refit = self._linear_fit(context, secant, self._shifted_system(context, system, secant))
            if refit is not None and self._check_affine(context, secant, refit)[0]:
                return (refit, 0) if self._contacts_hold(context, refit) else None
        # Relinearize at the fit; a location that stopped at a joint goes onto the link
        # beyond it (a point exactly at a joint belongs to the distal link).
        first = self._stops(system, fit.arc_lengths)
        at = [
            float(np.nextafter(s, -np.inf)) if stop < 0 else s
            for s, stop in zip(fit.arc_lengths, first, strict=True)
        ]
        fit.arc_lengths = at
        lin = self._linearize(context, fit.q, fit.tensions, at, fit.forces)
        if lin is None:
            return None
        renewed = self._make_anchor(context.model, lin, fit)
        self._keep_anchor(renewed)
        fitted = self._consistent_fit(context, renewed, state)
        if fitted is None:
            return None
        fit, system = fitted
        if fit.search_incomplete:
            # A location that stopped at a joint from one side and stops there again from the
            # other sits at a kink of the backbone: both links push it into the joint, which
            # is a local optimum. It is taken only in a smooth stream (loads close to the
            # warm start's): after a jump, a better place may lie links away (positions
            # alone leave a body contact's location with several local optima), and the full
            # fit, whose locations travel, decides.
            second = self._stops(system, fit.arc_lengths)
            kinks = (first * second == -1) & np.isclose(at, fit.arc_lengths, rtol=0, atol=1e-9)
            warm = pack(state.forces, state.arc_lengths, state.tensions)
            theta = pack(fit.forces, fit.arc_lengths, fit.tensions)
            if not _loads_close(theta, warm, len(fit.arc_lengths)):
                kinks[:] = False
            fit.search_incomplete = bool(np.any(second[~kinks]))
        if not self._check_affine(context, renewed, fit)[0]:
            return None
        return (fit, 1) if self._contacts_hold(context, fit) else None

    def _check_function(self, model: MeasurementModel, n_contacts: int) -> BufferedFunction:
        """CasADi function (q, T, forces, arc lengths, links) -> the true model's numbers, kept.

        Its outputs: the equilibrium residual, the predictions (input of
        :meth:`MeasurementModel.values_from`), and the contacts' points and tangents. The
        contacts' links are an input (:meth:`models.SymbolicChain.selected_residual_function`),
        so there is one function per number of contacts and measurement layout: a contact
        that moves to another link needs no new one (a build takes about 0.1 s).
        """
        key = (n_contacts, model.structure)
        function = self._check_functions.get(key)
        if function is None:
            if self._symbolic is None:
                self._symbolic = SymbolicChain(self.chain)
            sym = self._symbolic
            q = ca.SX.sym("q", self.chain.nv)
            tensions = ca.SX.sym("T", self.catheter.n_tendons)
            forces = ca.SX.sym("f", 3, n_contacts)
            s = ca.SX.sym("s", n_contacts)
            links = ca.SX.sym("links", self.chain.n_links + 1, n_contacts)
            selected = sym.selected_residual_function(n_contacts, gravity=self.gravity)
            residual, points, tangents = selected(q, tensions, forces, s, links)
            predictions = model.prediction_function(sym)(q)
            # One flat expression graph; common subexpressions (the link frames, shared by
            # the residual and the predictions) are evaluated once.
            function = BufferedFunction(
                [q, tensions, forces, s, links], [residual, predictions, tangents, points], "check"
            )
            self._check_functions = bounded(self._check_functions, key, function)
        return function

    def _truth(self, context, anchor: Anchor, theta: np.ndarray, q: np.ndarray) -> Truth | None:  # noqa: ANN001
        """The true model at parameters ``theta``, from the affine model's joint angles ``q``.

        The equilibrium residual r of ``q`` gives the correction dq = -H^-1 r (the anchor's
        factorization) and the predictions h(q) + C dq follow from the kinematics: the true
        model to second order in the correction. ``None`` where it cannot be evaluated.
        """
        n_c = (len(theta) - self.catheter.n_tendons) // 4
        forces, arc_lengths, tensions = unpack(theta, n_c)
        function = self._check_function(context.model, n_c)
        # The links carrying the contacts, one-hot (row 0: the base stub).
        links = np.zeros((self.chain.n_links + 1, n_c))
        links[self.chain.link_index(np.asarray(arc_lengths)) + 1, np.arange(n_c)] = 1.0
        out = function(q, tensions, np.ravel(forces), arc_lengths, links)
        if out is None:
            return None
        r, raw, tangents, points = out
        h_q = context.model.values_from(raw)
        try:
            dq = anchor.factor.solve(-r)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(dq)) or not np.all(np.isfinite(h_q)):
            return None
        rows = context.model.rotation_rows
        rotation = raw[-9:].reshape(3, 3, order="F") if len(rows) else anchor.tip_rotation
        return Truth(
            theta=theta,
            h=h_q,
            dq=dq,
            q=q.copy(),
            tip_rotation=rotation,
            tangents=tangents.reshape(n_c, 3),
            points=points.reshape(n_c, 3),
        )

    def _sensitivities_hold(self, anchor: Anchor, theta: np.ndarray) -> bool:
        """Are the anchor's sensitivities still good at parameters ``theta``?

        They change with the loads (the load and tendon stiffness are linear in them): a
        relative change of the forces and tensions eps since they were computed shifts the
        estimate by about eps standard deviations (the change of the sensitivities, against
        the fit's residual). They are kept up to ``_SECANT_CHANGE``.
        """
        return _loads_close(theta, anchor.sensitivity_theta, len(anchor.arc_lengths))

    def _secant_anchor(self, anchor: Anchor, truth: Truth) -> Anchor:
        """An affine model through the true predictions ``truth``, sensitivities kept.

        Tangents and points are those of the affine model's joint angles (first order in the
        equilibrium correction, which is small where the secant is used).
        """
        n_c = len(truth.points)
        return replace(
            anchor,
            theta=truth.theta,
            arc_lengths=truth.theta[3 : 4 * n_c : 4].copy(),
            q=truth.q + truth.dq,
            h=truth.h,
            correction=anchor.C @ truth.dq,
            tip_rotation=truth.tip_rotation,
            tangents=list(truth.tangents),
            points=truth.points,
        )

    def _same_family(self, anchor: Anchor, structure: bytes, arc_lengths: np.ndarray) -> bool:
        """Is ``anchor`` made for this sensor layout and these contacts, in this order?

        Each contact must lie within the merge distance of its counterpart (contacts are
        farther apart than that).
        """
        return (
            anchor.structure == structure
            and len(anchor.arc_lengths) == len(arc_lengths)
            and bool(np.all(np.abs(anchor.arc_lengths - arc_lengths) < self.merge_distance))
        )

    def _keep_anchor(self, anchor: Anchor) -> None:
        """Put a linearization first among the recent ones (at most ``_ANCHORS``).

        It replaces the one of its family (:meth:`_same_family`): the list keeps one per
        contact set and sensor layout in use, so that a contact that comes and goes, or
        sensors that alternate, find theirs again.
        """
        rest = [
            a
            for a in self._anchors
            if not self._same_family(a, anchor.structure, anchor.arc_lengths)
        ]
        self._anchors = [anchor, *rest][:_ANCHORS]

    def _check_affine(self, context, anchor: Anchor, fit: Fit) -> tuple[bool, Truth | None]:  # noqa: ANN001
        """Does the affine model hold at this fit? If so, correct ``fit`` to the true model.

        The true model at the fit's parameters (:meth:`_truth`) is evaluated by one CasADi
        function of :class:`models.SymbolicChain` (the numeric model's numbers). The affine
        model holds if its prediction error moves the estimate by at most the tolerance
        (:meth:`_shift`) and its sensitivities are still those of the fit
        (:meth:`_sensitivities_hold`): equal values at one point do not make the fit a
        minimum of the true model if its slopes have changed since (a frame far from the
        last). The fit then reports the corrected joint angles and the true chi^2.

        Returns:
            Whether it holds, and the true model at the fit, or ``None`` where it could not
            be evaluated.
        """
        if fit.search_incomplete:  # a location reached a joint, where the affine model ends
            return False, None
        # Set by _linear_fit: the affine predictions, sensitivities and residual.
        assert fit.residual is not None and fit.sensitivity is not None
        assert fit.augmented_residual is not None
        model = context.model
        theta = pack(fit.forces, fit.arc_lengths, fit.tensions)
        truth = self._truth(context, anchor, theta, fit.q)
        if truth is None:
            return False, None
        h = truth.h + anchor.C @ truth.dq
        # fit.residual holds the affine predictions here.
        shift = self._shift(model, h - fit.residual, fit.sensitivity, fit.normal_matrix)
        if not shift <= self.linearization_tolerance or not self._sensitivities_hold(anchor, theta):
            return False, truth
        prior = fit.augmented_residual[model.size : model.size + self.catheter.n_tendons]
        error = model.weights * (h - model.targets)
        fit.q = fit.q + truth.dq
        fit.chi_square = float(error @ error + prior @ prior)
        fit.residual = fit.sensitivity = fit.augmented_residual = None
        return True, truth

    @staticmethod
    def _shift(
        model: MeasurementModel, mismatch: np.ndarray, S: np.ndarray, N: np.ndarray
    ) -> float:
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

    def _affine_system(self, context, anchor: Anchor, state: State) -> System:  # noqa: ANN001
        """The frame's least-squares problem on the affine model of ``anchor``, about ``state``.

        The axial prior and the cones are linearized about the warm start's forces, with the
        anchor's tangents; the locations are bounded to the anchor's links.
        """
        model = context.model
        n_c, n_t = len(state.arc_lengths), self.catheter.n_tendons
        n_p = 4 * n_c + n_t
        theta = pack(state.forces, state.arc_lengths, state.tensions)
        w = model.weights
        h = self._anchor_predictions(anchor, model) + anchor.D @ (theta - anchor.theta)
        prior = (state.tensions - context.tensions) / context.tension_std
        S = np.zeros((model.size + n_t, n_p))
        S[: model.size] = w[:, None] * anchor.D
        S[model.size :, 4 * n_c :] = np.diag(1.0 / context.tension_std)
        e0 = np.concatenate([w * (h - model.targets), prior])
        rows, values = self._axial_prior(
            state.forces, anchor.tangents, anchor.points, state.arc_lengths
        )
        S = np.vstack([S, rows])
        e0 = np.concatenate([e0, values])
        N = S.T @ S
        lb = np.full(n_p, -np.inf)
        ub = np.full(n_p, np.inf)
        k = np.arange(n_c) * 4 + 3
        low = high = None
        if self.fixed_locations:
            N[k, :] = N[:, k] = 0.0
            N[k, k] = 1.0
            lb[k] = ub[k] = 0.0
        else:
            low, high = self._link_span(anchor.arc_lengths)
            lb[k] = low - np.array(state.arc_lengths)
            ub[k] = high - np.array(state.arc_lengths)
        lb[4 * n_c :] = -state.tensions
        G, g = self._cone_constraints(state.forces, anchor.tangents, anchor.points, n_p)
        return System(theta, h, S, e0, N, G, g, lb, ub, low, high)

    def _consistent_fit(self, context, anchor: Anchor, state: State) -> tuple[Fit, System] | None:  # noqa: ANN001
        """The frame's affine fit, with the axial prior and the cones at its own forces.

        They are linearized about the warm start's forces, but the prior's width scales with
        the lateral force, which may jump between frames (tripled from 20 to 60 mN, the
        prior would be three times too tight, in the fit and in its covariance). While a
        contact's lateral force at the fit differs from the warm start's by more than
        ``_PRIOR_TOLERANCE``, the system is expanded about the fit and solved again.
        """
        system = self._affine_system(context, anchor, state)
        for _ in range(_PRIOR_REPEATS):
            fit = self._linear_fit(context, anchor, system)
            if fit is None:
                return None
            before, _, _ = unpack(system.theta, len(fit.forces))
            if all(
                _prior_holds(old, new, tangent)
                for old, new, tangent in zip(before, fit.forces, anchor.tangents, strict=True)
            ):
                return fit, system
            system = self._affine_system(
                context, anchor, State(fit.q, fit.tensions, fit.arc_lengths, fit.forces)
            )
        return None

    def _shifted_system(self, context, system: System, anchor: Anchor) -> System:  # noqa: ANN001
        """``system`` with the predictions of another affine model with the same sensitivities.

        The priors, cones and bounds stay as they are: only the data residual moves.
        """
        model = context.model
        h = self._anchor_predictions(anchor, model) + anchor.D @ (system.theta - anchor.theta)
        e0 = system.e0.copy()
        e0[: model.size] = model.weights * (h - model.targets)
        return replace(system, h=h, e0=e0)

    def _stops(self, system: System, arc_lengths: list[float]) -> np.ndarray:
        """Where each location stopped: +1 at its link's distal joint, -1 at its proximal one.

        0 if it is free, or stopped at the tip or at the first joint (the ends of the range).
        """
        stops = np.zeros(len(arc_lengths), dtype=int)
        if system.low is not None and system.high is not None and len(arc_lengths):
            s = np.array(arc_lengths)
            stops[(s >= system.high - 1e-12) & (system.high < self.catheter.length)] = 1
            # (The first joint bounds the locations, like the tip: the base stub is not a link.)
            first_joint = self.chain.joint_arc_lengths[0]
            stops[(s <= system.low + 1e-12) & (system.low > first_joint)] = -1
        return stops

    def _linear_fit(self, context, anchor: Anchor, system: System) -> Fit | None:  # noqa: ANN001
        """One QP: the frame's fit on the affine model of ``anchor`` (exact for it)."""
        model = context.model
        n_c = len(anchor.arc_lengths)
        n_t = self.catheter.n_tendons
        lb, ub = system.lb, system.ub
        result = self.qp.solve(system.N, system.S.T @ system.e0, system.G, system.g, lb, ub)
        if not result.ok or result.x is None:
            return None
        step = np.clip(result.x, lb, ub)
        residual = system.e0 + system.S @ step
        theta = system.theta + step
        forces, arc_lengths, tensions = unpack(theta, n_c)
        # A location stopped at a joint: the affine model ends there (the backbone turns).
        edge = bool(np.any(self._stops(system, arc_lengths)))
        delta = theta - anchor.theta
        return Fit(
            q=anchor.q + anchor.dq @ delta,
            tensions=tensions,
            arc_lengths=arc_lengths,
            forces=forces,
            chi_square=float(residual[: model.size + n_t] @ residual[: model.size + n_t]),
            normal_matrix=system.N,
            converged=True,
            iterations=0,
            search_incomplete=edge,
            residual=system.h + anchor.D @ step,  # the affine predictions, for _check_affine
            sensitivity=system.S,
            augmented_residual=residual,
            positions=anchor.points + anchor.point_rates @ delta,
            tangents=np.array(anchor.tangents).reshape(n_c, 3),
        )


def _loads_close(theta: np.ndarray, reference: np.ndarray, n_contacts: int) -> bool:
    """Whether the loads of ``theta`` (forces, tensions) are close to those of ``reference``.

    Within ``_SECANT_CHANGE`` of them, relative and Euclidean, at least ``_SECANT_FLOOR``.
    """
    loads = np.ones(len(theta), dtype=bool)
    loads[3 : 4 * n_contacts : 4] = False  # arc lengths are not loads
    change = float(np.linalg.norm(theta[loads] - reference[loads]))
    scale = max(float(np.linalg.norm(reference[loads])), _SECANT_FLOOR)
    return change <= _SECANT_CHANGE * scale


def _prior_holds(old: np.ndarray, new: np.ndarray, tangent: np.ndarray) -> bool:
    """Whether a prior linearized at force ``old`` holds at ``new`` (same lateral, nearly)."""
    old_axial, new_axial = float(old @ tangent), float(new @ tangent)
    lateral_old = max(math.sqrt(max(float(old @ old) - old_axial**2, 0.0)), AXIAL_PRIOR_FLOOR)
    lateral_new = max(math.sqrt(max(float(new @ new) - new_axial**2, 0.0)), AXIAL_PRIOR_FLOOR)
    return abs(lateral_new / lateral_old - 1.0) <= _PRIOR_TOLERANCE
