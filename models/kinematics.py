r"""Kinematics of the PRB chain on top of Pinocchio: point Jacobians and load stiffness.

Pinocchio's ``computeJointJacobians`` gives, for every revolute coordinate :math:`j`, the world
axis :math:`a_j` and the moment :math:`m_j = o_j \times a_j` of that axis about the world origin
(the columns of ``data.J``, linear part first). Everything here is written with these Plücker
coordinates and vectorized over coordinates, with no per-link Python loop:

- the velocity of a body point :math:`p` due to coordinate :math:`j` is
  :math:`a_j \times p + m_j` for every coordinate proximal to the point;
- for one load (force :math:`f`, couple :math:`c` at :math:`p`), :math:`\tau_m = v_m \cdot f +
  a_m \cdot c`, and its derivative (the geometric or load stiffness) follows from the rules
  :math:`\partial a_m / \partial q_j = a_j \times a_m` and :math:`\partial v_m / \partial q_j =
  a_j \times v_m` for :math:`j \le m`, :math:`\partial v_m / \partial q_j = a_m \times v_j` for
  :math:`j > m`:

  .. math::

     \frac{\partial \tau_m}{\partial q_j} =
     \begin{cases} a_j \cdot (v_m \times f + a_m \times c) & j \le m \\
                    a_m \cdot (v_j \times f) & j > m \end{cases}

  for a load of fixed world direction; a follower load adds
  :math:`v_m \cdot (a_j \times f) + a_m \cdot (a_j \times c)`.
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .chain import PRBChain

__all__ = [
    "LinkFrames",
    "chain_frames",
    "chain_kinematics",
    "cross",
    "hat",
    "link_frames",
    "point_jacobians",
    "proximal_mask",
    "wrench_torques",
]


class LinkFrames:
    """World placements of every rigid link of a chain at one configuration.

    Attributes:
        origins: Link origins (the elastic joint positions), (n_links, 3) [m].
        rotations: Link rotations, link to base, (n_links, 3, 3).
    """

    def __init__(self, origins: np.ndarray, rotations: np.ndarray) -> None:
        self.origins = origins
        self.rotations = rotations

    def points(self, chain: PRBChain, arc_lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions of backbone points and the index of their link (-1 = base stub)."""
        link = chain.link_index(arc_lengths)
        if len(link) and link.min() >= 0:  # no point on the base stub: no masking needed
            along = arc_lengths - chain.joint_arc_lengths[link]
            return self.origins[link] + along[:, None] * self.rotations[link, :, 2], link
        along = arc_lengths - np.where(link >= 0, chain.joint_arc_lengths[link], 0.0)
        safe = np.maximum(link, 0)
        origin = np.where((link >= 0)[:, None], self.origins[safe], 0.0)
        axis = np.where((link >= 0)[:, None], self.rotations[safe, :, 2], [0.0, 0.0, 1.0])
        return origin + along[:, None] * axis, link

    def rotations_at(self, chain: PRBChain, arc_lengths: np.ndarray) -> np.ndarray:
        """Rotation (body to base) of the link carrying each arc length, (N, 3, 3)."""
        link = chain.link_index(arc_lengths)
        return np.where((link >= 0)[:, None, None], self.rotations[np.maximum(link, 0)], np.eye(3))


def link_frames(chain: PRBChain, data) -> LinkFrames:  # noqa: ANN001 - pinocchio.Data
    """The link placements from Pinocchio data after ``computeJointJacobians``.

    With torsion, every elastic joint is three revolute joints about x, y and z in sequence
    with no offset between them, so the axes in ``data.J`` already hold the frames: the z axis
    of link k is its own torsion axis, its x axis the first axis of joint k + 1, and its origin
    lies one segment along the previous link's z axis. That reads the frames without a Python
    loop over links: the origins and the x and z axes are Pinocchio's to the bit, the y axis
    (their cross product) to rounding; only the last link's x axis comes from its placement.
    Without torsion, the placements are read one by one.
    """
    placements = data.oMi
    if not chain.torsion:
        homogeneous = np.array([placements[i].homogeneous for i in chain.link_joint_ids])
        return LinkFrames(homogeneous[:, :3, 3], homogeneous[:, :3, :3])
    axes = data.J[3:].T.reshape(chain.n_links, 3, 3)  # (link, coordinate x/y/z, vector)
    z = axes[:, 2]
    x = np.empty_like(z)
    x[:-1] = axes[1:, 0]
    x[-1] = placements[chain.link_joint_ids[-1]].rotation[:, 0]
    rotations = np.stack([x, cross(z, x), z], axis=-1)
    offsets = chain.joint_offsets
    origins = np.empty_like(z)
    origins[0] = (0.0, 0.0, offsets[0])
    origins[1:] = offsets[1:, None] * z[:-1]
    np.cumsum(origins, axis=0, out=origins)
    return LinkFrames(origins, rotations)


