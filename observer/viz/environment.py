r"""Pure-numpy drawing of a contact simulation: obstacles, their poses, contact arrows, shapes.

Nothing here needs Meshcat. An obstacle (:class:`models.Plane`, :class:`models.Sphere`,
:class:`models.Vessel`) is meshed once in its initial geometry (where it was built) and placed
by the 4 x 4 pose of its rigid motion, so that a moving wall re-sends a transform, not a mesh:
with :math:`o` the initial reference point, :math:`t` its displacement and :math:`R` the
rotation (:mod:`models.obstacles`), a point :math:`x_0` of the initial geometry is at

.. math::

    x = R\,x_0 + (o + t - R\,o).

Faces wind counter-clockwise seen from outside (the viewer's materials draw both sides, so
walls show from inside too). A plane is drawn as a square, a sphere as a UV sphere, a vessel
as a tube of its lumen radius along its centreline, with ring frames transported along the
centreline (the double-reflection method of Wang et al. 2008, "Computation of rotation
minimizing frames", ACM TOG 27(1)), so that the tube does not twist.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, NamedTuple

import numpy as np

from ..exceptions import InputError
from ._checks import count, float_array, positive
from .forces import ForceArrow, as_force_arrows
from .geometry import plane_mesh, sphere_mesh, tube_faces

__all__ = [
    "ObstacleMesh",
    "contact_force_arrows",
    "obstacle_mesh",
    "obstacle_pose",
    "simulated_chain_pose",
    "transported_frames",
    "vessel_mesh",
]


class ObstacleMesh(NamedTuple):
    """Triangle mesh of one obstacle in its initial geometry.

    Attributes:
        vertices: Vertices in the base frame at the obstacle's initial pose, (V, 3) [m].
        faces: Triangles, (F, 3) vertex indices.
        kind: ``"plane"``, ``"sphere"`` or ``"vessel"``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    kind: str


def obstacle_pose(obstacle: Any) -> np.ndarray:
    """The 4 x 4 pose that moves an obstacle's initial geometry to where it is now [m].

    Args:
        obstacle: A :class:`models.Obstacle` (``reference_point``, ``position``,
            ``rotation``).
    """
    try:
        rotation = float_array(obstacle.rotation, "rotation", [3, 3])
        now = float_array(obstacle.reference_point, "reference_point", [3])
        moved = float_array(obstacle.position, "position", [3])
    except AttributeError:
        raise InputError(
            f"obstacle: expected a models.Obstacle, got {type(obstacle).__name__}"
        ) from None
    initial = now - moved
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = now - rotation @ initial
    return pose


def _initial(obstacle: Any, points: np.ndarray) -> np.ndarray:
    """Points of the obstacle's current geometry taken back to its initial geometry."""
    pose = obstacle_pose(obstacle)
    return (points - pose[:3, 3]) @ pose[:3, :3]


