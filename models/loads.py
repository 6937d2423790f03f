"""External loads applied by the environment to the catheter."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._validation import boolean, brief, finite_array, nonnegative_float
from .exceptions import ParameterError

if TYPE_CHECKING:
    from .chain import PRBChain

__all__ = ["PointLoad", "check_loads"]


@dataclass(frozen=True, eq=False)
class PointLoad:
    """A force and moment that the environment applies at one point of the backbone.

    Attributes:
        arc_length: Where the load acts, arc length from the base [m]; any value in [0, L],
            not only at joints.
        force: Force applied to the catheter, shape (3,) [N]; in the base frame, or in the body
            frame at the point when ``follower`` is true.
        moment: Moment applied to the catheter, shape (3,) [N*m]; same frame as ``force``.
        follower: If true the load turns with the catheter (body frame); otherwise it keeps its
            direction in the base frame (a dead load, e.g. a contact with a fixed wall).
    """

    arc_length: float
    force: np.ndarray = (0.0, 0.0, 0.0)  # type: ignore[assignment]
    moment: np.ndarray = (0.0, 0.0, 0.0)  # type: ignore[assignment]
    follower: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "arc_length", nonnegative_float(self.arc_length, "arc_length"))
        force = finite_array(self.force, "force", [3])
        moment = finite_array(self.moment, "moment", [3])
        force.setflags(write=False)
        moment.setflags(write=False)
        object.__setattr__(self, "force", force)
        object.__setattr__(self, "moment", moment)
        object.__setattr__(self, "follower", boolean(self.follower, "follower"))

    def __repr__(self) -> str:
        frame = "body" if self.follower else "base"
        return (
            f"PointLoad(arc_length={self.arc_length:g}, force={self.force.tolist()}, "
            f"moment={self.moment.tolist()}, frame={frame})"
        )


def check_loads(chain: PRBChain, loads: object) -> tuple[tuple[PointLoad, ...], np.ndarray]:
    """Validate loads for a chain: one :class:`PointLoad` or a sequence of them, on the body.

    No loads is an empty sequence, ``()``. ``None`` is refused rather than read as no loads:
    it is more often a list of loads that was never filled in than a deliberate choice, and
    solving without the loads would return a plausible shape.

    Returns:
        The loads as a tuple, and their arc lengths (N,) [m].

    Raises:
        ParameterError: If ``loads`` is not a PointLoad or a sequence of them, or an
            arc length is outside [0, L].
    """
    if isinstance(loads, PointLoad):
        loads = (loads,)
    if isinstance(loads, str | bytes | Mapping) or not isinstance(loads, Iterable):
        raise ParameterError(
            "loads: expected a PointLoad or a sequence of them (() for none), got "
            f"{type(loads).__name__} {brief(loads)}"
        )
    checked: tuple[PointLoad, ...] = tuple(loads)  # type: ignore[arg-type]
    for i, load in enumerate(checked):
        if not isinstance(load, PointLoad):
            raise ParameterError(f"loads[{i}]: expected a PointLoad, got {brief(load)}")
    s = chain.check_arc_lengths(
        np.array([float(load.arc_length) for load in checked]), "loads[].arc_length"
    )
    return checked, s
