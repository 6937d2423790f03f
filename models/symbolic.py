r"""CasADi symbolic expressions of the PRB chain: kinematics, strains, tendons and equilibrium.

The ``pin`` wheel ships without ``pinocchio.casadi``, so optimization problems written in CasADi
(contact estimation with continuous contact locations, steering) need the chain's kinematics and
statics as CasADi expressions. This module writes them once, in SX, and mirrors the numeric code
term by term; ``tests/test_symbolic.py`` checks that the two agree.

Kinematics (the URDF of :mod:`models.urdf`, as Pinocchio reads it). Link :math:`k` sits at the
end of link :math:`k-1`, :math:`\lambda_{k-1}` along its axis (:math:`\lambda_{-1}` = the arc
length of joint 0), and turns by :math:`R_x(q_{k,1}) R_y(q_{k,2}) R_z(q_{k,3})`:

.. math::

    o_k = o_{k-1} + \lambda_{k-1} R_{k-1} e_3, \qquad
    R_k = R_{k-1} R_x(q_{k,1}) R_y(q_{k,2}) R_z(q_{k,3}),

with :math:`o_{-1} = 0`, :math:`R_{-1} = I`, and the offsets :math:`\lambda` of
:attr:`models.PRBChain.joint_offsets` (the URDF writes them exactly, so that the expressions
equal Pinocchio's model of the chain). A backbone point at arc length :math:`s` on link
:math:`k` (joint at :math:`s_k`) is :math:`p = o_k + (s - s_k) R_k e_3`; on the fixed base stub
(:math:`s < s_0`, link ``-1``) it is :math:`s e_3` (:meth:`models.LinkFrames.points`).

Statics (:mod:`models.statics`). With the strains :math:`\psi_k = 2 \mathrm{vec}(Q_x Q_y Q_z)`
(:mod:`models.strain`), tendon segment lengths :math:`\ell_{jk}` and capstan tensions
:math:`T_{jk}(q)` (:mod:`models.tendons`), the residual is the virtual work per coordinate,

.. math::

    r(q) = \nabla_q \Bigl(\tfrac12 \sum_k \psi_k^T K_k \psi_k
        + \sum_{jk} \bar T_{jk} \ell_{jk} - \sum_c p_c \cdot f_c\Bigr)\Big|_{\bar T = T(q)}
        - \sum_c J_{\omega,c}^T m_c,

where :math:`\bar T` and :math:`f_c` are held constant while differentiating (a gradient of the
work of fixed forces is the transposed Jacobian: :math:`\nabla_q (p \cdot f) = J^T f`), gravity
adds the link weights :math:`m_k g` at the link centres as forces, and :math:`J_{\omega,c}` has
the world joint axes of the coordinates proximal to contact :math:`c` as columns.

Supported: chains with and without torsion, helical tendon channels, channel friction (the
capstan model of :mod:`models.tendons` is a closed-form function of :math:`q`, reproduced
exactly, including its smoothing constant), gravity (lumped link weights), and point forces and
moments at any arc length, in the base frame or following their link
(:class:`models.PointLoad` ``follower``; such a load is rotated into the base frame after the
differentiation, so the Jacobian of the residual carries its load stiffness). Not represented:
curvatures as functions of a continuous arc length (the interpolation weights are taken
constant at given arc lengths, as the numeric code evaluates them), and what the numeric model
itself leaves out (friction of a released tendon, see :mod:`models.tendons`).

Discrete link assignment. Which rigid link carries an arc length is a discrete choice, so every
function of arc lengths is built for a fixed assignment ``links`` (one link index per point,
``-1`` for the base stub, from :meth:`SymbolicChain.links_at` or
:meth:`models.PRBChain.link_index`). Within the assignment the arc lengths are continuous inputs;
a point taken beyond its link's ends lies on the straight extension of that link, not on the
backbone, so an optimizer must bound each arc length by :meth:`SymbolicChain.arc_length_bounds`.

Example:
    >>> import casadi as ca
    >>> from models import presets
    >>> from models.symbolic import SymbolicChain
    >>> chain = presets.yaftian().discretize(20)
    >>> sym = SymbolicChain(chain)
    >>> links = sym.links_at([0.03])
    >>> residual = sym.residual_function(links)  # (q, tensions, forces, arc_lengths) -> r
    >>> q = ca.SX.sym("q", chain.nv)
    >>> tip = sym.tip_position(q)  # an SX expression of q
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from ._validation import finite_array
from .chain import PRBChain
from .exceptions import ParameterError
from .loads import PointLoad, check_loads
from .tendons import _WRAP_EPS

__all__ = ["SymbolicChain"]

#: Any CasADi matrix type a caller may pass for q (numeric DM is converted and validated).
_Symbolic = ca.SX | ca.MX
#: A link index per point (-1: the base stub), a sequence or an integer array.
Links = Sequence[int] | np.ndarray


class SymbolicChain:
    """CasADi functions of one PRB chain, built once in SX.

    Attributes:
        chain: The numeric chain this mirrors.
        nv: Number of joint coordinates.
        n_links: Number of rigid links.
        frames: ``Function`` ``q -> (origins (3, n_links) [m], rotations (3, 3 n_links))``;
            block ``k`` of ``rotations`` is the rotation link ``k`` to base.
        strain: ``Function`` ``q -> psi (3, n_links)`` [rad], the joint strains.
        segment_tensions: ``Function`` ``(q, tensions (n_tendons,)) -> (n_tendons, n_links)``
            [N], the capstan tension of each tendon at each segment midpoint (0 where it does
            not run).
        joint_torques: ``Function`` ``(q, tensions) -> (nv,)`` [N*m], the elastic plus tendon
            part of the residual.
        tip: ``Function`` ``q -> (tip_position (3,) [m], tip_rotation (3, 3))``.

    Args:
        chain: The PRB chain.

    Raises:
        ParameterError: If ``chain`` is not a :class:`models.PRBChain`.
    """

    def __init__(self, chain: PRBChain) -> None:
        if not isinstance(chain, PRBChain):
            raise ParameterError(f"chain: expected a PRBChain, got {type(chain).__name__}")
        self.chain = chain
        self.nv = chain.nv
        self.n_links = chain.n_links
        n, n_t = chain.n_links, chain.catheter.n_tendons
        q = ca.SX.sym("q", chain.nv)
        self._q = q
        self._tensions = tensions = ca.SX.sym("tensions", n_t)
        self._origins, self._rotations, self._axes = _forward_kinematics(chain, q)
        self._psi = psi = _joint_strains(chain, q)  # (3, n_links)
        segment_tensions = _segment_tensions(chain, psi, tensions)

        self.frames = ca.Function(
            "link_frames",
            [q],
            [ca.horzcat(*self._origins), ca.horzcat(*self._rotations)],
            ["q"],
            ["origins", "rotations"],
        )
        self.strain = ca.Function("joint_strain", [q], [psi], ["q"], ["psi"])
        self.segment_tensions = ca.Function(
            "segment_tensions",
            [q, tensions],
            [segment_tensions],
            ["q", "tensions"],
            ["segment_tensions"],
        )
        # Differentiate the stored energy and the tendon work at frozen segment tensions, then
        # put the configuration-dependent (friction) tensions back: the residual of the numeric
        # code is A^T (K psi + sum_j T_j dl_j/dpsi), not the gradient of a potential.
        frozen = ca.SX.sym("frozen_tensions", n_t, n)
        work = _elastic_energy(chain, psi) + _tendon_work(chain, psi, frozen)
        virtual_work = ca.Function("virtual_work", [q, frozen], [ca.gradient(work, q)])
        self._joint_torques = ca.densify(virtual_work(q, segment_tensions))
        self.joint_torques = ca.Function(
            "joint_torques", [q, tensions], [self._joint_torques], ["q", "tensions"], ["tau"]
        )
        last = n - 1
        tip_position = self._point(last, chain.catheter.length)
        self.tip = ca.Function(
            "tip",
            [q],
            [tip_position, self._rotations[last]],
            ["q"],
            ["tip_position", "tip_rotation"],
        )

    # ------------------------------------------------------------------ link assignments
    def links_at(self, arc_lengths: object) -> tuple[int, ...]:
        """Link carrying each arc length (``-1``: the fixed base stub), as the numeric code does.

        Args:
            arc_lengths: Arc lengths from the base, in [0, L] [m].

        Returns:
            One link index per arc length; a point exactly at a joint belongs to the distal link.

        Raises:
            ParameterError: If an arc length is not finite or outside [0, L].
        """
        s = self.chain.check_arc_lengths(arc_lengths)
        return tuple(int(k) for k in self.chain.link_index(s))

    def arc_length_bounds(self, links: Links) -> tuple[np.ndarray, np.ndarray]:
        """Arc-length interval covered by each assigned link (the bounds an optimizer needs).

        Args:
            links: Link index per point (``-1`` for the base stub).

        Returns:
            ``(lower, upper)``, each (N,) [m]: from the link's joint to the next joint (the
            tip for the last link); ``[0, s_0]`` for the base stub.

        Raises:
            ParameterError: If a link index is not an integer in [-1, n_links - 1].
        """
        links = self._check_links(links)
        joints = self.chain.joint_arc_lengths
        ends = np.concatenate([[0.0], joints, [self.chain.catheter.length]])
        index = np.asarray(links, dtype=int) + 1
        return ends[index], ends[index + 1]

    # ------------------------------------------------------------------ kinematics
    def point_function(self, links: Links) -> ca.Function:
        """Backbone positions for a fixed link assignment, continuous in the arc lengths.

        Args:
            links: Link index per point (``-1`` for the base stub), e.g. from :meth:`links_at`.

        Returns:
            ``Function`` ``(q (nv,) [rad], arc_lengths (N,) [m]) -> positions (3, N) [m]`` in
            the base frame.

        Raises:
            ParameterError: If a link index is not an integer in [-1, n_links - 1].
        """
        links = self._check_links(links)
        s = ca.SX.sym("arc_lengths", len(links))
        points = [self._point(link, s[i]) for i, link in enumerate(links)]
        return ca.Function(
            "backbone_points",
            [self._q, s],
            [ca.horzcat(*points) if points else ca.SX(3, 0)],
            ["q", "arc_lengths"],
            ["positions"],
        )

    def tangent_function(self, links: Links) -> ca.Function:
        """Unit backbone tangents of the given links (as :meth:`models.Configuration.tangents`).

        Args:
            links: Link index per point (``-1`` for the base stub), e.g. from :meth:`links_at`.

        Returns:
            ``Function`` ``q (nv,) [rad] -> tangents (3, N)`` in the base frame: the links'
            z axes (the base stub's is z).

        Raises:
            ParameterError: If a link index is not an integer in [-1, n_links - 1].
        """
        links = self._check_links(links)
        columns = [
            ca.SX(ca.DM([0.0, 0.0, 1.0])) if link < 0 else self._rotations[link][:, 2]
            for link in links
        ]
        return ca.Function(
            "backbone_tangents",
            [self._q],
            [ca.horzcat(*columns) if columns else ca.SX(3, 0)],
            ["q"],
            ["tangents"],
        )

    def link_frames(self, q: Any) -> tuple[object, list]:
        """World placements of all rigid links (what Pinocchio's forward kinematics gives).

        Args:
            q: Joint angles, (nv,) [rad]; numeric, or a CasADi SX/MX column.

        Returns:
            ``(origins, rotations)``: link origins (3, n_links) [m] and a list of the n_links
            rotations link to base (3, 3); NumPy arrays for numeric ``q``, CasADi otherwise.

        Raises:
            ParameterError: If ``q`` has the wrong shape or is not finite.
        """
        q, symbolic = self._check_q(q)
        origins, rotations = self.frames(q)
        blocks = [rotations[:, 3 * k : 3 * k + 3] for k in range(self.n_links)]
        if symbolic:
            return origins, blocks
        return np.array(origins), [np.array(block) for block in blocks]

    def positions(self, q: Any, arc_lengths: object) -> object:
        """Backbone positions in the base frame at the given arc lengths.

        Args:
            q: Joint angles, (nv,) [rad]; numeric, or a CasADi SX/MX column.
            arc_lengths: Arc lengths in [0, L] [m] (numeric: they select the links).

        Returns:
            Positions (3, N) [m]: a NumPy array for numeric ``q``, CasADi otherwise.

        Raises:
            ParameterError: On a bad ``q`` or an arc length outside [0, L].
        """
        q, symbolic = self._check_q(q)
        s = self.chain.check_arc_lengths(arc_lengths)
        out = self.point_function(self.chain.link_index(s))(q, s)
        return out if symbolic else np.array(out)

    def curvature_function(self, arc_lengths: object) -> ca.Function:
        """Body-frame curvature at fixed arc lengths, as :meth:`models.Configuration.curvatures`.

        The curvature is the joint strain over the segment length, interpolated with the
        constant weights of :meth:`models.PRBChain.curvature_weights`.

        Args:
            arc_lengths: Arc lengths in [0, L] [m].

        Returns:
            ``Function`` ``q (nv,) [rad] -> curvatures (3, N) [1/m]`` (bending u1, u2, twist u3).

        Raises:
            ParameterError: If an arc length is not finite or outside [0, L].
        """
        s = self.chain.check_arc_lengths(arc_lengths)
        weights = self.chain.curvature_weights(s)  # (N, n_links)
        lengths = ca.repmat(ca.DM(self.chain.segment_lengths).T, 3, 1)
        per_segment = self._psi / lengths  # the curvature at each joint
        return ca.Function(
            "curvatures", [self._q], [per_segment @ ca.DM(weights.T)], ["q"], ["curvatures"]
        )

    def curvatures(self, q: Any, arc_lengths: object) -> object:
        """Body-frame curvature (3, N) [1/m] at the arc lengths (:meth:`curvature_function`).

        Args:
            q: Joint angles, (nv,) [rad]; numeric, or a CasADi SX/MX column.
            arc_lengths: Arc lengths in [0, L] [m].

        Raises:
            ParameterError: On a bad ``q`` or an arc length outside [0, L].
        """
        q, symbolic = self._check_q(q)
        out = self.curvature_function(arc_lengths)(q)
        return out if symbolic else np.array(out)

    def tip_position(self, q: Any) -> object:
        """Tip position in the base frame, (3,) [m] (a CasADi column for symbolic ``q``)."""
        q, symbolic = self._check_q(q)
        out = self.tip(q)[0]
        return out if symbolic else np.array(out).reshape(3)

    def tip_rotation(self, q: Any) -> object:
        """Tip rotation, tip frame to base frame, (3, 3) (CasADi for symbolic ``q``)."""
        q, symbolic = self._check_q(q)
        out = self.tip(q)[1]
        return out if symbolic else np.array(out)

    # ------------------------------------------------------------------ statics
    def residual_function(
        self,
        links: Links,
        *,
        gravity: object = None,
        moments: bool = False,
        follower: bool | Sequence[bool] = False,
        jacobian: bool = False,
    ) -> ca.Function:
        r"""Equilibrium residual for point loads on a fixed link assignment.

        Equals the residual of :meth:`models.StaticsSolver.residual` for point loads at arc
        lengths carried by ``links``; see the module docstring for the equation.

        Args:
            links: Link index of each contact (``-1``: the fixed base stub, which takes no
                load), e.g. from :meth:`links_at`.
            gravity: Gravity acceleration in the base frame, (3,) [m/s^2]; ``None`` (or zero)
                for none. Fixed when the function is built.
            moments: Add an input of point moments.
            follower: Per contact (or one flag for all): its force and moment are given in the
                frame of its link and turn with it (:class:`models.PointLoad` ``follower``);
                otherwise they are in the base frame.
            jacobian: Add the output ``dr_dq`` (nv, nv) [N*m/rad], the tangent (with the load
                stiffness of follower loads).

        Returns:
            ``Function`` with inputs ``q`` (nv,) [rad], ``tensions`` (n_tendons,) [N] (proximal),
            ``forces`` (3, C) [N] (applied to the catheter), ``arc_lengths`` (C,) [m] and, with
            ``moments``, ``moments`` (3, C) [N*m]; outputs ``residual`` (nv,) [N*m] and, with
            ``jacobian``, ``dr_dq``. CasADi itself checks the shapes of the inputs.

        Raises:
            ParameterError: On a bad link index, gravity vector or follower flags.
        """
        links = self._check_links(links)
        count = len(links)
        followers = _check_flags(follower, count)
        q = self._q
        forces = ca.SX.sym("forces", 3, count)
        s = ca.SX.sym("arc_lengths", count)
        couples = ca.SX.sym("moments", 3, count) if moments else ca.SX.zeros(3, count)
        load_torques = self._load_torques(links, gravity)
        turned = list(zip(links, followers, strict=True))
        forces_in_base = ca.horzcat(
            *[self._turn(link, forces[:, i], moves) for i, (link, moves) in enumerate(turned)]
        )
        couples_in_base = ca.horzcat(
            *[self._turn(link, couples[:, i], moves) for i, (link, moves) in enumerate(turned)]
        )
        if count == 0:
            forces_in_base = couples_in_base = ca.SX(3, 0)
        residual = self._joint_torques - load_torques(q, s, forces_in_base, couples_in_base)
        inputs = [q, self._tensions, forces, s]
        names = ["q", "tensions", "forces", "arc_lengths"]
        if moments:
            inputs.append(couples)
            names.append("moments")
        outputs, output_names = [residual], ["residual"]
        if jacobian:
            outputs.append(ca.jacobian(residual, q))
            output_names.append("dr_dq")
        return ca.Function("equilibrium_residual", inputs, outputs, names, output_names)

    def selected_residual_function(self, count: int, *, gravity: object = None) -> ca.Function:
        """Equilibrium residual for ``count`` base-frame point forces on links given as inputs.

        The same numbers as :meth:`residual_function` (base-frame forces, no moments), but
        each contact's link is an input instead of being fixed when the function is built:
        one function serves every link assignment, so nothing is rebuilt when a contact moves
        to another link.

        Args:
            count: Number of point forces.
            gravity: Gravity acceleration in the base frame, (3,) [m/s^2], or ``None``.

        Returns:
            ``Function`` with inputs ``q`` (nv,) [rad], ``tensions`` (n_tendons,) [N],
            ``forces`` (3, C) [N], ``arc_lengths`` (C,) [m] and ``links`` (n_links + 1, C):
            each column one-hot, a 1 in row ``k + 1`` for link ``k`` (row 0: the base
            stub), see :meth:`link_selection`; outputs ``residual`` (nv,) [N*m] and the
            contacts' ``points`` (3, C) [m] and ``tangents`` (3, C).

        Raises:
            ParameterError: If ``count`` is negative or gravity is not a 3-vector.
        """
        if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 0:
            raise ParameterError(f"count: expected an integer >= 0, got {count!r}")
        g = None if gravity is None else finite_array(gravity, "gravity", [3])
        chain, q, n = self.chain, self._q, self.n_links
        forces = ca.SX.sym("forces", 3, count)
        s = ca.SX.sym("arc_lengths", count)
        weights = ca.SX.sym("links", n + 1, count)
        origins = ca.horzcat(*self._origins)  # (3, n)
        axes = ca.horzcat(*[rotation[:, 2] for rotation in self._rotations])  # (3, n)
        starts = ca.DM(chain.joint_arc_lengths).T  # (1, n)
        stub = ca.DM([0.0, 0.0, 1.0])
        points, tangents = [], []
        work = ca.SX(0.0)
        for i in range(count):
            w = weights[1:, i]
            along = s[i] - starts @ w  # distance from the link's joint [m]
            point = origins @ w + along * (axes @ w) + weights[0, i] * s[i] * stub
            points.append(point)
            tangents.append(axes @ w + weights[0, i] * stub)
            work += ca.dot(point, forces[:, i])
        if g is not None and np.any(g):
            for k in range(n):  # each link's weight at its centre, as in StaticsSolver
                centre = chain.joint_arc_lengths[k] + 0.5 * chain.link_lengths[k]
                work += chain.link_masses[k] * ca.dot(self._point(k, centre), ca.DM(g))
        residual = self._joint_torques - ca.densify(ca.gradient(work, q))
        empty = ca.SX(3, 0)
        return ca.Function(
            "selected_residual",
            [q, self._tensions, forces, s, weights],
            [
                residual,
                ca.horzcat(*points) if count else empty,
                ca.horzcat(*tangents) if count else empty,
            ],
            ["q", "tensions", "forces", "arc_lengths", "links"],
            ["residual", "points", "tangents"],
        )

    def link_selection(self, arc_lengths: object) -> np.ndarray:
        """The ``links`` input of :meth:`selected_residual_function`, (n_links + 1, C).

        Args:
            arc_lengths: Arc lengths in [0, L] [m]; each selects its link as in :meth:`links_at`.
        """
        links = np.array(self.links_at(arc_lengths), dtype=int)
        selection = np.zeros((self.n_links + 1, len(links)))
        selection[links + 1, np.arange(len(links))] = 1.0
        return selection

    def residual(
        self,
        q: object,
        tensions: object,
        loads: Sequence[PointLoad] | PointLoad = (),
        gravity: object = None,
        tangent: bool = False,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Numeric equilibrium residual from validated inputs, like :meth:`StaticsSolver.residual`.

        Builds a :meth:`residual_function` for these loads on every call: meant for checks and
        one-off evaluations; repeated evaluation should build the function once.

        Args:
            q: Joint angles, (nv,) [rad].
            tensions: Proximal tendon tensions, one per tendon, >= 0 [N].
            loads: Point loads (:class:`models.PointLoad`).
            gravity: Gravity in the base frame, (3,) [m/s^2], or ``None``.
            tangent: Also return ``dr/dq``.

        Returns:
            ``(r, H)``: residual (nv,) [N*m] and tangent (nv, nv) [N*m/rad] or ``None``.

        Raises:
            ParameterError: On bad shapes, negative tensions or arc lengths outside [0, L].
        """
        q = finite_array(q, "q", [self.nv])
        tension = self.chain.check_tensions(tensions)
        loads, s = check_loads(self.chain, loads)
        function = self.residual_function(
            self.chain.link_index(s),
            gravity=gravity,
            moments=True,
            follower=[load.follower for load in loads],
            jacobian=tangent,
        )
        forces = np.array([load.force for load in loads]).reshape(-1, 3).T
        couples = np.array([load.moment for load in loads]).reshape(-1, 3).T
        out = function(q, tension, forces, s, couples)
        if not tangent:
            return np.array(out).reshape(-1), None
        return np.array(out[0]).reshape(-1), np.array(out[1])

    # ------------------------------------------------------------------ internals
    def _point(self, link: int, arc_length: Any) -> ca.SX:
        """Backbone point at ``arc_length`` on ``link`` (extrapolated beyond the link's ends)."""
        if link < 0:
            return ca.vertcat(0.0, 0.0, arc_length)
        along = arc_length - self.chain.joint_arc_lengths[link]
        return self._origins[link] + along * self._rotations[link][:, 2]

    def _load_torques(self, links: tuple[int, ...], gravity: object) -> ca.Function:
        """``(q, arc_lengths, forces, moments) -> J^T f + J_w^T m`` (+ weights) [N*m].

        Forces and moments are base-frame inputs, so the gradient of the work holds them
        constant, as virtual work requires; a follower load is rotated into the base frame
        only after this function is built, which adds its load stiffness to the tangent.
        """
        g = None if gravity is None else finite_array(gravity, "gravity", [3])
        chain, q, count = self.chain, self._q, len(links)
        s = ca.SX.sym("arc_lengths", count)
        forces = ca.SX.sym("forces", 3, count)
        couples = ca.SX.sym("moments", 3, count)
        work = ca.SX(0.0)
        for i, link in enumerate(links):
            work += ca.dot(self._point(link, s[i]), forces[:, i])
        if g is not None and np.any(g):
            # The numeric solver lumps each link's mass at the link centre (StaticsSolver.problem).
            for k in range(self.n_links):
                centre = chain.joint_arc_lengths[k] + 0.5 * chain.link_lengths[k]
                work += chain.link_masses[k] * ca.dot(self._point(k, centre), ca.DM(g))
        torques = ca.densify(ca.gradient(work, q))
        for i, link in enumerate(links):
            if link >= 0:
                # A moment does work on the angular velocity: the world axes of the proximal
                # coordinates.
                end = (link + 1) * chain.dof_per_joint
                torques[:end] += self._axes[:, :end].T @ couples[:, i]
        return ca.Function("load_torques", [q, s, forces, couples], [torques])

    def _turn(self, link: int, vector: ca.SX, follower: bool) -> ca.SX:
        """A load vector in the base frame: rotated by its link's rotation if it follows it."""
        if not follower or link < 0:
            return vector  # the base stub does not turn
        return self._rotations[link] @ vector

    def _check_links(self, links: object) -> tuple[int, ...]:
        values = np.atleast_1d(np.asarray(links))
        if values.ndim != 1 or (values.size and values.dtype.kind not in "iu"):
            raise ParameterError(
                f"links: expected a 1-D sequence of link indices (integers), got {links!r}"
            )
        bad = (values < -1) | (values >= self.n_links)
        if np.any(bad):
            raise ParameterError(
                f"links: indices must lie in [-1, {self.n_links - 1}] (-1 = base stub), "
                f"got {int(values[bad][0])}"
            )
        return tuple(int(k) for k in values)

    def _check_q(self, q: Any) -> tuple[Any, bool]:
        """Return ``(q, symbolic)``: a CasADi column passes (shape checked), else validated."""
        if isinstance(q, _Symbolic):
            if q.shape != (self.nv, 1):
                raise ParameterError(f"q: expected a ({self.nv}, 1) CasADi column, got {q.shape}")
            return q, True
        if isinstance(q, ca.DM):
            q = np.array(q).reshape(-1)
        return finite_array(q, "q", [self.nv]), False


# ---------------------------------------------------------------------- expression builders
def _forward_kinematics(chain: PRBChain, q: ca.SX) -> tuple[list[ca.SX], list[ca.SX], ca.SX]:
    """Link origins, rotations and the world axis of every coordinate, as in the URDF.

    Rotations are updated column by column: an elementary rotation ``R Rx(a)`` changes only
    columns 1 and 2 of ``R`` (and so on), which keeps the graph smaller than 3x3 products, and
    the world axis of a revolute coordinate is the column of its own axis, which it leaves
    unchanged.
    """
    d = chain.dof_per_joint
    columns = [ca.SX(ca.DM(unit)) for unit in np.eye(3)]
    origin = ca.SX.zeros(3)
    origins, rotations, axes = [], [], []
    for k in range(chain.n_links):
        # Joint k sits where link k-1 ends (the first one on the base, at the first midpoint);
        # the URDF writes the same offsets exactly.
        origin = origin + float(chain.joint_offsets[k]) * columns[2]
        for a in range(d):
            angle = q[k * d + a]
            cos, sin = ca.cos(angle), ca.sin(angle)
            axes.append(columns[a])
            # R R_a(angle): the two columns other than `a` rotate about it (right-handed).
            i, j = (a + 1) % 3, (a + 2) % 3
            columns[i], columns[j] = (
                cos * columns[i] + sin * columns[j],
                cos * columns[j] - sin * columns[i],
            )
        origins.append(origin)
        rotations.append(ca.horzcat(*columns))
    return origins, rotations, ca.horzcat(*axes)


def _quaternion_product(p: tuple, r: tuple) -> tuple:
    """Hamilton product of quaternions given as (w, x, y, z); components may be rows of many."""
    pw, px, py, pz = p
    rw, rx, ry, rz = r
    return (
        pw * rw - px * rx - py * ry - pz * rz,
        pw * rx + px * rw + py * rz - pz * ry,
        pw * ry - px * rz + py * rw + pz * rx,
        pw * rz + px * ry - py * rx + pz * rw,
    )


def _joint_strains(chain: PRBChain, q: ca.SX) -> ca.SX:
    """Strain psi = 2 vec(Q_x Q_y Q_z) of every joint (:mod:`models.strain`), (3, n_links).

    Vectorized over the joints: each quaternion component is a column of all joints.
    """
    n, d = chain.n_links, chain.dof_per_joint
    half = 0.5 * ca.reshape(q, d, n)  # column k: the angles of joint k
    zero = ca.SX.zeros(1, n)
    quaternion = (ca.SX.ones(1, n), zero, zero, zero)
    for a in range(d):
        factor = [ca.cos(half[a, :]), zero, zero, zero]
        factor[1 + a] = ca.sin(half[a, :])
        quaternion = _quaternion_product(quaternion, tuple(factor))
    return 2.0 * ca.vertcat(*quaternion[1:])


def _elastic_energy(chain: PRBChain, psi: ca.SX) -> ca.SX:
    """Stored energy 1/2 sum_k psi_k^T K_k psi_k [J] (K diagonal)."""
    return 0.5 * ca.sum1(ca.sum2(ca.DM(chain.joint_stiffness.T) * psi * psi))


def _tendon_segment_lengths(chain: PRBChain, j: int, psi: ca.SX) -> ca.SX:
    """Path lengths of tendon j over the segments it runs through, (1, m) [m].

    Per segment, |h e3 + psi x r + h omega e3 x r| with r the channel offset in the joint frame.
    """
    crossed = np.nonzero(chain.tendon_crosses[j])[0]
    h = chain.segment_lengths[crossed][:, None]
    offsets = chain.tendon_offsets[j, crossed]  # (m, 3)
    e3 = np.array([0.0, 0.0, 1.0])
    # The part that does not depend on q: the straight segment and the helix's own advance.
    constant = h * e3 + h * chain.tendon_angle_rates[j, crossed][:, None] * np.cross(e3, offsets)
    vectors = ca.DM(constant.T) + ca.cross(psi[:, crossed.tolist()], ca.DM(offsets.T))
    return ca.sqrt(ca.sum1(vectors * vectors))


def _tendon_work(chain: PRBChain, psi: ca.SX, tensions: ca.SX) -> ca.SX:
    """Sum over tendons and the segments they run through of T_jk l_jk [J]."""
    work = ca.SX(0.0)
    for j in range(chain.catheter.n_tendons):
        crossed = np.nonzero(chain.tendon_crosses[j])[0].tolist()
        work += ca.dot(tensions[j, crossed], _tendon_segment_lengths(chain, j, psi))
    return work


def _segment_tensions(chain: PRBChain, psi: ca.SX, proximal: ca.SX) -> ca.SX:
    """Capstan tensions at the segment midpoints, (n_tendons, n_links) [N].

    T_jk = T_j0 exp(-mu_j (sum_{i<k} w_ji + w_jk / 2)) with the smoothed wrap angle of
    :func:`models.tendons.tendon_state` (same smoothing constant, so the same numbers).
    """
    out = ca.SX.zeros(chain.catheter.n_tendons, chain.n_links)
    for j, mu in enumerate(chain.tendon_friction):
        crossed = np.nonzero(chain.tendon_crosses[j])[0]
        if mu == 0.0:
            out[j, crossed.tolist()] = ca.repmat(proximal[j], 1, len(crossed))
            continue
        # The helix's own turning per segment: h |r| omega^2 (curvature of a helix times h).
        helix_bend = (
            chain.segment_lengths[crossed]
            * np.sqrt(chain.tendon_offset_squares[j, crossed])
            * chain.tendon_angle_rates[j, crossed] ** 2
        )
        bend = psi[0, crossed.tolist()] ** 2 + psi[1, crossed.tolist()] ** 2
        wrap = ca.sqrt(bend + ca.DM(helix_bend**2 + _WRAP_EPS**2).T) - _WRAP_EPS
        out[j, crossed.tolist()] = proximal[j] * ca.exp(-mu * (ca.cumsum(wrap) - 0.5 * wrap))
    return out


def _check_flags(follower: object, count: int) -> list[bool]:
    """One follower flag per contact from a single flag or a sequence of ``count`` flags."""
    if isinstance(follower, bool | np.bool_):
        return [bool(follower)] * count
    flags = list(np.atleast_1d(np.asarray(follower, dtype=object)))
    if len(flags) != count or not all(isinstance(f, bool | np.bool_) for f in flags):
        raise ParameterError(
            f"follower: expected one flag or {count} flags (one per contact), got {follower!r}"
        )
    return [bool(f) for f in flags]
