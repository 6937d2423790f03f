"""What the contact simulator returns: the shape, the contacts and the state of one call.

:class:`SimulationState` is the result of :meth:`models.ContactSimulator.solve`: its shape
(:class:`SimulatedShape`, queried like :class:`models.Equilibrium`, arc lengths from the
introducer's exit), the contacts found (:class:`SimulatedContact`) and the convergence report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validation import finite_array
from .chain import PRBChain
from .configuration import Configuration
from .exceptions import ParameterError

__all__ = ["SimulatedContact", "SimulatedShape", "SimulationState", "rotation_z"]


def rotation_z(angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about the base z axis (the roll), (3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class SimulatedContact:
    """One contact the simulator found.

    Attributes:
        arc_length: Where on the catheter, from the introducer's exit [m].
        position: Centreline point in the base frame [m], (3,).
        force: Force of the obstacle on the catheter, base frame [N], (3,).
        normal: Obstacle normal at the contact, into free space, (3,).
        penetration: Depth of the catheter's surface in the obstacle [m] (0 for rigid walls
            up to the tolerance; the tissue's indentation for compliant ones).
        sliding: Whether the contact slips (its friction force is on the cone).
        obstacle: Index of the obstacle in ``Environment.obstacles``.
    """

    arc_length: float
    position: np.ndarray
    force: np.ndarray
    normal: np.ndarray
    penetration: float
    sliding: bool
    obstacle: int


class SimulatedShape:
    """The catheter's shape in a simulated state, queried like :class:`models.Equilibrium`.

    Arc lengths count from the introducer's exit, in [0, free_length]; positions and rotations
    are in the base frame (the exit, before roll).

    Attributes:
        chain: The chain of the longest free length (its material).
        q: Joint angles of that chain [rad] (zero inside the introducer).
        free_length: Length out of the introducer [m].
        roll: Roll about the base axis [rad].
    """

    def __init__(self, chain: PRBChain, q: np.ndarray, exit_arc_length: float, roll: float):
        self.chain = chain
        self.q = q
        self.configuration = Configuration(chain, q)
        self.exit_arc_length = exit_arc_length
        self.free_length = chain.catheter.length - exit_arc_length
        self.roll = roll
        self._rotation = rotation_z(roll)

    def _chain_arc_lengths(self, arc_lengths: object) -> np.ndarray:
        ndim = np.ndim(arc_lengths)  # type: ignore[arg-type]  # any input; checked below
        s = np.atleast_1d(finite_array(arc_lengths, "arc_lengths", [None] * ndim))
        if s.ndim != 1:
            raise ParameterError(f"arc_lengths: expected a scalar or 1-D array, got {s.shape}")
        if np.any(s < 0.0) or np.any(s > self.free_length * (1 + 1e-9)):
            raise ParameterError(
                f"arc_lengths: must lie in [0, {self.free_length:g}] m (the free length out of "
                f"the introducer), got {s[(s < 0) | (s > self.free_length)][0]:g}"
            )
        return np.minimum(s, self.free_length) + self.exit_arc_length

    def positions(self, arc_lengths: object) -> np.ndarray:
        """Backbone positions in the base frame, (N, 3) [m]."""
        p = self.configuration.positions(self._chain_arc_lengths(arc_lengths))
        p[:, 2] -= self.exit_arc_length
        return p @ self._rotation.T

    def rotations(self, arc_lengths: object) -> np.ndarray:
        """Rotations body-to-base, (N, 3, 3)."""
        return self._rotation @ self.configuration.rotations(self._chain_arc_lengths(arc_lengths))

    def tangents(self, arc_lengths: object) -> np.ndarray:
        """Unit backbone tangents, (N, 3)."""
        return self.rotations(arc_lengths)[:, :, 2]

    def curvatures(self, arc_lengths: object) -> np.ndarray:
        """Body-frame curvatures (u1, u2, twist), (N, 3) [1/m]."""
        return self.configuration.curvatures(self._chain_arc_lengths(arc_lengths))

    @property
    def tip_position(self) -> np.ndarray:
        """Tip position, (3,) [m]."""
        return self.positions([self.free_length])[0]

    @property
    def tip_rotation(self) -> np.ndarray:
        """Tip rotation, tip frame to base frame, (3, 3)."""
        return self.rotations([self.free_length])[0]


@dataclass
class SimulationState:
    """A quasi-static state of the catheter in its environment.

    Attributes:
        equilibrium: The shape (:class:`SimulatedShape`).
        contacts: The contacts, each a :class:`SimulatedContact`.
        converged: Whether every convergence test passed (a state that did not raises
            :class:`models.ConvergenceError` unless ``solve(..., raise_on_failure=False)``).
        residual: Infinity norm of the equilibrium residual [N*m].
        complementarity: Largest violation of unilateral contact: rigid penetration [m] and
            force times gap over the force scale [m], whichever is larger.
        cone: Largest excess of a friction force over mu times its normal force [N].
        iterations: Newton-QP iterations.
        tensions: Proximal tendon tensions [N].
        insertion: Insertion [m].
        roll: Roll [rad].
        solve_time: Wall time [s].
    """

    equilibrium: SimulatedShape
    contacts: list[SimulatedContact]
    converged: bool
    residual: float
    complementarity: float
    cone: float
    iterations: int
    tensions: np.ndarray
    insertion: float
    roll: float
    solve_time: float = 0.0
    message: str = ""

    @property
    def total_contact_force(self) -> np.ndarray:
        """Sum of the contact forces on the catheter, base frame [N], (3,)."""
        return np.sum([c.force for c in self.contacts], axis=0) if self.contacts else np.zeros(3)
