r"""Equilibrium residual of the PRB chain and its tangent, both in O(n) time and memory.

Residual (:mod:`models.statics` states it in full): elastic and tendon terms per joint, minus the
generalized force of the point loads. For coordinate :math:`m` (world axis :math:`a_m`, moment
:math:`m_m = o_m \times a_m` about the origin) the loads distal to it give

.. math::

    \tau_m = a_m \cdot \Gamma_k + m_m \cdot F_k = a_m \cdot (\Gamma_k - o_k \times F_k),

with :math:`F_k` and :math:`\Gamma_k` the sums of the forces and of their moments about the
world origin over the loads on links :math:`\ge k` (suffix sums, no (loads x coordinates)
array). The tangent is returned as a :class:`models.tangent.StructuredTangent`. Its load part
(the geometric stiffness of :func:`models.kinematics.wrench_torques`) has, for joint blocks
:math:`j < m` and :math:`j > m` respectively,

.. math::

    \frac{\partial \tau_m}{\partial q_j} = a_j \cdot X_m, \qquad
    \frac{\partial \tau_m}{\partial q_j} = a_m \cdot Y_j + m_m \cdot Z_j,

with, over the dead loads distal to :math:`m`, :math:`X_m = (G - \mathrm{tr}\,G\, I) a_m + m_m
\times F + a_m \times C` (:math:`G = \sum p f^T`, :math:`C` the couples), and over all loads
distal to :math:`j`, :math:`Y_j = (G - \mathrm{tr}\,G\, I) a_j + m_j \times F` less the follower
loads' :math:`(G_f^T - \mathrm{tr}\,G_f\, I) a_j + C_f \times a_j`, and :math:`Z_j = -F_f \times
a_j`. The tendon-friction tangent couples each joint to all proximal ones through one column
per tendon.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache

import numpy as np

from .chain import PRBChain
from .kinematics import LinkFrames, chain_frames, cross, hat
from .loads import PointLoad
from .strain import joint_strain
from .tangent import StructuredTangent
from .tendons import TendonRouting, TendonState

__all__ = ["Assembler", "Evaluation", "Problem"]


@dataclass
class Problem:
    """Validated inputs of one solve.

    The point-force arrays hold the user's loads first, then (with gravity) the weight of every
    link at its centre, so that gravity shares the load machinery and its stiffness.
    """

    tensions: np.ndarray
    loads: tuple[PointLoad, ...]
    load_arc_lengths: np.ndarray  # of the user's loads [m]
    gravity: np.ndarray | None
    forces: np.ndarray  # (N, 3) [N]
    couples: np.ndarray  # (N, 3) [N*m]
    follower: np.ndarray  # (N,) bool
    load_links: np.ndarray  # link carrying each point, (N,) int (-1: base stub, no effect)
    load_along: np.ndarray  # distance of each point from its link's origin along the link [m]
    n_links: int  # of the chain
    #: Joint stiffness to use instead of the chain's, (n_links, 3) [N*m/rad]; e.g. the joint
    #: whose segment is partly inside an introducer is stiffer (models.simulator).
    joint_stiffness: np.ndarray | None = None

    def __post_init__(self) -> None:
        links = np.asarray(self.load_links)
        body = np.flatnonzero(links >= 0)
        #: Loads on the body (a load on the base stub goes into the clamp), most distal first.
        self.order = body[np.argsort(-links[body], kind="stable")]
        # count_distal[k]: number of loads on links >= k; suffix sums over links >= k are then
        # prefix sums over `order` read at these counts.
        self.count_distal = np.searchsorted(
            -links[self.order], -np.arange(self.n_links), side="right"
        )
        follower = self.follower[self.order]
        self.has_follower = bool(follower.any())
        #: Whether the loads derive from a potential (then the tangent is symmetric): dead
        #: forces do; follower loads and dead couples (a fixed world moment does no
        #: path-independent work under finite rotations) do not.
        self.has_couples = bool(self.couples[self.order].any())
        self.conservative = not self.has_follower and not self.has_couples

    def scaled(self, factor: float) -> Problem:
        """The same problem with tensions, loads and gravity scaled by ``factor``."""
        return replace(
            self,
            tensions=factor * self.tensions,
            forces=factor * self.forces,
            couples=factor * self.couples,
        )


@dataclass
class Evaluation:
    """Residual (and optionally tangent) at one configuration."""

    residual: np.ndarray  # (nv,) [N*m]
    tangent: StructuredTangent | None
    scale: float  # magnitude of the torques that balance, for the relative tolerance [N*m]
    #: Smallest tendon segment length over its rest length [-]: at 0 a joint bends so far
    #: that the inner side of the bend has no length left (curvature 1 / offset); the tendon
    #: model, and the catheter, end there. 1 without tendons.
    tendon_clearance: float = 1.0
    #: :math:`\partial r / \partial T`, (nv, n_tendons) [N*m/N], if asked for
    #: (:func:`tension_columns`); the residual is linear in the proximal tensions.
    tension_jacobian: np.ndarray | None = None


@cache
def _lower_triangle(d: int) -> np.ndarray:
    """Boolean lower triangle, diagonal included, of a (d, d) block."""
    return np.tri(d, dtype=bool)


def tension_columns(dpsi: np.ndarray, tendons: TendonState) -> np.ndarray:
    r"""Derivative of the residual by the proximal tensions, (nv, n_tendons).

    :math:`\partial r / \partial T_j = A^T (w_j\, \partial \ell_j / \partial \psi)`, with
    :math:`A` the strain Jacobians ``dpsi`` (n_links, 3, dof) and :math:`w_j` the friction
    attenuation of ``tendons`` (:func:`models.tendons.tendon_state`).
    """
    weighted = tendons.attenuation[..., None] * tendons.gradients
    columns = np.einsum("kci,jkc->jki", dpsi, weighted)
    return columns.reshape(len(tendons.gradients), -1).T


def _tendon_clearance(chain: PRBChain, axial: np.ndarray | None) -> float:
    r"""Smallest :math:`\beta / h` of the tendon segments (:func:`models.tendons.tendon_state`).

    :math:`\beta = h + \rho \cdot \psi` is the length of a tendon segment along the link
    axis: it reaches 0 when the joint bends by :math:`h / |r|`, a curvature of one over the
    channel's offset, where the inner side of the bend has no length left.
    """
    if axial is None or not axial.size:
        return 1.0
    ratio = axial / chain.segment_lengths
    return min(float(ratio.min(where=chain.tendon_crosses, initial=np.inf)), 1.0)


class Assembler:
    """Evaluates the equilibrium residual and tangent of a chain (no Pinocchio data needed)."""

    def __init__(self, chain: PRBChain) -> None:
        self.chain = chain
        self._routing = TendonRouting(chain)

    def evaluate(
        self,
        q: np.ndarray,
        problem: Problem,
        tangent: bool,
        kinematics: tuple[np.ndarray, LinkFrames] | None = None,
        tension_jacobian: bool = False,
    ) -> Evaluation:
        r"""Residual at ``q`` and, if asked, the tangent as a structured matrix.

        ``kinematics``: the joint axes (n_links, dof, 3) and link frames at ``q``, if the
        caller has them already (:func:`models.kinematics.chain_frames`).
        ``tension_jacobian``: also return :math:`\partial r / \partial T` (from the strain
        and tendon terms the residual computes anyway).
        """
        chain = self.chain
        n, d = chain.n_links, chain.dof_per_joint
        psi, dpsi, d2psi = joint_strain(q.reshape(n, d), order=2 if tangent else 1)
        assert dpsi is not None  # order >= 1
        tendons = self._routing.state(psi, second_order=tangent)
        tension = problem.tensions[:, None] * tendons.attenuation  # (nt, n)
        clearance = _tendon_clearance(chain, tendons.axial)
        stiffness = (
            chain.joint_stiffness if problem.joint_stiffness is None else problem.joint_stiffness
        )
        elastic = stiffness * psi
        tendon_grad = np.einsum("jk,jkc->kc", tension, tendons.gradients)
        g_psi = elastic + tendon_grad  # dV/dpsi (n, 3)
        residual = np.einsum("kci,kc->ki", dpsi, g_psi).reshape(-1)
        scale = max(float(np.abs(elastic).max()), float(np.abs(tendon_grad).max(initial=0.0)))
        lower_left, lower_right = [], []
        upper_left, upper_right = [], []
        blocks = None
        if tangent:
            assert tendons.hessians is not None and d2psi is not None  # order 2 asked for
            h_psi = np.einsum("jk,jkab->kab", tension, tendons.hessians)
            h_psi.reshape(n, 9)[:, ::4] += stiffness  # the diagonals (a view)
            blocks = dpsi.transpose(0, 2, 1) @ h_psi @ dpsi
            blocks += np.einsum("kc,kcij->kij", g_psi, d2psi)
            if tendons.wrap_gradients is not None:
                pull, wrap = self._friction_generators(tendons, tension, dpsi)
                # d r_k / d q_i = -sum_j mu_j T_jk C_ki (A_k^T dl_jk)(A_i^T dw_ji)^T, with
                # C_ki = 1 for i < k (below the diagonal blocks) and 1/2 for i = k.
                blocks -= 0.5 * np.einsum("jka,jkb->kab", pull, wrap)
                lower_left.append(-np.transpose(pull, (1, 2, 0)))
                lower_right.append(np.transpose(wrap, (1, 2, 0)))
        symmetric = tendons.wrap_gradients is None
        if len(problem.order):
            axes, frames = chain_frames(chain, q) if kinematics is None else kinematics
            tau, generators = self._load_terms(axes, frames, problem, tangent)
            residual = residual - tau
            scale = max(scale, float(np.abs(tau).max()))
            symmetric = symmetric and problem.conservative
            if tangent:
                assert blocks is not None and generators is not None
                X, Y, Z, axes, moments, within = generators
                blocks -= within
                lower_left.append(-X)
                lower_right.append(axes)
                upper_left.append(axes)
                upper_right.append(-Y)
                if Z is not None:
                    upper_left.append(moments)
                    upper_right.append(-Z)
        columns = None
        if tension_jacobian:
            columns = (
                tension_columns(dpsi, tendons) if problem.tensions.size else np.zeros((n * d, 0))
            )
        if not tangent:
            return Evaluation(residual, None, scale, clearance, columns)
        assert blocks is not None

        def stack(parts: list[np.ndarray]) -> np.ndarray:
            # One part is used as it is (the tangent's generators are never written to).
            if len(parts) == 1:
                return parts[0]
            return np.concatenate(parts, axis=2) if parts else np.zeros((n, d, 0))

        structured = StructuredTangent(
            blocks,
            stack(lower_left),
            stack(lower_right),
            stack(upper_left),
            stack(upper_right),
            symmetric,
        )
        return Evaluation(residual, structured, scale, clearance, columns)

    def _friction_generators(self, tendons, tension, dpsi):  # noqa: ANN001, ANN202
        """Per tendon: the pull on each coordinate and the wrap-angle rate, (nt, n, d) each."""
        mu = self.chain.tendon_friction
        pull = np.einsum("kci,jkc->jki", dpsi, tendons.gradients)
        pull *= (mu[:, None] * tension)[..., None]
        wrap = np.einsum("kci,jkc->jki", dpsi, tendons.wrap_gradients)
        return pull, wrap

    def _load_terms(self, axes, frames: LinkFrames, problem: Problem, tangent: bool):  # noqa: ANN001, ANN202
        """Generalized load force (nv,) and, with ``tangent``, the generators of its derivative.

        Generators per joint block: X (n, d, 3), Y (n, d, 3), Z (n, d, 3) or None, the axes and
        moments (n, d, 3), and the within-block part of the derivative (n, d, d).
        """
        chain = self.chain
        n, d = chain.n_links, chain.dof_per_joint
        order = problem.order
        link = problem.load_links[order]
        rotation = frames.rotations[link]
        points = frames.origins[link] + problem.load_along[order, None] * rotation[:, :, 2]
        forces, couples = problem.forces[order], problem.couples[order]
        follower = problem.follower[order]
        if problem.has_follower:
            turned = np.einsum("nij,nj->ni", rotation, forces)
            forces = np.where(follower[:, None], turned, forces)
            turned = np.einsum("nij,nj->ni", rotation, couples)
            couples = np.where(follower[:, None], turned, couples)
        counts = problem.count_distal

        def distal(values: np.ndarray) -> np.ndarray:
            """Sums over the loads on links >= k, for every block k: (n, ...)."""
            cumulative = np.zeros((len(values) + 1, *values.shape[1:]))
            np.cumsum(values, axis=0, out=cumulative[1:])
            return cumulative[counts]

        columns = [forces, cross(points, forces) + couples]
        if tangent:
            outer = (points[:, :, None] * forces[:, None, :]).reshape(-1, 9)  # p f^T
            columns += [outer, couples]
            if problem.has_follower:  # the same sums over the follower loads alone
                follow = follower[:, None]
                columns += [np.where(follow, outer, 0.0), np.where(follow, forces, 0.0)]
                columns.append(np.where(follow, couples, 0.0))
        sums = distal(np.concatenate(columns, axis=1))
        force_sum, moment_sum = sums[:, 0:3], sums[:, 3:6]
        # tau = a . (moment about the origin) + (o x a) . F = a . (moment about the joint).
        origins = frames.origins
        tau = np.einsum("kdc,kc->kd", axes, moment_sum - cross(origins, force_sum)).reshape(-1)
        if not tangent:
            return tau, None
        outer_all = sums[:, 6:15].reshape(n, 3, 3)
        couple_all = sums[:, 15:18]
        # X, Y and Z of the module docstring are linear in the axes with one 3x3 map per block,
        # in row form v -> v @ M: (G - tr G I) v is v @ (G^T - tr G I), (o x v) x F is
        # v @ ((o . F) I - F o^T) and v x c is v @ hat(c). Built per block (n of them), then
        # one product with the axes, instead of per-coordinate cross products.
        dead = outer_all.transpose(0, 2, 1) - force_sum[:, :, None] * origins[:, None, :]
        diagonal = np.einsum("kc,kc->k", origins, force_sum) - sums[:, 6:15:4].sum(axis=1)
        dead.reshape(n, 9)[:, ::4] += diagonal[:, None]
        if problem.has_follower:
            outer_follow = sums[:, 18:27].reshape(n, 3, 3)
            force_follow, couple_follow = sums[:, 27:30], sums[:, 30:33]
            trace_follow = np.trace(outer_follow, axis1=1, axis2=2)
            # X over the dead loads only: all loads less the followers.
            map_x = dead - outer_follow.transpose(0, 2, 1)
            map_x += force_follow[:, :, None] * origins[:, None, :]
            map_x += hat(couple_all - couple_follow)
            shift = trace_follow - np.einsum("kc,kc->k", origins, force_follow)
            map_x.reshape(n, 9)[:, ::4] += shift[:, None]
            map_y = dead - outer_follow
            map_y += hat(couple_follow)
            map_y.reshape(n, 9)[:, ::4] += trace_follow[:, None]
            X, Y, Z = axes @ map_x, axes @ map_y, axes @ hat(force_follow)
            moments = cross(origins[:, None], axes)  # o x a, (n, d, 3)
        elif problem.has_couples:
            X, Y, Z = axes @ (dead + hat(couple_all)), axes @ dead, None
            moments = None
        else:  # point forces alone (contacts, gravity): X = Y
            X = Y = axes @ dead
            Z = moments = None
        # Within one joint block the coordinates are ordered: lower triangle from X, strict
        # upper from Y and Z.
        axes_t = axes.transpose(0, 2, 1)
        lower = X @ axes_t
        # With X = Y the strict upper part is the transpose of the lower one's (the same sums).
        upper = lower.transpose(0, 2, 1) if X is Y else axes @ Y.transpose(0, 2, 1)
        if Z is not None:
            upper += moments @ Z.transpose(0, 2, 1)
        within = np.where(_lower_triangle(d), lower, upper)
        return tau, (X, Y, Z, axes, moments, within)
