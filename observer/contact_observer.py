r"""Multi-contact observer: contact forces and their locations from tendon tensions and shape.

Formulation (simultaneous analysis and design). Unknowns: the joint angles :math:`q` of the
observer's PRB chain, the tendon tensions :math:`T` (measured, with a prior), and up to
``max_contacts`` point contacts, each an arc length :math:`s_c` anywhere on the body and a 3D
force :math:`f_c`. The fit minimizes

.. math::

    \|W (h(q) - y)\|^2 + \|(T - T_{meas}) / \sigma_T\|^2
    + \sum_c (f_c \cdot t_c / \sigma_c)^2
    \quad \text{s.t.} \quad r(q; T, \{s_c, f_c\}) = 0, \quad f_c \in \mathcal{K}_c,

with :math:`h` the predicted measurements (:mod:`observer.measurement`), :math:`r` the PRB
equilibrium (:mod:`models.statics`), :math:`\mathcal{K}_c` the contact's friction cone and
:math:`\sigma_c` the width of the axial prior (below). Each
Gauss-Newton step linearizes the equilibrium, :math:`\Delta q = -H^{-1}(r + G \Delta\theta)`
(one factorization of the tangent :math:`H`, :math:`G = \partial r / \partial \theta`), which
turns the step into a small dense QP in :math:`\Delta\theta` with the linearized cones,
solved through qpsolvers. Positions are fitted directly: nothing is differentiated.

Cones. Unknown environment (default): the force enters through the wall, so its axial part is
bounded by friction, :math:`|f \cdot t| \le \mu |f_\perp|`. That set is not convex; each step
linearizes it about the current lateral direction :math:`\hat n = f_\perp / |f_\perp|`, giving
:math:`|f \cdot t| \le \mu\, f \cdot \hat n`. Known surface with normal :math:`n`:
:math:`f \cdot n \ge 0` and :math:`|f - (f \cdot n) n| \le \mu f \cdot n`, linearized by an
inscribed 8-sided pyramid.

Number and places of contacts. After a fit, the weighted residual :math:`\chi^2` is compared
with its distribution under the current model (chi-square with the residual degrees of
freedom). If it is too large, a contact is proposed where one more force explains most of the
remaining residual: every link is a candidate, and the score of a candidate is the
:math:`\chi^2` reduction of its best force with the current parameters projected out
(orthogonal matching pursuit on the linearized model). The new contact is kept only if the
refined fit lowers :math:`\chi^2` significantly. Contacts whose force is not significant (Wald
test with the force covariance) are dropped; contacts closer than ``merge_distance`` merge at
their force-weighted arc length.

Axial prior. With positions only, the axial force of a wall contact is nearly unobservable:
constrained least squares puts it on an edge of the cone chosen by the noise, and its error
leaks into the lateral force through the small angle between the unobservable direction and
the tangent. By default the axial part carries a prior spread over the cone (``axial_prior``),
which puts such an estimate at the cone's centre, the minimum mean-square error choice. In a
stream, the prior of a persisting contact is the previous frame's estimate of its
axial-to-lateral ratio, widened by a random walk back toward the cone's spread
(``axial_memory``): a contact keeps its friction state over a few frames, and what each frame
sees of its axial force accumulates.

Streaming. Each frame warm-starts from the previous one. Recent linearizations are kept: a
frame whose parameters stay close is fitted on one of them (predictions affine in the
parameters, one QP) and the fit is verified against the equilibrium residual and the
kinematics at its parameters; a failed check's true predictions give a secant model (same
sensitivities) for a second try before a new linearization; see ``linearization_tolerance``
and :mod:`observer._streaming`.

Honest outputs. The covariance of the parameters is the inverse of the Gauss-Newton normal
matrix at the solution; directions the data do not determine (the axial force of a nearly
straight catheter, two contacts too close to separate) show up as large variances, and a
normal matrix whose condition number exceeds ``max_condition`` sets the status
``ill_conditioned``. A residual that the contacts cannot explain (chi-square beyond its
threshold with no further contact significant) sets ``poor_fit``.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.stats import chi2

from models import (
    JOINT_RANGE,
    Catheter,
    Configuration,
    ModelError,
    PRBChain,
    StaticsSolver,
    SymbolicChain,
    tension_jacobian,
)

from ._checks import brief, numbers
from ._fit import AXIAL_PRIOR_FLOOR, Context, Fit, State
from ._streaming import LinearizationReuse
from .estimate import Contact, ContactEstimate, EstimateStatus
from .exceptions import InputError
from .measurement import MeasurementModel, ShapeMeasurement
from .nlp import ExactConeRefinement
from .qp import QPSolver
from .settings import ObserverSettings
from .sites import ContactSites
from .surface import Surface

#: Gauss-Newton stops when the next step would change chi^2 by less than this fraction of it
#: [-] (statistically irrelevant: one unit of chi^2 is one standard deviation of one
#: observation) ...
_DECREMENT_TOL = 1e-4
#: ... plus this floor [-] (for noise-free data, where chi^2 itself goes to zero: 1e-16 is a
#: step of 1e-8 standard deviations) ...
_DECREMENT_FLOOR = 1e-16
#: ... and the linearized equilibrium correction is below this [rad] (a safety net: its effect
#: on the predictions is already inside the chi^2 change).
_EQUILIBRIUM_TOL = 1e-6
#: Levenberg-Marquardt damping of the Gauss-Newton step, relative to the normal matrix's
#: diagonal [-]: enough to keep the QP positive definite, too little to slow convergence.
_STEP_DAMPING = 1e-6
#: Largest arc-length step of a contact per Gauss-Newton iteration, in link lengths [-]: the
#: trust radius starts at one link (the position has a kink at every joint) and doubles while
#: the location keeps moving the same way.
_TRUST_LINKS = 8
#: Gauss-Newton iterations for the previous frame's contacts before the contact set is
#: questioned [-]: a streaming frame needs one or two; more means the contacts changed.
_WARM_ITERATIONS = 6

__all__ = ["Contact", "ContactEstimate", "ContactObserver", "EstimateStatus", "Surface"]


class ContactObserver(LinearizationReuse):
    """Estimates contact forces and locations on a tendon-driven catheter.

    Args:
        catheter: The catheter description.
        n_links: Links of the observer's PRB chain.
        max_contacts: Largest number of simultaneous contacts (>= 0).
        friction_coefficient: Friction between catheter wall and environment [-], >= 0; bounds
            the axial part of a contact force.
        surfaces: Known environment surfaces (:class:`Surface`), a list or tuple.
        qp_solver: qpsolvers backend name; ``None`` picks the fastest installed
            (:data:`observer.qp.DEFAULT_SOLVERS`).
        torsion: Model torsion in the chain (a bool).
        gravity: Gravity in the base frame, a finite (3,) vector [m/s^2], or ``None``.
        confidence: Confidence level of the chi-square and Wald tests that add and drop
            contacts [-], in (0.5, 1); higher means fewer false contacts and later detection.
        merge_distance: Contacts closer than this merge [m], > 0; default two link lengths.
        max_iterations: Gauss-Newton iterations allowed per fit, >= 1.
        max_condition: Largest condition number of the normal matrix for status ``ok`` [-],
            >= 1; ``np.inf`` never reports ``ill_conditioned``.
        contact_locations: Arc lengths where contacts may act, if known (e.g. ``[L]`` for a
            tip contact) [m], at least one; their locations are then not estimated.
            ``None``: anywhere.
        refinement: ``"qp"``: Gauss-Newton with linearized cones (fast); ``"nlp"``: then
            refine the selected contacts with the exact cones in a CasADi/IPOPT NLP
            (:mod:`observer.nlp`; about 0.1-0.3 s more per frame at 50 links, plus a few
            seconds to build per contact structure).
        linearization_tolerance: Streaming shortcut [standard deviations], >= 0. A frame is first
            fitted on a recent linearization (one small QP, no equilibrium solve), and that
            fit is checked: at its parameters, the equilibrium residual and the kinematics
            give the true predictions to second order, and the fit is kept if their
            difference from the affine ones would shift the estimate by at most this many
            standard deviations (0.1 adds 1 % to its variance), and if its loads are within
            5 % of where the sensitivities were computed. Otherwise the frame is refitted on
            an affine model through the true predictions just evaluated (same
            sensitivities), then relinearized at the fit; if that fails too, or the contact
            tests (chi-square, Wald, merging) ask for a change, it gets the full Gauss-Newton
            fit.
            Such frames report ``linearized=True``. ``0`` fits every frame in full. The check
            evaluates a CasADi function built once per number of contacts and sensor layout (about
            0.1 s each).
        axial_prior: (A bool.) Give the axial part of each wall contact's force a prior spread
            over its friction cone (mean 0, standard deviation mu |f_perp| / sqrt(3), that of a
            uniform spread). Where the data cannot tell the axial force (a nearly straight
            catheter seen by positions), the estimate then sits at the cone's centre instead
            of on an edge picked by the noise, and its covariance is the cone's width; the
            price is a pull toward the centre on noise-free data. ``False``: plain
            constrained least squares.
        axial_memory: Temporal prior on the axial part [frames], finite and >= 0: how long a
            contact keeps its friction state (the ratio of its axial to its lateral force), as the
            correlation time of a random walk that reverts to the cone's spread. A frame's
            estimate of the ratio, with its variance, becomes the next frame's prior for
            the contact at the same place (blended into the cone's spread over about
            ``merge_distance``), widened toward the cone's spread:
            mean ``a r``, variance ``a^2 var(r) + (1 - a^2) mu^2 / 3``,
            ``a = exp(-1 / axial_memory)``. Frames that each barely see the axial force
            (positions only) accumulate what they see, as long as the contact lasts. Choose
            it from the frame rate and how long a contact holds still or slides one way (10
            frames at 30 Hz is a third of a second); ``0``: each frame on its own. Only
            ``ok`` frames are remembered; :meth:`reset` forgets. A remembered ratio that
            the frame's data contradict (innovation test at ``confidence``: the contact
            started to slide, or another one took its place) is dropped and the frame fitted
            again without it.

    Raises:
        InputError: On invalid settings, or if the QP backend is not installed.
    """

    def __init__(
        self,
        catheter: Catheter,
        n_links: int = 50,
        max_contacts: int = 3,
        friction_coefficient: float = 0.3,
        surfaces: tuple[Surface, ...] | list[Surface] = (),
        qp_solver: str | None = None,
        torsion: bool = True,
        gravity: np.ndarray | None = None,
        confidence: float = 0.999,
        merge_distance: float | None = None,
        max_iterations: int = 30,
        max_condition: float = 1e12,
        contact_locations: np.ndarray | list[float] | None = None,
        refinement: str = "qp",
        linearization_tolerance: float = 0.1,
        axial_prior: bool = True,
        axial_memory: float = 10.0,
    ) -> None:
        if not isinstance(catheter, Catheter):
            raise InputError(f"catheter: expected a models.Catheter, got {type(catheter).__name__}")
        self.settings = settings = ObserverSettings(
            n_links=n_links,
            max_contacts=max_contacts,
            friction_coefficient=friction_coefficient,
            surfaces=surfaces,
            qp_solver=qp_solver,
            torsion=torsion,
            gravity=gravity,
            confidence=confidence,
            merge_distance=merge_distance,
            max_iterations=max_iterations,
            max_condition=max_condition,
            contact_locations=contact_locations,
            refinement=refinement,
            linearization_tolerance=linearization_tolerance,
            axial_prior=axial_prior,
            axial_memory=axial_memory,
        )
        self.max_contacts = settings.max_contacts
        self.friction_coefficient = settings.friction_coefficient
        self.gravity = settings.gravity
        self.confidence = settings.confidence
        self.max_iterations = settings.max_iterations
        self.max_condition = settings.max_condition
        self.linearization_tolerance = settings.linearization_tolerance
        self.axial_prior = settings.axial_prior
        self.axial_memory = settings.axial_memory
        self.chain: PRBChain = settings.discretize(catheter)
        self.catheter = catheter
        self.surfaces = tuple(settings.surfaces)
        self.qp = QPSolver(settings.qp_solver)
        self.sites = sites = ContactSites.build(settings, self.chain)
        self.merge_distance = sites.merge_distance
        self._statics = StaticsSolver(self.chain)
        self.candidates = sites.candidates
        self.fixed_locations = sites.fixed
        self.refinement = settings.refinement
        self._exact = (
            ExactConeRefinement(SymbolicChain(self.chain), self.gravity)
            if refinement == "nlp"
            else None
        )
        self._trust_arc_length = sites.link_length  # [m] per iteration
        self._axial_memory: list[tuple[float, float, float]] = []
        self._state: State | None = None
        self._geometry_cache: tuple | None = None
        LinearizationReuse.__init__(self)
        self._thresholds: dict[int, float] = {}

    def reset(self) -> None:
        """Forget the streaming state (previous contacts and shape)."""
        self._state = None
        self._geometry_cache = None
        self._axial_memory = []
        self._anchors = []  # the check functions stay: they depend on the chain only

    # ------------------------------------------------------------------ public entry point
    def estimate(
        self,
        tensions: np.ndarray,
        shape: ShapeMeasurement,
        tension_std: float | np.ndarray | None = None,
    ) -> ContactEstimate:
        """Estimate the contacts of one frame, warm-started from the previous frame.

        Args:
            tensions: Measured proximal tensions, (n_tendons,) [N].
            shape: The shape measurement of this frame.
            tension_std: Tension noise [N], scalar or per tendon; default 1 % of the reading
                plus 1 mN.

        Returns:
            The estimate; check ``status`` before using the numbers.

        Raises:
            InputError: On invalid inputs, or too little data to observe ``max_contacts``.
        """
        start = time.perf_counter()
        tension, sigma_t = self._check_tensions(tensions, tension_std)
        if not isinstance(shape, ShapeMeasurement):
            raise InputError(f"shape: expected an observer.ShapeMeasurement, got {shape!r}")
        model = MeasurementModel(self.chain, shape)
        needed = 4 * self.max_contacts + 1
        if model.size < needed:
            raise InputError(
                f"shape: {model.size} observed components cannot determine {self.max_contacts} "
                f"contacts (3 force components and a location each): give at least {needed}, "
                "or lower max_contacts"
            )
        state = self._state or State(self.chain.neutral(), tension.copy())
        context = Context(model, tension, sigma_t)
        fit, iterations, linearized = self._fit_frame(context, state)
        stale = self._stale_memory(fit)
        if stale:
            # A contact's friction state changed (it started to slide, or it is another
            # contact): the data contradict the remembered ratio. Forget it and fit again.
            self._axial_memory = [m for k, m in enumerate(self._axial_memory) if k not in stale]
            fit, more, linearized = self._fit_frame(context, state)
            iterations += more
        estimate = self._report(context, fit, iterations, time.perf_counter() - start)
        estimate.linearized = linearized
        self._remember_axial(fit, estimate.status)
        if linearized or (not fit.failed and fit.converged):
            self._state = State(fit.q, fit.tensions, list(fit.arc_lengths), list(fit.forces))
            # (A reused linearization has kept its anchors already.)
            if not linearized and self._reuse_allowed and fit.linearization is not None:
                self._keep_anchor(self._make_anchor(context.model, fit.linearization, fit))
        else:
            self._state = None  # do not warm-start from a failed frame
        return estimate

    def _fit_frame(self, context, state: State) -> tuple[Fit, int, bool]:  # noqa: ANN001
        """The frame's fit from the warm start: its linearizations, and whether it reused one."""
        fast = self._reuse_linearization(context, state)
        if fast is not None:
            return fast[0], fast[1], True
        fit = self._refine(
            context,
            state.q,
            state.tensions,
            state.arc_lengths,
            state.forces,
            max_iterations=min(_WARM_ITERATIONS, self.max_iterations),
        )
        iterations = fit.iterations
        restart = fit.failed
        if not fit.failed and not fit.converged:
            # Slow convergence of an adequate fit with a force that is no longer significant
            # is the sign of a contact that was released (its location wanders with a
            # vanishing force): start over from no contact. If every force stays significant,
            # a location is only hopping across a joint of the chain (where the backbone
            # turns): the fit is converged further below. An inadequate fit means a contact
            # was made: converging the old contacts would only drag them toward it, so the
            # selection proposes one from this fit at once.
            adequate = fit.chi_square <= self._threshold(self._dof(context, len(fit.arc_lengths)))
            restart = adequate and (
                not fit.arc_lengths or min(self._force_significance(fit)) < self._threshold(3)
            )
        if restart and state.arc_lengths:
            fit = self._refine(context, state.q, context.tensions, [], [])
            iterations += fit.iterations
        if not fit.failed:
            fit, extra = self._select_contacts(context, fit)
            iterations += extra
        if not fit.failed and not fit.converged:
            incomplete = fit.search_incomplete
            fit = self._refine(context, fit.q, fit.tensions, fit.arc_lengths, fit.forces)
            fit.search_incomplete = incomplete
            iterations += fit.iterations
        if self._exact is not None and not fit.failed and fit.converged and fit.arc_lengths:
            fit = self._refine_exact(context, fit)
        return fit, iterations, False

    # ------------------------------------------------------------------ inputs
    def _check_tensions(self, tensions, tension_std):  # noqa: ANN001, ANN202
        n_t = self.catheter.n_tendons
        tension = numbers(tensions, "tensions").reshape(-1)
        if tension.shape != (n_t,):
            raise InputError(
                f"tensions: expected {n_t} values (one per tendon), got {tension.size}"
            )
        if not np.all(np.isfinite(tension)):
            raise InputError(f"tensions: entries must be finite, got {tension}")
        if np.any(tension < 0):
            raise InputError(f"tensions: must be >= 0 N (tendons only pull), got {tension}")
        if tension_std is None:
            sigma = 0.01 * tension + 1e-3
        else:
            sigma = numbers(tension_std, "tension_std")
            if sigma.shape not in ((), (n_t,)):
                raise InputError(
                    f"tension_std: expected a scalar or {n_t} values (one per tendon) [N], "
                    f"got shape {sigma.shape}"
                )
            sigma = np.broadcast_to(sigma, (n_t,)).copy()
            if not np.all(np.isfinite(sigma)) or np.any(sigma <= 0):
                raise InputError(f"tension_std: must be finite and > 0 N, got {brief(tension_std)}")
        return tension, sigma

    # ------------------------------------------------------------------ Gauss-Newton fit
    def _refine(  # noqa: ANN001
        self,
        context,
        q,
        tensions,
        arc_lengths,
        forces,
        max_iterations: int | None = None,
        travel: bool = False,
    ) -> Fit:
        """Gauss-Newton fit of a fixed number of contacts from the given start.

        ``travel``: a contact was just proposed, possibly far from its place, and the others
        may have to make room: the locations' trust radii may grow (see ``_TRUST_LINKS``).
        Otherwise locations start near their optimum, and a contact whose force vanishes
        must not wander off fast.
        """
        max_iterations = self.max_iterations if max_iterations is None else max_iterations
        q = np.array(q, dtype=float)
        tensions = np.array(tensions, dtype=float)
        arc_lengths = [float(s) for s in arc_lengths]
        forces = [np.array(f, dtype=float) for f in forces]
        n_c, n_t = len(arc_lengths), self.catheter.n_tendons
        length = self.catheter.length
        lin = None
        # Arc-length trust radius per contact [m]: a contact's position has a kink at every
        # joint of the chain (the tangent turns there), so a contact whose optimum sits near a
        # joint would hop across it forever; each reversal of its step halves its radius.
        trust = np.full(n_c, self._trust_arc_length)
        # A force on the base stub, proximal to the first joint, goes straight into the clamp:
        # nothing measures it, so no location may go there.
        first_joint = float(self.chain.joint_arc_lengths[0])
        last_ds = np.zeros(n_c)
        for iteration in range(1, max_iterations + 1):
            lin = self._linearize(context, q, tensions, arc_lengths, forces)
            if lin is None:
                return Fit(
                    q, tensions, arc_lengths, forces, np.inf, np.eye(1), False, iteration, True
                )
            S, e0, Zr, ZG, P = lin["S"], lin["e0"], lin["Zr"], lin["ZG"], lin["N"]
            # Damp the step (Levenberg-Marquardt): two contacts that meet while a proposal
            # converges share one force, which makes the QP singular. A location moves nothing
            # while its force is zero: its diagonal gets a floor, (1e-3 ds / L)^2. Acting on
            # the step only, the damping leaves the solution where it is.
            P = P + np.diag(_STEP_DAMPING * np.diag(P))
            if n_c and not self.fixed_locations:
                rows = np.arange(n_c) * 4 + 3
                P[rows, rows] += 1e-6 / length**2
            g = S.T @ e0
            G_rows, h_rows = self._cone_constraints(
                forces, lin["tangents"], lin["points"], 4 * n_c + n_t
            )
            lb = np.full(4 * n_c + n_t, -np.inf)
            ub = np.full(4 * n_c + n_t, np.inf)
            for c in range(n_c):
                k = 4 * c + 3
                if self.fixed_locations:
                    lb[k] = ub[k] = 0.0
                else:
                    lb[k] = max(first_joint - arc_lengths[c], -trust[c])
                    ub[k] = min(length - arc_lengths[c], trust[c])
            lb[4 * n_c :] = -tensions
            result = self.qp.solve(P, g, G_rows, h_rows, lb, ub)
            if not result.ok:
                return Fit(
                    q, tensions, arc_lengths, forces, lin["chi2_data"], P, False, iteration, True
                )
            # Backends meet bounds to their own tolerance: clip, so that q and theta move
            # consistently (a bound violated by 1e-9 would otherwise cycle).
            assert result.x is not None  # ok
            step = np.clip(result.x, lb, ub)
            # Converged when the full step (parameters and the equilibrium correction) would
            # change chi^2 by a statistically irrelevant amount: the current point is then the
            # solution and its linearization, already at hand, gives the covariance.
            predicted = e0 + S @ step
            tolerance = _DECREMENT_TOL * lin["chi2"] + _DECREMENT_FLOOR
            if (
                abs(lin["chi2"] - predicted @ predicted) <= tolerance
                and step @ P @ step <= tolerance
                and np.max(np.abs(Zr), initial=0.0) <= _EQUILIBRIUM_TOL
            ):
                return self._fit_from(lin, q, tensions, arc_lengths, forces, True, iteration)
            q = q - Zr - ZG @ step
            ds = step[3 : 4 * n_c : 4]
            # A proposed contact's location that keeps moving the same way at its full radius
            # is still far from its optimum: double the radius (up to _TRUST_LINKS links), so
            # that it crosses the chain in a few iterations instead of one link per iteration.
            if travel:
                pushing = (ds * last_ds > 0.0) & (np.abs(ds) >= trust * (1.0 - 1e-9))
                limit = _TRUST_LINKS * self._trust_arc_length
                trust[pushing] = np.minimum(2.0 * trust[pushing], limit)
            trust[ds * last_ds < 0.0] *= 0.5
            last_ds = ds
            for c in range(n_c):
                forces[c] = forces[c] + step[4 * c : 4 * c + 3]
                arc_lengths[c] = float(
                    np.clip(arc_lengths[c] + step[4 * c + 3], first_joint, length)
                )
            tensions = tensions + step[4 * n_c :]
        final = self._linearize(context, q, tensions, arc_lengths, forces)
        if final is None:
            return Fit(
                q, tensions, arc_lengths, forces, np.inf, np.eye(1), False, max_iterations, True
            )
        return self._fit_from(final, q, tensions, arc_lengths, forces, False, max_iterations)

    @staticmethod
    def _fit_from(lin, q, tensions, arc_lengths, forces, converged, iterations) -> Fit:  # noqa: ANN001
        return Fit(
            q,
            tensions,
            arc_lengths,
            forces,
            lin["chi2_data"],
            lin["N"],
            converged,
            iterations,
            factor=lin["factor"],
            jacobian=lin["C_weighted"],
            residual=lin["e"],
            sensitivity=lin["S"],
            augmented_residual=lin["e0"],
            configuration=lin["configuration"],
            linearization=lin,
            tangents=np.array(lin["tangents"]).reshape(len(arc_lengths), 3),
        )

    def _geometry(self, q, tensions, arc_lengths, forces, model) -> dict | None:  # noqa: ANN001
        """What depends on the point only: equilibrium, its sensitivities, predictions.

        The last one is cached: a streaming frame starts where the previous one ended, so its
        first linearization costs only the new data's residual.
        """
        key = (
            q.tobytes(),
            tensions.tobytes(),
            np.array(arc_lengths).tobytes(),
            np.array(forces).tobytes(),
            model.layout,
        )
        cached = self._geometry_cache
        if cached is not None and cached[0] == key:
            return cached[1]
        chain = self.chain
        n_c = len(arc_lengths)
        try:
            problem = self._statics.point_force_problem(
                tensions, np.array(arc_lengths), np.array(forces).reshape(-1, 3), self.gravity
            )
            evaluation = self._statics.evaluate(q, problem)
            r = evaluation.residual
            assert evaluation.tangent is not None  # asked for
            factor, stable = evaluation.tangent.factor_checked()
        except (ModelError, ValueError, np.linalg.LinAlgError):
            return None
        if not np.all(np.isfinite(r)):
            return None
        configuration = Configuration(chain, q)
        h, C = model.predict(configuration)
        G = np.empty((chain.nv, 4 * n_c + self.catheter.n_tendons))
        tangents, points = [], []
        jac = np.zeros((0, 3, chain.nv))
        if n_c:
            s = np.array(arc_lengths)
            jac = configuration.position_jacobians(s)  # (C, 3, nv)
            rate = configuration.position_jacobian_rates(s)
            tangents = list(configuration.tangents(s))
            points = list(configuration.positions(s))
            for c in range(n_c):
                G[:, 4 * c : 4 * c + 3] = -jac[c].T
                G[:, 4 * c + 3] = -rate[c].T @ forces[c]
        G[:, 4 * n_c :] = tension_jacobian(chain, q)
        try:
            Z = factor.solve(np.column_stack([r, G]))
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(Z)):
            return None
        geometry = {
            "h": h,
            "C": C,
            "Zr": Z[:, 0],
            "ZG": Z[:, 1:],
            "factor": factor,
            # A fitted shape must be a stable equilibrium within the joints' range, like any
            # the statics return (models.StaticsSolver): the report checks it.
            "stable": stable
            and float(np.max(np.abs(q), initial=0.0)) <= JOINT_RANGE
            and evaluation.tendon_clearance > 0.0,
            "tangents": tangents,
            "points": points,
            "contact_jacobians": jac,
            "configuration": configuration,
        }
        self._geometry_cache = (key, geometry)
        return geometry

    def _linearize(self, context, q, tensions, arc_lengths, forces) -> dict | None:  # noqa: ANN001
        geometry = self._geometry(q, tensions, arc_lengths, forces, context.model)
        if geometry is None:
            return None
        n_c, n_t = len(arc_lengths), self.catheter.n_tendons
        model = context.model
        e = model.weights * (geometry["h"] - model.targets)
        C = model.weights[:, None] * geometry["C"]
        Zr, ZG = geometry["Zr"], geometry["ZG"]
        prior = (tensions - context.tensions) / context.tension_std
        S = np.zeros((model.size + n_t, 4 * n_c + n_t))
        S[: model.size] = -C @ ZG
        S[model.size :, 4 * n_c :] = np.diag(1.0 / context.tension_std)
        e0 = np.concatenate([e - C @ Zr, prior])
        rows, values = self._axial_prior(
            forces, geometry["tangents"], geometry["points"], arc_lengths
        )
        S = np.vstack([S, rows])
        e0 = np.concatenate([e0, values])
        N = S.T @ S
        if self.fixed_locations:
            # Known locations are not parameters: no sensitivity, unit placeholder curvature.
            for c in range(n_c):
                k = 4 * c + 3
                S[:, k] = 0.0
                N[k, :] = N[:, k] = 0.0
                N[k, k] = 1.0
        return {
            **geometry,
            "N": N,
            "S": S,
            "e0": e0,
            "e": e,
            "C_weighted": C,
            "chi2": float(e @ e + prior @ prior + values @ values),  # the objective
            "chi2_data": float(e @ e + prior @ prior),  # the tests' chi^2: data and tensions
        }

    def _axial_prior(self, forces, tangents, points, arc_lengths) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
        """Rows (k, p) and residuals (k,) of the axial-force prior of wall contacts.

        A contact of unknown environment may carry any axial part within its friction cone,
        |f . t| <= mu |f_perp|. Where the data cannot tell it (the axial force of a nearly
        straight catheter), the constrained least-squares estimate sits on an edge of the
        cone chosen by the noise; the prior takes the axial part as spread over the cone
        instead (uniform: mean 0, standard deviation mu |f_perp| / sqrt(3)), so that such an
        estimate sits at the cone's centre, the minimum mean-square error choice, and its
        covariance says how wide the cone is. Informative data outweigh it. In a stream the
        ratio's mean m and standard deviation come from the previous frame
        (:meth:`_ratio_prior`); the residual is (f . t - m |f_perp|) / sigma. The standard
        deviation sigma uses the current lateral force (at least ``AXIAL_PRIOR_FLOOR``).
        """
        n_c = len(forces)
        n_p = 4 * n_c + self.catheter.n_tendons
        rows, values = [], []
        mu = self.friction_coefficient
        if self.axial_prior and mu > 0:
            for c, (force, tangent) in enumerate(zip(forces, tangents, strict=True)):
                if self._surface_of(points[c]) is not None:
                    continue  # a known surface has its own cone, about its normal
                axial = force @ tangent
                across = force - axial * tangent
                lateral = float(np.linalg.norm(across))
                mean, sd = self._ratio_prior(arc_lengths[c])
                sigma = sd * max(lateral, AXIAL_PRIOR_FLOOR)
                row = np.zeros(n_p)
                direction = tangent
                if mean != 0.0 and lateral > 0.0:
                    direction = tangent - mean * across / lateral
                row[4 * c : 4 * c + 3] = direction / sigma
                rows.append(row)
                values.append((axial - mean * lateral) / sigma)
        return (np.array(rows) if rows else np.zeros((0, n_p))), np.array(values)

    def _remembered(self, arc_length: float) -> tuple[int | None, float, float]:
        """The remembered contact nearest to ``arc_length`` (index), and the prior it gives.

        A contact is the remembered one if it stayed put: the remembered mean and standard
        deviation of its ratio are blended with the cone's spread (mean 0, standard deviation
        mu / sqrt(3)) by a weight w that falls from 1 with the distance d as
        exp(-2 (d / merge_distance)^2), cut to 0 beyond twice the merge distance (w = 3e-4
        there). Smooth in the location, the prior does not jump while a location moves in a
        Gauss-Newton fit. Index ``None``: nothing remembered there, the cone's spread.
        """
        spread = self.friction_coefficient / math.sqrt(3.0)
        best, nearest = 2.0 * self.merge_distance, None
        for k, (s, _, _) in enumerate(self._axial_memory):
            if abs(s - arc_length) < best:
                best, nearest = abs(s - arc_length), k
        if nearest is None:
            return None, 0.0, spread
        weight = math.exp(-2.0 * (best / self.merge_distance) ** 2)
        _, mean, sd = self._axial_memory[nearest]
        return nearest, weight * mean, math.sqrt(weight * sd**2 + (1.0 - weight) * spread**2)

    def _ratio_prior(self, arc_length: float) -> tuple[float, float]:
        """Mean and sd of a contact's axial-to-lateral ratio prior [-] (:meth:`_remembered`)."""
        _, mean, sd = self._remembered(arc_length)
        return mean, sd

    def _stale_memory(self, fit: Fit) -> set[int]:
        """Remembered friction states that this frame's data contradict (indices).

        The innovation test of a Kalman filter, in the axial-to-lateral ratio r of each
        contact with a remembered prior (mean m, precision P_0): the data alone have
        precision P_d = P - P_0 (P the fit's, by the delta method) and put r at
        m + (r_fit - m) P / P_d, so that z^2 = (r_fit - m)^2 P P_0 / P_d. A state is stale
        when z^2 exceeds the chi-square quantile of 1 degree of freedom at ``confidence``.
        """
        stale: set[int] = set()
        if not self._axial_memory or fit.failed:
            return stale
        for s, ratio in zip(fit.arc_lengths, self._axial_ratios(fit), strict=True):
            k, mean, sd = self._remembered(s)
            if k is None or ratio is None or not ratio[1] > 0.0:
                continue  # nothing remembered, no axial prior, or nothing known
            precision, prior = 1.0 / ratio[1], 1.0 / sd**2
            data = precision - prior
            if data <= 1e-3 * prior:
                continue  # the data do not see the axial force: nothing to contradict
            if (ratio[0] - mean) ** 2 * precision * prior / data > self._threshold(1):
                stale.add(k)
        return stale

    def _axial_ratios(self, fit: Fit) -> list[tuple[float, float] | None]:
        """Per contact, the axial-to-lateral force ratio and its variance [-], [-].

        The ratio r = f . t / |f_perp|; its variance by the delta method with the force
        covariance (dr/df = (t - r n) / |f_perp|, n the lateral direction). ``None`` for a
        contact on a known surface (no axial prior) or with a vanishing lateral force.
        Computed once per fit.
        """
        if fit.axial_ratios is not None:
            return fit.axial_ratios
        ratios: list[tuple[float, float] | None] = [None] * len(fit.arc_lengths)
        points = self._contact_points(fit)
        if fit.tangents is not None and points is not None:
            covariance = self._fit_covariance(fit)
            for c, (force, tangent) in enumerate(zip(fit.forces, fit.tangents, strict=True)):
                if self._surface_of(points[c]) is not None:
                    continue  # a known surface has its own cone, and no axial prior
                axial = float(force @ tangent)
                across = force - axial * tangent
                lateral = math.sqrt(float(across @ across))
                if lateral < AXIAL_PRIOR_FLOOR:
                    continue
                ratio = axial / lateral
                gradient = (tangent - (ratio / lateral) * across) / lateral
                block = covariance[4 * c : 4 * c + 3, 4 * c : 4 * c + 3]
                ratios[c] = (ratio, float(gradient @ block @ gradient))
        fit.axial_ratios = ratios
        return ratios

    def _remember_axial(self, fit: Fit, status: EstimateStatus) -> None:
        """The next frame's axial prior from this frame's estimate (see ``axial_memory``).

        Each contact's ratio and its variance (:meth:`_axial_ratios`), one step of the random
        walk on.
        """
        self._axial_memory = []
        if status != EstimateStatus.OK or not self.axial_memory:
            return
        mu = self.friction_coefficient
        spread = mu / math.sqrt(3.0)
        keep = math.exp(-1.0 / self.axial_memory)
        for s, ratio in zip(fit.arc_lengths, self._axial_ratios(fit), strict=True):
            if ratio is None or not math.isfinite(ratio[1]):
                continue
            variance = min(ratio[1], spread**2)
            sd = math.sqrt(keep**2 * variance + (1.0 - keep**2) * spread**2)
            self._axial_memory.append((s, keep * min(max(ratio[0], -mu), mu), sd))

    def _refine_exact(self, context, fit: Fit) -> Fit:  # noqa: ANN001
        """The exact-cone NLP from a converged Gauss-Newton fit; covariance at its solution."""
        assert self._exact is not None and fit.configuration is not None  # a full fit
        positions = fit.configuration.positions(np.array(fit.arc_lengths))
        cones: list[tuple[np.ndarray | None, float]] = []
        for point in positions:
            surface = self._surface_of(point)
            if surface is None:
                cones.append((None, self.friction_coefficient))
            else:
                mu = self.surfaces[surface].friction_coefficient
                mu = self.friction_coefficient if mu is None else mu
                cones.append((self.surfaces[surface].normal, mu))
        # The axial prior keeps the width it has at the Gauss-Newton estimate, so that both
        # minimize the same objective.
        weights = np.zeros(len(cones))
        tangents = fit.configuration.tangents(np.array(fit.arc_lengths))
        rows, _ = self._axial_prior(fit.forces, tangents, positions, fit.arc_lengths)
        prior_contacts = [c for c, (normal, _) in enumerate(cones) if normal is None]
        offsets = np.zeros((len(cones), 3))
        # Each row is (t - m n) / sigma, n the unit lateral direction: the NLP has its own t
        # (the tangent moves with q) and takes m n as the offset.
        for row, c in zip(rows, prior_contacts if len(rows) else [], strict=True):
            block = row[4 * c : 4 * c + 3]
            weights[c] = block @ tangents[c]
            offsets[c] = tangents[c] - block / weights[c]
        result = self._exact.solve(
            context.model,
            context.tensions,
            context.tension_std,
            (fit.q, fit.tensions, np.array(fit.forces), np.array(fit.arc_lengths)),
            cones,
            self.fixed_locations,
            weights,
            offsets,
        )
        if not result.success:
            fit.refinement_failure = f"NLP refinement failed: IPOPT {result.message}"
            return fit
        arc_lengths = [float(x) for x in result.arc_lengths]
        forces = list(result.forces)
        lin = self._linearize(context, result.q, result.tensions, arc_lengths, forces)
        if lin is None:
            fit.refinement_failure = "NLP refinement: the linearization at its solution failed"
            return fit
        refined = self._fit_from(
            lin, result.q, result.tensions, arc_lengths, forces, True, fit.iterations
        )
        refined.search_incomplete = fit.search_incomplete  # the contact set is unchanged
        return refined

    @property
    def _reuse_allowed(self) -> bool:
        return self.linearization_tolerance > 0 and self._exact is None

    def _link_span(self, arc_lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc-length span [m] of the rigid link (or base stub) carrying each arc length."""
        joints = self.chain.joint_arc_lengths
        bounds = np.concatenate([[0.0], joints, [self.catheter.length]])
        index = self.chain.link_index(arc_lengths) + 1
        return bounds[index], bounds[index + 1]

    def _contacts_hold(self, context, fit: Fit) -> bool:  # noqa: ANN001
        """Would the full fit keep this contact set? (chi-square, Wald and merge tests).

        A fit that does not explain the data (chi-square beyond its threshold) never holds,
        even with ``max_contacts`` contacts: its residual is not noise, and the sensitivities
        of an earlier frame are no guide to where its minimum lies.
        """
        n_c = len(fit.arc_lengths)
        if fit.chi_square > self._threshold(self._dof(context, n_c)):
            return False
        s = np.sort(fit.arc_lengths)
        if n_c > 1 and np.min(np.diff(s)) < self.merge_distance:
            return False
        if n_c:
            return min(self._force_significance(fit)) >= self._threshold(3)
        return True

    def _cone_constraints(self, forces, tangents, points, n_params):  # noqa: ANN001, ANN202
        """Linearized friction cones as rows of ``G dtheta <= h``."""
        rows, bounds = [], []
        for c, (force, tangent) in enumerate(zip(forces, tangents, strict=True)):
            surface = self._surface_of(points[c])
            if surface is not None:
                normal = self.surfaces[surface].normal
                mu = self.surfaces[surface].friction_coefficient
                mu = self.friction_coefficient if mu is None else mu
                u = np.cross(normal, tangent)
                if np.linalg.norm(u) < 1e-9:
                    u = np.cross(normal, [1.0, 0.0, 0.0])
                u /= np.linalg.norm(u)
                v = np.cross(normal, u)
                directions = [np.cos(a) * u + np.sin(a) * v for a in np.arange(8) * np.pi / 4]
                inscribed = mu * np.cos(np.pi / 8)
                normals = [-normal] + [d - inscribed * normal for d in directions]
            else:
                lateral = force - (force @ tangent) * tangent
                norm = np.linalg.norm(lateral)
                if norm < 1e-12:
                    continue  # no lateral direction yet: the next step sets it
                n_hat = lateral / norm
                mu = self.friction_coefficient
                normals = [tangent - mu * n_hat, -tangent - mu * n_hat]
            for a in normals:
                row = np.zeros(n_params)
                row[4 * c : 4 * c + 3] = a
                rows.append(row)
                bounds.append(-a @ force)
        if not rows:
            return None, None
        return np.array(rows), np.array(bounds)

    def _surface_of(self, point: np.ndarray) -> int | None:
        best, index = np.inf, None
        for i, surface in enumerate(self.surfaces):
            distance = abs((point - surface.point) @ surface.normal)
            if distance <= surface.capture_distance and distance < best:
                best, index = distance, i
        return index

    # ------------------------------------------------------------------ model selection
    def _threshold(self, dof: int) -> float:
        dof = max(dof, 1)
        if dof not in self._thresholds:
            self._thresholds[dof] = float(chi2.ppf(self.confidence, dof))
        return self._thresholds[dof]

    def _dof(self, context, n_contacts: int) -> int:  # noqa: ANN001
        return context.model.size - self._per_contact * n_contacts

    @property
    def _per_contact(self) -> int:
        """Parameters per contact: a force, and a location unless locations are known."""
        return 3 if self.fixed_locations else 4

    def _select_contacts(self, context, fit: Fit) -> tuple[Fit, int]:  # noqa: ANN001
        extra = 0
        if fit.converged:  # the tests that drop contacts need a converged fit
            fit, merged_iterations = self._merge_and_drop(context, fit)
            extra += merged_iterations
        # Each round proposes one contact; a round that ends with no more contacts than it
        # started with (the new one was merged or dropped) ends the search.
        for _ in range(self.max_contacts):
            if len(fit.arc_lengths) >= self.max_contacts:
                break
            before = len(fit.arc_lengths)
            dof = self._dof(context, before)
            if fit.chi_square <= self._threshold(dof):
                break
            proposal = self._propose(fit)
            if proposal is None:
                break
            s_new, f_new = proposal
            trial = self._refine(
                context,
                fit.q,
                fit.tensions,
                [*fit.arc_lengths, s_new],
                [*fit.forces, f_new],
                travel=True,
            )
            extra += trial.iterations
            gain = fit.chi_square - trial.chi_square
            required = float(chi2.ppf(self.confidence, self._per_contact))
            if trial.failed or not trial.converged:
                # chi^2 asks for another contact but its fit did not converge: the search is
                # unfinished, and the estimate must say so even if the current fit converges.
                fit.search_incomplete = True
                break
            if gain < required:
                break
            fit, merged_iterations = self._merge_and_drop(context, trial)
            extra += merged_iterations
            if len(fit.arc_lengths) <= before:
                break
        return fit, extra

    def _merge_and_drop(self, context, fit: Fit) -> tuple[Fit, int]:  # noqa: ANN001
        """Merge contacts that are too close, drop insignificant ones, refit if changed."""
        extra = 0
        for _ in range(2 * self.max_contacts + 1):
            s, f = list(fit.arc_lengths), list(fit.forces)
            changed = False
            order = np.argsort(s)
            for a, b in zip(order[:-1], order[1:], strict=True):
                if s[b] - s[a] < self.merge_distance:
                    weight_a, weight_b = np.linalg.norm(f[a]), np.linalg.norm(f[b])
                    total = weight_a + weight_b
                    s_merged = (weight_a * s[a] + weight_b * s[b]) / total if total > 0 else s[a]
                    f_merged = f[a] + f[b]
                    keep = [i for i in range(len(s)) if i not in (a, b)]
                    s = [s[i] for i in keep] + [s_merged]
                    f = [f[i] for i in keep] + [f_merged]
                    changed = True
                    break
            if not changed and s:
                scores = self._force_significance(fit)
                weakest = int(np.argmin(scores))
                if scores[weakest] < float(chi2.ppf(self.confidence, 3)):
                    s = [x for i, x in enumerate(s) if i != weakest]
                    f = [x for i, x in enumerate(f) if i != weakest]
                    changed = True
            if not changed:
                return fit, extra
            refit = self._refine(context, fit.q, fit.tensions, s, f)
            extra += refit.iterations
            if refit.failed:
                return fit, extra
            fit = refit
        return fit, extra

    def _force_significance(self, fit: Fit) -> list[float]:
        """Wald statistic of each contact force, with its own location held fixed.

        With the location free, a weak force and a shifted location trade off and the marginal
        covariance hides a clear detection; with it fixed, the statistic is the chi-square
        increase of removing the force (to first order), the other parameters re-fitted.
        """
        A = self._fit_covariance(fit)
        scores = []
        for c in range(len(fit.arc_lengths)):
            f, k = slice(4 * c, 4 * c + 3), 4 * c + 3
            # Covariance given the location (the inverse of N without its row and column):
            # a rank-one downdate of the full covariance. Known locations are decoupled.
            block = A[f, f]
            if not self.fixed_locations and np.isfinite(A[k, k]) and A[k, k] > 0:
                block = block - np.outer(A[f, k], A[k, f]) / A[k, k]
            try:
                score = float(fit.forces[c] @ np.linalg.solve(block, fit.forces[c]))
            except np.linalg.LinAlgError:
                score = 0.0
            # A force without a finite covariance is not determined by the data: not
            # significant (a NaN would never be dropped).
            scores.append(score if np.isfinite(score) else 0.0)
        return scores

    def _propose(self, fit: Fit) -> tuple[float, np.ndarray] | None:
        """Best new contact by orthogonal matching pursuit on the linearized model."""
        chain = self.chain
        configuration = fit.configuration
        # A full fit's linearization (set by _fit_from).
        assert configuration is not None and fit.factor is not None
        assert fit.jacobian is not None and fit.residual is not None
        assert fit.sensitivity is not None and fit.augmented_residual is not None
        m = len(fit.residual)
        # X = H^{-T} C^T, so that the sensitivity of the measurements to a force at s is
        # -C H^{-1} J(s)^T = -(J(s) X)^T.
        try:
            X = fit.factor.solve(fit.jacobian.T, transpose=True)
        except np.linalg.LinAlgError:
            return None
        jac = configuration.position_jacobians(self.candidates)  # (K, 3, nv)
        K = len(self.candidates)
        S_candidates = -(jac.reshape(3 * K, chain.nv) @ X).T  # (m, 3K)
        S_candidates = np.vstack([S_candidates, np.zeros((fit.sensitivity.shape[0] - m, 3 * K))])
        residual = np.concatenate([fit.residual, fit.augmented_residual[m:]])
        active = fit.sensitivity
        if active.shape[1]:
            Q, _ = np.linalg.qr(active)
            residual = residual - Q @ (Q.T @ residual)
            S_candidates = S_candidates - Q @ (Q.T @ S_candidates)
        blocks = S_candidates.reshape(-1, K, 3).transpose(1, 0, 2)  # (K, rows, 3)
        A = np.einsum("kri,krj->kij", blocks, blocks) + 1e-12 * np.eye(3)
        b = np.einsum("kri,r->ki", blocks, residual)
        try:
            best_force = -np.linalg.solve(A, b[..., None])[..., 0]
        except np.linalg.LinAlgError:
            return None
        gains = -np.einsum("ki,ki->k", b, best_force)
        best = int(np.argmax(gains))
        s = float(self.candidates[best])
        force = best_force[best]
        tangent = configuration.tangents([s])[0]
        axial = force @ tangent
        lateral = force - axial * tangent
        bound = self.friction_coefficient * np.linalg.norm(lateral)
        force = lateral + np.clip(axial, -bound, bound) * tangent
        return s, force

    # ------------------------------------------------------------------ outputs
    def _fit_covariance(self, fit: Fit) -> np.ndarray:
        """The inverse of the fit's normal matrix, computed once per fit."""
        if fit.covariance is None:
            fit.covariance = self._covariance(fit.normal_matrix)
        return fit.covariance

    @staticmethod
    def _covariance(normal_matrix: np.ndarray) -> np.ndarray:
        try:
            return np.linalg.inv(normal_matrix)
        except np.linalg.LinAlgError:
            return np.full_like(normal_matrix, np.inf)

    @staticmethod
    def _contact_points(fit: Fit) -> np.ndarray | None:
        """The fit's contact positions (n_c, 3) [m], if it has them."""
        if fit.positions is None and fit.configuration is not None and fit.arc_lengths:
            fit.positions = fit.configuration.positions(np.array(fit.arc_lengths))
        return fit.positions

    def _report(self, context, fit: Fit, iterations: int, elapsed: float) -> ContactEstimate:  # noqa: ANN001
        n_c = len(fit.arc_lengths)
        dof = self._dof(context, n_c)
        if fit.failed:
            status, message = EstimateStatus.SOLVER_FAILED, "a QP or linear solve failed"
        elif not fit.converged:
            status = EstimateStatus.NOT_CONVERGED
            message = f"Gauss-Newton did not converge in {self.max_iterations} iterations"
        elif fit.refinement_failure:
            status, message = EstimateStatus.SOLVER_FAILED, fit.refinement_failure
        elif fit.search_incomplete:
            status = EstimateStatus.NOT_CONVERGED
            message = (
                "the residual asks for another contact, but its fit did not converge in "
                f"{self.max_iterations} iterations"
            )
        elif fit.linearization is not None and not fit.linearization.get("stable", True):
            status = EstimateStatus.NOT_CONVERGED
            message = (
                "the fitted shape is not a stable equilibrium within the joints' range (its "
                "stiffness is not positive definite, a joint bends beyond +-pi/2, or a bend is "
                "tighter than one over a tendon's offset): the data ask for loads the model "
                "cannot hold"
            )
        else:
            condition = _condition(fit.normal_matrix)
            threshold = self._threshold(dof)
            if not np.isfinite(condition) or condition > self.max_condition:
                status = EstimateStatus.ILL_CONDITIONED
                message = f"normal matrix condition number {condition:.2e}"
            elif fit.chi_square > threshold:
                status = EstimateStatus.POOR_FIT
                message = (
                    f"chi-square {fit.chi_square:.1f} on {dof} degrees of freedom is beyond "
                    f"its {self.confidence} quantile {threshold:.1f}, with {n_c} of at most "
                    f"{self.max_contacts} contacts: raise max_contacts, or check the sensor "
                    "stds and the catheter model"
                )
            elif n_c == 0:
                status, message = EstimateStatus.NO_CONTACT, ""
            else:
                status, message = EstimateStatus.OK, ""
        covariance = self._fit_covariance(fit)
        contacts = []
        positions = self._contact_points(fit)
        if positions is not None and n_c:
            for c in range(n_c):
                contacts.append(
                    Contact(
                        arc_length=fit.arc_lengths[c],
                        position=positions[c],
                        force=fit.forces[c].copy(),
                        force_covariance=covariance[4 * c : 4 * c + 3, 4 * c : 4 * c + 3].copy(),
                        arc_length_std=0.0
                        if self.fixed_locations
                        else float(np.sqrt(max(covariance[4 * c + 3, 4 * c + 3], 0.0))),
                        surface=self._surface_of(positions[c]),
                    )
                )
            contacts.sort(key=lambda contact: contact.arc_length)
        return ContactEstimate(
            status=status,
            contacts=contacts,
            q=fit.q,
            tensions=fit.tensions,
            residual=fit.chi_square,
            dof=dof,
            iterations=iterations,
            solve_time=elapsed,
            message=message,
        )


def _condition(normal_matrix: np.ndarray) -> float:
    """2-norm condition number of a symmetric positive semidefinite matrix (inf if singular)."""
    if normal_matrix.size == 0:  # nothing to estimate (no contact, no tendon)
        return 1.0
    try:
        eigenvalues = np.linalg.eigvalsh(normal_matrix)
    except np.linalg.LinAlgError:
        return np.inf
    if not np.all(np.isfinite(eigenvalues)) or eigenvalues[0] <= 0.0:
        return np.inf
    return float(eigenvalues[-1] / eigenvalues[0])
