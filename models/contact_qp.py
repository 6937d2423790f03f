r"""The contact QP of one Newton step over every candidate contact.

When the known contact states do not hold
(:meth:`models.contact_step.ContactStep.known_set_step`),
the contact forces of the step come from a small convex QP in the contact frames: the
condensed Newton matrix (:mod:`models.contact_solves`) with the laws' terms
(:mod:`models.contact_frames`), normal forces >= 0, friction inside a 16-sided polygon of
the Tresca bound (mu times the last normal force) for sticking contacts and along the slip
for sliding ones. :func:`qp_step` returns the joint step and the forces and states its answer
implies (:func:`models.contact_laws.classify`).
The ``step`` argument is the simulator's :class:`models.contact_step.ContactStep` (the obstacles,
the chain and the scales they read).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .contact_frames import law_terms, local_frames
from .contact_laws import classify
from .contact_solves import indefinite, solves

if TYPE_CHECKING:
    from .contact_step import ContactStep

__all__ = ["qp_step"]

#: Directions of the friction polygon of sticking contacts in the tangent plane [rad]: 16
#: sides (within 2 % of the circle); sliding contacts use the exact bound along the slip.
_POLYGON = np.arange(8) / 8 * np.pi
#: Rows of the friction polygon in the (t1, t2) plane, each direction and its opposite in turn.
_POLYGON_ROWS = np.array(
    [sign * np.array([np.cos(a), np.sin(a)]) for a in _POLYGON for sign in (1.0, -1.0)]
)
#: Compliance added to the contact QP, relative to its largest diagonal entry [-].
_REGULARIZATION = 1e-7


def qp_step(  # noqa: PLR0913
    step: ContactStep, keys, jac, geometry, forces, anchors, directions, residual, factor, gradients
):  # noqa: ANN001, ANN202
    """The Newton step with the contact QP over every candidate, or None if it fails."""
    m = len(keys)
    frames, current, slack, lam_hat = local_frames(keys, geometry, forces, anchors, directions)
    sliding = directions["sliding"]
    G = np.einsum("mrc,mck->mrk", frames, jac).reshape(3 * m, -1)
    X, y = solves(step, keys, geometry, lam_hat, jac, frames, factor, residual, False, gradients)
    A = G @ X
    A_sym = 0.5 * (A + A.T)
    if indefinite(A_sym):
        # Pressed hard by its walls, the catheter's free stiffness may be indefinite though
        # the contacts hold it: add a spring along each pushing rigid contact's normal, on
        # both sides of the linearized equilibrium (zero once those contacts stay on
        # their walls, so the converged state is unchanged), until the force-space QP is
        # convex again.
        X, y = solves(step, keys, geometry, lam_hat, jac, frames, factor, residual, True, gradients)
        A = G @ X
        A_sym = 0.5 * (A + A.T)
        if indefinite(A_sym):
            return None
    b = slack - A @ current - G @ y + (A - A_sym) @ current
    # A proximal term eps |f - f_current|^2 / 2 keeps the QP strictly convex (candidates on
    # one rigid link make A singular, and active-set solvers turn inexact on singular
    # problems) without biasing the converged forces (f = f_current there).
    eps = _REGULARIZATION * float(np.max(np.abs(np.diag(A_sym)), initial=1e-300))
    compliance, offset = law_terms(step, keys, geometry, slack, lam_hat, sliding)
    P = A_sym + eps * np.eye(3 * m) + np.diag(compliance)
    b = b - eps * current + offset
    lower = np.full(3 * m, -np.inf)
    upper = np.full(3 * m, np.inf)
    rows, bounds = [], []
    for j, key in enumerate(keys):
        mu = step.environment.obstacles[key[1]].friction_coefficient
        lower[3 * j] = 0.0
        if mu == 0.0 or lam_hat[j] <= 0.0:
            # No friction without a normal force (Tresca bound of the last iterate).
            lower[3 * j + 1 : 3 * j + 3] = upper[3 * j + 1 : 3 * j + 3] = 0.0
            continue
        if key in sliding and compliance[3 * j + 2] > 0.0:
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
    for solver in dict.fromkeys([step.qp_solver, "proxqp", "osqp"]):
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
    return dq, classify(step, keys, frames, solution, slips, lam_hat, False, directions)
