r"""Friction cones of the contacts: which one applies where, and their linearization.

Three kinds of contact (Coulomb friction, coefficient :math:`\mu`, :math:`t` the backbone
tangent at the contact, :math:`f_\perp = f - (f \cdot t) t`):

- **body** (unknown environment, anywhere but the distal end): the force enters through the
  tube's wall, whose normal is perpendicular to :math:`t`, so its axial part is bounded by
  friction, :math:`|f \cdot t| \le \mu |f_\perp|`;
- **cap** (unknown environment, at the distal end :math:`s = L`, once the data ask for it,
  see :mod:`observer.axial_prior`; before, the body's cone): the tip's cap faces forward,
  so the wall's normal :math:`n` may point anywhere with :math:`n \cdot t \le 0` (back at the
  catheter, or across it). The union of the cones about all such normals is
  :math:`f \cdot t \le \mu |f_\perp|`: the environment pushes the tip back as hard as it likes,
  or sideways, but does not pull it forward beyond the friction angle. It contains the body
  cone (the side of the tip may touch too);
- **surface** (a known :class:`observer.Surface` within its capture distance): the classical
  cone about its normal, :math:`f \cdot n \ge 0` and :math:`|f - (f \cdot n) n| \le \mu f
  \cdot n`, with the surface's own coefficient.

The body and cap sets are not convex; each step linearizes them about the current lateral
direction :math:`\hat n = f_\perp / |f_\perp|`: :math:`|f \cdot t| \le \mu\, f \cdot \hat n`
(body), :math:`f \cdot t \le \mu\, f \cdot \hat n` (cap; :math:`f \cdot t \le 0` while the
force has no lateral direction), both inside the exact sets. A surface's cone is linearized by
an inscribed 8-sided pyramid.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum
from typing import NamedTuple

import numpy as np

from .layout import ParameterLayout
from .surface import Surface

__all__ = ["CAP_TOLERANCE", "ConeKind", "Cones", "ExactCone"]

#: A contact this close to the distal end touches with the cap [m] (a location clipped to the
#: tip sits exactly at L; 1 nm is far below any sensor's resolution).
CAP_TOLERANCE = 1e-9


class ConeKind(StrEnum):
    """Which friction cone a contact has (see the module's docstring)."""

    BODY = "body"
    CAP = "cap"
    SURFACE = "surface"


class ExactCone(NamedTuple):
    """A contact's exact cone, for the exact-cone NLP (:mod:`observer.nlp`)."""

    kind: ConeKind
    normal: np.ndarray | None  #: the surface's normal (base frame), for ``SURFACE`` only [-]
    friction_coefficient: float  #: [-]


class Cones:
    """The friction cones of an observer: the body's, the cap's, and its known surfaces'.

    Args:
        friction_coefficient: Coefficient of the catheter on an unknown environment [-].
        surfaces: Known surfaces; one without its own coefficient uses the catheter's.
        length: The catheter's length [m]: contacts at it touch with the cap. ``None``: every
            contact of unknown environment has the body cone.
    """

    def __init__(
        self,
        friction_coefficient: float,
        surfaces: tuple[Surface, ...],
        length: float | None = None,
    ) -> None:
        self.friction_coefficient = friction_coefficient
        self.surfaces = surfaces
        self.length = length
        #: Whether a contact at the distal end has the cap's cone (streaming state): at first
        #: it has the body's, with the body's axial prior (the side of the tip touching);
        #: :meth:`observer.axial_prior.AxialPrior.release_cap` opens the cap where the data
        #: need it (a push along the tangent) and closes it again where they do not.
        self.cap_open = False

    def is_cap(self, arc_length: float) -> bool:
        """Whether a contact at ``arc_length`` [m] is at the distal end (the tip's cap)."""
        return self.length is not None and arc_length >= self.length - CAP_TOLERANCE

    def holds_at_cap(self, arc_length: float) -> bool:
        """Whether a contact at ``arc_length`` [m] is held at the open cap (its location fixed).

        On a known surface it would not be a cap, but a contact's location is held at L then
        too: the cone it has there differs from the one a step inward would give it.
        """
        return self.cap_open and self.is_cap(arc_length)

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

    def kind(self, point: np.ndarray, arc_length: float | None) -> ConeKind:
        """The cone of a contact at ``point`` [m] and ``arc_length`` [m] (``None``: not at L)."""
        if self.surface_of(point) is not None:
            return ConeKind.SURFACE
        if self.cap_open and arc_length is not None and self.is_cap(arc_length):
            return ConeKind.CAP
        return ConeKind.BODY

    def exact(
        self, points: np.ndarray, arc_lengths: Sequence[float] | None = None
    ) -> list[ExactCone]:
        """Each contact's exact cone (``arc_lengths`` [m] tell the cap; ``None``: no cap)."""
        cones = []
        for c, point in enumerate(points):
            surface = self.surface_of(point)
            if surface is not None:
                normal = self.surfaces[surface].normal
                cones.append(ExactCone(ConeKind.SURFACE, normal, self.surface_friction(surface)))
            else:
                at = None if arc_lengths is None else float(arc_lengths[c])
                cones.append(ExactCone(self.kind(point, at), None, self.friction_coefficient))
        return cones

    def linearized(
        self,
        layout: ParameterLayout,
        forces: Sequence[np.ndarray],
        tangents: np.ndarray,
        points: np.ndarray,
        arc_lengths: Sequence[float] | None = None,
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Linearized cones about ``forces`` [N] as rows of ``G dtheta <= h``.

        Args:
            layout: The parameter layout of ``dtheta``.
            forces: Current contact forces [N].
            tangents: Backbone tangents at the contacts (n_c, 3) [-].
            points: Contact positions (n_c, 3) [m].
            arc_lengths: Contact arc lengths [m], which tell a cap contact; ``None``: every
                contact of unknown environment has the body cone.

        Returns:
            ``G`` and ``h``, or ``(None, None)`` if no contact has a cone yet.
        """
        rows, bounds = [], []
        for c, (force, tangent) in enumerate(zip(forces, tangents, strict=True)):
            at = None if arc_lengths is None else float(arc_lengths[c])
            kind = self.kind(points[c], at)
            if kind == ConeKind.SURFACE:
                surface = self.surface_of(points[c])
                assert surface is not None  # its kind says so
                normals = self._pyramid(surface, tangent)
            else:
                normals = self._wall_rows(force, tangent, kind)
            for a in normals:
                row = np.zeros(layout.size)
                row[layout.force(c)] = a
                rows.append(row)
                bounds.append(-a @ force)
        if not rows:
            return None, None
        return np.array(rows), np.array(bounds)

    def _wall_rows(self, force: np.ndarray, tangent: np.ndarray, kind: ConeKind) -> list:
        """Outward normals of the linearized body or cap cone about ``force`` [N]."""
        lateral = force - (force @ tangent) * tangent
        norm = np.linalg.norm(lateral)
        mu = self.friction_coefficient
        if norm < 1e-12:  # [N] no lateral direction yet
            # The cap's push back is admissible whatever the lateral direction turns out to
            # be; the body's cone needs one (the next step sets it).
            return [tangent] if kind == ConeKind.CAP else []
        n_hat = lateral / norm
        pulling = tangent - mu * n_hat  # f . t <= mu f . n_hat: no pull beyond friction
        if kind == ConeKind.CAP:
            return [pulling]
        return [pulling, -tangent - mu * n_hat]

    def _pyramid(self, surface: int, tangent: np.ndarray) -> list[np.ndarray]:
        """Outward face normals of the 8-sided pyramid inscribed in a surface's cone."""
        normal = self.surfaces[surface].normal
        mu = self.surface_friction(surface)
        u = np.cross(normal, tangent)
        if np.linalg.norm(u) < 1e-9:  # tangent along the normal: any axis across it will do
            u = np.cross(normal, np.eye(3)[int(np.argmin(np.abs(normal)))])
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        directions = [np.cos(a) * u + np.sin(a) * v for a in np.arange(8) * np.pi / 4]
        inscribed = mu * np.cos(np.pi / 8)
        return [-normal] + [d - inscribed * normal for d in directions]
