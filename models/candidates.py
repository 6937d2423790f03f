"""The candidate contact points of an iterate: sample points near an obstacle or pushed by one.

Candidate contact points are sampled along the free part of the backbone; a candidate's gap is
its centreline distance to an obstacle less the catheter's radius. :class:`CandidateSearch`
finds the candidates of an iterate (querying only the points that may be near), shortens a
Newton step that would land deep inside a rigid wall, and carries contact forces over to their
points' current normals.
"""

from __future__ import annotations

import numpy as np

from ._vectors import norm3 as _norm
from .chain import PRBChain
from .configuration import Configuration
from .environment import Environment
from .obstacles import Plane, Sphere, Vessel
from .simulation_setup import to_world

__all__ = ["CandidateSearch"]

#: Obstacles whose signed distance changes no faster than the point moves (1-Lipschitz: the
#: distance to a plane or a sphere, a vessel's largest r(sigma) - |p - c(sigma)|). Exact
#: types: a subclass may redefine the distance.
_LIPSCHITZ = (Plane, Sphere, Vessel)


class CandidateSearch:
    """Candidate contact points of the sample points along the backbone.

    Args:
        environment: The obstacles.
        chain: The simulator's chain.
        samples: Chain arc lengths of the sample points [m].
        radius: Outer radius of the catheter [m].
    """

    def __init__(
        self, environment: Environment, chain: PRBChain, samples: np.ndarray, radius: float
    ) -> None:
        self.environment = environment
        self.chain = chain
        self.samples = samples
        self.radius = radius

    def penetration_search(self, q, dq, alpha, geometry, start, setup, seen=None):  # noqa: ANN001, ANN202, PLR0913
        """Shorten a step that would push the catheter deep into a rigid wall.

        The contact QP keeps the linearized gaps open; a large step (a big change of the
        inputs) can still land far inside a curved or distant wall, where the next
        linearization is poor (the catheter then looks buckled by a huge contact force). The
        step is halved, at most six times, until no sample point ends more than a tenth of
        the radius deeper than the deepest one now. ``start`` holds the sample points now
        (chain frame) [m]: a step that moves none of them by a tenth of the radius cannot
        land that deep in a plane or a sphere (their signed distances change no faster than
        the point moves), so it is taken without querying them. Likewise, with the call's
        query bounds ``seen`` (:meth:`candidates`), a point of a 1-Lipschitz obstacle whose
        last gap less how far it moved since is not that deep is not queried.

        Returns:
            The step length and the configuration at the end of the step with its sample
            points (chain frame), or ``None, None`` if the last halving was not tried.
        """
        current = min((g for _, g, _ in geometry.values()), default=0.0)
        allowed = min(current, 0.0) - 0.1 * self.radius
        s = self.samples[setup.active]
        free = setup.first_coordinate
        rigid = [o for o in self.environment.obstacles if o.tissue is None]
        lipschitz = all(type(o) in _LIPSCHITZ for o in rigid)
        for _ in range(6):
            trial = q.copy()
            trial[free:] += alpha * dq
            configuration = Configuration(self.chain, trial)
            positions = configuration.positions(s)
            if not rigid:
                return alpha, configuration, positions
            if lipschitz:
                moved = positions - start
                # 0.09, not 0.1: a margin for the rounding of the distances [-].
                if float(np.max(np.einsum("ij,ij->i", moved, moved))) < (0.09 * self.radius) ** 2:
                    return alpha, configuration, positions
            points = to_world(positions, setup)
            deepest = self._deepest(points, setup.active, allowed, seen)
            if deepest >= allowed:
                return alpha, configuration, positions
            alpha *= 0.5
        return alpha, None, None

    def _deepest(self, points, active, allowed, seen) -> float:  # noqa: ANN001
        """The smallest gap of the points to the rigid obstacles, or 0 if larger [m].

        Points whose bound in ``seen`` (last gap less the move since) is at least
        ``allowed`` (< 0) are not queried: whether the answer is below ``allowed`` is the
        same.
        """
        deepest = 0.0
        for o, obstacle in enumerate(self.environment.obstacles):
            if obstacle.tissue is not None:
                continue
            asked = points
            if seen is not None and o in seen and type(obstacle) in _LIPSCHITZ:
                last_points, last_gaps = seen[o][:2]
                moved = points - last_points[active]
                bound = last_gaps[active] - np.sqrt(np.einsum("ij,ij->i", moved, moved))
                asked = points[bound < allowed]
                if not len(asked):
                    continue
            deepest = min(deepest, float(np.min(obstacle.query(asked).distance)) - self.radius)
        return deepest

    @staticmethod
    def reseated(forces: dict, normals: dict, geometry: dict) -> dict:
        """Contact forces carried over to their points' current normals.

        On a curved obstacle the normal turns as the point moves: the normal force follows it
        (a frictionless contact stays frictionless) and the friction force is turned into the
        new tangent plane with its magnitude kept.
        """
        out = {}
        for key, force in forces.items():
            old = normals.get(key)
            if old is None or key not in geometry:
                out[key] = force
                continue
            new = geometry[key][2]
            normal_force = float(old @ force)
            tangential = force - normal_force * old
            turned = tangential - float(new @ tangential) * new
            size, turned_size = _norm(tangential), _norm(turned)
            if turned_size > 0.0:
                turned *= size / turned_size
            out[key] = normal_force * new + turned
        return out

    def frictionless_on_normals(self, forces: dict, geometry: dict) -> dict:
        """The forces on frictionless obstacles turned onto their points' current normals.

        A frictionless contact's force lies along the normal; a start extrapolated from the
        last states (:mod:`models.predictor`, componentwise in the base frame) leaves it a
        little off the normal at the predicted point, and the first Newton step from that
        start then lands about as far from the state as it began (the atrium at 500 Hz: a
        second step undid most of the first, three evaluations instead of two). The force's
        magnitude is kept (accurate to higher order than its direction); forces on walls with
        friction, pulling ones and those without a candidate are left as they are.
        """
        obstacles = self.environment.obstacles
        out = {}
        for key, force in forces.items():
            candidate = geometry.get(key)
            if candidate is None or obstacles[key[1]].friction_coefficient != 0.0:
                out[key] = force
                continue
            normal = candidate[2]
            out[key] = _norm(force) * normal if float(normal @ force) > 0.0 else force
        return out

    def candidates(self, positions, forces, setup, margin, seen, gradients):  # noqa: ANN001, ANN202, PLR0913
        """Sample points near an obstacle (or carrying a force): keys and their geometry.

        ``positions`` are the active sample points in the chain frame [m]. ``seen`` holds,
        per 1-Lipschitz obstacle (:data:`_LIPSCHITZ`), every sample's point (base frame) and
        gap when it was last queried (-inf if never), from this call or, if the obstacle has
        not moved since, the previous ones: a point whose last gap, less how far it moved
        since, is still beyond the margin cannot be near, and is not queried again. The normal
        derivatives at the points carrying a force (the contact QP's curvature stiffness) are
        probed in the same query of a curved obstacle and kept in ``gradients``.
        """
        active = setup.active
        points = to_world(positions, setup)
        keys, geometry = [], {}
        for o, obstacle in enumerate(self.environment.obstacles):
            loaded = np.array([k[0] for k in forces if k[1] == o], dtype=int)
            wanted = np.zeros(len(active), dtype=bool)
            if len(loaded):
                # np.isin(active, loaded) for the sorted active indices, without its sort.
                where = np.minimum(np.searchsorted(active, loaded), len(active) - 1)
                wanted[where[active[where] == loaded]] = True
            lipschitz = type(obstacle) in _LIPSCHITZ
            if lipschitz:
                if o not in seen:  # never queried: no bound (-inf)
                    seen[o] = (
                        np.zeros((len(self.samples), 3)),
                        np.full(len(self.samples), -np.inf),
                    )
                last_points, last_gaps = seen[o]
                moved = points - last_points[active]
                reach = last_gaps[active] - np.sqrt(np.einsum("ij,ij->i", moved, moved))
                asked = np.flatnonzero(wanted | (reach < margin))
            else:
                asked = np.arange(len(active))
            if not asked.size:
                continue
            curved = np.flatnonzero(wanted[asked]) if type(obstacle) is not Plane else []
            probes = gradients.probes(points[asked[curved]]) if len(curved) else np.empty((0, 3))
            proximity = obstacle.query(np.vstack([points[asked], probes]))
            if len(curved):
                gradients.keep(
                    [(int(active[asked[c]]), o) for c in curved],
                    points[asked[curved]],
                    proximity.normal[len(asked) :],
                )
            gap = proximity.distance[: len(asked)] - self.radius
            if lipschitz:
                last_points[active[asked]], last_gaps[active[asked]] = points[asked], gap
            for c in np.flatnonzero((gap < margin) | wanted[asked]):
                i = asked[c]
                key = (int(active[i]), o)
                keys.append(key)
                geometry[key] = (points[i], float(gap[c]), proximity.normal[c])
        return keys, geometry
