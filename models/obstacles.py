r"""Obstacles of the environment: what a wall, a ball or a vessel says about a set of points.

Every obstacle answers :meth:`Obstacle.query` with a :class:`Proximity`: the signed distance
:math:`d(p)` from its surface to each point (> 0 in free space, < 0 inside the obstacle), the
unit normal :math:`\nabla_p d` pointing into free space, and the closest surface point
:math:`p - d(p)\,\nabla_p d`. The distance is continuously differentiable wherever a contact
solver needs it (near the surface), so Newton's method can use the normal as the exact
gradient of the gap.

An obstacle is built at a given geometry in the base frame and can then move as a rigid body
(a wall that moves with the heartbeat): :attr:`Obstacle.position` is the displacement of its
reference point (the plane's point, the sphere's centre, the vessel's first centreline point)
from where it was built and :attr:`Obstacle.rotation` its rotation about that point, so a
point :math:`x_0` of the initial geometry is now at

.. math::

    x = o + t + R\,(x_0 - o),

with :math:`o` the initial reference point, :math:`t` the position and :math:`R` the rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validation import boolean, brief, finite_array, nonnegative_float, positive_float, real_array
from .centerline import Centerline
from .exceptions import ParameterError
from .tissue import Tissue

__all__ = ["Obstacle", "Plane", "Proximity", "Sphere", "Vessel", "check_points", "rotation_matrix"]

#: Largest deviation of R^T R from the identity, and of det R from 1, accepted for a rotation
#: [-]: loose enough for rotations written with 7 or 8 digits, tight enough to refuse a scaled
#: or sheared matrix. An accepted matrix is projected on the nearest rotation.
_ROTATION_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class Proximity:
    """What an obstacle says about a set of points, in the base frame.

    Attributes:
        distance: Signed distance from the obstacle's surface to each point, shape (N,) [m];
            > 0 in free space, < 0 inside the obstacle.
        normal: Unit gradient of ``distance`` with respect to the point, shape (N, 3) [-];
            points into free space.
        closest: Closest point of the obstacle's surface to each point, shape (N, 3) [m];
            ``points - distance[:, None] * normal``.
    """

    distance: np.ndarray
    normal: np.ndarray
    closest: np.ndarray

    def __len__(self) -> int:
        return int(self.distance.shape[0])


def check_points(points: object, name: str = "points") -> np.ndarray:
    """``points`` as a finite float array of shape (N, 3) [m]; a single (3,) point is refused.

    Raises:
        ParameterError: If ``points`` is not a finite (N, 3) array of numbers.
    """
    if isinstance(points, np.ndarray) and points.dtype.kind == "f":
        # The fast path of the contact solver's inner loop: no copy, same checks.
        if points.ndim != 2 or points.shape[1] != 3:
            raise ParameterError(f"{name}: expected shape (N, 3), got {points.shape}")
        if not np.isfinite(points).all():
            bad = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
            raise ParameterError(
                f"{name}: entries must be finite, got {points[bad].tolist()} at row {bad}"
            )
        return points
    return finite_array(points, name, [None, 3])


def rotation_matrix(rotation: object, name: str = "rotation") -> np.ndarray:
    """``rotation`` as a proper rotation matrix (3, 3), projected on the nearest rotation.

    Raises:
        ParameterError: If ``rotation`` is not a finite (3, 3) array, is not orthogonal within
            1e-6 or is a reflection (determinant -1).
    """
    matrix = finite_array(rotation, name, [3, 3])
    error = float(np.abs(matrix.T @ matrix - np.eye(3)).max())
    determinant = float(np.linalg.det(matrix))
    if error > _ROTATION_TOLERANCE or abs(determinant - 1.0) > _ROTATION_TOLERANCE:
        raise ParameterError(
            f"{name}: expected a rotation matrix (R^T R = I, det R = +1 within "
            f"{_ROTATION_TOLERANCE:g}), got |R^T R - I| = {error:.3g} and det R = "
            f"{determinant:.6g}: {brief(matrix)}"
        )
    u, _, vt = np.linalg.svd(matrix)
    return u @ vt


class Obstacle:
    r"""Base class of the obstacles: contact properties, pose and the query in the base frame.

    A subclass implements :meth:`_query_initial`, the signed distance, normal and closest point
    for points expressed in the initial geometry; this class moves them with the pose.

    Attributes:
        friction_coefficient: Coulomb friction coefficient :math:`\mu` [-], >= 0.
        tissue: Contact law of a compliant obstacle, or ``None`` for a rigid one.
    """

    def __init__(
        self, reference: np.ndarray, friction_coefficient: float, tissue: Tissue | None
    ) -> None:
        self._friction_coefficient = nonnegative_float(friction_coefficient, "friction_coefficient")
        if tissue is not None and not isinstance(tissue, Tissue):
            raise ParameterError(
                f"tissue: expected a models.Tissue or None (rigid), got "
                f"{type(tissue).__name__} {brief(tissue)}"
            )
        self._tissue = tissue
        self._reference = np.array(reference, dtype=float)
        self._position = np.zeros(3)
        self._rotation = np.eye(3)

    @property
    def friction_coefficient(self) -> float:
        r"""Coulomb friction coefficient :math:`\mu` [-], >= 0."""
        return self._friction_coefficient

    @property
    def tissue(self) -> Tissue | None:
        """Contact law of a compliant obstacle; ``None`` for a rigid one."""
        return self._tissue

    @property
    def rigid(self) -> bool:
        """Whether the obstacle is rigid (no :attr:`tissue`)."""
        return self._tissue is None

    @property
    def position(self) -> np.ndarray:
        """Displacement of the reference point from where it was built, shape (3,) [m]."""
        return self._position.copy()

    @property
    def rotation(self) -> np.ndarray:
        """Rotation of the obstacle about its reference point, initial to now, shape (3, 3)."""
        return self._rotation.copy()

    @property
    def reference_point(self) -> np.ndarray:
        """Where the reference point is now, in the base frame, shape (3,) [m]."""
        return self._reference + self._position

    def move(self, offset: object = (0.0, 0.0, 0.0), rotation: object = None) -> None:
        """Move the obstacle from its current pose (composes with earlier moves).

        Args:
            offset: Translation of the reference point, in the base frame, shape (3,) [m].
            rotation: Rotation about the (current) reference point, in the base frame, shape
                (3, 3); ``None`` for none.

        Raises:
            ParameterError: If ``offset`` is not a finite 3-vector or ``rotation`` is not a
                rotation matrix.
        """
        translation = finite_array(offset, "offset", [3])
        if rotation is not None:
            turn = rotation_matrix(rotation)
            # Re-project: many small moves (a heartbeat over minutes) must not drift off SO(3).
            self._rotation = rotation_matrix(turn @ self._rotation)
        self._position = self._position + translation

    def set_pose(self, position: object, rotation: object = None) -> None:
        """Set the pose relative to the initial geometry (``set_pose([0, 0, 0])`` undoes moves).

        Args:
            position: Displacement of the reference point from its initial place, shape (3,)
                [m].
            rotation: Rotation about the reference point from the initial geometry, shape
                (3, 3); ``None`` for the identity.

        Raises:
            ParameterError: If ``position`` is not a finite 3-vector or ``rotation`` is not a
                rotation matrix.
        """
        translation = finite_array(position, "position", [3])
        self._rotation = np.eye(3) if rotation is None else rotation_matrix(rotation)
        self._position = translation

    def query(self, points: object) -> Proximity:
        """Signed distance, normal and closest surface point for each point.

        Args:
            points: Points in the base frame, shape (N, 3) [m].

        Returns:
            The :class:`Proximity` of the points, in the base frame.

        Raises:
            ParameterError: If ``points`` is not a finite (N, 3) array.
        """
        array = check_points(points)
        origin = self._reference + self._position
        # Row vectors: x0 = o + R^T (x - o - t) is (x - o - t) @ R.
        initial = (array - origin) @ self._rotation + self._reference
        distance, normal, closest = self._query_initial(initial)
        return Proximity(
            distance=distance,
            normal=normal @ self._rotation.T,
            closest=(closest - self._reference) @ self._rotation.T + origin,
        )

    def _query_initial(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Distance (N,), normal (N, 3) and closest point (N, 3) in the initial geometry."""
        raise NotImplementedError

    def _contact_repr(self) -> str:
        law = "rigid" if self._tissue is None else repr(self._tissue)
        return f"friction_coefficient={self._friction_coefficient:g}, tissue={law}"


