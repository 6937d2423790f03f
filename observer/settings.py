"""The contact observer's settings: one validated, frozen record of its constructor arguments.

:class:`ObserverSettings` checks every argument that can be checked on its own (types,
ranges, finiteness) when it is built; what needs the catheter is checked where the catheter
is at hand: the number of links when the chain is built (:meth:`ObserverSettings.discretize`),
the contact locations against its length (:class:`observer.sites.ContactSites`), the QP
backend when it is loaded (:class:`observer.qp.QPSolver`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models import Catheter, ModelError, PRBChain
from models.simulator import extended_catheter

from ._checks import brief, flag, float_array, integer, number
from .exceptions import InputError
from .surface import Surface

__all__ = ["TIP_CAP_MODES", "ObserverSettings"]

#: How a contact at the distal end may be treated (``tip_cap`` of the observer).
TIP_CAP_MODES = ("auto", "open", "body")


@dataclass(frozen=True)
class ObserverSettings:
    """Settings of :class:`observer.ContactObserver`; see its arguments for their meaning.

    Attributes:
        n_links: Links of the observer's PRB chain (checked by :meth:`discretize`).
        max_contacts: Largest number of simultaneous contacts, >= 0.
        friction_coefficient: Friction between catheter wall and environment [-], >= 0.
        surfaces: Known environment surfaces (a tuple once built).
        qp_solver: qpsolvers backend name, or ``None`` for the fastest installed.
        torsion: Model torsion in the chain.
        gravity: Gravity in the base frame (3,) [m/s^2], or ``None``.
        confidence: Level of the chi-square and Wald tests [-], in (0.5, 1).
        merge_distance: Contacts closer than this merge [m], > 0; ``None``: two link lengths
            (resolved by :class:`observer.sites.ContactSites`).
        max_iterations: Gauss-Newton iterations per fit, >= 1.
        max_condition: Largest condition number of the normal matrix for ``ok`` [-], >= 1.
        contact_locations: Known contact arc lengths as given [m], or ``None`` (anywhere);
            checked against the catheter by :class:`observer.sites.ContactSites`.
        refinement: ``"qp"`` or ``"nlp"``.
        linearization_tolerance: Streaming shortcut [standard deviations], >= 0.
        axial_prior: Give the axial part of wall contacts a prior over the friction cone.
        axial_memory: Correlation time of the temporal axial prior [frames], finite, >= 0.
        insertion_range: Smallest and largest insertion out of the introducer [m], finite,
            lower <= upper; ``(0, 0)``: a fixed free length (the catheter's).
        frame_budget: Linearizations per frame, >= 2, or ``None`` (no limit).
        frame_time: Wall time per frame [s], > 0, or ``None`` (no limit).
        tip_cap: How a contact at the distal end is treated: ``"auto"``, ``"open"`` or
            ``"body"`` (see :class:`observer.ContactObserver`).
        contacts_present: With ``contact_locations``: every known place is in contact.

    Raises:
        InputError: On a value of the wrong type or out of its range; the message names the
            argument.
    """

    n_links: int = 50
    max_contacts: int = 3
    friction_coefficient: float = 0.3
    surfaces: tuple[Surface, ...] | list[Surface] = ()
    qp_solver: str | None = None
    torsion: bool = True
    gravity: np.ndarray | None = None
    confidence: float = 0.999
    merge_distance: float | None = None
    max_iterations: int = 30
    max_condition: float = 1e12
    contact_locations: np.ndarray | list[float] | None = None
    refinement: str = "qp"
    linearization_tolerance: float = 0.1
    axial_prior: bool = True
    axial_memory: float = 10.0
    insertion_range: tuple[float, float] = (0.0, 0.0)
    frame_budget: int | None = None
    frame_time: float | None = None
    tip_cap: str = "auto"
    contacts_present: bool = False

    def __post_init__(self) -> None:
        # The order of the checks is the order of the arguments a message names first.
        self._set("max_contacts", integer(self.max_contacts, "max_contacts", 0))
        self._set(
            "friction_coefficient",
            number(self.friction_coefficient, "friction_coefficient", low=0.0),
        )
        self._set("surfaces", _surfaces(self.surfaces))
        self._set("torsion", flag(self.torsion, "torsion"))
        self._set(
            "gravity", None if self.gravity is None else float_array(self.gravity, "gravity", [3])
        )
        self._set(
            "confidence",
            number(self.confidence, "confidence", low=0.5, high=1.0, low_open=True, high_open=True),
        )
        self._set("max_iterations", integer(self.max_iterations, "max_iterations", 1))
        # A condition number is >= 1; np.inf turns the ill_conditioned status off on purpose.
        self._set(
            "max_condition", number(self.max_condition, "max_condition", low=1.0, finite=False)
        )
        if self.refinement not in ("qp", "nlp"):
            raise InputError(f'refinement: expected "qp" or "nlp", got {brief(self.refinement)}')
        self._set(
            "linearization_tolerance",
            number(self.linearization_tolerance, "linearization_tolerance", low=0.0),
        )
        self._set("axial_prior", flag(self.axial_prior, "axial_prior"))
        self._set("axial_memory", number(self.axial_memory, "axial_memory", low=0.0, unit="frames"))
        self._set("insertion_range", _insertion_range(self.insertion_range))
        if self.frame_budget is not None:
            # Two: one linearization to step, one at the point reached.
            self._set("frame_budget", integer(self.frame_budget, "frame_budget", 2))
        if self.frame_time is not None:
            self._set(
                "frame_time",
                number(self.frame_time, "frame_time", low=0.0, low_open=True, unit="s"),
            )
        if self.refinement == "nlp" and (
            self.frame_budget is not None or self.frame_time is not None
        ):
            raise InputError(
                'frame_budget, frame_time: the "nlp" refinement is not budgeted (0.1-0.3 s '
                'per frame); use refinement="qp" with a frame budget'
            )
        if self.refinement == "nlp" and self.insertion_range != (0.0, 0.0):
            raise InputError(
                'refinement: "nlp" does not model the introducer; use "qp" with an '
                f"insertion_range (got {self.insertion_range})"
            )
        if self.tip_cap not in TIP_CAP_MODES:
            raise InputError(
                f"tip_cap: expected one of {', '.join(map(repr, TIP_CAP_MODES))}, "
                f"got {brief(self.tip_cap)}"
            )
        self._set("contacts_present", flag(self.contacts_present, "contacts_present"))
        if self.contacts_present:
            if self.contact_locations is None:
                raise InputError(
                    "contacts_present: only with known contact_locations (the places that are "
                    "in contact); without them the observer finds the contacts itself"
                )
            count = np.size(self.contact_locations)
            if count > self.max_contacts:
                raise InputError(
                    f"contacts_present: {count} known contact_locations are all in contact, "
                    f"more than max_contacts={self.max_contacts}: raise max_contacts to {count}"
                )
        if self.merge_distance is not None:
            self._set(
                "merge_distance",
                number(self.merge_distance, "merge_distance", low=0.0, low_open=True, unit="m"),
            )

    def _set(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)

    def discretize(self, catheter: Catheter) -> PRBChain:
        """The observer's PRB chain of ``catheter`` (``n_links`` links, ``torsion``).

        With an insertion range whose upper end is above 0, the chain of the longest free
        length: the catheter extended by that insertion at its base, with proportionally
        more links (as :class:`models.ContactSimulator` builds it).

        Raises:
            InputError: If the catheter refuses ``n_links``, or the smallest insertion
                leaves no free length.
        """
        low, high = self.insertion_range
        if catheter.length + low <= 0.0:
            raise InputError(
                f"insertion_range: the free length {catheter.length:g} + {low:g} m must stay "
                "> 0 (the smallest insertion pulls the whole catheter into the introducer)"
            )
        try:
            if high == 0.0:
                return catheter.discretize(self.n_links, torsion=self.torsion)
            integer(self.n_links, "n_links", 1)
            total = max(1, round(self.n_links * (catheter.length + high) / catheter.length))
            return extended_catheter(catheter, high).discretize(total, torsion=self.torsion)
        except ModelError as error:
            raise InputError(str(error)) from error

    @property
    def reuses_linearizations(self) -> bool:
        """Whether streaming frames may be fitted on reused linearizations.

        Not with the exact-cone NLP, whose fits are not those of the affine model.
        """
        return self.linearization_tolerance > 0 and self.refinement != "nlp"


def _insertion_range(value: object) -> tuple[float, float]:
    if not isinstance(value, list | tuple | np.ndarray) or len(value) != 2:
        raise InputError(f"insertion_range: expected (lower, upper) [m], got {brief(value)}")
    low = number(value[0], "insertion_range[0]", unit="m")
    high = number(value[1], "insertion_range[1]", unit="m")
    if low > high:
        raise InputError(f"insertion_range: lower {low:g} m above upper {high:g} m")
    return (low, high)


def _surfaces(surfaces: object) -> tuple[Surface, ...]:
    if not isinstance(surfaces, list | tuple):
        raise InputError(
            "surfaces: expected a list or tuple of observer.Surface (() for none), got "
            f"{type(surfaces).__name__} {brief(surfaces)}"
        )
    for i, surface in enumerate(surfaces):
        if not isinstance(surface, Surface):
            raise InputError(f"surfaces[{i}]: expected an observer.Surface, got {brief(surface)}")
    return tuple(surfaces)
