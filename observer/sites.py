"""Where contacts may act on the observer's chain: candidate places, bounds, merge distance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models import ModelError, PRBChain

from .exceptions import InputError
from .settings import ObserverSettings

__all__ = ["ContactSites"]


@dataclass(frozen=True)
class ContactSites:
    """The places contacts may take on a chain, fixed once the observer is built.

    Attributes:
        candidates: Arc lengths proposed for a new contact [m]: every link midpoint and the
            tip, or the known ``contact_locations``.
        fixed: Whether the locations are known (then they are not estimated).
        merge_distance: Contacts closer than this merge [m].
        first_joint: Smallest arc length a contact may take [m]: a force on the base stub,
            proximal to the first joint, goes straight into the clamp and nothing measures it.
        length: Largest arc length, the catheter's length [m].
        link_length: The longest link [m], the starting trust radius of a location step.
    """

    candidates: np.ndarray
    fixed: bool
    merge_distance: float
    first_joint: float
    length: float
    link_length: float

    @classmethod
    def build(cls, settings: ObserverSettings, chain: PRBChain) -> ContactSites:
        """The sites of ``chain`` for ``settings`` (its contact locations checked here).

        With an insertion range, ``chain`` is that of the longest free length (the catheter
        extended by the largest insertion at its base), and the known ``contact_locations``
        are places on the catheter's material counted from the introducer's exit at zero
        insertion (``[L]`` is the tip at any insertion): they must stay out of the introducer
        at the smallest insertion.

        Raises:
            InputError: If a contact location lies off the catheter (or inside the
                introducer at an insertion of the range), is not a number, or none is given.
        """
        low, high = settings.insertion_range
        link_length = float(np.max(chain.link_lengths))
        length = chain.catheter.length
        if settings.contact_locations is None:
            # Candidate contact points for proposals: every link midpoint, and the tip.
            candidates = np.append(chain.link_midpoints, length)
        else:
            try:
                nominal = chain.check_arc_lengths(settings.contact_locations, "contact_locations")
            except ModelError as error:
                raise InputError(str(error)) from error
            if nominal.size == 0:
                raise InputError(
                    "contact_locations: expected at least one arc length [m], got none "
                    "(None: contacts anywhere)"
                )
            if np.any(nominal + low < 0.0) or np.any(nominal > (length - high) * (1 + 1e-9)):
                raise InputError(
                    f"contact_locations: expected arc lengths in [{max(-low, 0.0):g}, "
                    f"{length - high:g}] m (on the catheter, out of the introducer at the "
                    f"smallest insertion {low:g} m), got {nominal}"
                )
            candidates = np.minimum(nominal + high, length)
        merge = settings.merge_distance
        return cls(
            candidates=candidates,
            fixed=settings.contact_locations is not None,
            merge_distance=2.0 * link_length if merge is None else merge,
            first_joint=float(chain.joint_arc_lengths[0]),
            length=length,
            link_length=link_length,
        )

    @property
    def per_contact(self) -> int:
        """Parameters estimated per contact: a force, and a location unless it is known."""
        return 3 if self.fixed else 4
