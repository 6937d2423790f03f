"""The parameter vector of the observer's fits: which entries are forces, locations, tensions."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["ParameterLayout"]


@dataclass(frozen=True)
class ParameterLayout:
    r"""Layout of :math:`\theta = (f_1, s_1, \ldots, f_n, s_n, T)`.

    Each contact has a block of four entries, its force (3,) [N] then its arc length [m]; the
    tendon tensions [N] follow. A known location keeps its entry (held by zero step bounds).

    Attributes:
        n_contacts: Number of contacts n.
        n_tendons: Number of tendons.
    """

    n_contacts: int
    n_tendons: int

    @classmethod
    def of(cls, theta: np.ndarray, n_tendons: int) -> ParameterLayout:
        """The layout of a parameter vector ``theta`` with ``n_tendons`` tensions."""
        return cls((len(theta) - n_tendons) // 4, n_tendons)

    @property
    def size(self) -> int:
        """Length of the parameter vector."""
        return 4 * self.n_contacts + self.n_tendons

    def force(self, contact: int) -> slice:
        """Entries of a contact's force."""
        return slice(4 * contact, 4 * contact + 3)

    def location(self, contact: int) -> int:
        """Entry of a contact's arc length."""
        return 4 * contact + 3

    @property
    def locations(self) -> slice:
        """Entries of all arc lengths, in contact order."""
        return slice(3, 4 * self.n_contacts, 4)

    @property
    def location_indices(self) -> np.ndarray:
        """Entries of all arc lengths, as an index array."""
        return np.arange(self.n_contacts) * 4 + 3

    @property
    def tensions(self) -> slice:
        """Entries of the tensions."""
        return slice(4 * self.n_contacts, None)

    def loads(self) -> np.ndarray:
        """Mask of the load entries (forces and tensions, not arc lengths)."""
        mask = np.ones(self.size, dtype=bool)
        mask[self.locations] = False
        return mask

    @staticmethod
    def pack(
        forces: Sequence[np.ndarray], arc_lengths: Sequence[float], tensions: np.ndarray
    ) -> np.ndarray:
        """The parameter vector of contact forces [N], arc lengths [m] and tensions [N]."""
        parts = [np.append(f, s) for f, s in zip(forces, arc_lengths, strict=True)]
        return np.concatenate([*parts, tensions])

    def unpack(self, theta: np.ndarray) -> tuple[list[np.ndarray], list[float], np.ndarray]:
        """Forces [N], arc lengths [m] and tensions [N] of a parameter vector."""
        n = self.n_contacts
        blocks = theta[: 4 * n].reshape(n, 4)
        return list(blocks[:, :3].copy()), [float(x) for x in blocks[:, 3]], theta[4 * n :]
