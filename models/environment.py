"""The environment of the catheter: the obstacles it may touch, queried together.

Example:
    >>> from models import Environment, Plane, Sphere, Tissue
    >>> env = Environment([
    ...     Plane(point=[0.012, 0, 0.03], normal=[-1, 0, 0], friction_coefficient=0.2),
    ...     Sphere(center=[0, 0, 0.04], radius=0.03, inside=True, tissue=Tissue.linear(300.0)),
    ... ])
    >>> [p.distance for p in env.query([[0.0, 0.0, 0.03]])]  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ._validation import brief, finite_array, positive_float
from .exceptions import ParameterError
from .obstacles import Obstacle, Proximity, check_points

__all__ = ["Environment"]

#: Slack of :meth:`Environment.check_clear` [m]: a centreline exactly one radius from a rigid
#: wall (a catheter resting on it) is clear, whatever the rounding of the distance.
_CLEAR_SLACK = 1e-9


class Environment:
    """The obstacles around the catheter.

    The list :attr:`obstacles` holds the obstacles themselves (not copies): moving one, e.g.
    ``env.obstacles[0].move(offset=[0.001, 0, 0])``, moves it in the environment.

    Args:
        obstacles: The obstacles, each a :class:`models.Obstacle` (plane, sphere, vessel).

    Raises:
        ParameterError: If ``obstacles`` is not a sequence of obstacles.
    """

    def __init__(self, obstacles: Sequence[Obstacle]) -> None:
        if isinstance(obstacles, Obstacle) or not isinstance(obstacles, Sequence):
            raise ParameterError(
                f"obstacles: expected a sequence of obstacles (a list), got "
                f"{type(obstacles).__name__} {brief(obstacles)}"
            )
        for index, obstacle in enumerate(obstacles):
            if not isinstance(obstacle, Obstacle):
                raise ParameterError(
                    f"obstacles[{index}]: expected a models.Obstacle (Plane, Sphere, Vessel), "
                    f"got {type(obstacle).__name__} {brief(obstacle)}"
                )
        self.obstacles: list[Obstacle] = list(obstacles)

    def __len__(self) -> int:
        return len(self.obstacles)

    def __repr__(self) -> str:
        return f"Environment({self.obstacles!r})"

    def query(self, points: object) -> list[Proximity]:
        """Signed distance, normal and closest point of each obstacle for each point.

        Args:
            points: Points in the base frame, shape (N, 3) [m].

        Returns:
            One :class:`models.Proximity` per obstacle, in the order of :attr:`obstacles`.

        Raises:
            ParameterError: If ``points`` is not a finite (N, 3) array.
        """
        array = check_points(points)
        return [obstacle.query(array) for obstacle in self.obstacles]

    def check_clear(self, points: object, radius: float, where: object = None) -> None:
        """Refuse a catheter that starts inside a rigid obstacle.

        A tube of outer radius ``radius`` around a centreline through ``points`` is clear of a
        rigid obstacle when every point is at least ``radius`` from its surface (1e-9 m
        slack: resting on a wall is allowed). Compliant obstacles may be penetrated.

        Args:
            points: Centreline points in the base frame, shape (N, 3) [m].
            radius: Outer radius of the catheter [m], > 0.
            where: Arc length of each point along the catheter, shape (N,) [m], named in the
                message; ``None`` to name the points by index only.

        Raises:
            ParameterError: If a rigid obstacle is too close to a point (the message names the
                obstacle by index and type, the deepest point, its arc length and position and
                how far it is), or if an argument is invalid.
        """
        array = check_points(points)
        outer = positive_float(radius, "radius")
        arc = None if where is None else finite_array(where, "where", [array.shape[0]])
        for index, obstacle in enumerate(self.obstacles):
            if not obstacle.rigid:
                continue
            distance = obstacle.query(array).distance
            inside = distance < outer - _CLEAR_SLACK
            if not inside.any():
                continue
            worst = int(np.argmin(distance))
            at = "" if arc is None else f" at arc length {arc[worst]:.6g} m"
            others = int(inside.sum()) - 1
            also = f"; {others} other point(s) too" if others else ""
            raise ParameterError(
                f"obstacles[{index}] ({type(obstacle).__name__}): the catheter starts inside "
                f"this rigid obstacle: point {worst}{at}, position "
                f"{np.round(array[worst], 9).tolist()} m, has its centreline "
                f"{distance[worst]:.6g} m from the surface, expected at least the outer radius "
                f"{outer:g} m{also}"
            )
