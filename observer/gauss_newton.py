r"""The solver: Gauss-Newton (Levenberg-Marquardt damped) over QPs, for a fixed contact set.

Each iteration linearizes the problem (:mod:`observer.linearization`), which turns the step
into a small dense QP in :math:`\Delta\theta` with the linearized cones
(:mod:`observer.cones`), solved through qpsolvers, then moves the joint angles by the
linearized equilibrium :math:`\Delta q = -H^{-1}(r + G \Delta\theta)`. Positions are fitted
directly: nothing is differentiated.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .budget import FrameBudget
from .cones import Cones
from .fit import Fit, FrameData
from .layout import ParameterLayout
from .linearization import Linearization, Linearizer
from .qp import QPSolver
from .sites import ContactSites

__all__ = ["GaussNewton", "fit_from_linearization"]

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
#: With a frame budget, a fit whose next step would move the estimate by at most this many of
#: its standard deviations [-] takes that step without linearizing again: the affine model's
#: optimum, within 0.1 standard deviations of the fit's (1 % of its variance), as a reused
#: linearization is accepted (``linearization_tolerance``). It saves the last linearization
#: of a converging fit, which only confirms that the step is small.
_BUDGET_SHIFT = 0.1
#: ... if the equilibrium correction of that linearization is at most this [rad] (the step's
#: first-order equilibrium is then good to about its square).
_BUDGET_EQUILIBRIUM = 1e-4
#: Largest arc-length step of a contact per Gauss-Newton iteration, in link lengths [-]: the
#: trust radius starts at one link (the position has a kink at every joint) and doubles while
#: the location keeps moving the same way.
_TRUST_LINKS = 8


def fit_from_linearization(
    lin: Linearization,
    q: np.ndarray,
    tensions: np.ndarray,
    arc_lengths: list[float],
    forces: list[np.ndarray],
    converged: bool,
    iterations: int,
) -> Fit:
    """The fit at a linearization's point, with what the contact tests need from it."""
    return Fit(
        q,
        tensions,
        arc_lengths,
        forces,
        lin.chi2_data,
        lin.N,
        converged,
        iterations,
        factor=lin.geometry.factor,
        residual=lin.e,
        sensitivity=lin.S,
        augmented_residual=lin.e0,
        configuration=lin.geometry.configuration,
        linearization=lin,
        tangents=np.array(lin.geometry.tangents).reshape(len(arc_lengths), 3),
        exit_arc_length=lin.geometry.exit_arc_length,
    )


