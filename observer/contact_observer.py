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
:math:`\sigma_c` the width of the axial prior.

:class:`ContactObserver` is the facade of a pipeline whose stages each have a module:

- the problem: the parameter layout (:mod:`observer.layout`), the linearization at a point
  (:mod:`observer.linearization`), the friction cones (:mod:`observer.cones`), the axial prior
  (:mod:`observer.axial_prior`) and its temporal memory (:mod:`observer.axial_memory`);
- the solver: Gauss-Newton over QPs for a fixed contact set (:mod:`observer.gauss_newton`),
  and optionally the exact-cone NLP (:mod:`observer.refinement`, :mod:`observer.nlp`);
- the contact-set search: propose, merge, drop (:mod:`observer.contact_search`), with the
  chi-square thresholds of :mod:`observer.chi_square`;
- the streaming shortcut: frames fitted on reused linearizations
  (:mod:`observer.streaming`, :mod:`observer.anchor`, :mod:`observer.affine_system`,
  :mod:`observer.model_check`);
- the report: statuses, contacts, covariance (:mod:`observer.report`,
  :mod:`observer.estimate`).

Its settings are one validated record (:class:`observer.settings.ObserverSettings`), and where
contacts may act is :class:`observer.sites.ContactSites`. Per frame: the warm start (the
previous fit) is fitted on a reused linearization if one holds; otherwise the previous
contacts are refitted by Gauss-Newton, the search adds, merges and drops contacts, the exact
cones refine if asked, a remembered friction state that the data contradict is dropped (and
the frame fitted again), and the report gives the status. With a ``frame_budget``
(:mod:`observer.budget`) every stage takes its linearizations from the frame's budget, and
what does not fit goes on in the next frame (status ``searching``). With an
``insertion_range`` (:mod:`observer.introducer`) each frame clamps the part of the chain
inside the introducer.
"""

from __future__ import annotations

import time

import numpy as np

from models import Catheter, PRBChain, SymbolicChain

from ._checks import brief, number, numbers
from .affine_system import AffineSystems
from .axial_memory import AxialMemory, axial_ratios, lateral_directions
from .axial_prior import AxialPrior
from .budget import FrameBudget
from .chi_square import ChiSquareTests
from .cones import Cones
from .contact_search import ContactSearch
from .estimate import Contact, ContactEstimate, EstimateStatus
from .exceptions import InputError
from .fit import Fit, FrameData, WarmStart
from .gauss_newton import GaussNewton
from .introducer import Introducer
from .linearization import Linearizer
from .measurement import MeasurementModel, ShapeMeasurement
from .model_check import ModelCheck
from .nlp import ExactConeRefinement
from .qp import QPSolver
from .refinement import ExactStage
from .report import Reporter
from .settings import ObserverSettings
from .sites import ContactSites
from .streaming import LinearizationReuse
from .surface import Surface

#: Gauss-Newton iterations for the previous frame's contacts before the contact set is
#: questioned [-]: a streaming frame needs one or two; more means the contacts changed.
_WARM_ITERATIONS = 6

__all__ = ["Contact", "ContactEstimate", "ContactObserver", "EstimateStatus", "Surface"]


class ContactObserver:
    """Estimates contact forces and locations on a tendon-driven catheter.

    Args:
        catheter: The catheter description.
        n_links: Links of the observer's PRB chain.
        max_contacts: Largest number of simultaneous contacts (>= 0).
        friction_coefficient: Friction between catheter wall and environment [-], >= 0; bounds
            the axial part of a contact force on the body, and how far a contact at the
            distal end (the tip's cap, :mod:`observer.cones`) may pull the tip forward: the cap
            may be pushed back along the tangent freely, where the data ask for it.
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
            constrained least squares. At the tip's cap the body's cone and this prior are
            the first hypothesis; where the data see the axial force or deny the prior, the
            cap's cone opens there without a prior (:mod:`observer.axial_prior`).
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
            again without it. A change of the insertion forgets too (the catheter slides
            through its contacts).
        insertion_range: Smallest and largest insertion out of the fixed introducer at the
            base [m] (see :mod:`observer.introducer`): the free length at insertion ``d`` is
            ``L + d``. The chain is then built for the longest free length, with
            ``n_links`` links per nominal length ``L`` (as :class:`models.ContactSimulator`
            builds its own), and each frame clamps the part inside the introducer.
            ``(0, 0)``: a fixed free length. Known ``contact_locations`` are then places on
            the catheter counted from the exit at zero insertion (``[L]``: the tip).
            Not with ``refinement="nlp"``.
        frame_budget: Linearizations of the fit one frame may do (each about 1-1.5 ms at 50
            links: an equilibrium evaluation, its tangent factorized, the kinematics and a
            small QP; one at the point where the previous stage or frame ended is cached and
            not counted), >= 2; ``None``: every frame finishes its fit and its contact search.
            With a budget, a frame whose fit or search is not done when it runs out returns
            on time with status ``searching`` (the current iterate's numbers) and the next
            frame goes on from there: a new contact takes a few frames to be confirmed.
            See :mod:`observer.budget`.
        frame_time: Wall time one frame may take [s], > 0, or ``None``: as ``frame_budget``,
            but counted in time (an iteration starts only if it is expected to end in
            time, its cost measured on the previous ones), so that a long or finely
            discretized catheter is bounded too. The answer then depends on the machine's
            speed and load; a frame does at least two linearizations (plus the streaming
            shortcut's checks), whatever the time. Both limits may be given.

        tip_cap: How a contact at the distal end (s = L) is treated. ``"auto"``: first
            like the body (its cone and axial prior: the side of the tip touching), with the
            cap's cone opened where the data see the axial force or deny the prior (a
            sideways touch stays within the body's claims; a head-on push that the data do
            not see is then reported with the body's narrower axial spread). ``"open"``: the
            cap's cone, no axial prior at the tip (the axial part is what the data say, with
            their variance: for a tip pushed into walls of any orientation, as in ablation);
            a frame that starts far from its solution is fitted under the body's hypothesis
            first, then refitted from there with the cap open. ``"body"``: never the cap
            (the behaviour before the cap).
        contacts_present: With ``contact_locations``: every known place is in contact in
            every frame (the known-contact setting of Khan et al.): the search puts every
            place in the fit and never drops one for an insignificant force (each force is
            only held to its cone, so it may still come out near zero). ``False`` (default):
            the known places are where contacts may act, and the data decide which do.
            Needs ``max_contacts`` >= the number of places.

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
        insertion_range: tuple[float, float] = (0.0, 0.0),
        frame_budget: int | None = None,
        frame_time: float | None = None,
        tip_cap: str = "auto",
        contacts_present: bool = False,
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
            insertion_range=insertion_range,
            frame_budget=frame_budget,
            frame_time=frame_time,
            tip_cap=tip_cap,
            contacts_present=contacts_present,
        )
        self.catheter = catheter
        self.chain: PRBChain = settings.discretize(catheter)
        self.qp = QPSolver(settings.qp_solver)
        self.sites = sites = ContactSites.build(settings, self.chain)
        self._build_pipeline(settings, sites)
        self._state: WarmStart | None = None
        #: Chain arc length of the introducer's exit in the warm start's frame [m].
        self._state_exit = 0.0
        self._last_insertion: float | None = None
        #: Running estimate of one fit iteration's wall time [s], for ``frame_time``.
        self._iteration_cost = 0.0

    def _build_pipeline(self, settings: ObserverSettings, sites: ContactSites) -> None:
        """The stages of the estimate, each given the pieces it needs."""
        chain, n_t = self.chain, self.catheter.n_tendons
        cones = Cones(settings.friction_coefficient, tuple(settings.surfaces), self.catheter.length)
        self._memory = AxialMemory(
            settings.friction_coefficient, sites.merge_distance, settings.axial_memory
        )
        prior = AxialPrior(settings.axial_prior, cones, self._memory, settings.tip_cap)
        self._cones, self._prior = cones, prior
        self._linearizer = Linearizer(chain, settings.gravity, sites.fixed, prior)
        self._tests = ChiSquareTests(settings.confidence, sites.per_contact)
        self._solver = GaussNewton(
            self._linearizer, cones, self.qp, sites, n_t, settings.max_iterations
        )
        self._search = ContactSearch(
            self._solver,
            self._tests,
            sites,
            chain,
            settings.friction_coefficient,
            settings.max_contacts,
            keep_all=settings.contacts_present,
        )
        self._exact = (
            ExactStage(
                ExactConeRefinement(SymbolicChain(chain), settings.gravity),
                cones,
                prior,
                self._linearizer,
                sites.fixed,
            )
            if settings.refinement == "nlp"
            else None
        )
        self._reuse = LinearizationReuse(
            chain,
            self._linearizer,
            AffineSystems(chain, prior, cones, self.qp, sites.fixed),
            self._search,
            ModelCheck(chain, settings.gravity),
            sites.merge_distance,
            settings.linearization_tolerance,
            sites.fixed,
            settings.max_contacts,
        )
        self._reporter = Reporter(settings, self._tests, cones, sites.fixed)

    # ------------------------------------------------------------------ settings, read-only
    @property
    def max_contacts(self) -> int:
        """Largest number of simultaneous contacts."""
        return self.settings.max_contacts

    @property
    def friction_coefficient(self) -> float:
        """Friction between catheter wall and environment [-]."""
        return self.settings.friction_coefficient

    @property
    def surfaces(self) -> tuple[Surface, ...]:
        """Known environment surfaces."""
        return tuple(self.settings.surfaces)

    @property
    def gravity(self) -> np.ndarray | None:
        """Gravity in the base frame (3,) [m/s^2], or ``None``."""
        return self.settings.gravity

    @property
    def confidence(self) -> float:
        """Confidence level of the contact tests [-]."""
        return self.settings.confidence

    @property
    def max_iterations(self) -> int:
        """Gauss-Newton iterations allowed per fit."""
        return self.settings.max_iterations

    @property
    def max_condition(self) -> float:
        """Largest condition number of the normal matrix for status ``ok`` [-]."""
        return self.settings.max_condition

    @property
    def refinement(self) -> str:
        """``"qp"`` or ``"nlp"``."""
        return self.settings.refinement

    @property
    def linearization_tolerance(self) -> float:
        """Streaming shortcut tolerance [standard deviations]."""
        return self.settings.linearization_tolerance

    @property
    def axial_prior(self) -> bool:
        """Whether wall contacts' axial force has a prior over the cone."""
        return self.settings.axial_prior

    @property
    def axial_memory(self) -> float:
        """Correlation time of the temporal axial prior [frames]."""
        return self.settings.axial_memory

    @property
    def insertion_range(self) -> tuple[float, float]:
        """Smallest and largest insertion [m]."""
        return self.settings.insertion_range

    @property
    def tip_cap(self) -> str:
        """How a contact at the distal end is treated: ``"auto"``, ``"open"`` or ``"body"``."""
        return self.settings.tip_cap

    @property
    def merge_distance(self) -> float:
        """Contacts closer than this merge [m]."""
        return self.sites.merge_distance

    @property
    def candidates(self) -> np.ndarray:
        """Arc lengths where a new contact may be proposed [m]."""
        return self.sites.candidates

    @property
    def fixed_locations(self) -> bool:
        """Whether contact locations are known (``contact_locations`` given)."""
        return self.sites.fixed

    # ------------------------------------------------------------------ public entry points
    def reset(self) -> None:
        """Forget the streaming state (previous contacts and shape)."""
        self._state = None
        self._state_exit = 0.0
        self._last_insertion = None
        self._linearizer.forget()
        self._memory.clear()
        self._prior.close_cap()
        self._reuse.reset()

    def prepare(self, shape: ShapeMeasurement, insertion: float = 0.0) -> None:
        """Build ahead what the frames of this sensor layout need, so that no frame builds it.

        The streaming shortcut checks a fit on a reused linearization with a CasADi function
        built once per number of contacts and sensor layout (about 0.1 s each at 50 links,
        about 1 s at 400). Without a frame budget (``frame_budget``, ``frame_time``) the
        first frame that needs one (the stream's second) builds those of every contact
        count at once; with a budget, frames never build one (they fit in full instead), so
        call this once before a budgeted stream to give them the shortcut. A no-op when the shortcut
        is off (``linearization_tolerance=0``, ``refinement="nlp"``) or the introducer
        clamps the chain at ``insertion``.

        Args:
            shape: A shape measurement with the stream's sensors (its values are not used).
            insertion: The stream's insertion [m].

        Raises:
            InputError: On an invalid shape or insertion.
        """
        frame = self._frame(np.zeros(self.catheter.n_tendons), shape, None, insertion)
        if self._reuses(frame):
            self._reuse.prepare(frame.model, self.settings.max_contacts)

    def estimate(
        self,
        tensions: np.ndarray,
        shape: ShapeMeasurement,
        tension_std: float | np.ndarray | None = None,
        insertion: float = 0.0,
    ) -> ContactEstimate:
        """Estimate the contacts of one frame, warm-started from the previous frame.

        Args:
            tensions: Measured proximal tensions, (n_tendons,) [N].
            shape: The shape measurement of this frame, in the base frame at the
                introducer's exit, arc lengths counted from the exit (gratings fixed in the
                material move with the insertion: :func:`models.sensors.material_arc_lengths`).
            tension_std: Tension noise [N], scalar or per tendon; default 1 % of the reading
                plus 1 mN.
            insertion: How far the catheter is advanced out of the introducer [m], within
                ``insertion_range``; the free length is ``L + insertion``.

        Returns:
            The estimate; check ``status`` before using the numbers. Contact arc lengths
            count from the introducer's exit.

        Raises:
            InputError: On invalid inputs, or too little data to observe ``max_contacts``.
        """
        start = time.perf_counter()
        frame = self._frame(tensions, shape, tension_std, insertion)
        if self._last_insertion is not None and frame.clamped and insertion != self._last_insertion:
            self._memory.clear()  # advancing slides the catheter through its contacts
        state = self._warm_start(frame)
        settings = self.settings
        budget = FrameBudget(settings.frame_budget, settings.frame_time, self._iteration_cost)
        fit, iterations, linearized = self._fit_frame(frame, state, budget)
        if (
            self._cones.cap_open
            and (fit.failed or not fit.converged)
            and not fit.stopped
            and budget.allows(2)
        ):
            # The open cap lets a weakly seen axial force run off: back to the body's
            # hypothesis for this frame (the test below may open the cap again, from there).
            self._prior.close_cap()
            fit, more, linearized = self._fit_frame(frame, state, budget)
            iterations += more
        stale = self._stale_memory(fit)
        if stale:
            # A contact's friction state changed (it started to slide, or it is another
            # contact): the data contradict the remembered ratio. Forget it and fit again
            # (in the next frame if this one's budget is spent).
            self._memory.forget(stale)
            if budget.allows(2):
                fit, more, linearized = self._fit_frame(frame, state, budget)
                iterations += more
            else:
                fit.stopped = budget.cut = True
        if not fit.stopped and budget.allows(2) and self._released_cap(frame, fit):
            # The tip may be pushed along its tangent beyond what the body's cone allows (a
            # head-on push), or the data see its axial part: fit the same contacts again
            # with the cap's cone open and no prior there, and keep that if it holds.
            refit, more = self._refit(frame, fit, budget)
            iterations += more
            if not refit.stopped and self._prior.open_supported(refit, self._tests.threshold(1)):
                fit, linearized = refit, False
            else:
                self._prior.close_cap()
        budget.finish()
        self._iteration_cost = budget.iteration_cost
        estimate = self._reporter.report(frame, fit, iterations, time.perf_counter() - start)
        estimate.linearized = linearized
        estimate.insertion = frame.introducer.insertion if frame.introducer else 0.0
        for contact in estimate.contacts:  # from the chain's base to the exit
            contact.arc_length -= fit.exit_arc_length
        if estimate.status == EstimateStatus.OK and self._memory.enabled:
            self._memory.remember(
                fit.arc_lengths,
                axial_ratios(fit, self._cones, self._prior),
                lateral_directions(fit, self._cones, self._prior),
            )
        else:
            self._memory.clear()
        self._prior.settle_cap(fit, self._tests.threshold(1), self._memory.enabled)
        if linearized or (not fit.failed and (fit.converged or fit.stopped)):
            if fit.restart:
                self._state = WarmStart(fit.q, fit.tensions)
            elif fit.next_contacts is not None:
                arcs, forces = fit.next_contacts
                self._state = WarmStart(fit.q, fit.tensions, list(arcs), list(forces))
            else:
                self._state = WarmStart(
                    fit.q, fit.tensions, list(fit.arc_lengths), list(fit.forces)
                )
            self._state_exit = frame.exit_arc_length
            # (A reused linearization has kept its anchors already.)
            lin = fit.linearization
            if not linearized and self._reuses(frame) and lin is not None:
                self._reuse.remember(frame.model, lin, fit)
        else:
            self._state = None  # do not warm-start from a failed frame
        self._last_insertion = estimate.insertion
        return estimate

    def _reuses(self, frame: FrameData) -> bool:
        """Whether this frame may use (and leave) reusable linearizations.

        Not with part of the chain in the introducer: the check of a reused linearization
        (:class:`observer.model_check.ModelCheck`) evaluates the unclamped chain.
        """
        return self.settings.reuses_linearizations and not frame.clamped

    def _warm_start(self, frame: FrameData) -> WarmStart:
        """The previous fit moved to this frame's insertion (or the neutral shape).

        The joints now inside the introducer are straightened; a contact of unknown place
        on the body keeps its distance from the exit (the walls stay where they are while
        the catheter slides through them), within the free part; one at the tip stays at the
        tip (the tip pushes on what it touches).
        """
        state = self._state
        if state is None:
            return WarmStart(self.chain.neutral(), frame.tensions.copy())
        shift = frame.exit_arc_length - self._state_exit
        first = 0 if frame.introducer is None else frame.introducer.first_coordinate
        if shift == 0.0 and (first == 0 or not np.any(state.q[:first])):
            return state
        q = state.q.copy()
        q[:first] = 0.0
        arc_lengths = list(state.arc_lengths)
        if not self.sites.fixed:
            low = max(self.sites.first_joint, frame.lowest_arc_length)
            tip = self.sites.length
            arc_lengths = [
                s if s >= tip - 1e-12 * tip else float(np.clip(s + shift, low, tip))
                for s in arc_lengths
            ]
        return WarmStart(q, state.tensions, arc_lengths, list(state.forces))

    # ------------------------------------------------------------------ the pipeline
    def _fit_frame(
        self, frame: FrameData, state: WarmStart, budget: FrameBudget
    ) -> tuple[Fit, int, bool]:
        """The frame's fit from the warm start: its linearizations, and whether it reused one.

        Every stage takes its linearizations from ``budget``; one that finds it spent leaves
        the fit ``stopped`` for the next frame.
        """
        fast = self._reuse.fit(frame, state, budget) if self._reuses(frame) else None
        if fast is None and self._switches(frame):
            fast = self._reuse.switched(frame, float(self.sites.candidates[0]), budget)
        if fast is not None:
            return fast[0], fast[1], True
        if budget.limited and self._reuse.relinearized_at is not None:
            # The shortcut's relinearization, paid from the budget: go on from there.
            state = self._reuse.relinearized_at
        solver = self._solver
        fit = solver.fit(
            frame,
            state.q,
            state.tensions,
            state.arc_lengths,
            state.forces,
            max_iterations=min(_WARM_ITERATIONS, self.settings.max_iterations),
            budget=budget,
        )
        iterations = fit.iterations
        if state.arc_lengths and self._released(frame, fit):
            if budget.allows(2):
                fit = solver.fit(frame, state.q, frame.tensions, [], [], budget=budget)
                iterations += fit.iterations
            else:
                fit.stopped = budget.cut = True
                fit.restart = True  # the next frame starts over from no contact
        if not fit.failed and not fit.stopped:
            fit, extra = self._search.select(frame, fit, budget)
            iterations += extra
        if not fit.failed and not fit.converged and not fit.stopped:
            if budget.allows(2):
                incomplete = fit.search_incomplete
                fit = solver.fit(
                    frame, fit.q, fit.tensions, fit.arc_lengths, fit.forces, budget=budget
                )
                fit.search_incomplete = incomplete
                iterations += fit.iterations
            else:
                fit.stopped = budget.cut = True
        if self._exact is not None and not fit.failed and fit.converged and fit.arc_lengths:
            fit = self._exact.refine(frame, fit)
        return fit, iterations, False

    def _switches(self, frame: FrameData) -> bool:
        """Whether a rejected shortcut may try the other contact set of one known place.

        With a single known place (a tip contact at ``[L]``), a fixed free length and the data
        deciding whether it touches (:meth:`LinearizationReuse.switched`).
        """
        settings = self.settings
        return (
            self._reuses(frame)
            and self.sites.fixed
            and len(self.sites.candidates) == 1
            and settings.max_contacts >= 1
            and not settings.contacts_present
            and settings.insertion_range == (0.0, 0.0)
        )

    def _released(self, frame: FrameData, fit: Fit) -> bool:
        """Whether the warm fit asks to start over from no contact.

        Slow convergence of an adequate fit with a force that is no longer significant is the
        sign of a contact that was released (its location wanders with a vanishing force):
        start over from no contact. If every force stays significant, a location is only
        hopping across a joint of the chain (where the backbone turns): the fit is converged
        further below. An inadequate fit means a contact was made: converging the old
        contacts would only drag them toward it, so the selection proposes one from this fit
        at once. A failed fit starts over too.
        """
        if fit.failed:
            return True
        if fit.converged or self.settings.contacts_present:
            return False
        adequate = fit.chi_square <= self._tests.threshold(
            self._tests.dof(frame, len(fit.arc_lengths))
        )
        return adequate and (
            not fit.arc_lengths
            or min(self._search.force_significance(fit)) < self._tests.threshold(3)
        )

    def _stale_memory(self, fit: Fit) -> set[int]:
        """Remembered friction states that this frame's data contradict (indices)."""
        if not self._memory.entries or fit.failed:
            return set()
        ratios = axial_ratios(fit, self._cones, self._prior)
        directions = lateral_directions(fit, self._cones, self._prior)
        return self._memory.stale(fit.arc_lengths, ratios, self._tests.threshold(1), directions)

    def _refit(self, frame: FrameData, fit: Fit, budget: FrameBudget) -> tuple[Fit, int]:
        """Gauss-Newton from ``fit`` with its contact set; its linearizations."""
        refit = self._solver.fit(
            frame, fit.q, fit.tensions, fit.arc_lengths, fit.forces, budget=budget
        )
        if self._exact is not None and not refit.failed and refit.converged and refit.arc_lengths:
            refit = self._exact.refine(frame, refit)
        return refit, refit.iterations

    def _released_cap(self, frame: FrameData, fit: Fit) -> bool:
        """Whether this fit contradicts the body's prior at the tip's cap (then released)."""
        if fit.failed:
            return False
        dof = self._tests.dof(frame, len(fit.arc_lengths))
        poor = fit.chi_square > self._tests.threshold(dof)
        return self._prior.release_cap(fit, self._tests.threshold(1), poor)

    # ------------------------------------------------------------------ inputs
    def _frame(
        self,
        tensions: np.ndarray,
        shape: ShapeMeasurement,
        tension_std: float | np.ndarray | None,
        insertion: float = 0.0,
    ) -> FrameData:
        """The frame's checked data and measurement model.

        Raises:
            InputError: On invalid inputs, or too little data to observe ``max_contacts``.
        """
        tension, sigma_t = self._check_tensions(tensions, tension_std)
        if not isinstance(shape, ShapeMeasurement):
            raise InputError(f"shape: expected an observer.ShapeMeasurement, got {shape!r}")
        introducer = self._introducer(insertion)
        if introducer is not None:
            shape = introducer.to_chain(shape, self.catheter.length + introducer.insertion)
        model = MeasurementModel(self.chain, shape)
        max_contacts = self.settings.max_contacts
        needed = 4 * max_contacts + 1
        if model.size < needed:
            raise InputError(
                f"shape: {model.size} observed components cannot determine {max_contacts} "
                f"contacts (3 force components and a location each): give at least {needed}, "
                "or lower max_contacts"
            )
        return FrameData(model, tension, sigma_t, introducer)

    def _introducer(self, insertion: float) -> Introducer | None:
        """The introducer's clamp at ``insertion`` [m]; ``None`` for a fixed free length.

        Raises:
            InputError: If ``insertion`` is not a finite number within ``insertion_range``.
        """
        low, high = self.settings.insertion_range
        if low == high == 0.0:
            if number(insertion, "insertion", unit="m") != 0.0:
                raise InputError(
                    f"insertion: this observer has a fixed free length (insertion_range "
                    f"(0, 0)), got {insertion!r} m; build it with insertion_range=(lower, upper)"
                )
            return None
        # (A rounding error of the caller's insertion arithmetic is let through.)
        value = number(insertion, "insertion", unit="m")
        if not low - 1e-12 <= value <= high + 1e-12:
            raise InputError(
                f"insertion: must lie in the observer's insertion_range [{low:g}, {high:g}] m, "
                f"got {value:g}"
            )
        return Introducer.at(self.chain, min(max(value, low), high), high)

    def _check_tensions(
        self, tensions: np.ndarray, tension_std: float | np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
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
