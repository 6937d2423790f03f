r"""The horizon problem with the full nonlinear PRB statics: a CasADi NLP solved by IPOPT.

The optional variant of :class:`observer.control.horizon_qp.HorizonQP` that
``SteeringMPC(..., prediction="nlp")`` uses. It takes the same :class:`QPData` (costs,
bounds, rate limits, force limit, targets, in the same scaled moves
:math:`\delta_i = (u_i - \bar u) / \sigma`) but predicts with the equilibrium itself instead
of its linearization: the joint angles :math:`q_i` of every step are decision variables, held
to the equilibrium of the PRB chain (:mod:`models.symbolic`, the CasADi mirror of
:mod:`models.statics`) by equality constraints,

.. math::

    r(q_i;\, T_i,\, f_i) = 0, \qquad
    y_i = R_z(\phi_i)\, p_{tip}(q_i) + b + a_d (d_i - \bar d),

with :math:`b` the constant offset that makes the prediction at :math:`\bar u` equal the
QP's (the output disturbance and the extrapolation between insertion grid points of
:class:`observer.control.prediction.PRBPrediction`), and :math:`a_d` the insertion column of
the free tip response (insertion stays first order: a new free length is a new chain).
With a contact of direction :math:`e`, its normal force :math:`\lambda_i` is a variable too,
the force on the catheter is :math:`f_i = \lambda_i e + f_t` (:math:`f_t` the estimate's
tangential part, held), and the contact point stays on the wall (sliding along it):

.. math::

    e \cdot p_c(q_i, \phi_i) + \lambda_i / k = w_i,

with :math:`w_i` the wall's position along :math:`e` (its estimated motion over the horizon
included) and :math:`1/k` its compliance. The force limit :math:`\lambda_i - s_i \le
\lambda_{max}` has the QP's exact-penalty slack.

The problem is built once per structure (free-length chain, contact or not) and warm-started
from the previous solution shifted by one step. A solve that IPOPT does not report as
converged returns no inputs: the controller holds its last command with status
``solver_failed``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from models import ConvergenceError, PointLoad, StaticsSolver
from models.symbolic import SymbolicChain

from ..estimate import Contact
from ..exceptions import InputError
from .actuators import ActuatorLayout
from .horizon_qp import _BIG, _SLACK_LINEAR, _SLACK_QUADRATIC, QPData, QPSolution
from .prediction import Linearization, PRBPrediction, free_length_catheter, rotation_z

__all__ = ["NLPHorizon"]

#: IPOPT settings: quiet, converged to well below the tracking scale (the cost is in units
#: of a 0.1 mm error squared), a bounded number of iterations per control step. The problem
#: is already scaled (moves per full-rate step); IPOPT's gradient scaling shrinks the cost
#: by the tracking gradient and leaves cost-free slack tendons ~5e-5 N off their bound.
_IPOPT_DEFAULTS = {
    "print_level": 0,
    "nlp_scaling_method": "none",
    "tol": 1e-8,
    "acceptable_tol": 1e-6,
    "max_iter": 200,
    "mu_strategy": "adaptive",
    "warm_start_init_point": "yes",
    "sb": "yes",
}


@dataclass
class _Structure:
    """One built NLP: its solver and the layout of its variables and parameters."""

    solver: ca.Function
    tips: ca.Function
    chain: SymbolicChain
    statics: StaticsSolver
    contact: bool
    n_g: int
    #: The last solution: inputs (N, n_u), angles (N, nv), normal forces and slacks (N, 1).
    previous: tuple[np.ndarray, ...] | None = None
    q_bar: np.ndarray | None = None


class NLPHorizon:
    """The horizon problem with the PRB equilibrium as constraints, solved by IPOPT.

    Args:
        model: The controller's prediction (its catheter, links per free length and insertion
            grid are used, so that both predictions share one chain).
        layout: The inputs (:class:`ActuatorLayout`).
        horizon: Steps :math:`N`.
        wall_compliance: :math:`1/k` of the wall the controller assumes [m/N], >= 0.
        ipopt_options: IPOPT options over :data:`_IPOPT_DEFAULTS` (e.g. ``{"max_iter": 50}``).

    Raises:
        InputError: If ``ipopt_options`` is not a dict of option names.
    """

    solver = "ipopt"

    def __init__(
        self,
        model: PRBPrediction,
        layout: ActuatorLayout,
        horizon: int,
        wall_compliance: float = 0.0,
        ipopt_options: dict | None = None,
    ) -> None:
        options = {} if ipopt_options is None else ipopt_options
        if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
            raise InputError(f"nlp_options: expected a dict of IPOPT options, got {options!r}")
        self.model = model
        self.layout = layout
        self.horizon = horizon
        self.wall_compliance = wall_compliance
        self.options = {**_IPOPT_DEFAULTS, **options}
        self.failure = ""
        self.iterations = 0
        self._structures: dict[tuple[int, bool], _Structure] = {}

    def reset(self) -> None:
        """Forget the warm starts."""
        for structure in self._structures.values():
            structure.previous = None
            structure.q_bar = None

    # -------------------------------------------------------------------------- solve
    def solve(self, data: QPData, lin: Linearization, contact: Contact | None) -> QPSolution:
        r"""Solve one step's horizon problem with the nonlinear prediction.

        Args:
            data: The step's costs, bounds and targets (as for the QP).
            lin: The linearization of this step (its tip, insertion column and contact).
            contact: The estimated contact the linearization was taken with, or ``None``.

        Returns:
            The solution; ``inputs`` is ``None`` when IPOPT did not converge (``failure``
            says why) or the statics at :math:`\bar u` failed.
        """
        layout, N = self.layout, self.horizon
        tensions, insertion, roll = layout.split(data.u_bar, 0.0, 0.0)
        key = round(insertion / self.model.resolution) if layout.use_insertion else 0
        rest = insertion - key * self.model.resolution
        use_contact = contact is not None and lin.contact is not None and data.force0 is not None
        structure = self._structure(key, use_contact)
        chain = structure.chain.chain
        rotation = rotation_z(roll)
        n_u, nv = layout.size, chain.nv
        e, f_t, s_c, force0 = np.zeros(3), np.zeros(3), 0.0, 0.0
        loads = []
        if use_contact:
            assert contact is not None and lin.contact is not None and data.force0 is not None
            e = lin.contact.direction
            force0 = float(data.force0)
            f_t = np.asarray(contact.force, dtype=float) - float(contact.force @ e) * e
            s_c = float(np.clip(contact.arc_length - rest, 0.0, chain.catheter.length))
            loads = [PointLoad(s_c, force=rotation.T @ (force0 * e + f_t))]
        start = time.perf_counter()
        try:
            equilibrium = structure.statics.solve(tensions, loads, q0=structure.q_bar)
        except ConvergenceError as error:
            self.failure = f"statics at the linearization inputs: {error}"
            return QPSolution(None, None, None, 0.0, time.perf_counter() - start)
        q_bar = np.array(equilibrium.q)
        structure.q_bar = q_bar
        tip_bar = rotation @ np.array(structure.chain.tip_position(q_bar)).reshape(3)
        bias = data.y0 - tip_bar
        a_d = lin.tip_jacobian[:, layout.insertion] if layout.insertion is not None else np.zeros(3)
        params = [
            data.u_bar,
            data.u_last,
            data.scale,
            bias,
            a_d,
            (data.targets if data.targets is not None else np.zeros((N, 3))).ravel(),
            data.position_weight if data.targets is not None else np.zeros(3),
            data.move_weight,
            data.tension_cost,
        ]
        if use_contact:
            params += self._contact_parameters(structure, data, lin, q_bar, rotation, s_c, f_t)
        p = np.concatenate([np.ravel(np.asarray(v, dtype=float)) for v in params])
        lbx, ubx = self._bounds(data, nv, use_contact)
        x0 = self._initial(structure, data, q_bar, force0)
        n_g = structure.n_g
        lbg, ubg = np.zeros(n_g), np.zeros(n_g)
        n_rate = N * n_u
        lbg[:n_rate], ubg[:n_rate] = -1.0, 1.0
        if use_contact:
            lbg[-N:] = -np.inf  # lambda - s - limit <= 0
        result = structure.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = structure.solver.stats()
        elapsed = time.perf_counter() - start
        self.iterations = int(stats.get("iter_count", 0))
        x = np.array(result["x"]).reshape(-1)
        if not stats.get("success", False) or not np.all(np.isfinite(x)):
            self.failure = f"IPOPT did not converge: {stats.get('return_status', 'unknown')}"
            structure.previous = None
            return QPSolution(None, None, None, 0.0, elapsed)
        self.failure = ""
        return self._unpack(structure, data, x, structure.tips(x, p), elapsed)

    # ---------------------------------------------------------------------- internals
    def _contact_parameters(self, structure, data, lin, q_bar, rotation, s_c, f_t) -> list:  # noqa: ANN001, PLR0913
        """The contact's parameters: direction, load, wall, force cost and limit."""
        N, layout, c = self.horizon, self.layout, lin.contact
        assert c is not None and data.force0 is not None
        e, force0 = c.direction, float(data.force0)
        p_c = rotation @ np.array(structure.chain.positions(q_bar, [s_c])).reshape(3)
        # The wall where the model at u_bar carries force0 (the QP's force at u_bar), moved
        # by the estimated wall motion over the horizon (the QP's force offsets per N/m).
        motion = data.force_offsets / c.normal_per_wall
        wall = float(e @ p_c) + self.wall_compliance * force0 + motion
        # Insertion moves the contact point along e by the free response (first order).
        i_d = layout.insertion
        c_d = -c.normal_gradient[i_d] / c.normal_per_wall if i_d is not None else 0.0
        regulated = data.force_targets is not None
        targets = data.force_targets if data.force_targets is not None else np.zeros(N)
        limit = data.force_limit if np.isfinite(data.force_limit) else _BIG
        return [
            e,
            f_t,
            [s_c],
            structure.chain.link_selection([s_c])[:, 0],
            wall,
            [self.wall_compliance, c_d, data.force_weight if regulated else 0.0],
            targets,
            [limit],
            [_SLACK_LINEAR * data.force_weight * max(1.0, min(limit, 1e3))],
        ]

    def _unpack(self, structure: _Structure, data: QPData, x: np.ndarray, tips, elapsed: float):  # noqa: ANN001, ANN202
        """The solution of the variables ``x``; kept (with its angles) as the next warm start."""
        N, n_u, nv = self.horizon, self.layout.size, structure.chain.nv
        n_rate = N * n_u
        inputs = data.u_bar + x[:n_rate].reshape(N, n_u) * data.scale
        q = x[n_rate : n_rate + N * nv].reshape(N, nv)
        forces, slack = None, 0.0
        lam, slacks = np.zeros((N, 1)), np.zeros((N, 1))
        if structure.contact:
            offset = n_rate + N * nv
            forces = x[offset : offset + N]
            lam, slacks = forces.reshape(N, 1), x[offset + N :].reshape(N, 1)
            slack = float(max(np.max(slacks), 0.0))
        structure.previous = (inputs, q, lam, slacks)
        return QPSolution(inputs, np.array(tips).T, forces, slack, elapsed)

    def _bounds(self, data: QPData, nv: int, contact: bool) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the variables: the inputs' (scaled), free angles and forces, slacks >= 0."""
        N = self.horizon
        low = np.tile(np.maximum((data.lower - data.u_bar) / data.scale, -_BIG), N)
        high = np.tile(np.minimum((data.upper - data.u_bar) / data.scale, _BIG), N)
        lows, highs = [low, np.full(N * nv, -np.inf)], [high, np.full(N * nv, np.inf)]
        if contact:
            lows += [np.full(N, -np.inf), np.zeros(N)]
            highs += [np.full(N, np.inf), np.full(N, np.inf)]
        return np.concatenate(lows), np.concatenate(highs)

    def _initial(self, structure: _Structure, data: QPData, q_bar: np.ndarray, force0: float):  # noqa: ANN202
        """The previous solution shifted by one step (its last repeated), else held at q_bar."""
        N = self.horizon
        if structure.previous is not None:
            inputs, q, forces, slack = (np.vstack([a[1:], a[-1:]]) for a in structure.previous)
            parts = [((inputs - data.u_bar) / data.scale).ravel(), q.ravel()]
            if structure.contact:
                parts += [forces.ravel(), slack.ravel()]
            return np.concatenate(parts)
        parts = [np.tile((data.u_last - data.u_bar) / data.scale, N), np.tile(q_bar, N)]
        if structure.contact:
            parts += [np.full(N, force0), np.zeros(N)]
        return np.concatenate(parts)

    def _structure(self, key: int, contact: bool) -> _Structure:
        """The NLP of one free-length chain, with or without a contact (built on first use)."""
        structure = self._structures.get((key, contact))
        if structure is None:
            structure = self._structures[key, contact] = self._build(key, contact)
        return structure

    def _build(self, key: int, contact: bool) -> _Structure:  # noqa: PLR0915
        model, layout, N = self.model, self.layout, self.horizon
        catheter = free_length_catheter(model.catheter, key * model.resolution)
        # The links of PRBPrediction's chain of this free length (in proportion to its length).
        links = max(2, round(model.n_links * catheter.length / model.catheter.length))
        chain = catheter.discretize(links)
        sym = SymbolicChain(chain)
        n_u, nv, n_t = layout.size, chain.nv, catheter.n_tendons
        residual = sym.selected_residual_function(1 if contact else 0)
        U = ca.SX.sym("delta", n_u, N)
        Q = ca.SX.sym("q", nv, N)
        lam = ca.SX.sym("normal_force", N) if contact else ca.SX(0, 1)
        slack = ca.SX.sym("slack", N) if contact else ca.SX(0, 1)
        u_bar, u_last, scale = (ca.SX.sym(name, n_u) for name in ("u_bar", "u_last", "scale"))
        bias, a_d = ca.SX.sym("bias", 3), ca.SX.sym("a_d", 3)
        targets, weight = ca.SX.sym("targets", 3, N), ca.SX.sym("position_weight", 3)
        move_weight, tension_cost = ca.SX.sym("move_weight", n_u), ca.SX.sym("cost", n_u)
        params = [u_bar, u_last, scale, bias, a_d, ca.vec(targets), weight, move_weight]
        params.append(tension_cost)
        if contact:
            e, f_t, s_c = ca.SX.sym("e", 3), ca.SX.sym("f_t", 3), ca.SX.sym("s_c", 1)
            selection = ca.SX.sym("links", chain.n_links + 1)
            wall = ca.SX.sym("wall", N)
            compliance, c_d, force_weight = (ca.SX.sym(n) for n in ("compliance", "c_d", "w_f"))
            force_targets, limit = ca.SX.sym("force_targets", N), ca.SX.sym("limit")
            slack_cost = ca.SX.sym("slack_cost")
            params += [e, f_t, s_c, selection, wall, compliance, c_d, force_weight]
            params += [force_targets, limit, slack_cost]
        cost = ca.SX(0.0)
        rates, equilibria, walls, limits, tips = [], [], [], [], []
        previous = (u_last - u_bar) / scale
        for i in range(N):
            delta = U[:, i]
            u = u_bar + delta * scale
            move = delta - previous
            previous = delta
            rates.append(move)
            cost += ca.dot(move_weight * move, move) + ca.dot(tension_cost, u)
            tensions = u[:n_t]
            i_d, i_phi = layout.insertion, layout.roll
            d = u[i_d] - u_bar[i_d] if i_d is not None else 0.0
            phi = u[i_phi] if i_phi is not None else ca.SX(0.0)
            rotation = ca.vertcat(
                ca.horzcat(ca.cos(phi), -ca.sin(phi), 0.0),
                ca.horzcat(ca.sin(phi), ca.cos(phi), 0.0),
                ca.horzcat(0.0, 0.0, 1.0),
            )
            q = Q[:, i]
            if contact:
                force = rotation.T @ (lam[i] * e + f_t)  # on the catheter, model frame
                r, points, _ = residual(q, tensions, force, s_c, selection)
                point = rotation @ points[:, 0]
                walls.append(ca.dot(e, point) + c_d * d + compliance * lam[i] - wall[i])
                limits.append(lam[i] - slack[i] - limit)
                cost += force_weight * (lam[i] - force_targets[i]) ** 2
                cost += slack_cost * slack[i] + _SLACK_QUADRATIC * force_weight * slack[i] ** 2
            else:
                r = residual(q, tensions, ca.SX(3, 0), ca.SX(0, 1), ca.SX(chain.n_links + 1, 0))[0]
            equilibria.append(r)
            tip = rotation @ sym.tip(q)[0] + bias + a_d * d
            tips.append(tip)
            error = tip - targets[:, i]
            cost += ca.dot(weight * error, error)
        x = ca.vertcat(ca.vec(U), ca.vec(Q), lam, slack)
        g = ca.vertcat(*rates, *equilibria, *walls, *limits)
        p = ca.vertcat(*params)
        solver = ca.nlpsol(
            "steering_nlp",
            "ipopt",
            {"x": x, "p": p, "f": cost, "g": g},
            {"ipopt": self.options, "print_time": False, "error_on_fail": False},
        )
        tip_function = ca.Function("predicted_tips", [x, p], [ca.horzcat(*tips)])
        return _Structure(solver, tip_function, sym, StaticsSolver(chain), contact, int(g.numel()))
