r"""The horizon QP of the steering controller: sparse, in scaled input moves.

Decision variables: the inputs of the horizon :math:`u_1 \dots u_N` as scaled deviations
:math:`\delta_i = (u_i - \bar u) / \sigma` from the linearization point, with
:math:`\sigma` the largest move of each input in one step (rate times dt), so that the
rate limits are :math:`|\delta_i - \delta_{i-1}| \le 1`, and one slack :math:`s_i \ge 0` per
step on the force limit when a contact is predicted. The cost

.. math::

    \sum_i \|y_i - r_i\|^2_W + w_f (\lambda_i - \lambda^*_i)^2
    + \|\delta_i - \delta_{i-1}\|^2_R + c_T^T T_i + \rho_1 s_i + \rho_2 s_i^2

has the linear tension term against needless co-contraction (with antagonistic tendons the
common-mode tension does not move the tip; the term drives the slack-most tendon to its lower
bound), and the force limit :math:`\lambda_i - s_i \le \lambda_{max}` is hard as long as the
slack is zero: its exact penalty :math:`\rho_1` exceeds any multiplier the tracking terms can
produce, so the slack is positive only when no input sequence within the rate limits keeps the
force below the limit. Every block couples only neighbouring steps: the Hessian is block
tridiagonal.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..exceptions import InputError, MissingDependencyError

__all__ = ["DEFAULT_SOLVERS", "HorizonQP", "QPData", "QPSolution"]

#: Backends in the order of their measured step time on the horizon QP (fastest first;
#: ``benchmarks/control.py`` prints the comparison).
DEFAULT_SOLVERS = ("daqp", "osqp", "proxqp")

#: Stand-in for an infinite bound in the scaled variables (a QP backend may refuse inf).
_BIG = 1e9
#: Exact penalty of the force-limit slack per newton, relative to the force weight [1/N].
_SLACK_LINEAR = 1e4
#: Quadratic penalty of the slack relative to the force weight [-] (strict convexity).
_SLACK_QUADRATIC = 1e2


@dataclass
class QPData:
    r"""The linear prediction and the targets of one step.

    Attributes:
        u_bar: Linearization inputs :math:`\bar u`, (n_u,).
        u_last: The last command (the start of the rate limits), (n_u,).
        scale: :math:`\sigma`, the largest move of each input per step, (n_u,).
        lower, upper: Input bounds, (n_u,).
        y0: Predicted tip at :math:`\bar u` (with the disturbance) [m], (3,).
        tip_jacobian: Tip response over the horizon, (3, n_u); with a contact, the constrained one.
        tip_offsets: Predicted tip motion from the wall's motion at each step [m], (N, 3).
        targets: Position targets (N, 3) [m] or ``None``.
        position_weight: Weight per axis [1/m^2], (3,).
        force0: Predicted normal force at :math:`\bar u` [N] or ``None`` (no contact).
        force_gradient: :math:`d\lambda/du`, (n_u,).
        force_offsets: Force change from the wall's motion at each step [N], (N,).
        force_targets: Normal-force targets [N], (N,), or ``None``.
        force_weight: Weight of the force error [1/N^2].
        force_limit: Largest normal force [N] (``inf``: none).
        move_weight: Weight of a full-rate move [-], (n_u,).
        tension_cost: Linear cost per newton of tension, (n_u,) (zero off the tensions).
        body_forces0: Predicted normal force of each body contact at :math:`\bar u` [N], (m,).
        body_gradients: Their :math:`d\lambda_i/du`, (m, n_u).
        body_limits: Their largest normal forces [N], (m,): hard while feasible, on the
            same slack as the force limit.
    """

    u_bar: np.ndarray
    u_last: np.ndarray
    scale: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    y0: np.ndarray
    tip_jacobian: np.ndarray
    tip_offsets: np.ndarray
    targets: np.ndarray | None
    position_weight: np.ndarray
    force0: float | None
    force_gradient: np.ndarray
    force_offsets: np.ndarray
    force_targets: np.ndarray | None
    force_weight: float
    force_limit: float
    move_weight: np.ndarray
    tension_cost: np.ndarray
    body_forces0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    body_gradients: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    body_limits: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def limits_distal(self) -> bool:
        """Whether the distal contact's force is bounded."""
        return self.force0 is not None and bool(np.isfinite(self.force_limit))

    @property
    def force_groups(self) -> int:
        """Force-limit constraints per step: the distal contact's, then the body's."""
        return int(self.limits_distal) + len(self.body_forces0)