def _local_rotations(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotations :math:`R_x(q_1) R_y(q_2) [R_z(q_3)]` of every elastic joint, (n, 3, 3).

    Also returns the cosines and sines of the angles, (n, dof) each.
    """
    n, dof = q.shape
    c, s = np.cos(q), np.sin(q)
    cx, cy, sx, sy = c[:, 0], c[:, 1], s[:, 0], s[:, 1]
    out = np.empty((n, 3, 3))
    if dof == 2:  # Rx Ry written out (no per-joint Python work)
        out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = cy, 0.0, sy
        out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = sx * sy, cx, -sx * cy
        out[:, 2, 0], out[:, 2, 1], out[:, 2, 2] = -cx * sy, sx, cx * cy
        return out, c, s
    cz, sz = c[:, 2], s[:, 2]
    sxsy, cxsy = sx * sy, cx * sy
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = cy * cz, -cy * sz, sy
    out[:, 1, 0] = cx * sz + sxsy * cz
    out[:, 1, 1] = cx * cz - sxsy * sz
    out[:, 1, 2] = -sx * cy
    out[:, 2, 0] = sx * sz - cxsy * cz
    out[:, 2, 1] = sx * cz + cxsy * sz
    out[:, 2, 2] = cx * cy
    return out, c, s


def _prefix_products(matrices: np.ndarray) -> np.ndarray:
    """Running products ``M_0 M_1 ... M_k`` of a stack of matrices, (n, 3, 3).

    A doubling scan (Hillis-Steele): log2(n) batched products instead of n sequential ones,
    so that long chains cost no Python loop over links.
    """
    out = matrices.copy()
    shift = 1
    while shift < len(out):
        out[shift:] = out[:-shift] @ out[shift:]
        shift *= 2
    return out


def chain_frames(chain: PRBChain, q: np.ndarray) -> tuple[np.ndarray, LinkFrames]:
    """Joint axes and link placements of the chain at ``q`` (see :func:`chain_kinematics`).

    Returns:
        ``(axes, frames)``: the world axis of every coordinate, (n_links, dof, 3), and the
        :class:`LinkFrames`; coordinate ``(k, i)`` turns about ``axes[k, i]`` through
        ``frames.origins[k]``.
    """
    n, dof = chain.n_links, chain.dof_per_joint
    local, cosines, sines = _local_rotations(np.asarray(q, dtype=float).reshape(n, dof))
    rotations = _prefix_products(local)
    # Axes of the frame each joint hangs from (the previous link's, the base's for the first),
    # as rows: parent_axes[k, i] is axis i in the base frame.
    parent_axes = np.concatenate([np.eye(3)[None], rotations[:-1].transpose(0, 2, 1)])
    origins = np.cumsum(chain.joint_offsets[:, None] * parent_axes[:, 2], axis=0)
    axes = np.empty((n, dof, 3))
    axes[:, 0] = parent_axes[:, 0]
    # Second axis: Rx(q1) e_y in the parent frame, (0, cos q1, sin q1).
    axes[:, 1] = cosines[:, :1] * parent_axes[:, 1] + sines[:, :1] * parent_axes[:, 2]
    if dof == 3:
        axes[:, 2] = rotations[:, :, 2]
    return axes, LinkFrames(origins, rotations)


def chain_kinematics(chain: PRBChain, q: np.ndarray) -> tuple[np.ndarray, LinkFrames]:
    r"""World joint Jacobian and link placements of the chain at ``q``, in O(n) memory.

    The same quantities as Pinocchio's ``computeJointJacobians`` followed by
    :func:`link_frames` (a test checks they agree), computed directly for the serial chain:
    link :math:`k` turns by :math:`R_k = R_{k-1} R_x R_y R_z` about its elastic joint, which
    sits ``joint_offsets[k]`` along the previous link's z axis. A ``pinocchio.Data`` holds
    buffers that grow as the cube of the coordinates (about 4 GB at 400 coordinates), which
    long catheters cannot afford; this needs (6, nv) for the Jacobian and (n, 3, 3) for the
    frames, and no buffer shared between calls (safe from several threads).

    Args:
        chain: The chain.
        q: Joint angles, (nv,) [rad].

    Returns:
        ``(J, frames)``: the Jacobian (6, nv), rows: axis moments about the world origin
        :math:`o_j \times a_j`, then axes :math:`a_j`; and the :class:`LinkFrames`.
    """
    axes, frames = chain_frames(chain, q)
    dof = chain.dof_per_joint
    flat = axes.reshape(-1, 3)
    J = np.concatenate([cross(np.repeat(frames.origins, dof, axis=0), flat).T, flat.T])
    return J, frames


def proximal_mask(chain: PRBChain, link: np.ndarray) -> np.ndarray:
    """Boolean (N, nv): coordinate j moves a point carried by ``link``."""
    last = (np.asarray(link) + 1) * chain.dof_per_joint  # one past the link's last coordinate
    return np.arange(chain.nv)[None, :] < last[:, None]


def point_jacobians(
    chain: PRBChain, J: np.ndarray, points: np.ndarray, link: np.ndarray
) -> np.ndarray:
    """Translational Jacobians of body points, (N, 3, nv) [m/rad].

    Args:
        chain: The chain.
        J: Pinocchio's world joint Jacobian ``data.J`` (6, nv).
        points: World positions of the points, (N, 3) [m].
        link: Link carrying each point, (N,) (-1: fixed base stub, zero Jacobian).
    """
    # Column j is a_j x p + m_j = m_j - hat(p) a_j: one batched product for all points.
    columns = J[:3][None] - hat(points) @ J[3:]  # (N, 3, nv)
    columns *= proximal_mask(chain, link)[:, None, :]
    return columns


_NEXT = np.array([1, 2, 0])
_PREVIOUS = np.array([2, 0, 1])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of stacks of 3-vectors (last axis), broadcast.

    ``np.cross`` without its per-call axis handling, which dominates for small stacks.
    """
    return a.take(_NEXT, axis=-1) * b.take(_PREVIOUS, axis=-1) - a.take(
        _PREVIOUS, axis=-1
    ) * b.take(_NEXT, axis=-1)


def hat(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrices of a stack of 3-vectors: ``hat(a) @ b == cross(a, b)``."""
    out = np.zeros((*v.shape, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


@cache
def _lower(nv: int) -> np.ndarray:
    """Boolean lower triangle (diagonal included) of an (nv, nv) matrix."""
    return np.tri(nv, dtype=bool)


def wrench_torques(
    J: np.ndarray,
    points: np.ndarray,
    mask: np.ndarray,
    forces: np.ndarray,
    couples: np.ndarray,
    follower: np.ndarray | None = None,
    stiffness: bool = True,
) -> tuple[np.ndarray, np.ndarray | None]:
    r"""Generalized force of point forces and couples, and its derivative.

    Args:
        J: ``data.J`` (6, nv).
        points: Application points in the world, (N, 3) [m].
        mask: :func:`proximal_mask` of the points' links, (N, nv).
        forces: World forces, (N, 3) [N].
        couples: World couples, (N, 3) [N*m].
        follower: Which loads turn with the body, (N,) bool; ``None``: none.
        stiffness: Also return :math:`\partial \tau / \partial q`.

    Returns:
        ``(tau, dtau_dq)``: (nv,) [N*m] and (nv, nv) [N*m/rad] (or ``None``).
    """
    moment, axis = J[:3].T, J[3:].T  # (nv, 3)
    weight = mask[:, :, None]
    axes = axis[None] * weight  # (N, nv, 3): a_j of the coordinates that move load i
    # v_j = a_j x p + m_j, the velocity of the point; a x p = a^T hat(p) in row form.
    velocity = (axis @ hat(points) + moment) * weight  # (N, nv, 3)
    tau = np.einsum("njk,nk->j", velocity, forces) + np.einsum("njk,nk->j", axes, couples)
    if not stiffness:
        return tau, None
    n_loads, nv = mask.shape
    # X_f[m, j] = v_m . (f x a_j), X_c[m, j] = a_m . (c x a_j), summed over loads.
    stack_axes = np.transpose(axes, (1, 0, 2)).reshape(nv, 3 * n_loads)
    x_force = np.transpose(velocity @ hat(forces), (1, 0, 2)).reshape(nv, 3 * n_loads)
    x_couple = np.transpose(axes @ hat(couples), (1, 0, 2)).reshape(nv, 3 * n_loads)
    X_f = x_force @ stack_axes.T
    X_c = x_couple @ stack_axes.T
    X_f += X_c
    dtau = np.where(_lower(nv), X_f, X_f.T - X_c.T)
    if follower is not None and np.any(follower):
        # A follower load turns with the body: d(R f)/dq_j = a_j x (R f).
        keep = np.repeat(follower, 3)
        dtau -= x_force[:, keep] @ stack_axes[:, keep].T + x_couple[:, keep] @ stack_axes[:, keep].T
    return tau, dtau
