"""The exact-cone stage: a converged Gauss-Newton fit handed to the NLP and back.

:class:`observer.nlp.ExactConeRefinement` solves the frame's problem with the exact cones from
the fit; this stage gives it the fit's cones and axial prior (the prior keeps the width it has
at the Gauss-Newton estimate, so that both minimize the same objective), and linearizes at its
solution for the covariance.
"""

from __future__ import annotations

import numpy as np

from .axial_prior import AxialPrior
from .cones import Cones, ExactCone
from .fit import Fit, FrameData
from .gauss_newton import fit_from_linearization
from .linearization import Linearizer
from .nlp import ExactConeRefinement

__all__ = ["ExactStage"]


class ExactStage:
    """Refines a fit's contacts with the exact friction cones.

    Args:
        nlp: The exact-cone NLP.
        cones: The friction cones.
        prior: The axial prior of the Gauss-Newton fit.
        linearizer: Linearizes at the NLP's solution.
        fixed_locations: Whether contact locations are known.
    """

    def __init__(
        self,
        nlp: ExactConeRefinement,
        cones: Cones,
        prior: AxialPrior,
        linearizer: Linearizer,
        fixed_locations: bool,
    ) -> None:
        self.nlp = nlp
        self.cones = cones
        self.prior = prior
        self.linearizer = linearizer
        self.fixed_locations = fixed_locations

    def refine(self, frame: FrameData, fit: Fit) -> Fit:
        """The exact-cone NLP from a converged Gauss-Newton fit; covariance at its solution.

        A failure keeps ``fit`` and records why (status ``solver_failed``).
        """
        assert fit.configuration is not None  # a full fit
        s = np.array(fit.arc_lengths)
        positions = fit.configuration.positions(s)
        cones = self.cones.exact(positions, fit.arc_lengths)
        tangents = fit.configuration.tangents(s)
        weights, offsets = self._prior_weights(fit, tangents, positions, cones)
        result = self.nlp.solve(
            frame.model,
            frame.tensions,
            frame.tension_std,
            (fit.q, fit.tensions, np.array(fit.forces), s),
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
        lin = self.linearizer.linearize(frame, result.q, result.tensions, arc_lengths, forces)
        if lin is None:
            fit.refinement_failure = "NLP refinement: the linearization at its solution failed"
            return fit
        refined = fit_from_linearization(
            lin, result.q, result.tensions, arc_lengths, forces, True, fit.iterations
        )
        refined.search_incomplete = fit.search_incomplete  # the contact set is unchanged
        return refined

    def _prior_weights(
        self,
        fit: Fit,
        tangents: np.ndarray,
        positions: np.ndarray,
        cones: list[ExactCone],
    ) -> tuple[np.ndarray, np.ndarray]:
        """The NLP's axial-prior weights (n_c,) and offsets (n_c, 3), from the fit's prior.

        Each prior row is (t - m n) / sigma, n the unit lateral direction: the NLP has its
        own t (the tangent moves with q) and takes m n as the offset.
        """
        layout = fit.layout
        weights = np.zeros(len(cones))
        rows, _ = self.prior.rows(layout, fit.forces, tangents, positions, fit.arc_lengths)
        prior_contacts = [
            c for c, s in enumerate(fit.arc_lengths) if self.prior.applies(positions[c], s)
        ]
        offsets = np.zeros((len(cones), 3))
        for row, c in zip(rows, prior_contacts if len(rows) else [], strict=True):
            block = row[layout.force(c)]
            weights[c] = block @ tangents[c]
            offsets[c] = tangents[c] - block / weights[c]
        return weights, offsets