@dataclass
class QPSolution:
    r"""The optimal input sequence and the prediction it gives.

    Attributes:
        inputs: :math:`u_1 \dots u_N`, (N, n_u); ``None`` if the solver failed.
        tips: Predicted tip positions, (N, 3) [m].
        forces: Predicted normal forces, (N,) [N], or ``None``.
        slack: Largest force-limit slack [N].
        solve_time: Wall time of the backend [s].
    """

    inputs: np.ndarray | None
    tips: np.ndarray | None
    forces: np.ndarray | None
    slack: float
    solve_time: float


class HorizonQP:
    """Builds the sparse horizon QP and solves it with a qpsolvers backend, warm-started.

    Args:
        horizon: Steps :math:`N`.
        n_inputs: Inputs :math:`n_u`.
        solver: qpsolvers backend name (``"osqp"``, ``"daqp"``, ``"proxqp"``, ...); ``None``
            for the first installed of :data:`DEFAULT_SOLVERS`.

    Raises:
        InputError: On an unknown backend; MissingDependencyError if it is not installed.
    """

    def __init__(self, horizon: int, n_inputs: int, solver: str | None = None) -> None:
        import qpsolvers

        if solver is None:
            solver = next((s for s in DEFAULT_SOLVERS if s in qpsolvers.available_solvers), None)
            if solver is None:
                raise MissingDependencyError(
                    'no QP backend installed: pip install "qpsolvers[osqp]"'
                )

        if solver not in qpsolvers.available_solvers:
            if solver in ("osqp", "daqp", "proxqp", "quadprog", "clarabel", "piqp", "highs"):
                raise MissingDependencyError(
                    f'qp_solver {solver!r} is not installed: pip install "qpsolvers[{solver}]"'
                )
            raise InputError(
                f"qp_solver: unknown backend {solver!r}; installed: {qpsolvers.available_solvers}"
            )
        self.horizon = horizon
        self.n_inputs = n_inputs
        self.solver = solver
        self._solve_qp = qpsolvers.solve_qp
        self._previous: tuple[np.ndarray, np.ndarray] | None = None
        self._osqp: dict[int, _PersistentOSQP] = {}  # one workspace per force-limit count
        N, n = horizon, n_inputs
        # delta_i - delta_{i-1} for every step (the first against the fixed last command).
        self._difference = np.eye(N * n) - np.eye(N * n, k=-n)
        self._constraints: dict[tuple[int, int], np.ndarray] = {}
        self._hessians: dict[int, tuple[tuple[bytes, float], np.ndarray]] = {}
        self._steps = np.arange(N)
        self._daqp = None
        if solver == "daqp":
            import daqp

            self._daqp = daqp

    def reset(self) -> None:
        """Forget the warm start."""
        self._previous = None
        for workspace in self._osqp.values():
            workspace.forget()

    def solve(self, data: QPData) -> QPSolution:
        """Solve one step's QP."""
        N, n = self.horizon, self.n_inputs
        groups = data.force_groups
        n_slack = N if groups else 0
        P, q, G, h, low, high = self._assemble(data, n_slack)
        initial = self._warm_start(data, n_slack)
        start = time.perf_counter()
        if self.solver == "osqp":
            workspace = self._osqp.get(groups)
            if workspace is None:
                workspace = self._osqp[groups] = _PersistentOSQP(N, n, groups)
            x = workspace.solve(P, q, G, h, low, high, initial)
        elif self._daqp is not None:
            x = self._solve_daqp(P, q, G, h, low, high, initial)
        else:
            try:
                x = self._solve_qp(
                    P, q, G, h, lb=low, ub=high, solver=self.solver, initvals=initial
                )
            except Exception:  # noqa: BLE001 - any backend failure is a failed solve
                x = None
        elapsed = time.perf_counter() - start
        if x is None or not np.all(np.isfinite(x)):
            self._previous = None
            return QPSolution(None, None, None, 0.0, elapsed)
        x = np.asarray(x, dtype=float)
        delta = x[: N * n].reshape(N, n)
        sigma = data.scale
        inputs = data.u_bar + delta * sigma
        self._previous = (inputs, x[N * n :])
        tips = data.y0 + data.tip_offsets + delta @ (data.tip_jacobian * sigma).T
        forces = None
        if data.force0 is not None:
            forces = data.force0 + data.force_offsets + delta @ (data.force_gradient * sigma)
        slack = float(np.max(x[N * n :])) if n_slack else 0.0
        return QPSolution(inputs, tips, forces, max(slack, 0.0), elapsed)

    def _solve_daqp(self, P, q, G, h, low, high, initial):  # noqa: ANN001, ANN202
        """DAQP called as qpsolvers calls it (the box first, then ``G``), without its wrapper.

        The same arrays reach the solver (the same solution to the bit); qpsolvers' problem
        checks and copies cost about as much as the solve of these small QPs.
        """
        size = len(q)
        upper, lower = np.empty(size + len(h)), np.empty(size + len(h))
        upper[:size], upper[size:] = high, h
        lower[:size], lower[size:] = low, -1e30
        sense = np.zeros(size + len(h), dtype=np.intc)  # C int, as qpsolvers passes it
        try:
            x, _, exitflag, _ = self._daqp.solve(P, q, G, upper, lower, sense, primal_start=initial)
        except Exception:  # noqa: BLE001 - any backend failure is a failed solve
            return None
        return x if exitflag > 0 else None

    def _constraint_rows(self, n_slack: int, groups: int) -> np.ndarray:
        """``G`` without the force gradients: rates ``[D, 0; -D, 0]``, force rows ``[0, -I]``.

        Built once per structure; :meth:`_assemble` copies it and writes the gradients.
        """
        key = (n_slack, groups)
        rows = self._constraints.get(key)
        if rows is None:
            N = self.horizon
            D = np.hstack([self._difference, np.zeros((len(self._difference), n_slack))])
            force = np.zeros((groups * N, D.shape[1]))
            for g in range(groups):
                force[g * N : (g + 1) * N, -N:] = -np.eye(N)
            rows = self._constraints[key] = np.vstack([D, -D, force])
        return rows

    def _hessian_base(self, data: QPData, n_slack: int) -> np.ndarray:
        """The Hessian's parts that change only with the weights: :math:`2 D^T R D`, the slacks'.

        Cached per slack count and weights (they rarely change); the step blocks are added to
        a copy.
        """
        key = (data.move_weight.tobytes(), data.force_weight)
        cached = self._hessians.get(n_slack)
        if cached is not None and cached[0] == key:
            return cached[1]
        N, n = self.horizon, self.n_inputs
        D = self._difference
        P = np.zeros((N * n + n_slack, N * n + n_slack))
        P[: N * n, : N * n] = 2.0 * (D.T * np.tile(data.move_weight, N)) @ D
        if n_slack:
            P[N * n :, N * n :] = np.eye(N) * 2.0 * _SLACK_QUADRATIC * data.force_weight
        self._hessians[n_slack] = (key, P)
        return P

    def _assemble(self, data: QPData, n_slack: int):  # noqa: ANN202
        """Dense P, q, G, h, lb, ub of the step (tens of variables: dense is cheapest)."""
        N, n = self.horizon, self.n_inputs
        Nn = N * n
        sigma = data.scale
        size = Nn + n_slack
        delta0 = (data.u_last - data.u_bar) / sigma
        block = None
        q = np.zeros(size)
        if data.targets is not None:
            Js = data.tip_jacobian * sigma  # (3, n)
            W = data.position_weight
            block = 2.0 * Js.T @ (W[:, None] * Js)
            error0 = data.y0 + data.tip_offsets - data.targets  # (N, 3)
            q[:Nn] += (2.0 * (error0 * W) @ Js).ravel()
        gs = data.force_gradient * sigma
        if data.force0 is not None and data.force_targets is not None:
            force_block = 2.0 * data.force_weight * (gs[:, None] * gs)
            block = force_block if block is None else block + force_block
            error = data.force0 + data.force_offsets - data.force_targets  # (N,)
            q[:Nn] += (2.0 * data.force_weight * error[:, None] * gs).ravel()
        P = self._hessian_base(data, n_slack).copy()
        if block is not None:  # the step blocks on the diagonal
            steps = self._steps
            P[:Nn, :Nn].reshape(N, n, N, n)[steps, :, steps, :] += block
        q[:n] += -2.0 * data.move_weight * delta0
        q[:Nn].reshape(N, n)[:] += data.tension_cost * sigma
        groups = data.force_groups if n_slack else 0
        G = self._constraint_rows(n_slack, groups).copy()
        h = np.ones(2 * Nn + groups * N)  # |delta_i - delta_{i-1}| <= 1, the first from the last
        h[:n] += delta0
        h[Nn : Nn + n] -= delta0
        if n_slack:
            weight = data.force_weight
            limits = [data.force_limit, *data.body_limits]
            largest = max([1.0, *(float(x) for x in limits if np.isfinite(x))])
            q[Nn:] = _SLACK_LINEAR * weight * largest
            gradients = np.empty((groups, n))
            bounds = h[2 * Nn :].reshape(groups, N)
            first = 0
            if data.limits_distal:
                force0 = 0.0 if data.force0 is None else data.force0
                gradients[0] = gs
                bounds[0] = data.force_limit - force0 - data.force_offsets
                first = 1
            if groups > first:
                gradients[first:] = data.body_gradients * sigma
                bounds[first:] = (data.body_limits - data.body_forces0)[:, None]
            steps = self._steps
            G[2 * Nn :, :Nn].reshape(groups, N, N, n)[:, steps, steps, :] = gradients[:, None]
        low, high = np.zeros(size), np.empty(size)  # the slacks: [0, _BIG]
        low[:Nn].reshape(N, n)[:] = np.maximum((data.lower - data.u_bar) / sigma, -_BIG)
        high[:Nn].reshape(N, n)[:] = np.minimum((data.upper - data.u_bar) / sigma, _BIG)
        high[Nn:] = _BIG
        return P, q, G, h, low, high

    def _warm_start(self, data: QPData, n_slack: int) -> np.ndarray | None:
        """The previous solution shifted by one step (its last step repeated), rescaled."""
        if self._previous is None:
            return None
        inputs, slack = self._previous
        N, n = inputs.shape
        initial = np.zeros(N * n + n_slack)
        delta = initial[: N * n].reshape(N, n)
        delta[:-1], delta[-1] = inputs[1:], inputs[-1]
        delta -= data.u_bar
        delta /= data.scale
        if slack.size == n_slack and n_slack:
            initial[N * n : -1], initial[-1] = slack[1:], slack[-1]
        return initial


