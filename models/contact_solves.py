r"""The condensed solves of the contact step: the Newton matrix with the contacts' curvature.

:func:`solves` gives :math:`H_c^{-1} G^T` and :math:`H_c^{-1} r` from the factorized tangent,
with the stiffness of the normal (and friction) forces turning with curved obstacles
(:func:`curvature_stiffness`) added by the push-through identity; :func:`indefinite` tests the
condensed matrix the force-space problem needs convex. Used by :mod:`models.contact_step`,
:mod:`models.contact_qp` and :mod:`models.contact_stability`.
The ``step`` argument is the simulator's :class:`models.contact_step.ContactStep` (the obstacles,
the chain and the scales they read).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .contact_step import ContactStep

__all__ = ["curvature_stiffness", "indefinite", "solves"]


def indefinite(matrix: np.ndarray) -> bool:
    """Whether a symmetric matrix has an eigenvalue below -1e-9 of its largest."""
    values = np.linalg.eigvalsh(matrix)
    return bool(values[0] < -1e-9 * max(abs(values[-1]), 1e-300))


def solves(  # noqa: PLR0913
    step: ContactStep,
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
    M = curvature_stiffness(step, keys, geometry, lam_hat, gradients, tangential)
    if augment:
        # H + rho N^T N on the pushing rigid contacts; the right side gains rho N^T g.
        M = np.zeros((3 * m, 3 * m)) if M is None else M
        rho = 1e3 * step.force_scale / step.catheter.length  # [N/m]
        spring = np.zeros(3 * m)
        for j, key in enumerate(keys):
            if lam_hat[j] > 0.0 and step.environment.obstacles[key[1]].tissue is None:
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


def curvature_stiffness(
    step: ContactStep, keys, geometry, lam_hat, gradients=None, tangential=None
):  # noqa: ANN001, ANN202, PLR0913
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
        gradients = step.normal_gradients()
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