def transported_frames(points: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """Rotation-minimizing frames along a curve: columns normal, binormal, unit tangent.

    Args:
        points: Curve points, (M, 3) [m], M >= 2.
        tangents: Tangents at the points, (M, 3), any non-zero length.

    Returns:
        Frames, (M, 3, 3).
    """
    x = float_array(points, "points", [None, 3])
    t = float_array(tangents, "tangents", [x.shape[0], 3])
    norms = np.linalg.norm(t, axis=1)
    if x.shape[0] < 2 or np.any(norms == 0.0):
        raise InputError("tangents: need at least 2 points and non-zero tangents")
    t = t / norms[:, None]
    helper = np.eye(3)[int(np.argmin(np.abs(t[0])))]
    normal = np.cross(t[0], helper)
    normal /= np.linalg.norm(normal)
    frames = np.empty((x.shape[0], 3, 3))
    frames[0] = np.column_stack([normal, np.cross(t[0], normal), t[0]])
    for i in range(x.shape[0] - 1):
        v1 = x[i + 1] - x[i]
        c1 = v1 @ v1
        if c1 == 0.0:
            r = normal
        else:  # reflect the frame across the chord, then across the tangents' bisector
            r = normal - (2.0 / c1) * (v1 @ normal) * v1
            t_l = t[i] - (2.0 / c1) * (v1 @ t[i]) * v1
            v2 = t[i + 1] - t_l
            c2 = v2 @ v2
            if c2 > 0.0:
                r = r - (2.0 / c2) * (v2 @ r) * v2
        r = r - (r @ t[i + 1]) * t[i + 1]
        normal = r / np.linalg.norm(r)
        frames[i + 1] = np.column_stack([normal, np.cross(t[i + 1], normal), t[i + 1]])
    return frames


def vessel_mesh(vessel: Any, n_sides: int = 24, spacing: float | None = None) -> ObstacleMesh:
    r"""Tube of the vessel's lumen radius along its centreline, in its initial geometry.

    Ring :math:`i` at centreline point :math:`c_i` with radius :math:`r_i`:
    :math:`c_i + r_i (\cos\phi_j\, n_i + \sin\phi_j\, b_i)`. The tube is open at both ends.

    Args:
        vessel: A :class:`models.Vessel`.
        n_sides: Vertices per ring (>= 3).
        spacing: Distance between rings along the centreline [m]; ``None`` for half the
            smallest radius (at least 8 and at most 2000 rings).
    """
    sides = count(n_sides, "n_sides", 3)
    length = float(vessel.length)
    smallest = float(np.min(vessel.radii))
    step = 0.5 * smallest if spacing is None else positive(spacing, "spacing")
    n_rings = int(np.clip(np.ceil(length / step) + 1, 8, 2000))
    s = np.linspace(0.0, length, n_rings)
    points = _initial(vessel, vessel.point_at(s))
    rotation = obstacle_pose(vessel)[:3, :3]
    tangents = vessel.tangent_at(s) @ rotation  # back to the initial geometry
    frames = transported_frames(points, tangents)
    radii = np.asarray(vessel.radius_at(s), dtype=float)
    angle = 2.0 * np.pi * np.arange(sides) / sides
    ring = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    rings = points[:, None, :] + radii[:, None, None] * (frames[:, :, :2] @ ring.T).transpose(
        0, 2, 1
    )
    return ObstacleMesh(rings.reshape(-1, 3), tube_faces(n_rings, sides, False), "vessel")


def obstacle_mesh(obstacle: Any, size: float, n_sides: int = 24) -> ObstacleMesh:
    """Mesh of a plane, sphere or vessel in its initial geometry.

    Args:
        obstacle: A :class:`models.Plane`, :class:`models.Sphere` or :class:`models.Vessel`.
        size: Side of the square drawn for a plane [m] (a plane has no size).
        n_sides: Resolution of spheres and vessels (vertices around).

    Raises:
        InputError: If ``obstacle`` is not one of the three, or ``size`` is not > 0.
    """
    from models import Plane, Sphere, Vessel

    side = positive(size, "size")
    if isinstance(obstacle, Plane):
        rotation = obstacle_pose(obstacle)[:3, :3]
        point = obstacle.point - obstacle.position
        vertices, faces = plane_mesh(point, rotation.T @ obstacle.normal, side)
        return ObstacleMesh(vertices, faces, "plane")
    if isinstance(obstacle, Sphere):
        n = count(n_sides, "n_sides", 3)
        vertices, faces = sphere_mesh(obstacle.radius, max(n // 2, 2), n)
        centre = obstacle.center - obstacle.position
        return ObstacleMesh(vertices + centre, faces, "sphere")
    if isinstance(obstacle, Vessel):
        return vessel_mesh(obstacle, n_sides)
    raise InputError(
        f"obstacle: expected a models.Plane, Sphere or Vessel, got {type(obstacle).__name__}"
    )


def contact_force_arrows(contacts: Iterable[Any] | None, radius: float = 0.0) -> list[ForceArrow]:
    """Arrows of simulated contacts (``models.SimulatedContact``), starting on the wall.

    A simulated contact's ``position`` is the centreline point; its arrow starts ``radius``
    from it against the wall's ``normal``, where the catheter's surface touches the wall.

    Args:
        contacts: Contact-like objects with ``position``, ``force`` and optionally ``normal``
            and ``arc_length`` (base frame, [m] and [N]).
        radius: The catheter's outer radius [m], >= 0; 0 starts arrows on the centreline.
    """
    offset = float(radius)
    if not np.isfinite(offset) or offset < 0.0:
        raise InputError(f"radius: must be a finite number >= 0 m, got {radius!r}")
    items = list(contacts or ())
    arrows = as_force_arrows(items, "contacts")
    shifted = []
    for item, arrow in zip(items, arrows, strict=True):
        normal = getattr(item, "normal", None)
        position = arrow.position
        if normal is not None and offset > 0.0:
            position = position - offset * float_array(normal, "normal", [3])
        shifted.append(ForceArrow(position, arrow.force, arrow.force_covariance, arrow.arc_length))
    return shifted


def simulated_chain_pose(shape: Any) -> np.ndarray:
    r"""Pose of a simulated shape's chain frame in the base frame, 4 x 4 [m].

    A :class:`models.SimulatedShape` holds the chain of the longest free length in the chain's
    frame, its base inside the introducer; the base frame is at the introducer's exit, turned
    by the roll. A point of the chain frame :math:`x_c` is at :math:`R_z(\phi)\,(x_c - e\,
    \hat z)` with :math:`e` the exit's chain arc length (the identity without insertion range
    and roll).

    Args:
        shape: A :class:`models.SimulatedShape` (``exit_arc_length``, ``roll``).
    """
    try:
        exit_arc_length = float(shape.exit_arc_length)
        roll = float(shape.roll)
    except AttributeError:
        raise InputError(
            f"shape: expected a models.SimulatedShape, got {type(shape).__name__}"
        ) from None
    c, s = np.cos(roll), np.sin(roll)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    pose[:3, 3] = pose[:3, :3] @ [0.0, 0.0, -exit_arc_length]
    return pose
