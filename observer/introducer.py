r"""The introducer at the base: how far the catheter is advanced, and what that clamps.

The catheter advances by the insertion :math:`d` out of a fixed introducer; its free length is
:math:`L + d`. As in :class:`models.ContactSimulator`, the observer's chain is built once for
the longest free length of its insertion range, :math:`L + d_{max}`; at insertion :math:`d`
the introducer's exit sits at the chain arc length :math:`e = d_{max} - d`. The chain proximal
to the exit is held straight: the joints whose segments lie inside the introducer are clamped
(removed from the unknowns), and the joint whose segment the exit cuts bends only over the
free part of its segment (its stiffness scaled by the segment's length over that part), so
that the shape changes continuously with the insertion.

Frames. Arc lengths given to and reported by the observer count from the exit, in
:math:`[0, L + d]`; the base frame is the exit's frame (the chain's frame translated by
:math:`e` along its axis, since the clamped part is straight). Sensors fixed in the material
(FBG gratings) move with the insertion (:func:`models.sensors.material_arc_lengths`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from models import PRBChain

from .exceptions import InputError
from .measurement import ShapeMeasurement

__all__ = ["Introducer"]


@dataclass(frozen=True)
class Introducer:
    """The introducer's clamp of the observer's chain at one insertion.

    Attributes:
        insertion: The insertion [m].
        exit_arc_length: Chain arc length of the introducer's exit [m], >= 0.
        first_coordinate: First free joint coordinate (those before it are clamped at 0).
        joint_stiffness: Joint stiffness with the exit's joint stiffened, (n_links, dof)
            [N*m/rad], or ``None`` when nothing is clamped (the chain's own).
        lowest_arc_length: Smallest chain arc length a contact may take [m]: out of the
            introducer, and distal to the first free joint (a force proximal to it goes
            straight into the clamp).
    """

    insertion: float
    exit_arc_length: float
    first_coordinate: int
    joint_stiffness: np.ndarray | None
    lowest_arc_length: float = 0.0

    @classmethod
    def at(cls, chain: PRBChain, insertion: float, longest: float) -> Introducer:
        """The clamp of ``chain`` (built for the insertion ``longest`` [m]) at ``insertion`` [m].

        The same rule as :class:`models.ContactSimulator` (tested against it).
        """
        exit_arc_length = min(max(longest - insertion, 0.0), chain.catheter.length)
        if exit_arc_length == 0.0:
            return cls(insertion, 0.0, 0, None)
        bounds = chain.segment_bounds
        first = int(np.searchsorted(bounds[1:], exit_arc_length, side="right"))
        first = min(first, chain.n_links - 1)
        stiffness = np.array(chain.joint_stiffness)
        free_part = bounds[first + 1] - max(exit_arc_length, bounds[first])
        stiffness[first] *= chain.segment_lengths[first] / max(
            free_part, 1e-9 * chain.catheter.length
        )
        lowest = max(exit_arc_length, float(chain.joint_arc_lengths[first]))
        return cls(insertion, exit_arc_length, first * chain.dof_per_joint, stiffness, lowest)

    @property
    def clamps(self) -> bool:
        """Whether part of the chain is inside the introducer."""
        return self.exit_arc_length > 0.0

    def to_chain(self, shape: ShapeMeasurement, free_length: float) -> ShapeMeasurement:
        """The measurement in the chain's frame and arc lengths (exit frame + ``e`` along z).

        Raises:
            InputError: If an arc length lies outside the free length [0, ``free_length``] [m].
        """
        for name in ("arc_lengths", "curvature_arc_lengths"):
            s = getattr(shape, name)
            if s is not None and (s[0] < 0.0 or s[-1] > free_length * (1 + 1e-9)):
                raise InputError(
                    f"shape.{name}: must lie in [0, {free_length:g}] m (from the introducer's "
                    f"exit: the free length at insertion {self.insertion:g} m), got "
                    f"[{s[0]:g}, {s[-1]:g}]"
                )
        e = self.exit_arc_length
        if e == 0.0:
            return shape
        offset = np.array([0.0, 0.0, e])
        changes: dict[str, object] = {}
        if shape.arc_lengths is not None:
            changes["arc_lengths"] = np.minimum(shape.arc_lengths, free_length) + e
            changes["positions"] = shape.positions + offset
        if shape.curvature_arc_lengths is not None:
            changes["curvature_arc_lengths"] = (
                np.minimum(shape.curvature_arc_lengths, free_length) + e
            )
        if shape.tip_position is not None:
            changes["tip_position"] = shape.tip_position + offset
        return replace(shape, **changes)  # type: ignore[arg-type]  # validated again
