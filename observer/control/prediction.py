r"""The controller's plant model: the PRB statics linearized at the current inputs.

The catheter is quasi-static, so its "state" is the inputs :math:`u` (tensions, insertion,
roll; :class:`ActuatorLayout`) and its output the tip position :math:`y(u)` and, with a
contact, the contact force. Each control step takes one Newton step of the equilibrium
:math:`r(q; T, f_c) = 0` from the previous step's joint angles at the new inputs (a real-time
iteration; a full warm-started solve when the step is large), and the implicit function
theorem gives the sensitivities from one factorization of the tangent :math:`H`
(:mod:`models.statics`):

.. math::

    \frac{\partial q}{\partial T} = -H^{-1}\frac{\partial r}{\partial T}, \qquad
    \frac{\partial q}{\partial f_c} = H^{-1} J_c^T, \qquad
    C_{ab} = J_a H^{-1} J_b^T .

Insertion :math:`d` adds material at the introducer's exit: with the loads held, the part
already out moves rigidly, translated along the base axis and turned by the base curvature
:math:`\omega_0` over the new length, :math:`\partial p / \partial d = e_z + \omega_0 \times p`
(exact for a uniform section with tip-anchored tendons). The controller keeps one chain per
free length on a grid (:class:`PRBPrediction`) and extrapolates to first order between.
Roll turns the whole shape about the base axis, :math:`\partial p / \partial \phi = e_z
\times p`.

With a contact of unit direction :math:`e` (from the wall toward the catheter) and wall
compliance :math:`1/k` (0 for a rigid wall), the normal force responds to the inputs and to
the wall's motion :math:`w` along :math:`e` as

.. math::

    \delta\lambda = \frac{\delta w - g^T \delta u}{c}, \qquad g = J_u^T e, \qquad
    c = e^T C_{cc} e + 1/k,

where :math:`J_u` is the free response of the contact point to the inputs (loads held), and
the tip then moves by :math:`J_u^{tip} \delta u + C_{tc} e\, \delta\lambda`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from models import Catheter, PointLoad, PRBChain, StaticsSolver, joint_strain, tension_jacobian
from models.kinematics import LinkFrames, chain_kinematics, point_jacobians
from models.residual import Problem

from .actuators import ActuatorLayout

__all__ = [
    "BodyConstraint",
    "ContactLinearization",
    "Linearization",
    "PRBPrediction",
    "ShapeSamples",
    "ShapeSampling",
    "free_length_catheter",
]

#: A Newton step moving a joint by more than this is followed by a full solve [rad]: the
#: real-time iteration is only trusted close to the equilibrium.
_RTI_STEP = 2e-3


_E_Z = np.array([0.0, 0.0, 1.0])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` for (3,) vectors or rows of (k, 3) arrays (``np.cross`` costs ~20 us a call)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def point_force_problem(
    chain: PRBChain, tensions: np.ndarray, arc_lengths: np.ndarray, forces: np.ndarray
) -> Problem:
    """:meth:`models.StaticsSolver.point_force_problem` without its validation, field by field.

    The controller's loads are its own (clipped into the chain, finite): the statics'
    per-call checks are a fifth of a real-time iteration's cost when its caches are cold.

    Args:
        chain: The chain.
        tensions: Proximal tensions [N], (n_tendons,).
        arc_lengths: Where the dead point forces act [m], (k,), in [0, L].
        forces: The forces, model frame [N], (k, 3).
    """
    link = chain.link_index(arc_lengths)
    along = arc_lengths - np.where(link >= 0, chain.joint_arc_lengths[np.maximum(link, 0)], 0.0)
    return Problem(
        tensions,
        (),
        arc_lengths,
        None,
        forces,
        np.zeros_like(forces),
        np.zeros(len(arc_lengths), dtype=bool),
        link,
        along,
        chain.n_links,
    )


def rotation_z(angle: float) -> np.ndarray:
    """Rotation about the base axis by ``angle`` [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class ContactLinearization:
    """The contact in the linearization.

    Attributes:
        position: Contact point in the base frame [m], (3,).
        direction: Unit direction :math:`e` the force is regulated along, (3,).
        force_jacobian: Contact force on the catheter per input, (3, n_u) [N/N, N/m, N/rad].
        force_per_wall: Contact force per metre of the wall's motion along ``e``, (3,) [N/m].
        tip_coupling: Tip motion per contact force, :math:`C_{tc}`, (3, 3) [m/N].
    """

    position: np.ndarray
    direction: np.ndarray
    force_jacobian: np.ndarray
    force_per_wall: np.ndarray
    tip_coupling: np.ndarray

    @property
    def normal_gradient(self) -> np.ndarray:
        r"""Normal force :math:`e \cdot f` per input, (n_u,)."""
        return self.direction @ self.force_jacobian

    @property
    def normal_per_wall(self) -> float:
        """Normal force per metre of the wall's motion [N/m]."""
        return float(self.direction @ self.force_per_wall)


@dataclass
class BodyConstraint:
    r"""The body contacts of the linearization: loads that hold their walls, sliding.

    Each contact :math:`i` keeps its point on its wall along its force's direction
    :math:`e_i` (the wall's normal; sliding freely along it), so its normal force responds
    to the inputs as :math:`\delta\lambda = -M^{-1} G\, \delta u` with :math:`M = E H^{-1}
    E^T`, :math:`E` the rows :math:`e_i^T J_i` and :math:`G` the rows :math:`e_i^T` times
    the free response of the point; every point then moves by its free response plus
    :math:`J_p H^{-1} E^T \delta\lambda`.

    Attributes:
        normals: Unit directions of the contact forces, base frame, (m, 3).
        forces: The estimated forces (the loads), base frame [N], (m, 3).
        joint_response: :math:`H^{-1} E^T`, joint motion per newton of each normal force, (nv, m).
        gradient: :math:`d\lambda / du`, (m, n_u) [N per input unit].
    """

    normals: np.ndarray
    forces: np.ndarray
    joint_response: np.ndarray
    gradient: np.ndarray

    def force_jacobians(self) -> np.ndarray:
        """Each contact force per input, (m, 3, n_u)."""
        return self.normals[:, :, None] * self.gradient[:, None, :]

    def held(self, jacobians: np.ndarray, responses: np.ndarray):  # noqa: ANN201
        """Point ``i``'s response with the contacts held, (3, n_u), as a function of ``i``.

        Args:
            jacobians: The points' Jacobians in the base frame, (k, 3, nv).
            responses: Their free responses to the inputs, (k, 3, n_u).
        """
        return lambda i: responses[i] + jacobians[i] @ self.joint_response @ self.gradient


@dataclass(frozen=True)
class ShapeSampling:
    """Where to sample the model's shape: the points of a shape measurement.

    Attributes:
        arc_lengths: Arc lengths of the points from the introducer's exit [m], (k,).
        insertion: Insertion at which they were measured [m].
        roll: Roll at which they were measured [rad].
    """

    arc_lengths: np.ndarray
    insertion: float = 0.0
    roll: float = 0.0


@dataclass
class ShapeSamples:
    r"""The model's shape at the sampled points (:class:`ShapeSampling`), loads held.

    Attributes:
        positions: The points in the base frame at the linearization's tensions and the
            sampling's insertion and roll [m], (k, 3).
        tension_response: :math:`\partial p / \partial T` of each point, (k, 3, n_t) [m/N].
    """

    positions: np.ndarray
    tension_response: np.ndarray


@dataclass
class Linearization:
    r"""The model at the linearization inputs.

    Attributes:
        inputs: The inputs :math:`\bar u` it was taken at, (n_u,).
        tip: Model tip position at :math:`\bar u`, base frame [m], (3,).
        tip_jacobian: Tip response :math:`\partial y / \partial u` (loads held; the body
            contacts holding their walls), (3, n_u).
        contact: The contact, or ``None``.
        body: The body contacts held (:class:`BodyConstraint`), or ``None``.
        samples: The shape at the points asked for (:class:`ShapeSamples`), or ``None``.
    """

    inputs: np.ndarray
    tip: np.ndarray
    tip_jacobian: np.ndarray
    contact: ContactLinearization | None
    body: BodyConstraint | None = None
    samples: ShapeSamples | None = None

    def contact_tip_jacobian(self) -> np.ndarray:
        """Tip response to the inputs with the contact holding its wall, (3, n_u)."""
        if self.contact is None:
            return self.tip_jacobian
        c = self.contact
        return self.tip_jacobian + c.tip_coupling @ c.force_jacobian


def free_length_catheter(catheter: Catheter, insertion: float) -> Catheter:
    """The catheter out of the introducer at ``insertion`` [m]: its proximal section longer.

    Tendon anchors and helix starts move distally with the material (as in
    :class:`models.ContactSimulator`).
    """
    if insertion == 0.0:
        return catheter
    sections = list(catheter.sections)
    sections[0] = replace(sections[0], length=sections[0].length + insertion)
    tendons = tuple(
        replace(
            t,
            anchor=None if t.anchor is None else t.anchor + insertion,
            helix_start=t.helix_start + insertion if t.helix_pitch else t.helix_start,
        )
        for t in catheter.tendons
    )
    return replace(
        catheter, length=catheter.length + insertion, sections=tuple(sections), tendons=tendons
    )


@dataclass
class _FreeLengthModel:
    """The chain of one free length, its solver and its warm start.

    ``kinematics`` holds the joint axes and link frames at ``q`` (what
    :meth:`models.StaticsSolver.evaluate` takes), from the linearization that left ``q``: the
    next step's tangent is evaluated at that ``q`` without a second forward-kinematics pass.
    """

    chain: PRBChain
    solver: StaticsSolver
    q: np.ndarray | None = None
    kinematics: tuple[np.ndarray, LinkFrames] | None = None


class PRBPrediction:
    """The PRB chains of the controller and their real-time linearization.

    The chain of the free length nearest to the insertion on a grid of ``resolution`` is
    used (built on first use, links in proportion to its length, kept with its warm start);
    the rest of the insertion is the first-order extrapolation of the module docstring.

    Args:
        catheter: The catheter as the controller knows it (its nominal length: zero insertion).
        n_links: Links of the controller's chain at the nominal length.
        layout: The inputs (:class:`ActuatorLayout`).
        resolution: Grid of the free lengths that get their own chain [m], > 0.
    """

    def __init__(
        self, catheter: Catheter, n_links: int, layout: ActuatorLayout, resolution: float = 1e-3
    ) -> None:
        self.catheter = catheter
        self.n_links = n_links
        self.layout = layout
        self.resolution = resolution
        self._models: dict[int, _FreeLengthModel] = {}
        self.chain = self._model(0).chain

    def reset(self) -> None:
        """Forget the previous shapes (the next call solves from straight)."""
        for model in self._models.values():
            model.q = None
            model.kinematics = None
            model.solver.reset()

    def _model(self, key: int) -> _FreeLengthModel:
        model = self._models.get(key)
        if model is None:
            catheter = free_length_catheter(self.catheter, key * self.resolution)
            links = max(2, round(self.n_links * catheter.length / self.catheter.length))
            chain = catheter.discretize(links)
            model = self._models[key] = _FreeLengthModel(chain, StaticsSolver(chain))
        return model

    def linearize(
        self,
        inputs: np.ndarray,
        contact_arc_length: float | None = None,
        contact_force: np.ndarray | None = None,
        direction: np.ndarray | None = None,
        wall_compliance: float = 0.0,
        stick: bool = True,
        body_arc_lengths: np.ndarray | None = None,
        body_forces: np.ndarray | None = None,
        sampling: ShapeSampling | None = None,
    ) -> Linearization:
        r"""Linearize at ``inputs`` (with the estimated contact force as a load, if any).

        Args:
            inputs: The inputs :math:`\bar u` (:class:`ActuatorLayout` order).
            contact_arc_length: Where the contact acts, from the introducer's exit [m].
            contact_force: The estimated contact force on the catheter, base frame [N], (3,).
            direction: Unit direction the force is regulated along, base frame, (3,).
            wall_compliance: :math:`1/k` of the wall [m/N], >= 0.
            stick: The contact sticks (the point held in all directions, the stiffer and
                safer prediction); ``False``: it slides freely along the wall.
            body_arc_lengths: Where the other contacts (on the body) act, from the exit [m],
                (m,); they are loads at their estimated forces and hold their walls, sliding
                (:meth:`_body_constraint`).
            body_forces: Their estimated forces on the catheter, base frame [N], (m, 3).
            sampling: Points at which to sample the shape as well (:class:`ShapeSampling`:
                a shape measurement's points at its insertion and roll), or ``None``.

        Raises:
            models.ConvergenceError: If the statics do not converge at these inputs.
            models.ParameterError: If the insertion leaves no catheter out of the introducer.
        """
        layout = self.layout
        tensions, insertion, roll = layout.split(inputs, 0.0, 0.0)
        key = round(insertion / self.resolution) if layout.use_insertion else 0
        model = self._model(key)
        chain = model.chain
        rest = insertion - key * self.resolution  # extrapolated to first order
        # No roll: the base frame is the model's (the identity's products skipped, exact).
        rotation = rotation_z(roll) if roll else None
        length = chain.catheter.length
        # The loads, the distal contact first: arc lengths in the model [m], model-frame [N].
        arcs, forces = [], []
        distal = contact_arc_length is not None and contact_force is not None
        if distal:
            arcs.append(contact_arc_length)
            forces.append(contact_force)
        n_body = 0 if body_arc_lengths is None else len(body_arc_lengths)
        if n_body:
            assert body_forces is not None  # with the arc lengths
            if len(body_forces) != n_body:
                raise ValueError("body_arc_lengths and body_forces differ in length")
            arcs.extend(body_arc_lengths)  # type: ignore[arg-type]  # not None with n_body
            forces.extend(body_forces)
        s_loads = np.minimum(np.maximum(np.array(arcs, dtype=float) - rest, 0.0), length)
        f_loads = np.array(forces, dtype=float).reshape(-1, 3)
        if rotation is not None:
            f_loads = f_loads @ rotation  # rows: rotation.T @ f
        q, solve, dq_dt = self._equilibrium(model, tensions, s_loads, f_loads)
        # One kinematics pass serves the points, their Jacobians and the base's turn.
        joint_jacobian, frames = chain_kinematics(chain, q)
        # The axes are the Jacobian's lower rows (copied to the layout chain_frames makes).
        axes = np.ascontiguousarray(joint_jacobian[3:].T).reshape(chain.n_links, -1, 3)
        model.kinematics = (axes, frames)
        points, link = frames.points(chain, np.concatenate([[length], s_loads]))  # model frame
        jacobians = point_jacobians(chain, joint_jacobian, points, link)  # (k, 3, nv)
        omega = self._base_turn(chain, q, frames)
        responses, moved = self._responses(points, jacobians, dq_dt, rest, omega)
        if rotation is not None:
            jacobians = rotation @ jacobians
            responses = rotation @ responses
            moved = moved @ rotation.T
        if layout.use_roll:
            responses[:, :, layout.roll] = _cross(_E_Z, moved)
        tip = moved[0]
        body = None
        if n_body:
            assert body_forces is not None  # with the arc lengths
            first = 1 + int(distal)  # index of the first body point
            body, solve = self._body_constraint(
                np.asarray(body_forces, dtype=float),
                jacobians[first : first + n_body],
                responses[first : first + n_body],
                solve,
            )
        # Each point's response with the body contacts holding their walls.
        held = (lambda i: responses[i]) if body is None else body.held(jacobians, responses)
        tip_jacobian = held(0)
        contact = None
        if distal:
            assert contact_force is not None  # distal
            e = np.asarray(direction if direction is not None else contact_force, dtype=float)
            e = e / np.sqrt(e @ e)
            contact = self._contact(e, jacobians, solve, held(1), moved[1], wall_compliance, stick)
        samples = None
        if sampling is not None:
            rest_sampled = (
                sampling.insertion - key * self.resolution if layout.use_insertion else 0.0
            )
            samples = self._samples(
                chain, joint_jacobian, frames, sampling, rest_sampled, omega, dq_dt
            )
        return Linearization(
            np.array(inputs, dtype=float), tip, tip_jacobian, contact, body, samples
        )

    def _base_turn(self, chain, q, frames):  # noqa: ANN001, ANN202
        """The rigid turn of the shape per metre inserted [rad/m], (3,); zeros without insertion.

        The base curvature in the base frame (the first joint's strain over its segment).
        """
        if not self.layout.use_insertion:
            return np.zeros(3)
        strain = joint_strain(q[: chain.dof_per_joint].reshape(1, -1), order=0)[0][0]
        return frames.rotations[0] @ (strain / chain.segment_lengths[0])

    def _responses(self, points, jacobians, dq_dt, rest, omega):  # noqa: ANN001, ANN202
        """Every point's free response to the inputs, (k, 3, n_u), and its extrapolated place.

        Model frame (the roll's column is the caller's); ``rest``: the insertion beyond the
        chain's free length [m]; ``omega``: the base's turn per metre inserted
        (:meth:`_base_turn`).
        """
        layout = self.layout
        responses = np.empty((len(points), 3, layout.size))
        responses[:, :, layout.tensions] = jacobians @ dq_dt
        if not layout.use_insertion:
            return responses, points
        rate = _E_Z + _cross(omega, points)  # (k, 3): each point per metre inserted
        responses[:, :, layout.insertion] = rate
        return responses, points + rest * rate

    @staticmethod
    def _samples(chain, joint_jacobian, frames, sampling, rest, omega, dq_dt):  # noqa: ANN001, ANN205, PLR0913
        r"""The chain's points at the sampled arc lengths, first order in the insertion's rest.

        A point moves with the coordinates proximal to it, :math:`\dot p = \sum_{j < n_p}
        (m_j - p \times a_j)\, \dot q_j` (``joint_jacobian``'s rows: moments, axes), so its
        tension response is a prefix sum over the coordinates: O(nv) for all the points.
        """
        length = chain.catheter.length
        s = np.clip(np.asarray(sampling.arc_lengths, dtype=float) - rest, 0.0, length)
        points, link = frames.points(chain, s)
        moved = points + rest * (np.array([0.0, 0.0, 1.0]) + _cross(omega, points))
        # Prefix sums of (m_j, a_j) dq_j/dT over the coordinates, (nv + 1, 6, n_t).
        weighted = joint_jacobian.T[:, :, None] * dq_dt[:, None, :]
        prefix = np.concatenate([np.zeros((1, *weighted.shape[1:])), np.cumsum(weighted, 0)])
        moving = prefix[(np.asarray(link) + 1) * chain.dof_per_joint]  # (k, 6, n_t)
        moment, axis = moving[:, :3], moving[:, 3:]
        response = moment - _cross(points[:, None, :], axis.transpose(0, 2, 1)).transpose(0, 2, 1)
        rotation = rotation_z(sampling.roll)
        return ShapeSamples(positions=moved @ rotation.T, tension_response=rotation @ response)

    @staticmethod
    def _body_constraint(forces, point_jacobians, responses, solve):  # noqa: ANN001, ANN205
        """The body contacts as sliding constraints, and the tangent solve that holds them."""
        norms = np.sqrt(np.add.reduce(forces * forces, axis=1, keepdims=True))
        normals = forces / np.maximum(norms, 1e-12)
        E = np.array([e @ J for e, J in zip(normals, point_jacobians, strict=True)])  # (m, nv)
        X = solve(E.T)  # (nv, m)
        M = E @ X
        M = M + 1e-9 * np.trace(M) / len(M) * np.eye(len(M))  # two contacts nearly one
        g = np.array([e @ R for e, R in zip(normals, responses, strict=True)])  # (m, n_u)
        gradient = -np.linalg.solve(M, g)

        def held_solve(rhs: np.ndarray) -> np.ndarray:
            Y = solve(rhs)
            return Y - X @ np.linalg.solve(M, E @ Y)

        constraint = BodyConstraint(normals, forces, X, gradient)
        return constraint, held_solve

    @staticmethod
    def _contact(e, jacobians, solve, free, position, wall_compliance, stick):  # noqa: ANN001, ANN205, PLR0913
        """The contact's force response (:class:`ContactLinearization`); base frame."""
        J_c = jacobians[1]  # (3, nv)
        J_t = jacobians[0]
        X = solve(J_c.T)  # dq/df, (nv, 3)
        C_cc, C_tc = J_c @ X, J_t @ X
        ee = e[:, None] * e  # e e^T
        C = C_cc + wall_compliance * ee
        if stick:
            K = np.linalg.inv(C)  # the contact point held: f = K (e dw - J_u du)
        else:
            K = ee / max(float(e @ C @ e), 1e-12)  # along e only
        return ContactLinearization(
            position=position,
            direction=e,
            force_jacobian=-K @ free,
            force_per_wall=K @ e,
            tip_coupling=C_tc,
        )

    def _equilibrium(
        self, model: _FreeLengthModel, tensions: np.ndarray, s_loads: np.ndarray, forces
    ) -> tuple[np.ndarray, Callable[[np.ndarray], np.ndarray], np.ndarray]:  # noqa: ANN001
        """Joint angles at the inputs, a solve with the tangent there, and :math:`dq/dT`.

        Real-time iteration: one Newton step from the previous angles, the tangent's
        factorization serving the step and the sensitivities; a full warm-started solve when
        the step is too large to trust. The loads: dead point forces at ``s_loads`` [m],
        ``forces`` (k, 3) [N] in the model frame.
        """
        solver, chain = model.solver, model.chain
        if model.q is not None:
            problem = point_force_problem(chain, tensions, s_loads, forces)
            evaluation = solver.evaluate(
                model.q, problem, True, model.kinematics, tension_jacobian=True
            )
            assert evaluation.tangent is not None and evaluation.tension_jacobian is not None
            factor = evaluation.tangent.factor()
            rhs = np.empty((chain.nv, 1 + evaluation.tension_jacobian.shape[1]))
            rhs[:, 0], rhs[:, 1:] = evaluation.residual, evaluation.tension_jacobian
            solved = factor.solve(rhs)
            step = -solved[:, 0]
            if float(np.max(np.abs(step))) <= _RTI_STEP:
                model.q, model.kinematics = model.q + step, None
                return model.q, factor.solve, -solved[:, 1:]
        loads = [PointLoad(float(s), force=f) for s, f in zip(s_loads, forces, strict=True)]
        equilibrium = solver.solve(tensions, loads, q0=model.q)
        model.q, model.kinematics = np.array(equilibrium.q), None
        dq_dt = -equilibrium.solve_tangent(tension_jacobian(chain, model.q))
        return model.q, equilibrium.solve_tangent, dq_dt
