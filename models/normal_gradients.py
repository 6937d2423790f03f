r"""How an obstacle's normal turns at contact points, by central differences, kept per point.

A normal force :math:`\lambda n(x)` on a curved obstacle turns with the normal as its point
moves; its stiffness :math:`\lambda\, \partial n / \partial x` enters the simulator's Newton
matrix and its stability test (:mod:`models.contact_step`). The derivative comes from the
obstacle's own normals at six probes around the point. :class:`NormalGradients` keeps the
derivative of each contact's point for one call of the simulator, so that the stability test at
the converged iterate and the probes queried together with the candidates' distances (one
obstacle query instead of two) are not queried again; a point that moved is probed anew.
"""

from __future__ import annotations

import numpy as np

from .environment import Environment
from .obstacles import Plane

__all__ = ["NormalGradients"]


class NormalGradients:
    r"""Per-call store of :math:`\partial n / \partial x` at contact points.

    Args:
        environment: The obstacles.
        step: Central-difference step [m].
    """

    def __init__(self, environment: Environment, step: float) -> None:
        self.environment = environment
        self.step = step
        self._offsets = np.concatenate([step * np.eye(3), -step * np.eye(3)])
        self._store: dict = {}  # key -> (point [m], dn/dx (3, 3) [1/m])

    def probes(self, points: np.ndarray) -> np.ndarray:
        """The six probes around each point, (6 k, 3) [m]."""
        return (points[:, None, :] + self._offsets[None]).reshape(-1, 3)

    def keep(self, keys: list, points: np.ndarray, probe_normals: np.ndarray) -> None:
        """Store the derivatives from the normals at :meth:`probes` of ``points``."""
        normals = probe_normals.reshape(len(keys), 6, 3)
        gradient = (normals[:, :3] - normals[:, 3:]) / (2 * self.step)  # [c, k, i] = dn_i/dx_k
        for key, point, block in zip(keys, points, gradient):
            self._store[key] = (point.copy(), block.T)

    def at(self, keys: list, points: list[np.ndarray]) -> list[np.ndarray | None]:
        r""":math:`\partial n_i / \partial x_k` at each (key, point); None on a plane.

        Keys whose stored point is exactly this one are not probed again.
        """
        out: list[np.ndarray | None] = [None] * len(keys)
        missing: dict[int, list[int]] = {}
        for c, (key, point) in enumerate(zip(keys, points)):
            if isinstance(self.environment.obstacles[key[1]], Plane):
                continue  # a plane's normal does not turn
            stored = self._store.get(key)
            if stored is not None and np.array_equal(stored[0], point):
                out[c] = stored[1]
            else:
                missing.setdefault(key[1], []).append(c)
        for o, rows in missing.items():
            chosen = np.array([points[c] for c in rows])
            normals = self.environment.obstacles[o].query(self.probes(chosen)).normal
            self.keep([keys[c] for c in rows], chosen, normals)
            for c in rows:
                out[c] = self._store[keys[c]][1]
        return out