def _unit_vector(value: object, name: str) -> np.ndarray:
    vector = finite_array(value, name, [3])
    norm = float(np.linalg.norm(vector))
    if norm == 0.0:
        raise ParameterError(f"{name}: expected a nonzero 3-vector (a direction), got {vector}")
    return vector / norm


class Plane(Obstacle):
    r"""A flat wall; the free space is the half-space its normal points into.

    .. math::

        d(p) = n \cdot (p - a), \qquad \nabla d = n.

    Args:
        point: A point :math:`a` of the wall's surface, base frame, shape (3,) [m]; the
            reference point.
        normal: Direction :math:`n` from the wall into free space, shape (3,); normalized here.
        friction_coefficient: Coulomb friction coefficient [-], >= 0.
        tissue: Contact law of a compliant wall; ``None`` (default) for a rigid one.

    Raises:
        ParameterError: If ``point`` or ``normal`` is not a finite 3-vector, ``normal`` is
            zero, or a contact property is invalid.
    """

    def __init__(
        self,
        point: object,
        normal: object,
        friction_coefficient: float = 0.0,
        tissue: Tissue | None = None,
    ) -> None:
        surface_point = finite_array(point, "point", [3])
        self._normal = _unit_vector(normal, "normal")
        super().__init__(surface_point, friction_coefficient, tissue)

    @property
    def point(self) -> np.ndarray:
        """The wall's point in its current pose, base frame, shape (3,) [m]."""
        return self.reference_point

    @property
    def normal(self) -> np.ndarray:
        """The wall's unit normal in its current pose, base frame, shape (3,)."""
        return self._rotation @ self._normal

    def _query_initial(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        distance = (points - self._reference) @ self._normal
        normal = np.broadcast_to(self._normal, points.shape).copy()
        return distance, normal, points - distance[:, None] * self._normal

    def __repr__(self) -> str:
        return (
            f"Plane(point={self.point.tolist()}, normal={self.normal.tolist()}, "
            f"{self._contact_repr()})"
        )


class Sphere(Obstacle):
    r"""A ball; seen from outside (a solid obstacle) or from inside (an atrium).

    .. math::

        d(p) = \pm\bigl(|p - c| - r\bigr), \qquad \nabla d = \pm \frac{p - c}{|p - c|},

    with the sign + outside (``inside=False``) and - inside. At the centre the normal is
    undefined; the query returns the unit vector along the sphere's initial +z axis there (a
    finite answer rather than NaN; every direction is equally far).

    Args:
        center: Centre :math:`c`, base frame, shape (3,) [m]; the reference point.
        radius: Radius :math:`r` [m], > 0.
        inside: If true, the free space is the ball's interior.
        friction_coefficient: Coulomb friction coefficient [-], >= 0.
        tissue: Contact law of a compliant wall; ``None`` (default) for a rigid one.

    Raises:
        ParameterError: If ``center`` is not a finite 3-vector, ``radius`` is not > 0,
            ``inside`` is not a bool, or a contact property is invalid.
    """

    def __init__(
        self,
        center: object,
        radius: float,
        inside: bool = False,
        friction_coefficient: float = 0.0,
        tissue: Tissue | None = None,
    ) -> None:
        middle = finite_array(center, "center", [3])
        self._radius = positive_float(radius, "radius")
        self._inside = boolean(inside, "inside")
        super().__init__(middle, friction_coefficient, tissue)

    @property
    def center(self) -> np.ndarray:
        """Centre in the current pose, base frame, shape (3,) [m]."""
        return self.reference_point

    @property
    def radius(self) -> float:
        """Radius [m]."""
        return self._radius

    @property
    def inside(self) -> bool:
        """Whether the free space is the ball's interior."""
        return self._inside

    def _query_initial(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        offset = points - self._reference
        length = np.sqrt(np.einsum("ij,ij->i", offset, offset))
        at_center = length == 0.0
        radial = offset / np.where(at_center, 1.0, length)[:, None]
        radial[at_center] = (0.0, 0.0, 1.0)
        closest = self._reference + self._radius * radial
        if self._inside:
            return self._radius - length, -radial, closest
        return length - self._radius, radial, closest

    def __repr__(self) -> str:
        return (
            f"Sphere(center={self.center.tolist()}, radius={self._radius:g}, "
            f"inside={self._inside}, {self._contact_repr()})"
        )


class Vessel(Obstacle):
    r"""A blood vessel: a smooth tube whose lumen is the free space (the catheter runs inside).

    The centreline is a cubic spline through the given points and the radius a monotone cubic
    through the given radii (:mod:`models.centerline`); both go on straight and constant
    beyond the ends, so points past an open end have a distance too. The distance is the
    wall's signed distance, > 0 in the lumen:

    .. math::

        d(p) = \max_\sigma \bigl(r(\sigma) - |p - c(\sigma)|\bigr),

    which with a constant radius is :math:`r` minus the distance to the centreline. On the
    centreline itself the normal is undefined; the query returns a unit vector perpendicular
    to the centreline there.

    Args:
        centerline: Centreline points, base frame, shape (K, 3), K >= 2, no two consecutive
            points equal [m]; the first point is the reference point.
        radius: Lumen radius, a scalar or one value per centreline point (K,) [m], > 0; with
            a varying radius, the radius of the inscribed balls (the cross-section is wider by
            :math:`1/\sqrt{1 - (dr/ds)^2}`, see :mod:`models.centerline`), and
            :math:`|dr/ds| < 1`.
        friction_coefficient: Coulomb friction coefficient [-], >= 0.
        tissue: Contact law of a compliant wall; ``None`` (default) for a rigid one.

    Raises:
        ParameterError: If the centreline or radius is invalid (see
            :class:`models.centerline.Centerline`) or a contact property is invalid.
    """

    def __init__(
        self,
        centerline: object,
        radius: object,
        friction_coefficient: float = 0.0,
        tissue: Tissue | None = None,
    ) -> None:
        self._centerline = Centerline(centerline, radius)
        super().__init__(self._centerline.points[0], friction_coefficient, tissue)

    @property
    def length(self) -> float:
        """Arc length of the smooth centreline from its first to its last point [m]."""
        return self._centerline.length

    @property
    def centerline(self) -> np.ndarray:
        """The centreline points in the current pose, base frame, shape (K, 3) [m]."""
        return self._to_base(self._centerline.points)

    @property
    def radii(self) -> np.ndarray:
        """The radius at each centreline point, shape (K,) [m]."""
        return self._centerline.radii.copy()

    def point_at(self, arc_length: object) -> np.ndarray:
        """Centreline points at arc lengths from the first point, in the current pose.

        Args:
            arc_length: Arc lengths in [0, :attr:`length`], a scalar or shape (M,) [m].

        Returns:
            Points in the base frame, shape ``arc_length.shape + (3,)`` [m].

        Raises:
            ParameterError: If an arc length is not a finite number within [0, length].
        """
        sigma, shape = self._parameters(arc_length)
        return self._to_base(self._centerline.evaluate(sigma)[0]).reshape(shape + (3,))

    def tangent_at(self, arc_length: object) -> np.ndarray:
        """Unit tangents of the centreline (towards its end) at arc lengths, current pose.

        Args:
            arc_length: Arc lengths in [0, :attr:`length`], a scalar or shape (M,) [m].

        Returns:
            Unit vectors in the base frame, shape ``arc_length.shape + (3,)``.

        Raises:
            ParameterError: If an arc length is not a finite number within [0, length].
        """
        sigma, shape = self._parameters(arc_length)
        tangent = self._centerline.evaluate(sigma)[1]
        tangent = tangent / np.linalg.norm(tangent, axis=1, keepdims=True)
        return (tangent @ self._rotation.T).reshape(shape + (3,))

    def radius_at(self, arc_length: object) -> np.ndarray:
        """Lumen radius at arc lengths along the centreline.

        Args:
            arc_length: Arc lengths in [0, :attr:`length`], a scalar or shape (M,) [m].

        Returns:
            Radii [m], shape ``arc_length.shape``.

        Raises:
            ParameterError: If an arc length is not a finite number within [0, length].
        """
        sigma, shape = self._parameters(arc_length)
        return self._centerline.radius(sigma)[0].reshape(shape)

    def _parameters(self, arc_length: object) -> tuple[np.ndarray, tuple[int, ...]]:
        values = real_array(arc_length, "arc_length")
        length = self.length
        # Arc lengths computed by a caller as fractions of `length` may exceed it by an ulp.
        slack = 1e-12 * length
        bad = ~(np.isfinite(values) & (values >= -slack) & (values <= length + slack))
        if bad.any():
            raise ParameterError(
                f"arc_length: expected values in [0, {length:.6g}] m (the vessel's length), got "
                f"{values[bad].ravel()[0]!r}"
            )
        flat = np.clip(values.ravel(), 0.0, length)
        return self._centerline.parameter_at(flat), values.shape

    def _to_base(self, points: np.ndarray) -> np.ndarray:
        return (points - self._reference) @ self._rotation.T + self._reference + self._position

    def _query_initial(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        line = self._centerline
        sigma = line.closest_parameter(points)
        # Centreline, tangent and radius from one evaluation (columns x, y, z, r).
        value, first, _ = line._jet(sigma)
        center, tangent, radius = value[:, :3], first[:, :3], value[:, 3]
        offset = points - center
        rho = np.sqrt(np.einsum("ij,ij->i", offset, offset))
        on_axis = rho == 0.0
        outward = offset / np.where(on_axis, 1.0, rho)[:, None]
        if on_axis.any():
            outward[on_axis] = _perpendicular(tangent[on_axis])
        return radius - rho, -outward, center + radius[:, None] * outward

    def __repr__(self) -> str:
        radius = self._centerline.radii
        shown = f"{radius[0]:g}" if np.all(radius == radius[0]) else brief(radius)
        return (
            f"Vessel(points={radius.size}, length={self.length:.6g}, radius={shown}, "
            f"{self._contact_repr()})"
        )


def _perpendicular(vectors: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each row of ``vectors`` (M, 3), nonzero rows."""
    axis = np.zeros_like(vectors)
    smallest = np.argmin(np.abs(vectors), axis=1)
    axis[np.arange(vectors.shape[0]), smallest] = 1.0
    normal = np.cross(vectors, axis)
    return normal / np.linalg.norm(normal, axis=1, keepdims=True)