class GaussNewton:
    """Gauss-Newton fits of a fixed number of contacts.

    Args:
        linearizer: Linearizes the problem at a point.
        cones: The friction cones, linearized at each step.
        qp: The QP backend.
        sites: Where contacts may act (bounds of the locations, trust radius).
        n_tendons: Number of tendons.
        max_iterations: Default iterations per fit.
    """

    def __init__(
        self,
        linearizer: Linearizer,
        cones: Cones,
        qp: QPSolver,
        sites: ContactSites,
        n_tendons: int,
        max_iterations: int,
    ) -> None:
        self.linearizer = linearizer
        self.cones = cones
        self.qp = qp
        self.sites = sites
        self.n_tendons = n_tendons
        self.max_iterations = max_iterations

    def fit(
        self,
        frame: FrameData,
        q: np.ndarray,
        tensions: np.ndarray,
        arc_lengths: Sequence[float],
        forces: Sequence[np.ndarray],
        max_iterations: int | None = None,
        travel: bool = False,
        budget: FrameBudget | None = None,
    ) -> Fit:
        """Gauss-Newton fit of a fixed number of contacts from the given start.

        Args:
            frame: The frame's data.
            q: Starting joint angles [rad].
            tensions: Starting tensions [N].
            arc_lengths: Starting contact arc lengths [m].
            forces: Starting contact forces [N].
            max_iterations: Iterations allowed; default the observer's.
            travel: A contact was just proposed, possibly far from its place, and the others
                may have to make room: the locations' trust radii may grow (see
                ``_TRUST_LINKS``). Otherwise locations start near their optimum, and a
                contact whose force vanishes must not wander off fast.
            budget: The frame's budget of linearizations; each iteration takes one, and one
                is kept for the linearization at the last point. A fit it cuts short ends
                unconverged with ``stopped`` set. ``None``: no limit.
        """
        max_iterations = self.max_iterations if max_iterations is None else max_iterations
        budget = FrameBudget(None) if budget is None else budget
        stopped = False
        q = np.array(q, dtype=float)
        tensions = np.array(tensions, dtype=float)
        s = [float(x) for x in arc_lengths]
        f = [np.array(x, dtype=float) for x in forces]
        layout = ParameterLayout(len(s), self.n_tendons)
        # Arc-length trust radius per contact [m]: a contact's position has a kink at every
        # joint of the chain (the tangent turns there), so a contact whose optimum sits near a
        # joint would hop across it forever; each reversal of its step halves its radius.
        trust = np.full(layout.n_contacts, self.sites.link_length)
        last_ds = np.zeros(layout.n_contacts)
        iteration = 0
        for iteration in range(1, max_iterations + 1):
            if iteration > 1 and not budget.allows(2):
                stopped = budget.cut = True
                iteration -= 1
                break
            self._take(budget, frame, q, tensions, s, f)
            lin = self.linearizer.linearize(frame, q, tensions, s, f)
            if lin is None:
                return Fit.failure(q, tensions, s, f, iteration)
            P = self._damped(lin.N, layout)
            low = max(self.sites.first_joint, frame.lowest_arc_length)
            lb, ub = self._bounds(layout, s, tensions, trust, low)
            geometry = lin.geometry
            G, h = self.cones.linearized(layout, f, geometry.tangents, geometry.points, s)
            result = self.qp.solve(P, lin.S.T @ lin.e0, G, h, lb, ub)
            if not result.ok:
                return Fit.failure(q, tensions, s, f, iteration, lin.chi2_data, P)
            # Backends meet bounds to their own tolerance: clip, so that q and theta move
            # consistently (a bound violated by 1e-9 would otherwise cycle).
            assert result.x is not None  # ok
            step = np.clip(result.x, lb, ub)
            if _converged(lin, step, P):
                return fit_from_linearization(lin, q, tensions, s, f, True, iteration)
            q = q - lin.geometry.Zr - lin.geometry.ZG @ step
            if budget.limited and _close_enough(lin, step, P):
                tensions = self._apply(layout, step, s, f, tensions, low)
                return _stepped_fit(lin, step, q, tensions, s, f, iteration)
            ds = step[layout.locations]
            self._adapt_trust(trust, ds, last_ds, travel)
            last_ds = ds
            tensions = self._apply(layout, step, s, f, tensions, low)
        self._take(budget, frame, q, tensions, s, f)
        final = self.linearizer.linearize(frame, q, tensions, s, f)
        if final is None:
            return Fit.failure(q, tensions, s, f, iteration)
        fit = fit_from_linearization(final, q, tensions, s, f, False, iteration)
        fit.stopped = stopped
        return fit

    def _take(
        self,
        budget: FrameBudget,
        frame: FrameData,
        q: np.ndarray,
        tensions: np.ndarray,
        arc_lengths: list[float],
        forces: list[np.ndarray],
    ) -> None:
        """Count the linearization at this point against the budget, unless it is cached."""
        if self.linearizer.cached(frame, q, tensions, arc_lengths, forces):
            budget.skip()
        else:
            budget.take()

    def _damped(self, N: np.ndarray, layout: ParameterLayout) -> np.ndarray:
        """The QP's Hessian: the normal matrix, damped.

        Damp the step (Levenberg-Marquardt): two contacts that meet while a proposal
        converges share one force, which makes the QP singular. A location moves nothing
        while its force is zero: its diagonal gets a floor, (1e-3 ds / L)^2. Acting on the
        step only, the damping leaves the solution where it is.
        """
        P = N + np.diag(_STEP_DAMPING * np.diag(N))
        if layout.n_contacts and not self.sites.fixed:
            rows = layout.location_indices
            P[rows, rows] += 1e-6 / self.sites.length**2
        return P

    def _bounds(
        self,
        layout: ParameterLayout,
        arc_lengths: list[float],
        tensions: np.ndarray,
        trust: np.ndarray,
        low: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Step bounds: locations on the body within their trust radii, tensions >= 0.

        ``low``: the smallest arc length a location may take [m]: the first joint, or the
        introducer's exit if it is farther.

        A contact at the tip's open cap stays there: leaving it would make it a body contact,
        another hypothesis (:mod:`observer.cones`), and the fit would chatter between them.
        """
        lb = np.full(layout.size, -np.inf)
        ub = np.full(layout.size, np.inf)
        for c in range(layout.n_contacts):
            k = layout.location(c)
            if self.sites.fixed or self.cones.holds_at_cap(arc_lengths[c]):
                lb[k] = ub[k] = 0.0
            else:
                lb[k] = min(max(low - arc_lengths[c], -trust[c]), 0.0)
                ub[k] = min(self.sites.length - arc_lengths[c], trust[c])
        lb[layout.tensions] = -tensions
        return lb, ub

    def _adapt_trust(
        self, trust: np.ndarray, ds: np.ndarray, last_ds: np.ndarray, travel: bool
    ) -> None:
        """Update the locations' trust radii [m] in place after a step ``ds`` [m].

        A proposed contact's location that keeps moving the same way at its full radius is
        still far from its optimum: double the radius (up to _TRUST_LINKS links), so that it
        crosses the chain in a few iterations instead of one link per iteration. A reversal
        halves it.
        """
        if travel:
            pushing = (ds * last_ds > 0.0) & (np.abs(ds) >= trust * (1.0 - 1e-9))
            limit = _TRUST_LINKS * self.sites.link_length
            trust[pushing] = np.minimum(2.0 * trust[pushing], limit)
        trust[ds * last_ds < 0.0] *= 0.5

    def _apply(
        self,
        layout: ParameterLayout,
        step: np.ndarray,
        arc_lengths: list[float],
        forces: list[np.ndarray],
        tensions: np.ndarray,
        low: float,
    ) -> np.ndarray:
        """Move the forces and locations in place by ``step``; return the new tensions."""
        for c in range(layout.n_contacts):
            forces[c] = forces[c] + step[layout.force(c)]
            arc_lengths[c] = float(
                np.clip(arc_lengths[c] + step[layout.location(c)], low, self.sites.length)
            )
        return tensions + step[layout.tensions]


def _close_enough(lin: Linearization, step: np.ndarray, P: np.ndarray) -> bool:
    """Whether the step moves the estimate by at most ``_BUDGET_SHIFT`` standard deviations."""
    return (
        step @ P @ step <= _BUDGET_SHIFT**2
        and np.max(np.abs(lin.geometry.Zr), initial=0.0) <= _BUDGET_EQUILIBRIUM
    )


def _stepped_fit(
    lin: Linearization,
    step: np.ndarray,
    q: np.ndarray,
    tensions: np.ndarray,
    arc_lengths: list[float],
    forces: list[np.ndarray],
    iterations: int,
) -> Fit:
    """The fit at the affine model's optimum, one small ``step`` beyond ``lin``'s point.

    Joint angles, parameters and residuals are the affine predictions at the step; the
    normal matrix, sensitivities and shape (contact positions, tangents) are those of the
    linearization, a step of at most ``_BUDGET_SHIFT`` standard deviations away.
    """
    fit = fit_from_linearization(lin, q, tensions, arc_lengths, forces, True, iterations)
    predicted = lin.e0 + lin.S @ step
    m, n_t = len(lin.e), lin.layout.n_tendons
    fit.residual = predicted[:m]
    fit.augmented_residual = predicted
    fit.chi_square = float(predicted[: m + n_t] @ predicted[: m + n_t])
    fit.stepped = True
    return fit


def _converged(lin: Linearization, step: np.ndarray, P: np.ndarray) -> bool:
    """Whether the full step would change chi^2 by a statistically irrelevant amount.

    The step counts with the equilibrium correction: the current point is then the solution,
    and its linearization, already at hand, gives the covariance.
    """
    predicted = lin.e0 + lin.S @ step
    tolerance = _DECREMENT_TOL * lin.chi2 + _DECREMENT_FLOOR
    return (
        abs(lin.chi2 - predicted @ predicted) <= tolerance
        and step @ P @ step <= tolerance
        and np.max(np.abs(lin.geometry.Zr), initial=0.0) <= _EQUILIBRIUM_TOL
    )
