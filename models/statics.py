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
chord steps with the previous factorization of :math:`H`. Every step is limited to a small
change of each joint angle, so that Newton does not jump across equilibrium branches.

An answer is returned only if it is a *stable* equilibrium with every joint angle within
:data:`JOINT_RANGE`: the symmetric part of :math:`H` must be positive definite (checked in O(n)
through the factorization of :mod:`models.tangent`). Otherwise the load is applied again by
continuation from the rest shape, with the same test at every step; if no stable equilibrium
can be followed to the full load (buckling beyond a bifurcation that no imperfection breaks, a
load that bends one link beyond its range), :class:`ConvergenceError` says so.

Residual and tangent are assembled in O(n) (:mod:`models.residual`), so a solve costs O(n) per
iteration for long chains. The implicit function theorem gives the sensitivities at the
solution from one factorization of :math:`H`:

.. math::

    \frac{dq}{dw_c} = H^{-1} J_c^T, \qquad
    \frac{dq}{dT} = -H^{-1} \frac{\partial r}{\partial T}, \qquad
    \frac{dq}{ds_c} = H^{-1} \Bigl(\frac{\partial J_c}{\partial s_c}\Bigr)^T f_c .
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from functools import cached_property

import numpy as np

from ._validation import finite_array, positive_float
from .chain import PRBChain
from .configuration import Configuration
from .exceptions import ConvergenceError, ParameterError
from .loads import PointLoad, check_loads
from .residual import Assembler, Evaluation, Problem, tension_columns
from .strain import joint_strain
from .tangent import TangentFactor
from .tendons import tendon_state

__all__ = ["JOINT_RANGE", "Equilibrium", "StaticsSolver", "tension_jacobian"]

#: A chord step is accepted when it reduces |r| by at least this factor ...
_CHORD_ACCEPT = 0.5
#: ... and triggers a fresh tangent when it reduces |r| by less than this (slow contraction).
_CHORD_REFRESH = 0.01
#: Largest change of one joint angle in one Newton or chord step [rad]; per-joint bends of a
#: sensible discretization are far smaller, so this only tames hard solves, where a full step
#: would jump to another equilibrium branch.
_MAX_JOINT_STEP = 0.2
#: Smallest line-search step before Newton gives up on the current continuation step.
_MIN_STEP = 1e-4
#: Tendon clearance (segment length over rest length) below which a failed solve is blamed on
#: the bend reaching one over a tendon's offset [-].
_CLEARANCE_WARNING = 0.1
#: Smallest load-continuation step (fraction of the load) before the solve gives up.
_MIN_CONTINUATION_STEP = 1e-3
#: Largest magnitude of any joint coordinate in an answer [rad]. One PRB joint stands for one
#: segment; bent by a right angle, the segment is far beyond the small-strain lumping (and the
#: x-y-z angles approach their gimbal singularity at pi/2), so a load that needs more asks for
#: more links, or lies beyond the model.
JOINT_RANGE = 0.5 * math.pi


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
    return tension_columns(dpsi, tendon_state(chain, psi, second_order=False))


