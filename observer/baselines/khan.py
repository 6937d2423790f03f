r"""Khan et al.: contact forces at KNOWN places from the FBG shape of a PRB chain.

Khan, Denasi, Kroese, Misra et al., "Reconstructing endovascular catheter interaction forces in
3D using multicore optical shape sensors". The catheter is a pseudo-rigid-body chain with two
orthogonal revolute joints per FBG sensor (Sec. II-B, Table I) and no torsion. Each joint is a
linear spring (Eq. 1), the torques balance the contact wrenches through the contact Jacobians
(Eq. 2, 3, 5), and the forces come from a damped least-squares inverse of the stacked
Jacobians (Eq. 4):

.. math::

    \tau_i = K_i q_i \quad (1), \qquad
    \tau = \sum_{c} J_c^T \begin{bmatrix} F_c \\ 0_3 \end{bmatrix} \quad (3, 5), \qquad
    \hat F = (J^T)_{DLS}\, \tau \quad (4)

with :math:`(A)_{DLS} = (A^T A + \lambda^2 I)^{-1} A^T`. The contacts are points (no moment,
Eq. 3) at places the user gives (the paper's contacts are known, Sec. II-D).

Choices the paper leaves open, and what this implementation does:

- Joint angles from FBG curvature: each joint sits at the middle of its link's segment and its
  two angles are the measured body-frame curvature (linearly interpolated between gratings)
  times the segment length, :math:`q_k = h_k\,(u_1, u_2)(s_k)` (the paper reconstructs the
  shape first and reads the angles off it; for a PRB joint the two agree to first order).
- Joint stiffness: :math:`K_i = EI / h_i` from the catheter description (the paper identifies
  one value, 1.5 N*m/rad, by Eq. 6; the ``khan`` preset's EI is that value times the 10.1 mm
  link).
- Damping: :math:`\lambda = 0.03\,\sigma_{max}(J^T)` (the paper cites damped least squares
  by SVD without a value). The axial parts of body contacts are nearly singular directions
  (32 gratings barely see them): with less damping they amplify the FBG noise (1e-3: 0.38 N
  RMS of total error on the benchmark's 340 mm frames), with more the lateral parts are
  biased (0.1: 23 mN); 0.03 is where the total error is smallest (``benchmarks/compare.py``
  prints the sweep). An axial force at a straight tip does no work on the joints and is
  returned near zero, as in the paper.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from models import Catheter, Configuration, PRBChain

from ..exceptions import InputError
from ._checks import MethodLimitError, array, increasing, positive

__all__ = ["KhanEstimate", "KhanEstimator"]


@dataclass(frozen=True)
class KhanEstimate:
    """Forces at the known contact places.

    Attributes:
        arc_lengths: Contact places [m], (m,).
        forces: Estimated contact forces in the base frame [N], (m, 3).
        joint_angles: Joint angles read from the FBG curvature [rad], (n_links, 2).
        torque_residual: Norm of the joint torques the forces leave unexplained [N*m].
        solve_time: Time of the estimate [s].
    """

    arc_lengths: np.ndarray
    forces: np.ndarray
    joint_angles: np.ndarray
    torque_residual: float
    solve_time: float


class KhanEstimator:
    r"""Khan et al.'s PRB force reconstruction (Eq. 1-5) for contacts at known places.

    Args:
        catheter: The catheter (its bending stiffness sets :math:`K_i`; tendons are ignored:
            Khan's catheter is passive).
        n_links: Links of the chain, two revolute joints each (default 32: one per FBG
            sensor of the paper's fiber).
        damping: Relative damping of the least squares, :math:`\lambda / \sigma_{max}` [-].
    """

    def __init__(self, catheter: Catheter, n_links: int = 32, damping: float = 0.03) -> None:
        if not isinstance(catheter, Catheter):
            raise InputError(f"catheter: expected a models.Catheter, got {type(catheter).__name__}")
        if isinstance(n_links, bool) or not isinstance(n_links, int) or n_links < 1:
            raise InputError(f"n_links: expected an integer >= 1, got {n_links!r}")
        if catheter.n_tendons:
            raise MethodLimitError(
                "KhanEstimator: the method models a passive catheter (joint torques K q only); "
                f"{catheter.name!r} has {catheter.n_tendons} tendons"
            )
        self.catheter = catheter
        self.damping = positive(damping, "damping")
        self.chain = PRBChain(catheter, n_links=n_links, torsion=False)
        self.stiffness = self.chain.joint_stiffness[:, :2].copy()  # [N*m/rad]

    def joint_angles(self, curvature_arc_lengths: object, curvatures: object) -> np.ndarray:
        """Joint angles of the chain from FBG curvatures, (n_links, 2) [rad].

        Args:
            curvature_arc_lengths: Grating arc lengths, increasing, (M,) [m], M >= 2.
            curvatures: Body-frame bending curvatures (u1, u2) at the gratings, (M, 2) [1/m].
        """
        s = increasing(
            array(curvature_arc_lengths, "curvature_arc_lengths", [None]),
            "curvature_arc_lengths",
            self.catheter.length,
        )
        if s.size < 2:
            raise InputError(f"curvature_arc_lengths: expected at least 2 gratings, got {s.size}")
        u = array(curvatures, "curvatures", [s.size, 2])
        nodes = self.chain.joint_arc_lengths
        bending = np.column_stack([np.interp(nodes, s, u[:, 0]), np.interp(nodes, s, u[:, 1])])
        return bending * self.chain.segment_lengths[:, None]

    def estimate(
        self, curvature_arc_lengths: object, curvatures: object, contact_arc_lengths: object
    ) -> KhanEstimate:
        """Forces at the given contact places from one FBG frame (Eq. 1-5).

        Args:
            curvature_arc_lengths: Grating arc lengths, increasing, (M,) [m].
            curvatures: Measured body-frame curvatures (u1, u2), (M, 2) [1/m].
            contact_arc_lengths: The known contact places, increasing, (m,) [m], m >= 1.

        Returns:
            The estimate.

        Raises:
            InputError: On wrong shapes, NaN, arc lengths off the catheter.
            MethodLimitError: Without contact places (the method needs them known) or with
                more force unknowns than joint torques.
        """
        start = time.perf_counter()
        q = self.joint_angles(curvature_arc_lengths, curvatures)
        places = array(contact_arc_lengths, "contact_arc_lengths", [None])
        if places.size == 0:
            raise MethodLimitError(
                "KhanEstimator: the contact places must be known (Khan et al. Sec. II-D); "
                "for unknown places use observer.ContactObserver"
            )
        increasing(places, "contact_arc_lengths", self.catheter.length)
        if places[0] <= self.chain.joint_arc_lengths[0]:
            raise MethodLimitError(
                f"contact_arc_lengths: a contact at {places[0]:g} m is before the first joint "
                f"({self.chain.joint_arc_lengths[0]:g} m) and bends nothing"
            )
        if 3 * places.size > self.chain.nv:
            raise MethodLimitError(
                f"KhanEstimator: {places.size} contacts need {3 * places.size} force "
                f"components, the chain has only {self.chain.nv} joint torques"
            )
        tau = (self.stiffness * q).ravel()  # Eq. 1
        jacobians = Configuration(self.chain, q.ravel()).position_jacobians(places)
        A = np.concatenate(list(jacobians), axis=0).T  # (nv, 3 m): tau = A F, Eq. 5
        U, sigma, Vt = np.linalg.svd(A, full_matrices=False)
        lam = self.damping * sigma[0]
        forces = Vt.T @ ((sigma / (sigma**2 + lam**2)) * (U.T @ tau))  # Eq. 4 by SVD
        residual = float(np.linalg.norm(A @ forces - tau))
        return KhanEstimate(
            arc_lengths=places,
            forces=forces.reshape(-1, 3),
            joint_angles=q,
            torque_residual=residual,
            solve_time=time.perf_counter() - start,
        )
