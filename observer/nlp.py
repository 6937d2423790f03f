r"""Exact-cone refinement of a contact fit: a CasADi NLP solved by IPOPT.

The Gauss-Newton fit of :mod:`observer.gauss_newton` linearizes the friction cones; this
refinement solves the same estimation problem with the exact ones, starting from that fit and
keeping its contacts on the links where it found them:

.. math::

    \min_{q, T, f_c, s_c} \|W (h(q) - y)\|^2 + \|(T - T_{meas}) / \sigma_T\|^2
    + \sum_c w_c^2 (f_c \cdot t_c - f_c \cdot v_c)^2
    \quad \text{s.t.} \quad r(q; T, \{s_c, f_c\}) = 0, \quad f_c \in \mathcal{K}_c,

with :math:`h` and :math:`r` from :class:`models.SymbolicChain` (CasADi expressions that equal
Pinocchio's kinematics and the numeric statics) and :math:`w_c` the weight of the axial-force
prior of a wall contact (``axial_weights``) and :math:`v_c` its mean axial-to-lateral ratio
times the lateral direction of the start (``axial_offsets``: the prior's mean
:math:`m |f_\perp|` is :math:`f \cdot v` to first order about the start). The observer passes
those of its Gauss-Newton fit, so both minimize the same objective. Cones:

- unknown environment, through the tube's wall (body):
  :math:`(f \cdot t)^2 \le \mu^2 (|f|^2 - (f \cdot t)^2)`, :math:`t` the contact's tangent;
- unknown environment, at the tip's cap (:mod:`observer.cones`):
  :math:`f \cdot t \le \mu \sqrt{|f|^2 - (f \cdot t)^2 + \epsilon^2}`;
- known surface with normal :math:`n`: :math:`f \cdot n \ge 0` and
  :math:`|f|^2 - (f \cdot n)^2 \le \mu^2 (f \cdot n)^2`.

The tip-orientation residual uses :math:`\mathrm{vee}(E - E^T)/2` with
:math:`E = R(q) R_{meas}^T` in place of the rotation vector of :math:`E` (they differ by
third-order terms of the residual angle, about 1e-6 of it at the 0.5 deg of a tracker).

One NLP is built per contact structure (links, surfaces, measurement layout) and kept for the
frames that share it: building costs tens of milliseconds to seconds, solving a few
milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from models import SymbolicChain

from .cones import ConeKind, ExactCone
from .measurement import MeasurementModel

__all__ = ["ExactConeRefinement", "RefinementResult"]

#: IPOPT tolerance [-] on the scaled KKT conditions: the Gauss-Newton start is already close,
#: and 1e-10 keeps the exactness on noise-free data at the level of the Gauss-Newton fit.
_IPOPT_TOLERANCE = 1e-10
#: IPOPT's acceptable tolerance [-] and the iterations in a row that must meet it: a fit
#: of tens of millimetres and newtons whose objective is a chi^2 of about 100 reaches a scaled
#: KKT error of a few 1e-10 and no lower (the gradient's round-off), where IPOPT would end
#: with ``Search_Direction_Becomes_Too_Small`` (a converged point reported as a failure, in
#: about 1 of 160 cap frames). Three iterates in a row within 1e-9 are converged: IPOPT
#: ends there with ``Solved_To_Acceptable_Level``.
_IPOPT_ACCEPTABLE = (1e-9, 3)
#: IPOPT iterations allowed [-]: from a converged Gauss-Newton start, 5-20 are typical.
_IPOPT_ITERATIONS = 100
#: Smoothing of the cap cone's lateral norm at a purely axial force [N] (1 uN: far below any
#: force resolution, large enough for IPOPT's derivatives of the root).
_CAP_FLOOR = 1e-6
#: Structures kept built [-] (each holds a compiled NLP).
_CACHE_SIZE = 8


@dataclass
class RefinementResult:
    """Outcome of one NLP refinement.

    Attributes:
        success: Whether IPOPT reported an optimal (or acceptable) point.
        message: IPOPT's return status.
        q: Joint angles [rad].
        tensions: Proximal tensions [N].
        forces: Contact forces, base frame, (C, 3) [N].
        arc_lengths: Contact arc lengths (C,) [m].
        iterations: IPOPT iterations.
    """

    success: bool
    message: str
    q: np.ndarray
    tensions: np.ndarray
    forces: np.ndarray
    arc_lengths: np.ndarray
    iterations: int


class ExactConeRefinement:
    """Builds and solves the exact-cone NLP for a chain.

    Args:
        symbolic: CasADi expressions of the observer's chain.
        gravity: Gravity in the base frame [m/s^2], or ``None``.
    """

    def __init__(self, symbolic: SymbolicChain, gravity: np.ndarray | None = None) -> None:
        self.symbolic = symbolic
        self.gravity = gravity
        self._solvers: dict = {}

    def solve(
        self,
        model: MeasurementModel,
        tensions_measured: np.ndarray,
        tension_std: np.ndarray,
        start: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        cones: list[ExactCone],
        fixed_locations: bool,
        axial_weights: np.ndarray | None = None,
        axial_offsets: np.ndarray | None = None,
    ) -> RefinementResult:
        """Refine a fit.

        Args:
            model: The frame's measurement model (targets and weights).
            tensions_measured: Measured proximal tensions (n_tendons,) [N].
            tension_std: Their standard deviations (n_tendons,) [N].
            start: ``(q, tensions, forces (C, 3), arc_lengths (C,))`` of the Gauss-Newton fit.
            cones: Per contact its exact cone (:class:`observer.cones.ExactCone`): body or cap
                (about the tangent), or a known surface's (about its normal), and the friction
                coefficient [-].
            fixed_locations: Keep the arc lengths (known contact locations).
            axial_weights: Per contact, 1 / standard deviation of the axial-force prior
                [1/N] (see ``ContactObserver``'s ``axial_prior``; 0 for none); only wall
                cones use it. Default: no prior.
            axial_offsets: Per contact (C, 3), the prior's mean axial-to-lateral force ratio
                times the start's unit lateral direction [-] (the observer's temporal prior,
                ``axial_memory``). Default: 0.

        Returns:
            The refined point and IPOPT's verdict.
        """
        q0, t0, f0, s0 = (np.asarray(x, dtype=float) for x in start)
        f0 = f0.reshape(-1, 3)
        links = self.symbolic.links_at(s0) if len(s0) else ()
        surfaces = tuple(None if c.normal is None else tuple(np.round(c.normal, 12)) for c in cones)
        mus = tuple(float(c.friction_coefficient) for c in cones)
        kinds = tuple(c.kind for c in cones)
        key = (links, kinds, surfaces, mus, fixed_locations, model.layout)
        if key not in self._solvers:
            if len(self._solvers) >= _CACHE_SIZE:
                self._solvers.pop(next(iter(self._solvers)))
            self._solvers[key] = self._build(model, links, cones, fixed_locations)
        solver, lbx, ubx, lbg, ubg, sizes = self._solvers[key]
        nv, nt, n_c, n_s = sizes
        x0 = np.concatenate([q0, t0, f0.ravel(), s0 if n_s else []])
        rotation = (
            model.measurement.tip_rotation
            if model.measurement.tip_rotation is not None
            else np.eye(3)
        )
        p = np.concatenate(
            [
                model.targets,
                model.weights,
                tensions_measured,
                1.0 / tension_std,
                s0 if not n_s else [],
                rotation.ravel(order="F"),
                np.zeros(n_c) if axial_weights is None else axial_weights,
                np.zeros(3 * n_c) if axial_offsets is None else np.ravel(axial_offsets),
            ]
        )
        lower, upper = np.array(lbx, dtype=float), np.array(ubx, dtype=float)
        x0 = np.clip(x0, lower, upper)
        result = solver(x0=x0, p=p, lbx=lower, ubx=upper, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        # IPOPT relaxes bounds by about 1e-8 of their scale: put the point back inside (a
        # tension of -1e-8 N is not a valid input of the statics).
        x = np.clip(np.array(result["x"]).ravel(), lower, upper)
        status = str(stats.get("return_status", "unknown"))
        success = bool(stats.get("success", False)) or status == "Solved_To_Acceptable_Level"
        forces = x[nv + nt : nv + nt + 3 * n_c].reshape(n_c, 3)
        arc_lengths = x[nv + nt + 3 * n_c :] if n_s else s0.copy()
        return RefinementResult(
            success=success and bool(np.all(np.isfinite(x))),
            message=status,
            q=x[:nv],
            tensions=x[nv : nv + nt],
            forces=forces,
            arc_lengths=arc_lengths,
            iterations=int(stats.get("iter_count", -1)),
        )

    # ------------------------------------------------------------------ building
    def _build(self, model, links, cones, fixed_locations):  # noqa: ANN001, ANN202
        sym = self.symbolic
        chain = sym.chain
        nv, nt, n_c = chain.nv, chain.catheter.n_tendons, len(links)
        n_s = 0 if fixed_locations else n_c
        q = ca.SX.sym("q", nv)
        tensions = ca.SX.sym("T", nt)
        forces = ca.SX.sym("f", 3, n_c)
        s_var = ca.SX.sym("s", n_s)
        m = model.size
        targets, weights = ca.SX.sym("y", m), ca.SX.sym("w", m)
        t_meas, t_weight = ca.SX.sym("Tm", nt), ca.SX.sym("wT", nt)
        s_fixed = ca.SX.sym("s_fixed", n_c - n_s)
        rotation_meas = ca.SX.sym("R_meas", 3, 3)
        axial_weights = ca.SX.sym("w_axial", n_c)
        axial_offsets = ca.SX.sym("v_axial", 3, n_c)
        s_contacts = s_var if n_s else s_fixed

        predicted = ca.vertcat(*self._predictions(model, q, rotation_meas))
        misfit = weights * (predicted - targets)
        prior = t_weight * (tensions - t_meas)
        objective = ca.sumsqr(misfit) + ca.sumsqr(prior)

        constraints, lbg, ubg = [], [], []
        if n_c:
            residual = sym.residual_function(links, gravity=self.gravity)
            r = residual(q, tensions, forces, s_contacts)
        else:
            residual = sym.residual_function((), gravity=self.gravity)
            r = residual(q, tensions, ca.SX(3, 0), ca.SX(0, 1))
        constraints.append(r)
        lbg += [0.0] * nv
        ubg += [0.0] * nv
        _, rotations = sym.link_frames(q)
        for c, (kind, normal, mu) in enumerate(cones):
            f = forces[:, c]
            if kind != ConeKind.SURFACE:
                link = links[c]
                tangent = rotations[link][:, 2] if link >= 0 else ca.DM([0.0, 0.0, 1.0])
                axial = ca.dot(f, tangent)
                offset = ca.dot(f, axial_offsets[:, c])
                objective += (axial_weights[c] * (axial - offset)) ** 2
                if kind == ConeKind.CAP:
                    # f . t <= mu |f_perp|; the floor keeps the root smooth at f_perp = 0.
                    lateral = ca.sqrt(ca.fmax(ca.dot(f, f) - axial**2, 0.0) + _CAP_FLOOR**2)
                    constraints.append(axial - mu * lateral)
                else:
                    constraints.append(axial**2 - mu**2 * (ca.dot(f, f) - axial**2))
                lbg.append(-ca.inf)
                ubg.append(0.0)
            else:
                assert normal is not None  # a surface's cone
                n = ca.DM(np.asarray(normal, dtype=float))
                pressing = ca.dot(f, n)
                constraints += [pressing, ca.dot(f, f) - (1.0 + mu**2) * pressing**2]
                lbg += [0.0, -ca.inf]
                ubg += [ca.inf, 0.0]
        x = ca.vertcat(q, tensions, ca.vec(forces), s_var)
        p = ca.vertcat(
            targets,
            weights,
            t_meas,
            t_weight,
            s_fixed,
            ca.vec(rotation_meas),
            axial_weights,
            ca.vec(axial_offsets),
        )
        nlp = {"x": x, "p": p, "f": objective, "g": ca.vertcat(*constraints)}
        options = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": _IPOPT_TOLERANCE,
            "ipopt.max_iter": _IPOPT_ITERATIONS,
            "ipopt.acceptable_tol": _IPOPT_ACCEPTABLE[0],
            "ipopt.acceptable_iter": _IPOPT_ACCEPTABLE[1],
            # The Gauss-Newton start is close to the solution: a small barrier start keeps
            # IPOPT from pushing it away from active cones.
            "ipopt.mu_init": 1e-8,
            "ipopt.warm_start_init_point": "yes",
        }
        solver = ca.nlpsol("contact_refinement", "ipopt", nlp, options)
        lbx = [-np.inf] * nv + [0.0] * nt + [-np.inf] * (3 * n_c)
        ubx = [np.inf] * (nv + nt + 3 * n_c)
        if n_s:
            lower, upper = sym.arc_length_bounds(links)
            lbx += list(np.maximum(lower, 0.0))
            ubx += list(np.minimum(upper, chain.catheter.length))
        return solver, lbx, ubx, lbg, ubg, (nv, nt, n_c, n_s)

    def _predictions(self, model: MeasurementModel, q: ca.SX, rotation_meas: ca.SX) -> list:
        """Predicted observed components, in the order and selection of ``model``."""
        parts, rotation = model.symbolic_parts(self.symbolic, q)
        if rotation is not None:
            error = rotation @ rotation_meas.T
            parts.append(
                0.5
                * ca.vertcat(
                    error[2, 1] - error[1, 2], error[0, 2] - error[2, 0], error[1, 0] - error[0, 1]
                )
            )
        full = ca.vertcat(*parts)
        keep = np.flatnonzero(model.keep)
        return [full[int(i)] for i in keep]