class StaticsSolver:
    r"""Newton solver of the PRB equilibrium, with warm starts across calls.

    The solver holds the streaming state (last solution and factorization); the chain stays
    constant. Use one solver per stream of related problems, and one per thread: a solver is
    not meant to be shared between threads (the chain is).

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
        self._assembler = Assembler(chain)
        self._floor = self.tolerance * 1e-3 * float(np.max(chain.joint_stiffness))
        self._last_q: np.ndarray | None = None
        self._last_factor: TangentFactor | None = None

    def residual(
        self, q: np.ndarray, problem: Problem, tangent: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Equilibrium residual at ``q`` and, optionally, its tangent ``dr/dq`` as a dense matrix.

        Args:
            q: Joint angles [rad], (nv,).
            problem: Validated inputs from :meth:`problem`.
            tangent: Also return the tangent.

        Returns:
            ``(r, H)``: residual (nv,) [N*m] and tangent (nv, nv) [N*m/rad] or ``None``.
        """
        if tangent:
            self.chain.check_dense(1, "the dense tangent")
        evaluation = self._assembler.evaluate(q, problem, tangent)
        dense = None if evaluation.tangent is None else evaluation.tangent.dense()
        return evaluation.residual, dense

    def evaluate(
        self,
        q: np.ndarray,
        problem: Problem,
        tangent: bool = True,
        kinematics=None,  # noqa: ANN001
        tension_jacobian: bool = False,
    ) -> Evaluation:
        r"""Residual and structured tangent (:class:`models.tangent.StructuredTangent`) at ``q``.

        ``kinematics``: joint axes and link frames at ``q`` if at hand (see
        :meth:`models.residual.Assembler.evaluate`); ``tension_jacobian``: also
        :math:`\partial r / \partial T` (:func:`tension_jacobian`, from the same terms).
        """
        return self._assembler.evaluate(q, problem, tangent, kinematics, tension_jacobian)

    def reset(self) -> None:
        """Forget the warm start."""
        self._last_q = None
        self._last_factor = None

    def problem(self, tensions, loads=(), gravity=None) -> Problem:  # noqa: ANN001
        """Validate the inputs of a solve (see :meth:`solve`)."""
        tension = self.chain.check_tensions(tensions)
        loads, s = check_loads(self.chain, loads)
        forces = np.array([load.force for load in loads]).reshape(-1, 3)
        couples = np.array([load.moment for load in loads]).reshape(-1, 3)
        follower = np.array([load.follower for load in loads], dtype=bool)
        return self._assemble(tension, loads, s, forces, couples, follower, gravity)

    def point_force_problem(self, tensions, arc_lengths, forces, gravity=None) -> Problem:  # noqa: ANN001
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

    def _assemble(self, tension, loads, s, forces, couples, follower, gravity) -> Problem:  # noqa: ANN001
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
        return Problem(tension, loads, s, g, forces, couples, follower, link, along, chain.n_links)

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
            q0: Initial guess [rad], every entry within :data:`JOINT_RANGE`; default: the
                previous solution of this solver, or straight.

        Returns:
            The converged equilibrium: stable, with every joint within :data:`JOINT_RANGE`.

        Raises:
            ParameterError: On invalid inputs.
            ConvergenceError: If no stable equilibrium was found along the load path (Newton
                with line search, then load continuation from the rest shape).
        """
        start = time.perf_counter()
        problem = self.problem(tensions, loads, gravity)
        chain = self.chain
        factor = None
        if q0 is not None:
            q = finite_array(q0, "q0", [chain.nv]).copy()
            beyond = np.abs(q) > JOINT_RANGE
            if np.any(beyond):
                raise ParameterError(
                    f"q0: every joint angle must lie within +-{JOINT_RANGE:.4g} rad (the range "
                    f"of one PRB joint), got {q[beyond][0]:g} at index {int(np.argmax(beyond))}"
                )
        elif self._last_q is not None:
            q, factor = self._last_q.copy(), self._last_factor
        else:
            q = chain.neutral()
        q, iterations, factor, evaluation = self._solve_with_continuation(q, problem, factor)
        self._last_q, self._last_factor = q.copy(), factor
        residual = float(np.max(np.abs(evaluation.residual)))
        return Equilibrium(
            chain, q, problem, iterations, residual, time.perf_counter() - start, evaluation, factor
        )

    # ----------------------------------------------------------------------------- internals
    def _converged(self, evaluation: Evaluation) -> bool:
        limit = self.tolerance * evaluation.scale + self._floor
        return float(np.max(np.abs(evaluation.residual))) <= limit

    def _newton(self, q: np.ndarray, problem: Problem, factor: TangentFactor | None):  # noqa: ANN202
        """Newton with line search from ``q``; returns (q, iterations, factor, ok, evaluation).

        ``factor`` is a factorization of the tangent at a nearby configuration, or ``None``.
        While one is at hand, chord steps (residual only, no new tangent) are taken as long as
        they contract the residual; a chord step that contracts slowly triggers a fresh tangent
        for the next step, and one that does not contract is rejected. Chord and Newton steps
        alike are limited to :data:`_MAX_JOINT_STEP` per joint.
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
                step = _limited(-factor.solve(current.residual))
                trial_q = q + step
                trial = evaluate(trial_q, problem, tangent=False)
                trial_norm = float(np.linalg.norm(trial.residual))
                ratio = trial_norm / norm if norm > 0.0 else 0.0
                if _valid(trial, trial_norm) and ratio < _CHORD_ACCEPT:
                    q, current, norm = trial_q, trial, trial_norm
                    if ratio > _CHORD_REFRESH:
                        current = evaluate(q, problem, tangent=True)
                    continue
                current = evaluate(q, problem, tangent=True)
            if current.tangent is None:
                current = evaluate(q, problem, tangent=True)
            assert current.tangent is not None
            try:
                factor = current.tangent.factor()
                step = -factor.solve(current.residual)
            except (ValueError, np.linalg.LinAlgError):
                return q, iteration, None, False, current
            if not np.all(np.isfinite(step)):
                return q, iteration, None, False, current
            # Trust limit: a Newton step from far away can jump to another equilibrium branch.
            alpha = min(1.0, _MAX_JOINT_STEP / max(float(np.max(np.abs(step))), 1e-300))
            while True:
                trial_q = q + alpha * step
                trial = evaluate(trial_q, problem, tangent=False)
                trial_norm = float(np.linalg.norm(trial.residual))
                valid = _valid(trial, trial_norm)
                if valid and trial_norm <= (1.0 - 1e-4 * alpha) * norm:
                    break
                alpha *= 0.5
                if alpha < _MIN_STEP:
                    return q, iteration, factor, False, current
            q, current, norm = trial_q, trial, trial_norm
        return q, self.max_iterations, factor, False, current

    def _verified(self, q: np.ndarray, problem: Problem, evaluation: Evaluation):  # noqa: ANN202
        """Check a converged ``q``: returns (why it is not acceptable or None, evaluation, factor).

        Acceptable: every joint within :data:`JOINT_RANGE` and the tangent's symmetric part
        positive definite (a stable equilibrium). The returned evaluation carries the tangent
        at ``q`` and the factor its factorization, for the sensitivities and the next warm start.
        """
        beyond = float(np.max(np.abs(q), initial=0.0))
        if beyond > JOINT_RANGE:
            return f"a joint bends by {beyond:.3g} rad, beyond +-{JOINT_RANGE:.3g} rad", None, None
        if evaluation.tendon_clearance <= 0.0:
            why = "a bend tighter than one over a tendon's offset (no length left on its side)"
            return why, None, None
        if evaluation.tangent is None:
            evaluation = self._assembler.evaluate(q, problem, tangent=True)
        assert evaluation.tangent is not None
        try:
            factor, stable = evaluation.tangent.factor_checked()
        except np.linalg.LinAlgError:
            return "the tangent is singular (a limit or bifurcation point)", None, None
        if not stable:
            why = "the equilibrium is unstable (its stiffness is not positive definite)"
            return why, None, None
        return None, evaluation, factor

    def _solve_with_continuation(self, q, problem: Problem, factor):  # noqa: ANN001, ANN202
        q_new, iterations, factor_new, ok, current = self._newton(q, problem, factor)
        total = iterations
        if ok:
            reason, evaluation, checked = self._verified(q_new, problem, current)
            if reason is None:
                return q_new, total, checked, evaluation
        # Load continuation from the rest shape: scale tensions, loads and gravity together;
        # every step must end on a stable equilibrium within range, or the step is shortened.
        q = self.chain.neutral()
        done, step, factor_new = 0.0, 0.25, None
        reason = "Newton did not converge"
        evaluation = None
        while done < 1.0:
            target = min(1.0, done + step)
            scaled = problem.scaled(target)
            q_try, iterations, factor_try, ok, current = self._newton(q, scaled, factor_new)
            total += iterations
            if ok:
                reason, checked_evaluation, checked = self._verified(q_try, scaled, current)
                ok = reason is None
            else:
                reason = "Newton did not converge"
                if current.tendon_clearance < _CLEARANCE_WARNING:
                    reason += (
                        ", the bend nears one over a tendon's offset, where the inner side of "
                        "the bend has no length left"
                    )
            if ok:
                q, done, factor_new, evaluation = q_try, target, checked, checked_evaluation
                step = min(2.0 * step, 1.0)
            else:
                step *= 0.5
                if step < _MIN_CONTINUATION_STEP:
                    raise ConvergenceError(
                        "statics found no stable equilibrium beyond "
                        f"{done:.3f} of the load along the load path (last try: {reason}); the "
                        "load may buckle or snap the catheter beyond what continuation can "
                        "follow, bend it tighter than the tendon channels allow (curvature "
                        "above one over a tendon's offset), or bend one link beyond its range "
                        "(use more links or a smaller load)",
                        residual=float(np.max(np.abs(current.residual))),
                        iterations=total,
                    )
        assert evaluation is not None
        return q, total, factor_new, evaluation


