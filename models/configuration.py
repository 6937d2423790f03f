"""Shape of the PRB chain at one configuration: positions, rotations, curvatures, Jacobians.

A :class:`Configuration` wraps joint angles ``q`` and answers shape queries at any arc length,
with one forward-kinematics pass (cached; :func:`models.kinematics.chain_kinematics`).
:class:`models.Equilibrium` is a configuration that also knows the loads that hold it;
estimators use bare configurations for the shapes they try.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from ._validation import finite_array
from .chain import PRBChain
from .exceptions import ParameterError
from .kinematics import LinkFrames, chain_kinematics, cross, point_jacobians, proximal_mask
from .strain import joint_strain

__all__ = ["Configuration"]


class Configuration:
    """The chain at joint angles ``q``.

    Args:
        chain: The chain.
        q: Joint angles, shape (nv,) [rad].

    A configuration computes its kinematics into its own arrays (no shared buffer), so
    configurations of one chain can be queried from several threads.
    """

    def __init__(self, chain: PRBChain, q: np.ndarray) -> None:
        if not isinstance(chain, PRBChain):
            raise ParameterError(f"chain: expected a PRBChain, got {type(chain).__name__}")
        self.chain = chain
        self.q = finite_array(q, "q", [chain.nv])
        self.q.setflags(write=False)

    # ------------------------------------------------------------------ kinematics
    @cached_property
    def _kinematics(self) -> tuple[np.ndarray, LinkFrames]:
        return chain_kinematics(self.chain, self.q)

    @property
    def joint_jacobian(self) -> np.ndarray:
        """World joint Jacobian (6, nv) as Pinocchio's ``data.J``: axis moments, then axes."""
        return self._kinematics[0]

    @property
    def frames(self) -> LinkFrames:
        """World placements of all rigid links."""
        return self._kinematics[1]

    def positions(self, arc_lengths: object) -> np.ndarray:
        """Backbone positions in the base frame at the given arc lengths, (N, 3) [m]."""
        s = self.chain.check_arc_lengths(arc_lengths)
        return self.frames.points(self.chain, s)[0]

    def rotations(self, arc_lengths: object) -> np.ndarray:
        """Rotation body-to-base of the link carrying each arc length, (N, 3, 3)."""
        s = self.chain.check_arc_lengths(arc_lengths)
        return self.frames.rotations_at(self.chain, s)

    @property
    def tip_position(self) -> np.ndarray:
        """Tip position in the base frame, (3,) [m]."""
        return self.positions([self.chain.catheter.length])[0]

    @property
    def tip_rotation(self) -> np.ndarray:
        """Tip rotation, tip frame to base frame, (3, 3)."""
        return self.frames.rotations[-1].copy()

    def tangents(self, arc_lengths: object) -> np.ndarray:
        """Unit backbone tangents in the base frame, (N, 3)."""
        return self.rotations(arc_lengths)[:, :, 2]

    def curvatures(self, arc_lengths: object) -> np.ndarray:
        """Body-frame curvature (u1, u2 bending, u3 twist) at the given arc lengths, (N, 3) [1/m].

        The strain of joint k divided by its segment length is the curvature at the joint's arc
        length; between joints it is interpolated linearly, and extrapolated linearly toward
        breakpoints (section ends, tendon anchors, base and tip) where the curvature may jump,
        never across them.
        """
        s = self.chain.check_arc_lengths(arc_lengths)
        return self.chain.curvature_weights(s) @ self._segment_curvatures

    @cached_property
    def _segment_curvatures(self) -> np.ndarray:
        chain = self.chain
        psi = joint_strain(self.q.reshape(chain.n_links, chain.dof_per_joint), order=0)[0]
        return psi / chain.segment_lengths[:, None]

    def position_jacobians(self, arc_lengths: object) -> np.ndarray:
        """Derivative of backbone positions with respect to q, (N, 3, nv) [m/rad]."""
        s = self.chain.check_arc_lengths(arc_lengths)
        points, link = self.frames.points(self.chain, s)
        return point_jacobians(self.chain, self.joint_jacobian, points, link)

    def position_jacobian_rates(self, arc_lengths: object) -> np.ndarray:
        r"""Derivative of :meth:`position_jacobians` along the arc length, (N, 3, nv) [1/rad].

        A point sliding along its rigid link with tangent :math:`t` has Jacobian columns
        :math:`a_j \times p + m_j`, so the rate is :math:`a_j \times t`.
        """
        s = self.chain.check_arc_lengths(arc_lengths)
        link = self.chain.link_index(s)
        tangent = self.frames.rotations_at(self.chain, s)[:, :, 2]  # (N, 3)
        axis = self.joint_jacobian[3:].T  # (nv, 3)
        rates = cross(axis[None, :, :], tangent[:, None, :])  # (N, nv, 3)
        rates *= proximal_mask(self.chain, link)[..., None]
        return np.swapaxes(rates, 1, 2)

    def rotation_jacobians(self, arc_lengths: object) -> np.ndarray:
        """Angular-velocity Jacobians (base frame) of the links at the arc lengths, (N, 3, nv)."""
        s = self.chain.check_arc_lengths(arc_lengths)
        mask = proximal_mask(self.chain, self.chain.link_index(s))
        return self.joint_jacobian[3:][None, :, :] * mask[:, None, :]

    def curvature_jacobians(self, arc_lengths: object) -> np.ndarray:
        """Derivative of :meth:`curvatures` with respect to q, (N, 3, nv) [1/(m*rad)]."""
        s = self.chain.check_arc_lengths(arc_lengths)
        chain = self.chain
        n, d = chain.n_links, chain.dof_per_joint
        dpsi = joint_strain(self.q.reshape(n, d), order=1)[1]
        dpsi = dpsi / chain.segment_lengths[:, None, None]  # (n, 3, d)
        out = np.einsum("Nk,kci->Ncki", chain.curvature_weights(s), dpsi)
        return out.reshape(len(s), 3, n * d)
