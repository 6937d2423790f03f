r"""Products of the chain's measurement Jacobians with a matrix, without forming the Jacobians.

The observer needs :math:`J X` for point Jacobians :math:`J(s)` (3, nv) at many points, or for
the curvature Jacobians, with a thin matrix :math:`X` (nv, k): the measurements' equilibrium
sensitivities :math:`C H^{-1} G`, the candidates' sensitivities of the contact proposal. Formed
explicitly, the Jacobians cost O(N nv) each and their product O(N nv k); the chain's structure
gives the products in O(nv k) plus O(N k):

- a point :math:`p` on link :math:`j` has Jacobian columns :math:`m_i - \hat p\, a_i` for the
  coordinates :math:`i` proximal to it (:func:`models.kinematics.point_jacobians`), so
  :math:`J(s) X = M_j - p \times A_j` with the prefix sums over the links
  :math:`M_j = \sum_{i \le j} m_i X_i^T`, :math:`A_j = \sum_{i \le j} a_i X_i^T`;
- the curvature at :math:`s` interpolates the joints' strains divided by their segment lengths
  with the weights :math:`w_k(s)` (:meth:`models.PRBChain.curvature_weights`), so its
  Jacobian times :math:`X` is :math:`\sum_k w_k(s)\, (\partial \psi_k / \partial q_k) X_k / h_k`.
"""

from __future__ import annotations

import numpy as np

from models import Configuration, PRBChain
from models.strain import joint_strain

__all__ = ["curvature_jacobian_products", "point_jacobian_products"]


def point_jacobian_products(
    chain: PRBChain, configuration: Configuration, arc_lengths: np.ndarray, X: np.ndarray
) -> np.ndarray:
    """:math:`J(s_i) X` for every point at once, (N, 3, k) [m/rad times X's unit].

    Args:
        chain: The chain.
        configuration: The chain at its joint angles.
        arc_lengths: Backbone arc lengths of the points (N,) [m] (on the base stub: zero).
        X: The matrix (nv, k).
    """
    n, d = chain.n_links, chain.dof_per_joint
    k = X.shape[1]
    # (n, 6, d) @ (n, d, k): per link, the moments' and axes' products with its rows of X.
    J = configuration.joint_jacobian.reshape(6, n, d).transpose(1, 0, 2)
    prefix = np.cumsum(J @ X.reshape(n, d, k), axis=0)  # (n, 6, k): links up to each one
    points, link = configuration.frames.points(chain, chain.check_arc_lengths(arc_lengths))
    inside = link >= 0  # a point on the base stub does not move
    sums = np.where(inside[:, None, None], prefix[np.maximum(link, 0)], 0.0)  # (N, 6, k)
    M, A = sums[:, :3], sums[:, 3:]
    p = points[:, :, None]  # (N, 3, 1)
    p_cross_A = np.stack(
        [
            p[:, 1] * A[:, 2] - p[:, 2] * A[:, 1],
            p[:, 2] * A[:, 0] - p[:, 0] * A[:, 2],
            p[:, 0] * A[:, 1] - p[:, 1] * A[:, 0],
        ],
        axis=1,
    )
    return M - p_cross_A


def curvature_jacobian_products(
    chain: PRBChain, configuration: Configuration, arc_lengths: np.ndarray, X: np.ndarray
) -> np.ndarray:
    """:meth:`models.Configuration.curvature_jacobians` times X, (N, 3, k) [1/(m rad) times X's].

    Args:
        chain: The chain.
        configuration: The chain at its joint angles.
        arc_lengths: Arc lengths of the curvatures (N,) [m].
        X: The matrix (nv, k).
    """
    n, d = chain.n_links, chain.dof_per_joint
    k = X.shape[1]
    s = chain.check_arc_lengths(arc_lengths)
    dpsi = joint_strain(configuration.q.reshape(n, d), order=1)[1]  # (n, 3, d)
    per_joint = (dpsi / chain.segment_lengths[:, None, None]) @ X.reshape(n, d, k)  # (n, 3, k)
    return (chain.curvature_weights(s) @ per_joint.reshape(n, 3 * k)).reshape(len(s), 3, k)
