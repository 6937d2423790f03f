"""Whether a converged state of the contact simulation is a stable equilibrium.

Stable: the stiffness, with the contact forces turning with the obstacles' normals and the
tissues' springs, positive definite on the motions its contacts allow (pushing rigid contacts
stay on their walls, sticking ones in place, sliding ones on their slip lines). Used by
:meth:`models.contact_step.ContactStep.unstable`; the formulation is in
:mod:`models.simulator`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg.lapack

from ._vectors import cross3, norm3
from .contact_solves import curvature_stiffness
from .tangent import DENSE_LIMIT

__all__ = ["instability"]


def instability(  # noqa: PLR0913
    step, configuration, evaluation, keys, geometry, forces, setup, newton=None, gradients=None
) -> str:  # noqa: ANN001
    """Why a converged state is not a stable equilibrium, or "" if it is.

    Stable: the stiffness, with the contact forces turning with the obstacles' normals and
    the tissues' springs, is positive definite on the motions that keep every pushing
    rigid contact on its wall (the null space of their normal rows; sticking contacts hold
    their tangent planes too, sliding ones the direction across their slip). ``step``: the
    :class:`models.contact_step.ContactStep` of the simulator. Dense up to
    :data:`models.tangent.DENSE_LIMIT` coordinates; beyond, the sufficient test that the
    whole stiffness is positive definite. ``newton``: the iterate's
    :class:`models.newton_matrix.NewtonMatrix`, if it was factorized (its dense matrix and
    Cholesky outcome are reused). A stiffness positive definite on every motion (less 1e-12
    of its scale) is accepted without the projection on the motions the contacts allow.
    """
    chain = step.chain
    free = setup.first_coordinate
    assert evaluation.tangent is not None
    tangent = evaluation.tangent.trailing(free // chain.dof_per_joint)
    pushing = [k for k in keys if k in forces and geometry[k][2] @ forces[k] > 0.0]
    if tangent.size > DENSE_LIMIT or not pushing:
        if newton is not None and newton.positive_definite is not None:
            stable = newton.positive_definite  # the same Cholesky as factor_checked's
        elif newton is not None and newton.dense is not None:
            # factor_checked's test of an unsymmetric tangent, on the dense matrix at hand.
            _, info = scipy.linalg.lapack.dpotrf(newton.symmetric_dense(), lower=1, clean=0)
            stable = info == 0
        elif tangent.size <= DENSE_LIMIT:
            # factor_checked's test without its factorization for solves (an LU of an
            # unsymmetric tangent, which nothing here solves with): the same Cholesky.
            matrix = tangent.dense()
            if not tangent.symmetric:
                matrix = 0.5 * (matrix + matrix.T)
            _, info = scipy.linalg.lapack.dpotrf(matrix, lower=1, clean=0)
            stable = info == 0
        else:
            try:
                _, stable = tangent.factor_checked()
            except np.linalg.LinAlgError:
                stable = False
        return "" if stable else "the catheter is unstable under these loads (buckling)"
    if newton is not None and newton.dense is not None:
        H = newton.symmetric_dense()
    else:
        H = tangent.dense()
        H = 0.5 * (H + H.T)
    # Quick accept: with walls whose normals do not turn toward instability (planes, or
    # concave ones: lambda dn/dx negative semidefinite), a positive definite free stiffness
    # stays so with the contacts (tissue springs and held points only add stiffness).
    lam = np.array([geometry[k][2] @ forces[k] for k in pushing])
    M = curvature_stiffness(step, pushing, geometry, lam, gradients)
    if M is None or float(np.linalg.eigvalsh(M)[-1]) <= 0.0:
        if newton is not None and newton.definite_with_margin is not None:
            definite = newton.definite_with_margin  # this very Cholesky, done already
        else:
            # H is the symmetric part, symmetric to the bit: factorized through its transpose.
            definite = _shifted_cholesky_succeeds(H, -1e-12, symmetric=True)
        if definite:
            return ""
    rigid_rows = []
    if pushing:
        s = np.array([step.samples[k[0]] for k in pushing])
        jac = configuration.position_jacobians(s)[:, :, free:]
        jac = setup.rotation @ jac
        J = jac.reshape(3 * len(pushing), -1)
        if M is not None:
            H = H - J.T @ M @ J
        for j, key in enumerate(pushing):
            normal = geometry[key][2]
            obstacle = step.environment.obstacles[key[1]]
            force = forces[key]
            normal_force = float(normal @ force)
            tangential = norm3(force - normal_force * normal)
            sticking = tangential < obstacle.friction_coefficient * normal_force * (1 - 1e-6)
            if obstacle.tissue is None:
                rigid_rows.append(normal @ jac[j])
            if sticking:
                # A sticking contact holds the point in its tangent plane too.
                basis = np.linalg.svd(normal[None])[2][1:]  # two tangents
                rigid_rows.extend(basis @ jac[j])
            elif obstacle.friction_coefficient > 0.0 and tangential > 0.0:
                # A sliding contact resists, to first order, every tangential motion but
                # the one along its slip (its friction does the work mu lambda |dt| > f.dt
                # otherwise): the point moves only along the slip line. (On that line the
                # quadratic form is even, so its half-line, along the slip, is the line.)
                across = cross3(normal, force - normal_force * normal) / tangential
                rigid_rows.append(across @ jac[j])
            if obstacle.tissue is not None:
                depth = np.array([max(-geometry[key][1], 1e-12)])
                spring = float(obstacle.tissue.stiffness(depth)[0])
                row = normal @ jac[j]
                H = H + spring * np.outer(row, row)
    if rigid_rows and _definite_with_margin(H):
        # Positive definite on every motion: on those the contacts allow too (one Cholesky
        # instead of the null space's SVD and projection).
        return ""
    if rigid_rows:
        N = np.array(rigid_rows)
        _, values, vt = np.linalg.svd(N)
        rank = int(np.sum(values > 1e-10 * max(values[0], 1e-300)))
        Z = vt[rank:].T  # the motions that keep the held points where they are
        H = Z.T @ H @ Z
    if H.size == 0:
        return ""
    # Positive definite within rounding: Cholesky of H plus 1e-12 of its scale.
    if not _shifted_cholesky_succeeds(H, 1e-12):
        return "the catheter is unstable under these loads (buckling against its contacts)"
    return ""


def _definite_with_margin(H: np.ndarray) -> bool:
    """Whether the symmetric ``H`` less 1e-12 of its largest diagonal entry is positive definite."""
    return _shifted_cholesky_succeeds(H, -1e-12)


def _shifted_cholesky_succeeds(H: np.ndarray, relative: float, symmetric: bool = False) -> bool:
    """Whether ``H`` plus ``relative`` times its largest diagonal entry (absolute) is definite.

    The Cholesky factorization of a shifted copy (the same matrix as ``H + relative * scale *
    I``, without the identity). ``symmetric``: ``H`` is symmetric to the bit, so its transpose
    (Fortran order) is factorized in place, not copied by LAPACK's wrapper first.
    """
    n = len(H)
    scale = float(np.max(np.abs(np.diag(H)), initial=1e-300))
    shifted = H.copy()
    diagonal = shifted.reshape(-1)[:: n + 1]  # a view
    shifted.reshape(-1)[:: n + 1] = diagonal + relative * scale
    if symmetric:
        _, info = scipy.linalg.lapack.dpotrf(shifted.T, lower=1, clean=0, overwrite_a=1)
    else:
        _, info = scipy.linalg.lapack.dpotrf(shifted, lower=1, clean=0)
    return info == 0
