r"""The axial-force prior of wall contacts: rows of the fit's least-squares problem.

With positions only, the axial force of a wall contact is nearly unobservable: constrained
least squares puts it on an edge of the cone chosen by the noise, and its error leaks into
the lateral force through the small angle between the unobservable direction and the
tangent. The prior takes the axial part as spread over the cone (uniform: mean 0, standard
deviation :math:`\mu |f_\perp| / \sqrt{3}`), which puts such an estimate at the cone's
centre, the minimum mean-square error choice. In a stream the prior's mean and width come from
the temporal memory (:mod:`observer.axial_memory`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .cones import Cones
from .layout import ParameterLayout

if TYPE_CHECKING:
    from .axial_memory import AxialMemory

__all__ = ["AXIAL_PRIOR_FLOOR", "AxialPrior"]

#: Smallest lateral force that scales the axial-force prior [N] (a new contact's force may
#: start near zero; the prior's standard deviation must not).
AXIAL_PRIOR_FLOOR = 1e-3


class AxialPrior:
    """The prior on the axial part of each wall contact's force.

    Args:
        enabled: Whether the prior applies (the observer's ``axial_prior``).
        cones: The friction cones; contacts on a known surface have no axial prior.
        memory: Where a contact's prior mean and width come from.
    """

    def __init__(self, enabled: bool, cones: Cones, memory: AxialMemory) -> None:
        self.enabled = enabled
        self.cones = cones
        self.memory = memory

    def rows(
        self,
        layout: ParameterLayout,
        forces: Sequence[np.ndarray],
        tangents: np.ndarray,
        points: np.ndarray,
        arc_lengths: Sequence[float],
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rows (k, p) and residuals (k,) of the axial-force prior of wall contacts.

        A contact of unknown environment may carry any axial part within its friction cone,
        |f . t| <= mu |f_perp|. Where the data cannot tell it (the axial force of a nearly
        straight catheter), the constrained least-squares estimate sits on an edge of the
        cone chosen by the noise; the prior takes the axial part as spread over the cone
        instead (uniform: mean 0, standard deviation mu |f_perp| / sqrt(3)), so that such an
        estimate sits at the cone's centre, the minimum mean-square error choice, and its
        covariance says how wide the cone is. Informative data outweigh it. In a stream the
        ratio's mean m and standard deviation come from the previous frame
        (:meth:`observer.axial_memory.AxialMemory.ratio_prior`); the residual is
        (f . t - m |f_perp|) / sigma. The standard deviation sigma uses the current lateral
        force (at least ``AXIAL_PRIOR_FLOOR``).

        Args:
            layout: The parameter layout of the rows.
            forces: Contact forces [N].
            tangents: Backbone tangents at the contacts (n_c, 3) [-].
            points: Contact positions (n_c, 3) [m].
            arc_lengths: Contact arc lengths [m].
        """
        n_p = layout.size
        rows, values = [], []
        mu = self.cones.friction_coefficient
        if self.enabled and mu > 0:
            for c, (force, tangent) in enumerate(zip(forces, tangents, strict=True)):
                if self.cones.surface_of(points[c]) is not None:
                    continue  # a known surface has its own cone, about its normal
                axial = force @ tangent
                across = force - axial * tangent
                lateral = float(np.linalg.norm(across))
                mean, sd = self.memory.ratio_prior(arc_lengths[c])
                sigma = sd * max(lateral, AXIAL_PRIOR_FLOOR)
                row = np.zeros(n_p)
                direction = tangent
                if mean != 0.0 and lateral > 0.0:
                    direction = tangent - mean * across / lateral
                row[layout.force(c)] = direction / sigma
                rows.append(row)
                values.append((axial - mean * lateral) / sigma)
        return (np.array(rows) if rows else np.zeros((0, n_p))), np.array(values)
