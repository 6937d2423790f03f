"""One call's inputs, checked and in the chain's frame; the chain that insertion pushes out.

The simulator's chain is built once for the longest free length; a call's insertion says where
the introducer's exit cuts it (the part inside is clamped straight, the joint the exit cuts is
stiffened to its free part), its roll turns the chain frame against the base frame.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ._validation import finite_float
from .catheter import Catheter
from .chain import PRBChain
from .exceptions import ParameterError
from .loads import check_loads
from .simulation_state import rotation_z

__all__ = ["CallSetup", "call_setup", "extended_catheter", "to_world"]


def extended_catheter(catheter: Catheter, extra: float) -> Catheter:
    """The catheter with ``extra`` [m] more of its proximal section: what insertion pushes out.

    Tendon anchors and helix starts move distally with the material.
    """
    if extra == 0.0:
        return catheter
    sections = list(catheter.sections)
    sections[0] = replace(sections[0], length=sections[0].length + extra)
    tendons = [
        replace(
            tendon,
            anchor=None if tendon.anchor is None else tendon.anchor + extra,
            helix_start=tendon.helix_start + extra if tendon.helix_pitch else tendon.helix_start,
        )
        for tendon in catheter.tendons
    ]
    return Catheter(
        length=catheter.length + extra,
        outer_diameter=catheter.outer_diameter,
        sections=tuple(sections),
        tendons=tuple(tendons),
        name=catheter.name,
    )


@dataclass(frozen=True)
class CallSetup:
    """Validated inputs of one call, in the chain's frame."""

    tensions: np.ndarray
    insertion: float
    roll: float
    rotation: np.ndarray  # roll: chain frame to base frame
    exit_arc_length: float  # chain arc length at the introducer's exit [m]
    first_coordinate: int  # first free joint coordinate
    stiffness: np.ndarray  # joint stiffness with the exit's joint stiffened [N*m/rad]
    gravity: np.ndarray | None  # chain frame [m/s^2]
    loads: tuple  # user loads, chain frame and arc lengths
    active: np.ndarray  # indices of the sample points out of the introducer
    user_arrays: tuple  # the user loads as arrays: arc lengths, forces, moments, follower
    #: The loads every iterate of the call has, around its contact forces (those come between
    #: the user's loads and the links' weights, as :meth:`models.StaticsSolver.problem` orders
    #: them): the gravity (chain frame, None if none) [m/s^2], link and distance along it [m]
    #: of the user's loads, and the weights (forces [N], links, distances [m]) or None.
    fixed_loads: tuple


class _FreeLength:
    """Validates load arc lengths against the free length (for :func:`check_loads`)."""

    def __init__(self, length: float) -> None:
        self.length = length

    def check_arc_lengths(self, arc_lengths: object, name: str) -> np.ndarray:
        s = np.atleast_1d(np.asarray(arc_lengths, dtype=float))
        bad = (s < 0.0) | (s > self.length * (1 + 1e-9)) | ~np.isfinite(s)
        if np.any(bad):
            raise ParameterError(
                f"{name}: must lie in [0, {self.length:g}] m (from the introducer's exit), "
                f"got {s[bad][0]:g}"
            )
        return np.minimum(s, self.length)


def call_setup(  # noqa: PLR0913
    chain: PRBChain,
    samples: np.ndarray,
    insertion_range: tuple[float, float],
    gravity: np.ndarray | None,
    tensions: object,
    insertion: object,
    roll: object,
    loads: object,
) -> CallSetup:
    """Check one call's inputs and bring them into the chain's frame.

    Args:
    chain: The chain of the longest free length.
    samples: Chain arc lengths of the candidate sample points [m].
    insertion_range: Smallest and largest insertion [m].
    gravity: Gravity in the base frame [m/s^2], or ``None``.
    tensions: Proximal tendon tensions [N].
    insertion: Insertion [m], within ``insertion_range``.
    roll: Roll about the base axis [rad].
    loads: User point loads (arc lengths from the introducer's exit, base frame).

    Raises:
    ParameterError: If an input is out of its range or not finite.
    """
    tension = chain.check_tensions(tensions)
    insertion = finite_float(insertion, "insertion")
    low, high = insertion_range
    if not low - 1e-12 <= insertion <= high + 1e-12:
        raise ParameterError(
            f"insertion: must lie in the insertion range [{low:g}, {high:g}] m, got "
            f"{insertion:g} (set insertion_range when building the simulator)"
        )
    roll = finite_float(roll, "roll")
    exit_arc_length = min(max(high - insertion, 0.0), chain.catheter.length)
    bounds = chain.segment_bounds
    first = int(np.searchsorted(bounds[1:], exit_arc_length, side="right"))
    first = min(first, chain.n_links - 1)
    stiffness = np.array(chain.joint_stiffness)
    free_part = bounds[first + 1] - max(exit_arc_length, bounds[first])
    # The joint whose segment the exit cuts bends only over the free part of it.
    stiffness[first] *= chain.segment_lengths[first] / max(free_part, 1e-9 * chain.catheter.length)
    rotation = rotation_z(roll)
    gravity_in_chain = None if gravity is None else rotation.T @ gravity
    user = []
    free_length = _FreeLength(chain.catheter.length - exit_arc_length)
    for load in check_loads(free_length, loads)[0]:  # type: ignore[arg-type]  # duck-typed
        user.append(
            replace(
                load,
                arc_length=load.arc_length + exit_arc_length,
                force=load.force if load.follower else rotation.T @ load.force,
                moment=load.moment if load.follower else rotation.T @ load.moment,
            )
        )
    active = np.flatnonzero(samples >= exit_arc_length)
    user_arrays = (
        np.array([load.arc_length for load in user], dtype=float),
        np.array([load.force for load in user]).reshape(-1, 3),
        np.array([load.moment for load in user]).reshape(-1, 3),
        np.array([load.follower for load in user], dtype=bool),
    )
    # Finite (checked by the simulator); none at all is no gravity, as for the statics.
    gravity_checked = (
        gravity_in_chain if gravity_in_chain is not None and np.any(gravity_in_chain) else None
    )
    link = chain.link_index(user_arrays[0])
    along = user_arrays[0] - np.where(link >= 0, chain.joint_arc_lengths[np.maximum(link, 0)], 0.0)
    weights = None
    if gravity_checked is not None:
        # As StaticsSolver's problem: each link's weight at its centre.
        weights = (
            chain.link_masses[:, None] * gravity_checked,
            np.arange(chain.n_links),
            0.5 * chain.link_lengths,
        )
    return CallSetup(
        tension,
        insertion,
        roll,
        rotation,
        exit_arc_length,
        first * chain.dof_per_joint,
        stiffness,
        gravity_in_chain,
        tuple(user),
        active,
        user_arrays,
        (gravity_checked, link, along, weights),
    )


def to_world(points: np.ndarray, setup: CallSetup) -> np.ndarray:
    """Points in the chain frame [m] in the base frame (the introducer's exit, rolled)."""
    shifted = points - np.array([0.0, 0.0, setup.exit_arc_length])
    # Without roll the rotation is the identity exactly: the product would change no bit.
    return shifted if setup.roll == 0.0 else shifted @ setup.rotation.T
