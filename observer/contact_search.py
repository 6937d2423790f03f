r"""The contact-set search: propose a contact, merge close ones, drop insignificant ones.

After a fit, the weighted residual :math:`\chi^2` is compared with its distribution under the
current model (chi-square with the residual degrees of freedom). If it is too large, a contact
is proposed where one more force explains most of the remaining residual: every candidate
place is scored by the :math:`\chi^2` reduction of its best force with the current parameters
projected out (orthogonal matching pursuit on the linearized model). The new contact is kept
only if the refined fit lowers :math:`\chi^2` significantly. Contacts whose force is not
significant (Wald test with the force covariance) are dropped; contacts closer than
``merge_distance`` merge at their force-weighted arc length.
"""

from __future__ import annotations

import numpy as np

from models import Configuration, PRBChain

from .budget import FrameBudget
from .chi_square import ChiSquareTests
from .fit import Fit, FrameData
from .gauss_newton import GaussNewton
from .jacobian_products import point_jacobian_products
from .sites import ContactSites

__all__ = ["ContactSearch"]


class ContactSearch:
    """Chooses the number and places of the contacts, refitting with the solver.

    Args:
        solver: Fits a fixed contact set.
        tests: The chi-square thresholds.
        sites: Candidate places, merge distance, whether locations are known.
        chain: The observer's PRB chain.
        friction_coefficient: The wall's friction coefficient [-] (a proposal is put in
            its cone).
        max_contacts: Largest number of contacts.
        keep_all: Every known place is in contact (``contacts_present``): the search adds
            the known places until all are in the fit, and never drops or merges one.
    """

    def __init__(
        self,
        solver: GaussNewton,
        tests: ChiSquareTests,
        sites: ContactSites,
        chain: PRBChain,
        friction_coefficient: float,
        max_contacts: int,
        keep_all: bool = False,
    ) -> None:
        self.keep_all = keep_all
        self.solver = solver
        self.tests = tests
        self.sites = sites
        self.chain = chain
        self.friction_coefficient = friction_coefficient
        self.max_contacts = max_contacts

    def select(
        self, frame: FrameData, fit: Fit, budget: FrameBudget | None = None
    ) -> tuple[Fit, int]:
        """The fit with contacts added, merged and dropped, and the iterations it took.

        With a ``budget``, the search stops where the frame's linearizations run out: the fit
        returned is then ``stopped`` (the next frame goes on from it). A proposal whose fit
        was cut short is kept in it, to be confirmed or dropped by the next frame's tests.
        """
        budget = FrameBudget(None) if budget is None else budget
        extra = 0
        keep = self.keep_all
        if fit.converged and not keep:  # the tests that drop contacts need a converged fit
            fit, merged_iterations = self.merge_and_drop(frame, fit, budget)
            extra += merged_iterations
        # Each round proposes one contact; a round that ends with no more contacts than it
        # started with (the new one was merged or dropped) ends the search.
        for _ in range(self.max_contacts):
            if fit.stopped or len(fit.arc_lengths) >= self.max_contacts:
                break
            before = len(fit.arc_lengths)
            if keep:
                if before >= len(self.sites.candidates):
                    break
            elif fit.chi_square <= self.tests.threshold(self.tests.dof(frame, before)):
                break
            proposal = self.propose(fit, frame.lowest_arc_length, exclude=keep)
            if proposal is None:
                break
            s_new, f_new = proposal
            if not budget.allows(2):
                # chi^2 asks for another contact: the next frame starts with the proposal.
                fit.stopped = budget.cut = True
                fit.next_contacts = ([*fit.arc_lengths, s_new], [*fit.forces, f_new])
                break
            trial = self.solver.fit(
                frame,
                fit.q,
                fit.tensions,
                [*fit.arc_lengths, s_new],
                [*fit.forces, f_new],
                travel=True,
                budget=budget,
            )
            extra += trial.iterations
            if trial.stopped and not trial.failed:
                return trial, extra  # the proposal is confirmed (or dropped) next frame
            gain = fit.chi_square - trial.chi_square
            if keep and not trial.failed:
                fit = trial  # a known contact: in the fit whatever its gain
                if not trial.converged:
                    fit.search_incomplete = True
                    break
                continue
            if trial.failed or not trial.converged:
                # chi^2 asks for another contact but its fit did not converge: the search is
                # unfinished, and the estimate must say so even if the current fit converges.
                fit.search_incomplete = True
                break
            if gain < self.tests.threshold(self.tests.per_contact):
                break
            fit, merged_iterations = self.merge_and_drop(frame, trial, budget)
            extra += merged_iterations
            if len(fit.arc_lengths) <= before:
                break
        return fit, extra

    def merge_and_drop(
        self, frame: FrameData, fit: Fit, budget: FrameBudget | None = None
    ) -> tuple[Fit, int]:
        """Merge contacts that are too close, drop insignificant ones, refit if changed.

        A refit that the ``budget`` cuts short ends the round (the fit is ``stopped``).
        """
        extra = 0
        for _ in range(2 * self.max_contacts + 1):
            merged = self._merged(fit.arc_lengths, fit.forces)
            if merged is None and fit.arc_lengths:
                merged = self._without_weakest(fit)
            if merged is None:
                return fit, extra
            if budget is not None and not budget.allows(2):
                # The set must change, but not in this frame: the next frame starts with it.
                fit.stopped = budget.cut = True
                fit.next_contacts = merged
                return fit, extra
            s, f = merged
            refit = self.solver.fit(frame, fit.q, fit.tensions, s, f, budget=budget)
            extra += refit.iterations
            if refit.failed:
                return fit, extra
            fit = refit
            if fit.stopped:
                return fit, extra
        return fit, extra

    def _merged(
        self, arc_lengths: list[float], forces: list[np.ndarray]
    ) -> tuple[list[float], list[np.ndarray]] | None:
        """The first pair closer than the merge distance merged, or ``None`` if there is none.

        The merged contact carries both forces, at their force-weighted arc length.
        """
        s, f = list(arc_lengths), list(forces)
        order = np.argsort(s)
        for a, b in zip(order[:-1], order[1:], strict=True):
            if s[b] - s[a] < self.sites.merge_distance:
                weight_a, weight_b = np.linalg.norm(f[a]), np.linalg.norm(f[b])
                total = weight_a + weight_b
                s_merged = (weight_a * s[a] + weight_b * s[b]) / total if total > 0 else s[a]
                f_merged = f[a] + f[b]
                keep = [i for i in range(len(s)) if i not in (a, b)]
                return [s[i] for i in keep] + [s_merged], [f[i] for i in keep] + [f_merged]
        return None

    def _without_weakest(self, fit: Fit) -> tuple[list[float], list[np.ndarray]] | None:
        """The contacts without the least significant one if it fails the Wald test."""
        scores = self.force_significance(fit)
        weakest = int(np.argmin(scores))
        if scores[weakest] >= self.tests.threshold(3):
            return None
        s = [x for i, x in enumerate(fit.arc_lengths) if i != weakest]
        f = [x for i, x in enumerate(fit.forces) if i != weakest]
        return s, f

    def force_significance(self, fit: Fit) -> list[float]:
        """Wald statistic of each contact force, with its own location held fixed.

        With the location free, a weak force and a shifted location trade off and the marginal
        covariance hides a clear detection; with it fixed, the statistic is the chi-square
        increase of removing the force (to first order), the other parameters re-fitted.
        """
        A = fit.covariance_matrix()
        layout = fit.layout
        scores = []
        for c in range(len(fit.arc_lengths)):
            f, k = layout.force(c), layout.location(c)
            # Covariance given the location (the inverse of N without its row and column):
            # a rank-one downdate of the full covariance. Known locations are decoupled.
            block = A[f, f]
            if not self.sites.fixed and np.isfinite(A[k, k]) and A[k, k] > 0:
                block = block - np.outer(A[f, k], A[k, f]) / A[k, k]
            try:
                score = float(fit.forces[c] @ np.linalg.solve(block, fit.forces[c]))
            except np.linalg.LinAlgError:
                score = 0.0
            # A force without a finite covariance is not determined by the data: not
            # significant (a NaN would never be dropped).
            scores.append(score if np.isfinite(score) else 0.0)
        return scores

    def explains(self, frame: FrameData, fit: Fit) -> bool:
        """Whether the fit's chi-square lies within its threshold (the data are explained)."""
        n_c = len(fit.arc_lengths)
        return fit.chi_square <= self.tests.threshold(self.tests.dof(frame, n_c))

    def holds(self, frame: FrameData, fit: Fit) -> bool:
        """Would the full search keep this contact set? (chi-square, Wald and merge tests).

        A fit that does not explain the data (chi-square beyond its threshold) never holds,
        even with ``max_contacts`` contacts: its residual is not noise, and the sensitivities
        of an earlier frame are no guide to where its minimum lies.
        """
        n_c = len(fit.arc_lengths)
        if not self.explains(frame, fit):
            return False
        if self.keep_all:
            return n_c == len(self.sites.candidates)
        s = np.sort(fit.arc_lengths)
        if n_c > 1 and np.min(np.diff(s)) < self.sites.merge_distance:
            return False
        if n_c:
            return min(self.force_significance(fit)) >= self.tests.threshold(3)
        return True

    def propose(
        self, fit: Fit, lowest: float = 0.0, exclude: bool = False
    ) -> tuple[float, np.ndarray] | None:
        """Best new contact by orthogonal matching pursuit on the linearized model.

        Args:
            fit: A full fit (with its linearization).
            lowest: Smallest chain arc length a contact may take in this frame [m] (the
                introducer's exit); candidates proximal to it are not proposed.
            exclude: Do not propose a candidate the fit has already.

        Returns:
            Its arc length [m] and force [N] (put in the wall's cone), or ``None`` if a
            solve failed.
        """
        configuration = fit.configuration
        # A full fit's linearization (set by fit_from_linearization).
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
        candidates = self.sites.candidates
        if lowest > 0.0:
            candidates = candidates[candidates >= lowest]
        if exclude and fit.arc_lengths:
            present = np.asarray(fit.arc_lengths)
            gap = np.abs(candidates[:, None] - present[None, :]).min(axis=1)
            candidates = candidates[gap > 1e-9 * self.sites.length]
        if candidates.size == 0:
            return None
        K = len(candidates)
        S_candidates = -_point_sensitivities(self.chain, configuration, candidates, X)  # (m, 3K)
        S_candidates = np.vstack([S_candidates, np.zeros((fit.sensitivity.shape[0] - m, 3 * K))])
        residual = np.concatenate([fit.residual, fit.augmented_residual[m:]])
        active = fit.sensitivity
        if active.shape[1]:
            Q, _ = np.linalg.qr(active)
            residual = residual - Q @ (Q.T @ residual)
            S_candidates = S_candidates - Q @ (Q.T @ S_candidates)
        blocks = S_candidates.reshape(-1, K, 3).transpose(1, 0, 2)  # (K, rows, 3)
        A = blocks.transpose(0, 2, 1) @ blocks + 1e-12 * np.eye(3)
        b = (residual @ S_candidates).reshape(K, 3)
        try:
            best_force = -np.linalg.solve(A, b[..., None])[..., 0]
        except np.linalg.LinAlgError:
            return None
        gains = -np.einsum("ki,ki->k", b, best_force)
        best = int(np.argmax(gains))
        s = float(candidates[best])
        force = best_force[best]
        tangent = configuration.tangents([s])[0]
        axial = force @ tangent
        lateral = force - axial * tangent
        bound = self.friction_coefficient * np.linalg.norm(lateral)
        force = lateral + np.clip(axial, -bound, bound) * tangent
        return s, force


def _point_sensitivities(
    chain: PRBChain, configuration: Configuration, arc_lengths: np.ndarray, X: np.ndarray
) -> np.ndarray:
    r"""The products :math:`(J(s_k) X)^T` for every candidate point at once, (m, 3K).

    By prefix sums over the links (:func:`observer.jacobian_products.point_jacobian_products`):
    O(nv m) instead of the O(K nv m) of the Jacobians times ``X`` (nv, m), which grows as the
    square of the links (K is about the number of links).
    """
    products = point_jacobian_products(chain, configuration, arc_lengths, X)  # (K, 3, m)
    return products.transpose(2, 0, 1).reshape(X.shape[1], 3 * len(arc_lengths))
