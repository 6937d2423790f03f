r"""The contact laws of one Newton step of the contact simulation, as a small convex QP.

:class:`ContactStep` holds what the step needs of the simulator's set-up (environment, chain,
sample points, scales) and turns the linearized statics of an iterate into the next contact
forces and joint step (:meth:`ContactStep.contact_step`): first with the known contact states
as equations on the candidates they involve (:meth:`ContactStep.known_set_step`, a condensed
system of three rows per contact), else with the QP over every candidate
(:meth:`ContactStep.qp_step`). It measures how well the contact laws hold
(:meth:`ContactStep.metrics`) and tests a converged state's stability
(:meth:`ContactStep.unstable`). The formulation is in :mod:`models.simulator`.
"""

from __future__ import annotations

import math

import numpy as np

from ._vectors import cross3 as _cross3
from ._vectors import norm3 as _norm
from .chain import PRBChain
from .contact_stability import instability
from .environment import Environment
from .kinematics import hat
from .normal_gradients import NormalGradients

__all__ = ["ContactStep"]

#: Directions of the friction polygon of sticking contacts in the tangent plane [rad]: 16
#: sides (within 2 % of the circle); sliding contacts use the exact bound along the slip.
_POLYGON = np.arange(8) / 8 * np.pi
#: Rows of the friction polygon in the (t1, t2) plane, each direction and its opposite in turn.
_POLYGON_ROWS = np.array(
    [sign * np.array([np.cos(a), np.sin(a)]) for a in _POLYGON for sign in (1.0, -1.0)]
)
#: Compliance added to the contact QP, relative to its largest diagonal entry [-].
_REGULARIZATION = 1e-7


def _indefinite(matrix: np.ndarray) -> bool:
    """Whether a symmetric matrix has an eigenvalue below -1e-9 of its largest."""
    values = np.linalg.eigvalsh(matrix)
    return bool(values[0] < -1e-9 * max(abs(values[-1]), 1e-300))


