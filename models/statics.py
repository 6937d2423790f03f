r"""Large-deflection statics of the PRB chain, and the equilibrium it returns.

Equilibrium (residual in joint space, :math:`q` the revolute angles, :math:`\psi(q)` the joint
strains of :mod:`models.strain`):

.. math::

    r(q) = A(q)^T \Bigl(K \psi + \sum_j T_j\, \partial \ell_j / \partial \psi\Bigr)
           + g(q) - \sum_c J_c(q)^T w_c = 0,

with :math:`A = \partial \psi / \partial q`, :math:`\ell_j` the tendon path lengths and
:math:`T_j` the segment tensions (:mod:`models.tendons`), :math:`g` the generalized gravity
(Pinocchio) and :math:`w_c` the external point loads (:mod:`models.kinematics`). Newton's method
solves it with the exact tangent :math:`H = \partial r / \partial q` (elastic, tendon-geometric,
friction, gravity and load-stiffness terms), a backtracking line search on :math:`|r|`, and load
continuation when a full step from the initial guess fails. A warm-started solve first tries
chord steps with the previous factorization of :math:`H`. The implicit function theorem gives the
sensitivities at the solution from one factorization of :math:`H`:

.. math::

    \frac{dq}{dw_c} = H^{-1} J_c^T, \qquad
    \frac{dq}{dT} = -H^{-1} \frac{\partial r}{\partial T}, \qquad
    \frac{dq}{ds_c} = H^{-1} \Bigl(\frac{\partial J_c}{\partial s_c}\Bigr)^T f_c .
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import scipy.linalg
import scipy.linalg.lapack

from ._validation import finite_array, positive_float
from .chain import PRBChain
from .configuration import Configuration
from .exceptions import ConvergenceError, ParameterError
from .kinematics import proximal_mask, wrench_torques
from .loads import PointLoad, check_loads
from .strain import joint_strain
from .tendons import tendon_state

__all__ = ["Equilibrium", "StaticsSolver", "tension_jacobian"]

#: A chord step is accepted when it reduces |r| by at least this factor ...
_CHORD_ACCEPT = 0.5
#: ... and triggers a fresh tangent when it reduces |r| by less than this (slow contraction).
_CHORD_REFRESH = 0.01
#: Largest change of one joint angle in one Newton step [rad]; per-joint bends of a sensible
#: discretization are far smaller, so this only tames the first steps of a hard solve.
_MAX_JOINT_STEP = 0.2
#: Smallest line-search step before Newton gives up on the current continuation step.
_MIN_STEP = 1e-4


@dataclass
class _Problem:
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
    load_mask: np.ndarray  # proximal_mask of each point's link, (N, nv) float
    load_joint_ids: list[int]  # Pinocchio joint id of each point's link (base stub: joint 0)
    load_along: np.ndarray  # distance of each point from its link's origin along the link [m]

    def scaled(self, factor: float) -> _Problem:
        """The same problem with tensions, loads and gravity scaled by ``factor``."""
        return replace(
            self,
            tensions=factor * self.tensions,
            forces=factor * self.forces,
            couples=factor * self.couples,
        )


@dataclass
class _Evaluation:
    """Residual (and optionally tangent) at one configuration."""

    residual: np.ndarray
    tangent: np.ndarray | None
    scale: float  # magnitude of the torques that balance, for the relative tolerance [N*m]


def _lu_factor(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """LU factorization by LAPACK getrf (scipy's wrapper costs more than the solve itself)."""
    lu, piv, info = scipy.linalg.lapack.dgetrf(matrix)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular tangent (getrf info {info})")
    return lu, piv


def _lu_solve(factor: tuple[np.ndarray, np.ndarray], rhs: np.ndarray) -> np.ndarray:
    """Solve with a factorization of :func:`_lu_factor`."""
    x, info = scipy.linalg.lapack.dgetrs(factor[0], factor[1], rhs)
    if info != 0:
        raise np.linalg.LinAlgError(f"getrs failed (info {info})")
    return x


class _Assembler:
    """Evaluates the equilibrium residual and tangent; owns a Pinocchio model copy and data."""

    def __init__(self, chain: PRBChain) -> None:
        import pinocchio as pin

        self._pin = pin
        self.chain = chain
        self.data = chain.scratch_data()
        n, d = chain.n_links, chain.dof_per_joint
        self._stiffness = chain.joint_stiffness[:, None, :]  # for K psi
        # Friction coupling weights: the wrap angle of segment i counts fully in every segment
        # distal to it and half in its own (tension evaluated at segment midpoints).
        self._coupling = np.tril(np.ones((n, n)), -1) + 0.5 * np.eye(n)
        self._shape = (n, d)

    def evaluate(self, q: np.ndarray, problem: _Problem, tangent: bool) -> _Evaluation:
        chain = self.chain
        n, d = self._shape
        psi, dpsi, d2psi = joint_strain(q.reshape(n, d), order=2 if tangent else 1)
        assert dpsi is not None  # order >= 1
        tendons = tendon_state(chain, psi, second_order=tangent)
        tension = problem.tensions[:, None] * tendons.attenuation  # (nt, n)
        elastic = chain.joint_stiffness * psi
        tendon_grad = np.einsum("jk,jkc->kc", tension, tendons.gradients)
        g_psi = elastic + tendon_grad  # dV/dpsi (n, 3)
        residual = np.einsum("kci,kc->ki", dpsi, g_psi).reshape(-1)
        scale = float(np.max(np.abs(elastic), initial=0.0))
        scale = max(scale, float(np.max(np.abs(tendon_grad), initial=0.0)))
        H: np.ndarray | None = None
        if tangent:
            assert tendons.hessians is not None and d2psi is not None  # order 2 asked for
            h_psi = np.einsum("jk,jkab->kab", tension, tendons.hessians)
            h_psi[:, [0, 1, 2], [0, 1, 2]] += chain.joint_stiffness
            blocks = np.einsum("kai,kab,kbj->kij", dpsi, h_psi, dpsi)
            blocks += np.einsum("kc,kcij->kij", g_psi, d2psi)
            full = np.zeros((n, d, n, d))
            full[np.arange(n), :, np.arange(n), :] = blocks
            H = full.reshape(n * d, n * d)
            if tendons.wrap_gradients is not None:
                H += self._friction_tangent(problem, tendons, tension, dpsi)
        if len(problem.forces):
            tau, dtau = self._load_torques(q, problem, tangent)
            residual = residual - tau
            scale = max(scale, float(np.max(np.abs(tau), initial=0.0)))
            if tangent:
                H -= dtau
        return _Evaluation(residual, H, scale)

    def _friction_tangent(self, problem, tendons, tension, dpsi) -> np.ndarray:  # noqa: ANN001
        chain = self.chain
        n, d = self._shape
        mu = chain.tendon_friction
        # d r_k / d q_i = -sum_j mu_j T_jk C_ki (A_k^T dl_jk)(A_i^T dw_ji)^T
        pull = (
            np.einsum("kci,jkc->jki", dpsi, tendons.gradients) * (mu[:, None] * tension)[..., None]
        )
        wrap = np.einsum("kci,jkc->jki", dpsi, tendons.wrap_gradients)
        coupled = np.einsum("jka,ki,jib->kaib", pull, self._coupling, wrap)
        return -coupled.reshape(n * d, n * d)

    def _load_torques(self, q, problem: _Problem, tangent: bool):  # noqa: ANN001, ANN202
        pin = self._pin
        pin.computeJointJacobians(self.chain.model, self.data, q)
        J = self.data.J
        # Placements of the links that carry loads (a load on the fixed base stub has a zero
        # Jacobian through the mask, its position is irrelevant).
        oMi = self.data.oMi
        placements = [oMi[joint_id] for joint_id in problem.load_joint_ids]
        origins = np.array([m.translation for m in placements])
        axes = np.array([m.rotation[:, 2] for m in placements])
        points = origins + problem.load_along[:, None] * axes
        forces, couples, follower = problem.forces, problem.couples, problem.follower
        if np.any(follower):
            rotation = np.array([m.rotation for m in placements])
            forces = np.where(follower[:, None], np.einsum("nij,nj->ni", rotation, forces), forces)
            couples = np.where(
                follower[:, None], np.einsum("nij,nj->ni", rotation, couples), couples
            )
        return wrench_torques(
            J, points, problem.load_mask, forces, couples, follower, stiffness=tangent
        )


def tension_jacobian(chain: PRBChain, q: np.ndarray) -> np.ndarray:
    r"""Derivative of the equilibrium residual by the proximal tensions, (nv, n_tendons).

    The residual is linear in the proximal tensions:
    :math:`\partial r / \partial T_j = A^T (w_j\, \partial \ell_j / \partial \psi)`,
    with :math:`w_j` the friction attenuation.
    """
    n, d = chain.n_links, chain.dof_per_joint
    if chain.catheter.n_tendons == 0:  # a passive catheter
        return np.zeros((chain.nv, 0))
    psi, dpsi, _ = joint_strain(np.asarray(q).reshape(n, d), order=1)
    assert dpsi is not None  # order 1 asked for
    tendons = tendon_state(chain, psi, second_order=False)
    weighted = tendons.attenuation[..., None] * tendons.gradients
    columns = np.einsum("kci,jkc->jki", dpsi, weighted)
    return columns.reshape(chain.catheter.n_tendons, -1).T


class StaticsSolver:
    r"""Newton solver of the PRB equilibrium, with warm starts across calls.

    The solver holds the streaming state (last solution and factorization); the chain stays
    constant. Use one solver per stream of related problems.

    Args:
        chain: The PRB chain.
        tolerance: Relative tolerance on the residual: converged when
            :math:`\|r\|_\infty \le` ``tolerance`` times the largest balancing torque (plus a
            floor of the torque that deflects the stiffest joint by ``tolerance`` * 1e-3 rad).
        max_iterations: Newton iterations allowed per continuation step.
    """

    def __init__(self, chain: PRBChain, tolerance: float = 1e-10, max_iterations: int = 50) -> None:
        if not isinstance(chain, PRBChain):
            raise ParameterError(f"chain: expected a PRBChain, got {type(chain).__name__}")
        self.chain = chain
        self.tolerance = positive_float(tolerance, "tolerance")
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, int):
            raise ParameterError(f"max_iterations: expected an integer, got {max_iterations!r}")
        if max_iterations < 1:
            raise ParameterError(f"max_iterations: must be >= 1, got {max_iterations}")
        self.max_iterations = max_iterations
        self._assembler = _Assembler(chain)
        self._floor = self.tolerance * 1e-3 * float(np.max(chain.joint_stiffness))
        self._last_q: np.ndarray | None = None
        self._last_factor = None

    def residual(
        self, q: np.ndarray, problem: _Problem, tangent: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Equilibrium residual at ``q`` and, optionally, its tangent ``dr/dq``.

        Args:
            q: Joint angles [rad], (nv,).
            problem: Validated inputs from :meth:`problem`.
            tangent: Also return the tangent.

        Returns:
            ``(r, H)``: residual (nv,) [N*m] and tangent (nv, nv) [N*m/rad] or ``None``.
        """
        evaluation = self._assembler.evaluate(q, problem, tangent)
        return evaluation.residual, evaluation.tangent

    def reset(self) -> None:
        """Forget the warm start."""
        self._last_q = None
        self._last_factor = None

    def problem(self, tensions, loads=(), gravity=None) -> _Problem:  # noqa: ANN001
        """Validate the inputs of a solve (see :meth:`solve`)."""
        tension = self.chain.check_tensions(tensions)
        loads, s = check_loads(self.chain, loads)
        forces = np.array([load.force for load in loads]).reshape(-1, 3)
        couples = np.array([load.moment for load in loads]).reshape(-1, 3)
        follower = np.array([load.follower for load in loads], dtype=bool)
        return self._assemble(tension, loads, s, forces, couples, follower, gravity)

    def point_force_problem(self, tensions, arc_lengths, forces, gravity=None) -> _Problem:  # noqa: ANN001
        """:meth:`problem` for dead point forces given as arrays: (N,) [m] and (N, 3) [N].

        For estimators that evaluate many force values at the same points (no
        :class:`PointLoad` objects are made: the problem's ``loads`` is empty, so it serves
        :meth:`residual`, not :meth:`solve`).
        """
        tension = self.chain.check_tensions(tensions)
        s = self.chain.check_arc_lengths(arc_lengths, "arc_lengths")
        forces = finite_array(forces, "forces", [len(s), 3])
        follower = np.zeros(len(s), dtype=bool)
        return self._assemble(tension, (), s, forces, np.zeros_like(forces), follower, gravity)

    def _assemble(self, tension, loads, s, forces, couples, follower, gravity) -> _Problem:  # noqa: ANN001
        chain = self.chain
        g = None if gravity is None else finite_array(gravity, "gravity", [3])
        if g is not None and not np.any(g):
            g = None
        link = chain.link_index(s)
        along = s - np.where(link >= 0, chain.joint_arc_lengths[np.maximum(link, 0)], 0.0)
        if g is not None:
            # Weight of each link at its centre: the lumped mass of the rod around it.
            links = np.arange(chain.n_links)
            link = np.concatenate([link, links])
            along = np.concatenate([along, 0.5 * chain.link_lengths])
            forces = np.vstack([forces, chain.link_masses[:, None] * g])
            couples = np.vstack([couples, np.zeros((chain.n_links, 3))])
            follower = np.concatenate([follower, np.zeros(chain.n_links, dtype=bool)])
        mask = proximal_mask(chain, link).astype(float)
        joint_ids = [int(i) if k >= 0 else 0 for k, i in zip(link, chain.link_joint_id(link))]
        return _Problem(tension, loads, s, g, forces, couples, follower, mask, joint_ids, along)

    def solve(
        self,
        tensions: Sequence[float] | np.ndarray,
        loads: Sequence[PointLoad] | PointLoad = (),
        *,
        gravity: Sequence[float] | np.ndarray | None = None,
        q0: np.ndarray | None = None,
    ) -> Equilibrium:
        """Solve the equilibrium for given proximal tensions and external loads.

        Args:
            tensions: Proximal tendon tensions, one per tendon [N].
            loads: External point loads.
            gravity: Gravity in the base frame [m/s^2], or ``None``.
            q0: Initial guess [rad]; default: the previous solution of this solver, or straight.

        Returns:
            The converged equilibrium.

        Raises:
            ParameterError: On invalid inputs.
            ConvergenceError: If Newton with line search and load continuation fails.
        """
        start = time.perf_counter()
        problem = self.problem(tensions, loads, gravity)
        chain = self.chain
        factor = None
        if q0 is not None:
            q = finite_array(q0, "q0", [chain.nv]).copy()
        elif self._last_q is not None:
            q, factor = self._last_q.copy(), self._last_factor
        else:
            q = chain.neutral()
        q, iterations, factor, residual = self._solve_with_continuation(q, problem, factor)
        self._last_q, self._last_factor = q.copy(), factor
        return Equilibrium(chain, q, problem, iterations, residual, time.perf_counter() - start)

    # ----------------------------------------------------------------------------- internals
    def _converged(self, evaluation: _Evaluation) -> bool:
        limit = self.tolerance * evaluation.scale + self._floor
        return float(np.max(np.abs(evaluation.residual))) <= limit

    def _newton(self, q: np.ndarray, problem: _Problem, factor):  # noqa: ANN001, ANN202
        """Newton with line search from ``q``; returns (q, iterations, factor, ok, evaluation).

        ``factor`` is an LU factorization of the tangent at a nearby configuration, or ``None``.
        While one is at hand, chord steps (residual only, no new tangent) are taken as long as
        they contract the residual; a chord step that contracts slowly triggers a fresh tangent
        for the next step, and one that does not contract is rejected.
        """
        evaluate = self._assembler.evaluate
        current = evaluate(q, problem, tangent=factor is None)
        norm = float(np.linalg.norm(current.residual))
        for iteration in range(self.max_iterations + 1):
            if self._converged(current):
                return q, iteration, factor, True, current
            if iteration == self.max_iterations or not np.isfinite(norm):
                break
            if factor is not None and current.tangent is None:
                step = -_lu_solve(factor, current.residual)
                trial_q = q + step
                trial = evaluate(trial_q, problem, tangent=False)
                trial_norm = float(np.linalg.norm(trial.residual))
                ratio = trial_norm / norm if norm > 0.0 else 0.0
                if np.isfinite(trial_norm) and ratio < _CHORD_ACCEPT:
                    q, current, norm = trial_q, trial, trial_norm
                    if ratio > _CHORD_REFRESH:
                        current = evaluate(q, problem, tangent=True)
                    continue
                current = evaluate(q, problem, tangent=True)
            if current.tangent is None:
                current = evaluate(q, problem, tangent=True)
            assert current.tangent is not None
            try:
                factor = _lu_factor(current.tangent)
            except (ValueError, np.linalg.LinAlgError):
                return q, iteration, None, False, current
            step = -_lu_solve(factor, current.residual)
            if not np.all(np.isfinite(step)):
                return q, iteration, None, False, current
            # Trust limit: a Newton step from far away can jump to another equilibrium branch.
            alpha = min(1.0, _MAX_JOINT_STEP / max(float(np.max(np.abs(step))), 1e-300))
            while True:
                trial_q = q + alpha * step
                trial = evaluate(trial_q, problem, tangent=False)
                trial_norm = float(np.linalg.norm(trial.residual))
                if np.isfinite(trial_norm) and trial_norm <= (1.0 - 1e-4 * alpha) * norm:
                    break
                alpha *= 0.5
                if alpha < _MIN_STEP:
                    return q, iteration, factor, False, current
            q, current, norm = trial_q, trial, trial_norm
        return q, self.max_iterations, factor, False, current

    def _solve_with_continuation(self, q, problem: _Problem, factor):  # noqa: ANN001, ANN202
        q_new, iterations, factor_new, ok, current = self._newton(q, problem, factor)
        total = iterations
        if ok:
            return q_new, total, factor_new, float(np.max(np.abs(current.residual)))
        # Load continuation from the rest shape: scale tensions, loads and gravity together.
        q = self.chain.neutral()
        done, step = 0.0, 0.25
        while done < 1.0:
            target = min(1.0, done + step)
            scaled = problem.scaled(target)
            q_try, iterations, factor_new, ok, current = self._newton(q, scaled, None)
            total += iterations
            if ok:
                q, done = q_try, target
                step = min(2.0 * step, 1.0)
            else:
                step *= 0.5
                if step < 1e-3:
                    raise ConvergenceError(
                        f"statics did not converge (load continuation stalled at {done:.3f} of "
                        "the load)",
                        residual=float(np.max(np.abs(current.residual))),
                        iterations=total,
                    )
        return q, total, factor_new, float(np.max(np.abs(current.residual)))


class Equilibrium(Configuration):
    """A converged equilibrium of the chain: shape queries and sensitivities.

    Shape queries (inherited from :class:`models.Configuration`) read one forward-kinematics
    pass. Sensitivities factorize the tangent at the solution once, on first use.

    Attributes:
        chain: The chain.
        q: Joint angles [rad], shape (nv,).
        tensions: Proximal tensions used [N].
        loads: External loads used.
        gravity: Gravity used [m/s^2] or ``None``.
        iterations: Newton iterations (all continuation steps).
        residual: Infinity norm of the final residual [N*m].
        solve_time: Wall time of the solve [s].
    """

    def __init__(self, chain, q, problem, iterations, residual, solve_time) -> None:  # noqa: ANN001
        super().__init__(chain, q)
        self._problem = problem
        self.tensions = problem.tensions
        self.loads = problem.loads
        self.gravity = problem.gravity
        self.iterations = iterations
        self.residual = residual
        self.solve_time = solve_time

    def __repr__(self) -> str:
        tip = np.array2string(self.tip_position * 1e3, precision=3)
        return f"Equilibrium(tip_position={tip} mm, iterations={self.iterations})"

    # ------------------------------------------------------------------ sensitivities
    @cached_property
    def _tangent(self):  # noqa: ANN202
        evaluation = _Assembler(self.chain).evaluate(self.q, self._problem, tangent=True)
        return evaluation.tangent, _lu_factor(evaluation.tangent)

    @property
    def tangent(self) -> np.ndarray:
        r"""The tangent :math:`H = \partial r / \partial q` at the solution, (nv, nv) [N*m/rad]."""
        return self._tangent[0]

    def solve_tangent(self, rhs: np.ndarray) -> np.ndarray:
        """Solve :math:`H x = rhs` with the cached factorization (rhs (nv,) or (nv, k))."""
        return _lu_solve(self._tangent[1], rhs)

    def tension_sensitivity(self) -> np.ndarray:
        """:math:`dq/dT`: joint angles by the proximal tensions, (nv, n_tendons)."""
        return -self.solve_tangent(tension_jacobian(self.chain, self.q))

    def force_sensitivity(self, arc_lengths: object) -> np.ndarray:
        """:math:`dq/df` of a base-frame force added at each arc length, (N, nv, 3) [rad/N]."""
        jac = self.position_jacobians(arc_lengths)  # (N, 3, nv)
        N = jac.shape[0]
        rhs = np.transpose(jac, (2, 0, 1)).reshape(self.chain.nv, 3 * N)
        return np.transpose(self.solve_tangent(rhs).reshape(self.chain.nv, N, 3), (1, 0, 2))

    def moment_sensitivity(self, arc_lengths: object) -> np.ndarray:
        """:math:`dq/dm` of a base-frame moment added at each arc length, (N, nv, 3) [rad/(N*m)]."""
        jac = self.rotation_jacobians(arc_lengths)
        N = jac.shape[0]
        rhs = np.transpose(jac, (2, 0, 1)).reshape(self.chain.nv, 3 * N)
        return np.transpose(self.solve_tangent(rhs).reshape(self.chain.nv, N, 3), (1, 0, 2))

    def arc_length_sensitivity(self, load_index: int) -> np.ndarray:
        r""":math:`dq/ds` of the application point of ``loads[load_index]``, (nv,) [rad/m].

        Moving a base-frame force f along its link changes its generalized force by
        :math:`(\partial J / \partial s)^T f` (:meth:`Configuration.position_jacobian_rates`).
        Defined for base-frame loads.
        """
        load = self.loads[load_index]
        if load.follower:
            raise ParameterError("arc_length_sensitivity: defined for base-frame loads only")
        rate = self.position_jacobian_rates([load.arc_length])[0]  # (3, nv)
        return self.solve_tangent(rate.T @ load.force)