def _valid(evaluation: Evaluation, norm: float) -> bool:
    """Whether the model holds at a trial point: finite residual, tendon segments of length > 0."""
    return bool(np.isfinite(norm)) and evaluation.tendon_clearance > 0.0


def _limited(step: np.ndarray) -> np.ndarray:
    """The step scaled so that no joint moves by more than :data:`_MAX_JOINT_STEP`."""
    largest = float(np.max(np.abs(step), initial=0.0))
    return step if largest <= _MAX_JOINT_STEP else step * (_MAX_JOINT_STEP / largest)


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

    def __init__(  # noqa: PLR0913
        self,
        chain: PRBChain,
        q: np.ndarray,
        problem: Problem,
        iterations: int,
        residual: float,
        solve_time: float,
        evaluation: Evaluation | None = None,
        factor: TangentFactor | None = None,
    ) -> None:
        super().__init__(chain, q)
        self._problem = problem
        self.tensions = problem.tensions
        self.loads = problem.loads
        self.gravity = problem.gravity
        self.iterations = iterations
        self.residual = residual
        self.solve_time = solve_time
        if evaluation is not None and evaluation.tangent is not None and factor is not None:
            self.__dict__["_tangent"] = (evaluation.tangent, factor)

    def __repr__(self) -> str:
        tip = np.array2string(self.tip_position * 1e3, precision=3)
        return f"Equilibrium(tip_position={tip} mm, iterations={self.iterations})"

    # ------------------------------------------------------------------ sensitivities
    @cached_property
    def _tangent(self):  # noqa: ANN202
        evaluation = Assembler(self.chain).evaluate(self.q, self._problem, tangent=True)
        assert evaluation.tangent is not None
        return evaluation.tangent, evaluation.tangent.factor()

    @property
    def tangent(self) -> np.ndarray:
        r"""The tangent :math:`H = \partial r / \partial q` at the solution, (nv, nv) [N*m/rad].

        A dense matrix (O(n^2) memory); :meth:`solve_tangent` needs none.
        """
        self.chain.check_dense(1, "the dense tangent")
        return self._tangent[0].dense()

    def solve_tangent(self, rhs: np.ndarray) -> np.ndarray:
        """Solve :math:`H x = rhs` with the cached factorization (rhs (nv,) or (nv, k))."""
        return self._tangent[1].solve(rhs)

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