class _PersistentOSQP:
    """One OSQP workspace, set up once for a sparsity pattern and updated in place.

    qpsolvers builds a new OSQP workspace (and factorizes its KKT matrix symbolically) on
    every call; here the pattern of the horizon QP is fixed for a structure (the blocks are
    dense in it), so the values are updated and the previous primal and dual solutions warm
    start the next solve.
    """

    def __init__(self, horizon: int, n_inputs: int, groups: int) -> None:
        import osqp

        self._osqp = osqp
        N, n = horizon, n_inputs
        n_slack = N if groups else 0
        # Every entry that can be nonzero in this structure: dense blocks on the diagonal,
        # the move terms between neighbouring steps, the slacks' diagonal.
        steps = sp.kron(sp.eye(N), np.ones((n, n))) + sp.kron(
            sp.eye(N, k=1) + sp.eye(N, k=-1), sp.eye(n)
        )
        hessian = sp.block_diag([steps, sp.eye(n_slack)]) if n_slack else steps
        self._P_pattern = sp.triu(sp.csc_matrix(hessian), format="csc")
        difference = sp.eye(N * n) - sp.eye(N * n, k=-n)
        rates = sp.hstack([difference, sp.csc_matrix((N * n, n_slack))])
        rows = [rates, -rates]
        for _ in range(groups):  # the force limits: the distal contact's, the body's
            rows.append(sp.hstack([sp.kron(sp.eye(N), np.ones((1, n))), -sp.eye(N)]))
        rows.append(sp.eye(N * n + n_slack))
        self._A_pattern = sp.csc_matrix(sp.vstack(rows))
        for pattern in (self._P_pattern, self._A_pattern):
            pattern.data[:] = 1.0
        self._P_index = _csc_index(self._P_pattern)
        self._A_index = _csc_index(self._A_pattern)
        self._solver = None
        self._dual: np.ndarray | None = None

    def forget(self) -> None:
        """Drop the warm start."""
        self._dual = None

    def solve(self, P, q, G, h, low, high, initial):  # noqa: ANN001, ANN201
        """Solve ``min x'Px/2 + q'x, G x <= h, low <= x <= high``; ``None`` on failure."""
        A = np.vstack([G, np.eye(P.shape[0])])
        lower = np.concatenate([np.full(G.shape[0], -np.inf), low])
        upper = np.concatenate([h, high])
        Px = P[self._P_index]
        Ax = A[self._A_index]
        if self._solver is None:
            solver = self._osqp.OSQP()
            P_csc = self._P_pattern.copy()
            P_csc.data = Px
            A_csc = self._A_pattern.copy()
            A_csc.data = Ax
            solver.setup(
                P_csc,
                q,
                A_csc,
                lower,
                upper,
                eps_abs=1e-7,
                eps_rel=1e-7,
                polishing=True,
                max_iter=4000,
                verbose=False,
            )
            self._solver = solver
        else:
            self._solver.update(q=q, l=lower, u=upper, Px=Px, Ax=Ax)
        if initial is not None:
            self._solver.warm_start(x=initial, y=self._dual)
        result = self._solver.solve(raise_error=False)  # a failure is a status, not an error
        status = self._osqp.SolverStatus
        solved = result.info.status_val in (status.OSQP_SOLVED, status.OSQP_SOLVED_INACCURATE)
        if not solved:
            self._dual = None
            return None
        self._dual = np.array(result.y)
        return np.array(result.x)


def _csc_index(pattern: sp.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
    """Row and column of each stored entry of a CSC matrix, in storage order."""
    columns = np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
    return pattern.indices.copy(), columns
