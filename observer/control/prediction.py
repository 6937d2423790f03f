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
(exact for a uniform section with tip-anchored tendons; the model's chain keeps its nominal
length, so larger insertions are a first-order extrapolation that the feedback corrects).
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
from dataclasses import dataclass

import numpy as np

from models import Catheter, Configuration, PointLoad, StaticsSolver, tension_jacobian

from .actuators import ActuatorLayout

__all__ = ["ContactLinearization", "Linearization", "PRBPrediction"]

#: A Newton step moving a joint by more than this is followed by a full solve [rad]: the
#: real-time iteration is only trusted close to the equilibrium.
_RTI_STEP = 2e-3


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
        gradient: :math:`g`: the contact point's free motion along ``e`` per input, (n_u,)
            [m/N, m/m, m/rad].
        compliance: :math:`c = e^T C_{cc} e + 1/k` [m/N], > 0.
        tip_coupling: Tip motion per newton of normal force, :math:`C_{tc} e` [m/N], (3,).
    """

    position: np.ndarray
    direction: np.ndarray
    gradient: np.ndarray
    compliance: float
    tip_coupling: np.ndarray


@dataclass
class Linearization:
    r"""The model at the linearization inputs.

    Attributes:
        inputs: The inputs :math:`\bar u` it was taken at, (n_u,).
        tip: Model tip position at :math:`\bar u`, base frame [m], (3,).
        tip_jacobian: Free tip response :math:`\partial y / \partial u` (loads held), (3, n_u).
        contact: The contact, or ``None``.
    """

    inputs: np.ndarray
    tip: np.ndarray
    tip_jacobian: np.ndarray
    contact: ContactLinearization | None

    def contact_tip_jacobian(self) -> np.ndarray:
        """Tip response to the inputs with the contact holding its wall, (3, n_u)."""
        if self.contact is None:
            return self.tip_jacobian
        c = self.contact
        return self.tip_jacobian - np.outer(c.tip_coupling, c.gradient) / c.compliance


class PRBPrediction:
    """The PRB chain of the controller and its real-time linearization.

    Args:
        catheter: The catheter as the controller knows it (its nominal length: zero insertion).
        n_links: Links of the controller's chain.
        layout: The inputs (:class:`ActuatorLayout`).
    """

    def __init__(self, catheter: Catheter, n_links: int, layout: ActuatorLayout) -> None:
        self.catheter = catheter
        self.chain = catheter.discretize(n_links)
        self.layout = layout
        self._solver = StaticsSolver(self.chain)
        self._q: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous shape (the next call solves from straight)."""
        self._q = None
        self._solver.reset()

    def linearize(
        self,
        inputs: np.ndarray,
        contact_arc_length: float | None = None,
        contact_force: np.ndarray | None = None,
        direction: np.ndarray | None = None,
        wall_compliance: float = 0.0,
    ) -> Linearization:
        r"""Linearize at ``inputs`` (with the estimated contact force as a load, if any).

        Args:
            inputs: The inputs :math:`\bar u` (:class:`ActuatorLayout` order).
            contact_arc_length: Where the contact acts, from the introducer's exit [m].
            contact_force: The estimated contact force on the catheter, base frame [N], (3,).
            direction: Unit direction the force is regulated along, base frame, (3,).
            wall_compliance: :math:`1/k` of the wall [m/N], >= 0.

        Raises:
            models.ConvergenceError: If the statics do not converge at these inputs.
        """
        layout, chain = self.layout, self.chain
        tensions, insertion, roll = layout.split(inputs, 0.0, 0.0)
        rotation = rotation_z(roll)
        length = self.catheter.length
        loads = []
        if contact_arc_length is not None and contact_force is not None:
            s = float(np.clip(contact_arc_length - insertion, 0.0, length))
            loads.append(PointLoad(s, force=rotation.T @ contact_force))
        q, solve = self._equilibrium(tensions, loads)
        configuration = Configuration(chain, q)
        s_points = [length] if not loads else [length, loads[0].arc_length]
        points = configuration.positions(s_points)  # model frame
        jacobians = configuration.position_jacobians(s_points)  # (k, 3, nv)
        dq_dt = -solve(tension_jacobian(chain, q))  # (nv, n_t)
        # Base curvature in the base frame: the rigid turn of the shape per metre inserted.
        omega = configuration.rotations([0.0])[0] @ configuration.curvatures([0.0])[0]
        e_z = np.array([0.0, 0.0, 1.0])

        def response(index: int) -> np.ndarray:
            """(3, n_u) free response of point ``index`` in the base frame."""
            p = points[index]
            columns = [rotation @ (jacobians[index] @ dq_dt)]
            if layout.use_insertion:
                columns.append((rotation @ (e_z + np.cross(omega, p)))[:, None])
            if layout.use_roll:
                columns.append(np.cross(e_z, rotation @ p)[:, None])
            return np.hstack(columns)

        tip_model = points[0]
        tip = rotation @ tip_model
        tip_jacobian = response(0)
        contact = None
        if loads:
            e = np.asarray(direction if direction is not None else contact_force, dtype=float)
            e = e / np.linalg.norm(e)
            e_model = rotation.T @ e
            compliance_rhs = jacobians[1].T @ e_model  # (nv,)
            dq_df = solve(compliance_rhs)
            c = float(e_model @ (jacobians[1] @ dq_df)) + wall_compliance
            contact = ContactLinearization(
                position=rotation @ points[1],
                direction=e,
                gradient=response(1).T @ e,
                compliance=max(c, 1e-12),
                tip_coupling=rotation @ (jacobians[0] @ dq_df),
            )
        if layout.use_insertion:
            # First-order extrapolation of the shape from the nominal length to ``insertion``.
            tip = tip + insertion * tip_jacobian[:, layout.insertion]
            if contact is not None:
                p_c = rotation @ points[1]
                contact.position = p_c + insertion * (rotation @ (e_z + np.cross(omega, points[1])))
        return Linearization(np.array(inputs, dtype=float), tip, tip_jacobian, contact)

    def _equilibrium(
        self, tensions: np.ndarray, loads: list
    ) -> tuple[np.ndarray, Callable[[np.ndarray], np.ndarray]]:
        """Joint angles at the inputs and a solve with the tangent's factorization there."""
        solver = self._solver
        problem = solver.problem(tensions, loads)
        if self._q is not None:
            evaluation = solver.evaluate(self._q, problem, tangent=True)
            assert evaluation.tangent is not None  # asked for
            factor = evaluation.tangent.factor()
            step = -factor.solve(evaluation.residual)
            largest = float(np.max(np.abs(step)))
            if largest <= _RTI_STEP:
                self._q = self._q + step
                return self._q, factor.solve
        equilibrium = solver.solve(tensions, loads, q0=self._q)
        self._q = np.array(equilibrium.q)
        return self._q, equilibrium.solve_tangent
