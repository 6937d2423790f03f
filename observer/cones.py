r"""Friction cones of the contacts: which one applies where, and their linearization.

Unknown environment (default): the force enters through the wall, so its axial part is
bounded by friction, :math:`|f \cdot t| \le \mu |f_\perp|`. That set is not convex; each step
linearizes it about the current lateral direction :math:`\hat n = f_\perp / |f_\perp|`, giving
:math:`|f \cdot t| \le \mu\, f \cdot \hat n`. Known surface with normal :math:`n`:
:math:`f \cdot n \ge 0` and :math:`|f - (f \cdot n) n| \le \mu f \cdot n`, linearized by an
inscribed 8-sided pyramid.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .layout import ParameterLayout
from .surface import Surface

__all__ = ["Cones"]


class Cones:
    """The friction cones of an observer: the wall's, and those of its known surfaces.

    Args:
        friction_coefficient: Coefficient of the catheter wall on an unknown environment [-].
        surfaces: Known surfaces; one without its own coefficient uses the wall's.
    """

    def __init__(self, friction_coefficient: float, surfaces: tuple[Surface, ...]) -> None:
        self.friction_coefficient = friction_coefficient
        self.surfaces = surfaces

    def surface_of(self, point: np.ndarray) -> int | None:
        """Index of the nearest surface within its capture distance of ``point`` [m], if any."""
        best, index = np.inf, None
        for i, surface in enumerate(self.surfaces):
            distance = abs((point - surface.point) @ surface.normal)
            if distance <= surface.capture_distance and distance < best:
                best, index = distance, i
        return index

    def surface_friction(self, surface: int) -> float:
        """Friction coefficient on a known surface [-]."""
        mu = self.surfaces[surface].friction_coefficient
        return self.friction_coefficient if mu is None else mu

    def exact(self, points: np.ndarray) -> list[tuple[np.ndarray | None, float]]:
        """Each contact's exact cone: (surface normal, or ``None`` for the wall's; mu)."""
        cones: list[tuple[np.ndarray | None, float]] = []
        for point in points:
            surface = self.surface_of(point)
            if surface is None:
                cones.append((None, self.friction_coefficient))
            else:
                cones.append((self.surfaces[surface].normal, self.surface_friction(surface)))
        return cones

    def linearized(
        self,
        layout: ParameterLayout,
        forces: Sequence[np.ndarray],
        tangents: np.ndarray,
        points: np.ndarray,
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Linearized cones about ``forces`` [N] as rows of ``G dtheta <= h``.

        Args:
            layout: The parameter layout of ``dtheta``.
            forces: Current contact forces [N].
            tangents: Backbone tangents at the contacts (n_c, 3) [-].
            points: Contact positions (n_c, 3) [m].

        Returns:
            ``G`` and ``h``, or ``(None, None)`` if no contact has a cone yet.
        """
        rows, bounds = [], []
        for c, (force, tangent) in enumerate(zip(forces, tangents, strict=True)):
            surface = self.surface_of(points[c])
            if surface is not None:
                normals = self._pyramid(surface, tangent)
            else:
                lateral = force - (force @ tangent) * tangent
                norm = np.linalg.norm(lateral)
                if norm < 1e-12:
                    continue  # no lateral direction yet: the next step sets it
                n_hat = lateral / norm
                mu = self.friction_coefficient
                normals = [tangent - mu * n_hat, -tangent - mu * n_hat]
            for a in normals:
                row = np.zeros(layout.size)
                row[layout.force(c)] = a
                rows.append(row)
                bounds.append(-a @ force)
        if not rows:
            return None, None
        return np.array(rows), np.array(bounds)

    def _pyramid(self, surface: int, tangent: np.ndarray) -> list[np.ndarray]:
        """Outward face normals of the 8-sided pyramid inscribed in a surface's cone."""
        normal = self.surfaces[surface].normal
        mu = self.surface_friction(surface)
        u = np.cross(normal, tangent)
        if np.linalg.norm(u) < 1e-9:
            u = np.cross(normal, [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        directions = [np.cos(a) * u + np.sin(a) * v for a in np.arange(8) * np.pi / 4]
        inscribed = mu * np.cos(np.pi / 8)
        return [-normal] + [d - inscribed * normal for d in directions]
