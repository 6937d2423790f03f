r"""The contact laws of one Newton step of the contact simulation.

:class:`ContactStep` holds what the step needs of the simulator's set-up (environment, chain,
sample points, scales) and turns the linearized statics of an iterate into the next contact
forces and joint step (:meth:`ContactStep.contact_step`): first with the known contact states
as equations on the candidates they involve (:meth:`ContactStep.known_set_step`, a condensed
system of three rows per contact), else with the QP over every candidate
(:func:`models.contact_qp.qp_step`). It measures how well the contact laws hold
(:meth:`ContactStep.metrics`) and tests a converged state's stability
(:meth:`ContactStep.unstable`). The parts: the contact frames and the laws' own terms
(:mod:`models.contact_frames`), the condensed solves with the curvature of the obstacles
(:mod:`models.contact_solves`), the laws as equations in known states and the states an
answer implies (:mod:`models.contact_laws`), the QP (:mod:`models.contact_qp`) and the
stability test (:mod:`models.contact_stability`). The formulation is in
:mod:`models.simulator`.
"""

from __future__ import annotations

import numpy as np

from ._vectors import norm3 as _norm
from .chain import PRBChain
from .contact_frames import law_terms, local_frames
from .contact_laws import classify, state_solution
from .contact_qp import qp_step
from .contact_solves import indefinite, solves
from .contact_stability import instability
from .environment import Environment
from .kinematics import hat
from .normal_gradients import NormalGradients

__all__ = ["ContactStep"]

#: Tangential compliance of sticking contacts relative to the catheter's L^3 / EI [-].
_STICK_COMPLIANCE = 1e-7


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
        # [m/N]: tangential compliance of a sticking contact, 1e-7 of the free catheter's tip
        # compliance L^3 / EI (a 1 N friction force slips a fraction of a micrometre on
        # Back's catheter): it decides how two sticking contacts share an axial load.
        stiffness = min(s.bending_stiffness for s in self.catheter.sections)
        self.stick_compliance = _STICK_COMPLIANCE * self.catheter.length**3 / stiffness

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
        (:meth:`refined_step`). With ``directions["qp_only"]`` set (the simulator's answer to
        a stalled call) the QP's step is taken as it is, without the equations.
        """
        free = setup.first_coordinate
        m = len(keys)
        if m == 0:
            return -factor.solve(residual), {}
        jac = self.free_jacobians(configuration, keys, free)  # chain frame
        if setup.roll != 0.0:  # without roll the chain frame is the world's (R = I exactly)
            jac = setup.rotation @ jac  # world
        states = directions.setdefault("states", {})
        # A candidate without a state yet (new near an obstacle) is tried as off: the answer
        # is checked against closing on the obstacle like any other off contact.
        known = {key: states.get(key, "off") for key in keys}
        if gradients is None:
            gradients = self.normal_gradients()
        qp_only = directions.get("qp_only", False)
        step = (
            None
            if qp_only
            else self.known_set_step(
                keys, known, jac, geometry, forces, anchors, directions, residual, factor, gradients
            )
        )
        if step is not None:
            return step
        step = qp_step(
            self, keys, jac, geometry, forces, anchors, directions, residual, factor, gradients
        )
        if step is None:
            return None
        if qp_only:
            return step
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
        frames, current, slack, lam_hat = local_frames(sub, geometry, forces, anchors, directions)
        sliding = directions["sliding"]
        changes = {}
        if sub:
            G = np.einsum("mrc,mck->mrk", frames, jac[involved]).reshape(3 * len(sub), -1)
            X, y = solves(
                self,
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
            if indefinite(0.5 * (A + A.T)):
                return None
            compliance, offset = law_terms(self, sub, geometry, slack, lam_hat, sliding)
            linear = slack - A @ current - G @ y
            pulling = []
            solution = state_solution(self, sub, known, A, linear, compliance, offset, pulling)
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
        return dq, classify(self, sub, frames, solution, slips, lam_hat, True, directions)

    def unstable(  # noqa: PLR0913
        self, configuration, evaluation, keys, geometry, forces, setup, newton=None, gradients=None
    ) -> str:  # noqa: ANN001
        """Why a converged state is not a stable equilibrium, or "" if it is.

        See :func:`models.contact_stability.instability`.
        """
        return instability(
            self, configuration, evaluation, keys, geometry, forces, setup, newton, gradients
        )

    def normal_gradients(self) -> NormalGradients:
        """A store of normal derivatives for one call (step 1e-6 of the length)."""
        # [m]: dn/dx to ~1e-6 relative on walls smooth on the scale of millimetres.
        return NormalGradients(self.environment, 1e-6 * self.chain.catheter.length)