class ContactStep:
    """The contact laws of one iteration (see the module docstring).

    Args:
        environment: The obstacles.
        chain: The simulator's chain (of the longest free length).
        samples: Chain arc lengths of the candidate contact points [m].
        radius: Outer radius of the catheter [m].
        force_scale: Force below which (times 1e-12) a contact force is rounding [N].
        qp_solver: qpsolvers backend of the contact QP.
    """

    def __init__(
        self,
        environment: Environment,
        chain: PRBChain,
        samples: np.ndarray,
        radius: float,
        force_scale: float,
        qp_solver: str,
    ) -> None:
        self.environment = environment
        self.chain = chain
        self.catheter = chain.catheter
        self.samples = samples
        self.radius = radius
        self.force_scale = force_scale
        self.qp_solver = qp_solver

    def metrics(self, keys, geometry, forces) -> tuple[float, float]:  # noqa: ANN001
        """Complementarity [m] and friction-cone [N] violations of the current iterate.

        Complementarity: for rigid obstacles the penetration, and the gap of a pushing contact
        weighted by its share of the largest normal force (force times gap over the force
        scale); for compliant ones the mismatch of the normal force and the tissue law,
        expressed as an indentation. Cone: how far a friction force exceeds mu times its
        normal force.
        """
        loaded = [key for key in keys if key in forces]
        normal_forces = {key: float(geometry[key][2] @ forces[key]) for key in loaded}
        scale = max([abs(f) for f in normal_forces.values()] + [self.force_scale])
        complementarity = cone = 0.0
        zero = np.zeros(3)
        for key in keys:
            _, gap, normal = geometry[key]
            obstacle = self.environment.obstacles[key[1]]
            force = forces.get(key)
            if force is None and obstacle.tissue is None:
                # No force on a rigid wall: its penetration is all (the force terms are zero).
                complementarity = max(complementarity, -gap)
                continue
            force = zero if force is None else force
            normal_force = normal_forces.get(key, 0.0)
            tangential = _norm(force - normal_force * normal)
            if obstacle.tissue is None:
                violation = max(-gap, max(normal_force, 0.0) * max(gap, 0.0) / scale)
            else:
                depth = np.array([max(-gap, 0.0)])
                law = float(obstacle.tissue.force(depth)[0])
                stiffness = float(obstacle.tissue.stiffness(np.maximum(depth, 1e-12))[0])
                violation = abs(normal_force - law) / stiffness
            complementarity = max(complementarity, violation, -normal_force / scale * 1e-3)
            cone = max(cone, tangential - obstacle.friction_coefficient * max(normal_force, 0.0))
        return complementarity, cone

    def tangent_basis(self, key, normal, force, point, anchors, directions) -> tuple:  # noqa: ANN001
        """Two tangents at a contact, the first along its friction force (or slip) if any.

        The first tangent is half-way between the last one used and the current friction
        direction: the polygon's edge follows the friction direction without flipping between
        two of its vertices (a two-cycle of the fixed point when the catheter is much stiffer
        in one tangent direction than in the other).
        """
        direction = force - (normal @ force) * normal
        if _norm(direction) <= 1e-12 * max((_norm(force)), 1e-300):
            slip = point - anchors[key] if key in anchors else np.zeros(3)
            direction = slip - (normal @ slip) * normal
        if _norm(direction) <= 1e-15:
            axis = np.eye(3)[int(np.argmin(np.abs(normal)))]
            direction = axis - (normal @ axis) * normal
        direction = direction / _norm(direction)
        last = directions.get(key)
        if last is not None:
            blend = last + direction - ((last + direction) @ normal) * normal
            if _norm(blend) > 1e-12:
                direction = blend / _norm(blend)
        directions[key] = direction
        return direction, _cross3(normal, direction)

    def contact_step(
        self,
        configuration,
        keys,
        geometry,
        forces,
        anchors,
        directions,
        residual,
        factor,
        setup,
        gradients=None,
    ):  # noqa: ANN001, ANN202, PLR0913
        """One Newton step with the contact QP: joint step (free coordinates) and new forces.

        The contact states of the last iteration (or call) are tried first, as equations on
        the candidates they involve (:meth:`known_set_step`); the QP over every candidate
        decides when they do not hold, and the states it finds are tried as equations again
        (:meth:`refined_step`).
        """
        free = setup.first_coordinate
        m = len(keys)
        if m == 0:
            return -factor.solve(residual), {}
        jac = setup.rotation @ self.free_jacobians(configuration, keys, free)  # world
        states = directions.setdefault("states", {})
        # A candidate without a state yet (new near an obstacle) is tried as off: the answer
        # is checked against closing on the obstacle like any other off contact.
        known = {key: states.get(key, "off") for key in keys}
        if gradients is None:
            gradients = self.normal_gradients()
        step = self.known_set_step(
            keys, known, jac, geometry, forces, anchors, directions, residual, factor, gradients
        )
        if step is not None:
            return step
        step = self.qp_step(
            keys, jac, geometry, forces, anchors, directions, residual, factor, gradients
        )
        if step is None:
            return None
        exact = self.refined_step(
            keys, jac, geometry, forces, anchors, directions, residual, factor, gradients
        )
        return step if exact is None else exact

    def free_jacobians(self, configuration, keys, free: int) -> np.ndarray:  # noqa: ANN001
        """Position Jacobians of the keys' sample points by the free coordinates, chain frame.

        :func:`models.kinematics.point_jacobians` on the columns from ``free`` on only (the
        same entries), (m, 3, nv - free) [m/rad].
        """
        chain = self.chain
        points, link = configuration.frames.points(chain, self.samples[[k[0] for k in keys]])
        J = configuration.joint_jacobian[:, free:]
        columns = J[:3][None] - hat(points) @ J[3:]  # a_j x p + m_j
        last = (link + 1) * chain.dof_per_joint  # one past each point's link's last coordinate
        columns *= (np.arange(free, chain.nv)[None, :] < last[:, None])[:, None, :]
        return columns

    def refined_step(  # noqa: PLR0913
        self, keys, jac, geometry, forces, anchors, directions, residual, factor, gradients
    ):  # noqa: ANN001, ANN202
        """The step of the contact states the QP just found, as equations, or None.

        The QP's friction bound lags (mu times the last normal force); the same states as
        equations on the same linearization (:meth:`known_set_step`) give the step with exact
        Coulomb friction, the one the next iteration would take, one evaluation earlier
        (vessel stream: 160 evaluations, now 147). None when those states do not hold.
        """
        states = directions["states"]
        known = {key: states.get(key, "off") for key in keys}
        return self.known_set_step(
            keys, known, jac, geometry, forces, anchors, directions, residual, factor, gradients
        )

    def local_frames(self, keys, geometry, forces, anchors, directions):  # noqa: ANN001, ANN202, PLR0913
        """Contact frames (rows: normal, t1, t2), current forces, gaps and slips, bounds.

        Returns:
            frames (m, 3, 3); the current forces in them and the gaps and slips since the
            stick points (3m,) [N], [m]; the normal forces of the last iterate, >= 0 (m,) [N].
        """
        m = len(keys)
        frames = np.empty((m, 3, 3))  # rows: normal, t1, t2 (world)
        current = np.zeros(3 * m)
        slack = np.zeros(3 * m)  # w0: gap and slip since the stick point
        lam_hat = np.zeros(m)
        sliding = directions.setdefault("sliding", {})
        zero = np.zeros(3)
        for j, key in enumerate(keys):
            point, gap, normal = geometry[key]
            force = forces.get(key, zero)
            if key in sliding:  # the friction direction found at the last iteration
                t1 = sliding[key] - (sliding[key] @ normal) * normal
                t1 /= _norm(t1)
                t2 = _cross3(normal, t1)
            else:
                t1, t2 = self.tangent_basis(key, normal, force, point, anchors, directions)
            frames[j] = (normal, t1, t2)
            current[3 * j : 3 * j + 3] = frames[j] @ force
            lam_hat[j] = max(current[3 * j], 0.0)
            slip = point - anchors[key] if key in anchors else zero
            slack[3 * j : 3 * j + 3] = (gap, t1 @ slip, t2 @ slip)
        return frames, current, slack, lam_hat

    def law_terms(self, keys, geometry, slack, lam_hat, sliding):  # noqa: ANN001, ANN202, PLR0913
        r"""The contact laws' own terms: compliance and offset, (3m,) each [m/N], [m].

        A tissue's linearized law on the normal (compliance 1/k, offset depth - F/k); on t2 of
        a sliding contact, the rotation of its friction direction with the slip s,
        :math:`f_{t2} = -\mu \lambda w_{t2} / |s|` (a compliance :math:`|s| / (\mu \lambda)`).
        """
        m = len(keys)
        compliance = np.zeros(3 * m)
        offset = np.zeros(3 * m)
        for j, key in enumerate(keys):
            obstacle = self.environment.obstacles[key[1]]
            if obstacle.tissue is not None:
                depth = max(-geometry[key][1], 0.0)
                stiffness = float(obstacle.tissue.stiffness(np.array([max(depth, 1e-12)]))[0])
                law = float(obstacle.tissue.force(np.array([depth]))[0])
                compliance[3 * j] = 1.0 / stiffness
                offset[3 * j] = depth - law / stiffness if depth > 0.0 else 0.0
            mu = obstacle.friction_coefficient
            if mu == 0.0 or lam_hat[j] <= 0.0 or key not in sliding:
                continue
            slip_norm = float(np.hypot(slack[3 * j + 1], slack[3 * j + 2]))
            if slip_norm > 0.0:
                compliance[3 * j + 2] = slip_norm / (mu * lam_hat[j])
        return compliance, offset

    def known_set_step(  # noqa: PLR0913
        self, keys, known, jac, geometry, forces, anchors, directions, residual, factor, gradients
    ):  # noqa: ANN001, ANN202
        r"""The Newton step with the contact laws as equations in known states, or None.

        Only the candidates the states involve (not off, or carrying a force) enter the
        condensed system: :math:`A = G H_c^{-1} G^T` of three rows each, from one
        factorization. The others must stay open after the step, checked with their normal
        rows: :math:`g + n^T J \Delta q \ge 0`. When the answer only has contacts that would
        pull or candidates that would close, those switch (off; on, in the state of a
        neighbour on the same obstacle: a contact moving from one sample point to the next)
        and the system is solved again, twice at most, a state never tried twice. None when
        the states do not hold (the QP decides).

        Returns:
            The joint step (free coordinates) [rad] and the new forces, or None.
        """
        known = dict(known)
        sliding = directions.setdefault("sliding", {})
        added = []  # sliding directions lent to candidates that closed
        tried = set(known.items())
        for _ in range(3):
            result = self._known_pass(
                keys, known, jac, geometry, forces, anchors, directions, residual, factor,
                gradients,
            )  # fmt: skip
            if not isinstance(result, dict):
                break
            changes = {key: state for key, state in result.items() if (key, state) not in tried}
            if len(changes) < len(result):
                result = None  # back to a state already tried: a cycle
                break
            for key, state in changes.items():
                if state == "slide":
                    sliding[key] = sliding[self._neighbour(key, known)].copy()
                    added.append(key)
            known.update(changes)
            tried.update(changes.items())
        else:
            result = None
        if result is None or isinstance(result, dict):
            for key in added:
                sliding.pop(key, None)
            return None
        return result

    @staticmethod
    def _neighbour(key, known):  # noqa: ANN001, ANN205
        """The nearest sample (index) on the same obstacle that slides, or None."""
        slides = [k for k, state in known.items() if state == "slide" and k[1] == key[1]]
        return min(slides, key=lambda k: abs(k[0] - key[0]), default=None)

    def _known_pass(  # noqa: PLR0913
        self, keys, known, jac, geometry, forces, anchors, directions, residual, factor, gradients
    ):  # noqa: ANN001, ANN202
        """One solve of :meth:`known_set_step`: the step, a dict of state changes, or None."""
        m = len(keys)
        involved = [j for j, key in enumerate(keys) if known[key] != "off" or key in forces]
        others = [j for j in range(m) if known[keys[j]] == "off" and keys[j] not in forces]
        sub = [keys[j] for j in involved]
        frames, current, slack, lam_hat = self.local_frames(
            sub, geometry, forces, anchors, directions
        )
        sliding = directions["sliding"]
        changes = {}
        if sub:
            G = np.einsum("mrc,mck->mrk", frames, jac[involved]).reshape(3 * len(sub), -1)
            X, y = self.solves(
                sub,
                geometry,
                lam_hat,
                jac[involved],
                frames,
                factor,
                residual,
                False,
                gradients,
                current,
            )
            A = G @ X
            if _indefinite(0.5 * (A + A.T)):
                return None
            compliance, offset = self.law_terms(sub, geometry, slack, lam_hat, sliding)
            linear = slack - A @ current - G @ y
            pulling = []
            solution = self.state_solution(sub, known, A, linear, compliance, offset, pulling)
            if solution is None and not pulling:
                return None
            if solution is None:
                return {key: "off" for key in pulling}
            dq = X @ (solution - current) - y
        else:
            dq = -factor.solve(residual)
        if others:
            normals = np.array([geometry[keys[j]][2] for j in others])
            gaps = np.array([geometry[keys[j]][1] for j in others])
            closing = gaps + np.einsum("mi,mik,k->m", normals, jac[others], dq)
            for c in np.flatnonzero(closing < -1e-12 * self.catheter.length):
                key = keys[others[c]]  # it would close on its obstacle
                friction = self.environment.obstacles[key[1]].friction_coefficient
                near = self._neighbour(key, known)
                changes[key] = "slide" if friction > 0.0 and near in sliding else "stick"
            if changes:
                return changes
        states = directions["states"]
        for j in others:
            states[keys[j]] = "off"
            sliding.pop(keys[j], None)
        if not sub:
            return dq, {}
        slips = (slack + A @ (solution - current) - G @ y).reshape(len(sub), 3)
        return dq, self.classify(sub, frames, solution, slips, lam_hat, True, directions)

    def qp_step(  # noqa: PLR0913
        self, keys, jac, geometry, forces, anchors, directions, residual, factor, gradients
    ):  # noqa: ANN001, ANN202
        """The Newton step with the contact QP over every candidate, or None if it fails."""
        m = len(keys)
        frames, current, slack, lam_hat = self.local_frames(
            keys, geometry, forces, anchors, directions
        )
        sliding = directions["sliding"]
        G = np.einsum("mrc,mck->mrk", frames, jac).reshape(3 * m, -1)
        X, y = self.solves(keys, geometry, lam_hat, jac, frames, factor, residual, False, gradients)
        A = G @ X
        A_sym = 0.5 * (A + A.T)
        if _indefinite(A_sym):
            # Pressed hard by its walls, the catheter's free stiffness may be indefinite though
            # the contacts hold it: add a spring along each pushing rigid contact's normal, on
            # both sides of the linearized equilibrium (zero once those contacts stay on
            # their walls, so the converged state is unchanged), until the force-space QP is
            # convex again.
            X, y = self.solves(
                keys, geometry, lam_hat, jac, frames, factor, residual, True, gradients
            )
            A = G @ X
            A_sym = 0.5 * (A + A.T)
            if _indefinite(A_sym):
                return None
        b = slack - A @ current - G @ y + (A - A_sym) @ current
        # A proximal term eps |f - f_current|^2 / 2 keeps the QP strictly convex (candidates on
        # one rigid link make A singular, and active-set solvers turn inexact on singular
        # problems) without biasing the converged forces (f = f_current there).
        eps = _REGULARIZATION * float(np.max(np.abs(np.diag(A_sym)), initial=1e-300))
        compliance, offset = self.law_terms(keys, geometry, slack, lam_hat, sliding)
        P = A_sym + eps * np.eye(3 * m) + np.diag(compliance)
        b = b - eps * current + offset
        lower = np.full(3 * m, -np.inf)
        upper = np.full(3 * m, np.inf)
        rows, bounds = [], []
        for j, key in enumerate(keys):
            mu = self.environment.obstacles[key[1]].friction_coefficient
            lower[3 * j] = 0.0
            if mu == 0.0 or lam_hat[j] <= 0.0:
                # No friction without a normal force (Tresca bound of the last iterate).
                lower[3 * j + 1 : 3 * j + 3] = upper[3 * j + 1 : 3 * j + 3] = 0.0
                continue
            if compliance[3 * j + 2] > 0.0:
                # Sliding: friction -mu lambda s/|s| against the slip s, linearized: up to
                # mu lambda along the last direction, and across it the rotation of that
                # direction (law_terms). A polygon edge would instead let it lean sideways by
                # up to tan(pi/16).
                lower[3 * j + 1], upper[3 * j + 1] = -mu * lam_hat[j], mu * lam_hat[j]
                continue
            block = np.zeros((len(_POLYGON_ROWS), 3 * m))
            block[:, 3 * j + 1 : 3 * j + 3] = _POLYGON_ROWS
            rows.append(block)
            bounds.append(np.full(len(_POLYGON_ROWS), mu * lam_hat[j]))
        import qpsolvers

        G_qp = np.vstack(rows) if rows else None
        h_qp = np.concatenate(bounds) if rows else None
        solution = None
        for solver in dict.fromkeys([self.qp_solver, "proxqp", "osqp"]):
            if solver not in qpsolvers.available_solvers:
                continue
            try:
                solution = qpsolvers.solve_qp(P, b, G_qp, h_qp, lb=lower, ub=upper, solver=solver)
            except Exception:  # noqa: BLE001 - a backend's own error is a failed QP here
                solution = None
            if solution is not None and np.all(np.isfinite(solution)):
                break
        if solution is None or not np.all(np.isfinite(solution)):
            return None
        dq = X @ (solution - current) - y
        slips = (slack + A @ (solution - current) - G @ y).reshape(m, 3)  # w after the step
        return dq, self.classify(keys, frames, solution, slips, lam_hat, False, directions)

    def classify(self, keys, frames, solution, slips, lam_hat, exact, directions):  # noqa: ANN001, ANN202, PLR0913
        """New forces (base frame) of a step's solution, and each contact's next state.

        A friction force on the bound with a slip slides, along the slip's opposite;
        anything else sticks. The bound is the QP's (mu times the last normal force), or,
        from the state equations (``exact``), mu times the new one: a sliding contact stays
        so while its slip goes against its friction.
        """
        sliding, states = directions["sliding"], directions["states"]
        new = {}
        floor = 1e-12 * max(float(solution[0::3].max(initial=0.0)), self.force_scale)
        for j, key in enumerate(keys):
            local = solution[3 * j : 3 * j + 3]
            # A normal force at rounding level (of the QP) is no contact.
            if local[0] > floor:
                new[key] = frames[j].T @ local
            mu = self.environment.obstacles[key[1]].friction_coefficient
            slip = frames[j, 1:].T @ slips[j, 1:]
            tangential = float(np.hypot(local[1], local[2]))
            bound = mu * (local[0] if exact else lam_hat[j])
            on_bound = mu > 0 and tangential >= bound * (1 - 1e-9) and local[0] > floor
            if on_bound and _norm(slip) > 1e-12 * self.chain.catheter.length:
                sliding[key] = -slip / _norm(slip)
            else:
                sliding.pop(key, None)
            if local[0] <= floor:
                states[key] = "off"
            else:
                states[key] = "slide" if key in sliding else "stick"
        return new

    def state_solution(self, keys, states, A, linear, compliance, offset, pulling=None):  # noqa: ANN001, ANN202, PLR0913
        """Contact forces from the contact laws as equations in the given states, or None.

        Rows per contact (its frame: normal, t1, t2, t1 along a sliding friction force):
        off, f = 0; sticking, w = 0 (no gap, no slip; a tissue's law on the normal); sliding,
        w_n = 0, f_t1 = mu lambda and w_t2 + c f_t2 = 0. ``w = A f + linear`` is the
        linearized gap and slip after the step. None when the system is singular or its
        answer leaves the states; ``pulling``, a list, then collects the contacts that would
        pull (if that is all that fails, they are all there).
        """
        m = len(keys)
        E = np.zeros((3 * m, 3 * m))
        h = np.zeros(3 * m)
        for j, key in enumerate(keys):
            r = slice(3 * j, 3 * j + 3)
            state = states[key]
            mu = self.environment.obstacles[key[1]].friction_coefficient
            if state == "off":
                E[r, r] = np.eye(3)
                continue
            E[3 * j] = A[3 * j]
            E[3 * j, 3 * j] += compliance[3 * j]
            h[3 * j] = -linear[3 * j] - offset[3 * j]
            if mu == 0.0:
                E[3 * j + 1, 3 * j + 1] = E[3 * j + 2, 3 * j + 2] = 1.0
            elif state == "stick":
                E[3 * j + 1 : 3 * j + 3] = A[3 * j + 1 : 3 * j + 3]
                h[3 * j + 1 : 3 * j + 3] = -linear[3 * j + 1 : 3 * j + 3]
            else:
                E[3 * j + 1, 3 * j + 1], E[3 * j + 1, 3 * j] = 1.0, -mu
                E[3 * j + 2] = A[3 * j + 2]
                E[3 * j + 2, 3 * j + 2] += compliance[3 * j + 2]
                h[3 * j + 2] = -linear[3 * j + 2]
        try:
            # np.linalg.cond(E) > 1e12 without its generic-norm overhead: the same SVD ratio.
            values = np.linalg.svd(E, compute_uv=False)
            largest, smallest = float(values[0]), float(values[-1])
            if smallest == 0.0 or largest / smallest > 1e12:
                return None
            f = np.linalg.solve(E, h)
        except np.linalg.LinAlgError:
            return None
        w = A @ f + linear
        scale = max(float(np.abs(f[0::3]).max(initial=0.0)), self.force_scale)
        for j, key in enumerate(keys):
            mu = self.environment.obstacles[key[1]].friction_coefficient
            normal, t1, t2 = f[3 * j : 3 * j + 3]
            if states[key] == "off":
                if w[3 * j] < -1e-12 * self.catheter.length:
                    return None  # it would close on the wall
                continue
            if normal < -1e-12 * scale:
                if pulling is None:
                    return None
                pulling.append(key)  # it would pull
                continue
            if states[key] == "stick" and math.hypot(t1, t2) > mu * normal:
                return None  # it would leave the cone
            if states[key] == "slide" and w[3 * j + 1] > 1e-12 * self.catheter.length:
                return None  # it would slip along its friction, not against it
        return None if pulling else f

    def unstable(  # noqa: PLR0913
        self, configuration, evaluation, keys, geometry, forces, setup, newton=None, gradients=None
    ) -> str:  # noqa: ANN001
        """Why a converged state is not a stable equilibrium, or "" if it is.

        See :func:`models.contact_stability.instability`.
        """
        return instability(
            self, configuration, evaluation, keys, geometry, forces, setup, newton, gradients
        )

    def solves(  # noqa: PLR0913
        self,
        keys,
        geometry,
        lam_hat,
        jac,
        frames,
        factor,
        residual,
        augment=False,
        gradients=None,
        current=None,
    ):  # noqa: ANN001, ANN202, FBT002
        r""":math:`H_c^{-1} G^T` and :math:`H_c^{-1} r` with the contacts' curvature stiffness.

        A normal force :math:`\lambda n(x)` turns with the obstacle's normal as its point
        moves: :math:`H_c = H - J^T M J`, :math:`M = \mathrm{diag}(\lambda_c\,
        \partial n / \partial x)`, whose inverse follows from :math:`H`'s factorization by the
        push-through identity :math:`H_c^{-1} = H^{-1} + H^{-1} J^T (I - M S)^{-1} M J H^{-1}`,
        :math:`S = J H^{-1} J^T` (small: three rows per contact). Without it, Newton diverges
        when the catheter presses on a curved wall harder than its own lateral stiffness (the
        tip pushed into a vessel's bend).
        """
        m = len(keys)
        J = jac.reshape(3 * m, -1)
        right = residual
        # The friction forces of the iterate in the base frame (``current``: local components),
        # for the exact state equations; the QP keeps the symmetric normal part only.
        tangential = None
        if current is not None:
            local = current.reshape(m, 3)
            tangential = np.einsum("mi,mik->mk", local[:, 1:], frames[:, 1:])
        M = self.curvature_stiffness(keys, geometry, lam_hat, gradients, tangential)
        if augment:
            # H + rho N^T N on the pushing rigid contacts; the right side gains rho N^T g.
            M = np.zeros((3 * m, 3 * m)) if M is None else M
            rho = 1e3 * self.force_scale / self.catheter.length  # [N/m]
            spring = np.zeros(3 * m)
            for j, key in enumerate(keys):
                if lam_hat[j] > 0.0 and self.environment.obstacles[key[1]].tissue is None:
                    normal = geometry[key][2]
                    M[3 * j : 3 * j + 3, 3 * j : 3 * j + 3] -= rho * np.outer(normal, normal)
                    spring[3 * j : 3 * j + 3] = rho * geometry[key][1] * normal
            right = residual + J.T @ spring
        solved = factor.solve(np.column_stack([J.T, right]))  # one solve for both
        XJ, y = solved[:, :-1], solved[:, -1]
        if M is not None:
            S = J @ XJ
            W = np.linalg.solve(np.eye(3 * m) - M @ S, np.eye(3 * m))  # (I - M S)^{-1}
            y = y + XJ @ (W @ (M @ (J @ y)))
            XJ = XJ @ W
        # Times the block-diagonal transpose of the contact frames: X = XJ F^T.
        X = np.einsum("nmk,mik->nmi", XJ.reshape(-1, m, 3), frames).reshape(-1, 3 * m)
        return X, y

    def curvature_stiffness(self, keys, geometry, lam_hat, gradients=None, tangential=None):  # noqa: ANN001, ANN202, PLR0913
        r"""Block-diagonal stiffness of the contact forces turning with the normals, or None.

        :math:`\lambda\, \partial n / \partial x` (symmetrized) of each pushing contact, by
        central differences. With ``tangential`` (m, 3) [N], the friction forces, whose
        tangent plane turns with the normal too (:math:`dt = -(t \cdot dn)\, n`), add
        :math:`-n f_t^T \partial n / \partial x` (unsymmetric: for the Newton step, not the
        stability test). ``gradients``: the call's
        :class:`models.normal_gradients.NormalGradients` (points already probed are not
        probed again); a fresh one if None.
        """
        m = len(keys)
        pushing = [j for j in range(m) if lam_hat[j] > 0.0]
        if not pushing:
            return None
        if gradients is None:
            gradients = self.normal_gradients()
        M = np.zeros((3 * m, 3 * m))
        blocks = gradients.at([keys[j] for j in pushing], [geometry[keys[j]][0] for j in pushing])
        if all(D is None for D in blocks):
            return None  # planes only: no normal turns
        for j, D in zip(pushing, blocks):
            if D is None:
                continue
            block = lam_hat[j] * 0.5 * (D + D.T)
            if tangential is not None:
                block = block - np.outer(geometry[keys[j]][2], tangential[j] @ D)
            M[3 * j : 3 * j + 3, 3 * j : 3 * j + 3] = block
        return M

    def normal_gradients(self) -> NormalGradients:
        """A store of normal derivatives for one call (step 1e-6 of the length)."""
        # [m]: dn/dx to ~1e-6 relative on walls smooth on the scale of millimetres.
        return NormalGradients(self.environment, 1e-6 * self.chain.catheter.length)
