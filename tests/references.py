"""Independent reference solutions of rod mechanics for the test suite.

This module deliberately shares no code with the library under test: it only imports
numpy and scipy.  It provides

* :func:`elastica_tip`: the classical large-deflection cantilever (tip force perpendicular
  to the undeformed axis, dead load) in closed form with elliptic integrals;
* :func:`elastica_shooting`: the same planar problem solved by shooting on the ODE;
* :func:`cosserat_rod`: a full 3D static Kirchhoff rod (inextensible, unshearable) with
  piecewise-constant stiffness, frictionless channel-routed tendons, point loads and
  optional self-weight, solved by shooting from the clamped base.

Conventions: SI units. The base is clamped at arc length ``s = 0`` at the world origin
with identity orientation and the rest shape is straight along ``+z``.  Kinematics
``p' = R e3`` and ``R' = R hat(u)`` with ``u`` the body-frame curvature/twist vector.
The rod's own moment is ``R diag(EI, EI, GJ) u``.  A tendon at body-frame offset
``r = offset (cos a, sin a, 0)`` with tension ``T >= 0`` anchored at ``s_a`` bends the rod
toward the tendon side.  Forces and moments passed in are what the environment applies
to the rod, in the world frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, root
from scipy.special import ellipe, ellipeinc, ellipk, ellipkinc

__all__ = ["cosserat_rod", "elastica_shooting", "elastica_tip"]

_E3 = np.array([0.0, 0.0, 1.0])


# ---------------------------------------------------------------------------------------
# Planar elastica: cantilever with a perpendicular dead tip force.
# ---------------------------------------------------------------------------------------


def _elastica_modulus(tip_angle: float) -> tuple[float, float]:
    """Elliptic parameter and lower amplitude of the cantilever elastica.

    Args:
        tip_angle: Tip angle theta_0 from the undeformed axis [rad], in (0, pi/2).

    Returns:
        ``(m, phi1)``: elliptic parameter ``m = k^2 = (1 + sin theta_0) / 2`` [-] and the
        amplitude at the clamp ``phi1`` [rad], defined by ``1 + sin(theta) =
        2 m sin(phi)^2`` with ``theta = 0``.
    """
    sin0 = np.sin(tip_angle)
    m = 0.5 * (1.0 + sin0)
    # sin(phi1) = 1/sqrt(2 m), cos(phi1) = sqrt(sin0 / (1 + sin0)): accurate near pi/2.
    phi1 = np.arctan2(1.0, np.sqrt(sin0))
    return m, phi1


def elastica_tip(alpha: float) -> tuple[float, float]:
    """Tip position of the large-deflection cantilever under a perpendicular tip force.

    Planar inextensible cantilever of length ``L``, clamped along ``+z``, with a dead tip
    force ``P`` along ``+x``: ``EI theta'' = -P cos(theta)``, ``theta(0) = 0``,
    ``theta'(L) = 0``, ``x' = sin(theta)``, ``z' = cos(theta)``.  With the substitution
    ``1 + sin(theta) = 2 k^2 sin(phi)^2`` (Bisshopp & Drucker 1945; Frisch-Fay 1962):

    * ``sqrt(alpha) = K(k) - F(phi1, k)`` fixes the tip angle ``theta_0`` through
      ``k^2 = (1 + sin(theta_0)) / 2`` and ``sin(phi1) = 1 / (k sqrt(2))``;
    * ``x_tip / L = 1 - 2 (E(k) - E(phi1, k)) / sqrt(alpha)``;
    * ``z_tip / L = sqrt(2 sin(theta_0) / alpha)``.

    Args:
        alpha: Load index ``P L^2 / EI`` [-]. Negative values mirror the solution in x.

    Returns:
        ``(x_tip / L, z_tip / L)`` [-]: tip deflection along the force direction and tip
        coordinate along the undeformed axis.

    Raises:
        ValueError: If ``|alpha|`` is too large for the bracketing of the tip angle
            (beyond roughly 300).
    """
    alpha = float(alpha)
    if alpha == 0.0:
        return 0.0, 1.0
    if alpha < 0.0:
        x, z = elastica_tip(-alpha)
        return -x, z
    root_alpha = np.sqrt(alpha)

    def length_mismatch(tip_angle: float) -> float:
        m, phi1 = _elastica_modulus(tip_angle)
        return float(ellipk(m) - ellipkinc(phi1, m) - root_alpha)

    lo, hi = 1e-300, 0.5 * np.pi - 1e-7
    if length_mismatch(hi) <= 0.0:
        raise ValueError(f"alpha = {alpha} is too large for elastica_tip")
    tip_angle = brentq(length_mismatch, lo, hi, xtol=1e-300, rtol=4.0 * np.finfo(float).eps)
    m, phi1 = _elastica_modulus(tip_angle)
    x_tip = 1.0 - 2.0 * (ellipe(m) - ellipeinc(phi1, m)) / root_alpha
    z_tip = np.sqrt(2.0 * np.sin(tip_angle) / alpha)
    return float(x_tip), float(z_tip)


def elastica_shooting(alpha: float, n_eval: int = 201) -> dict:
    """Cantilever elastica with a perpendicular tip force, solved by shooting.

    Same problem as :func:`elastica_tip`, in arc length normalized by ``L``:
    ``theta'' = -alpha cos(theta)``, ``x' = sin(theta)``, ``z' = cos(theta)``, with
    ``theta(0) = x(0) = z(0) = 0`` and the unknown ``theta'(0)`` found by ``brentq`` such
    that ``theta'(1) = 0``.  The principal (first-mode) branch is selected by requiring
    ``theta' > 0`` on ``[0, 1)``: the shooting function is ``theta'(1)`` when
    ``theta'`` stays positive and ``-(1 - s*)`` when ``theta'`` first vanishes at
    ``s* < 1``, which is continuous and increasing in ``theta'(0)`` on
    ``(0, sqrt(2 alpha))``.  Integration uses ``solve_ivp`` (DOP853, rtol = atol = 1e-12).

    Args:
        alpha: Load index ``P L^2 / EI`` [-], ``alpha > 0``.
        n_eval: Number of evenly spaced output points on ``[0, 1]``.

    Returns:
        Dict with arrays of length ``n_eval``: ``'s'`` (arc length / L), ``'x'`` (x / L),
        ``'z'`` (z / L), ``'theta'`` [rad].

    Raises:
        ValueError: If ``alpha <= 0``.
        RuntimeError: If the final integration fails.
    """
    alpha = float(alpha)
    if alpha <= 0.0:
        raise ValueError("elastica_shooting requires alpha > 0")
    tol = 1e-12

    def rhs(_s, y):
        theta, dtheta = y[0], y[1]
        return [dtheta, -alpha * np.cos(theta), np.sin(theta), np.cos(theta)]

    def slope_vanishes(_s, y):
        return y[1]

    slope_vanishes.terminal = True
    slope_vanishes.direction = -1.0

    def shoot(slope0: float) -> float:
        sol = solve_ivp(
            rhs,
            (0.0, 1.0),
            [0.0, slope0, 0.0, 0.0],
            method="DOP853",
            rtol=tol,
            atol=tol,
            events=slope_vanishes,
        )
        if sol.t_events[0].size:
            return -(1.0 - float(sol.t_events[0][0]))
        return float(sol.y[1, -1])

    slope_max = np.sqrt(2.0 * alpha)  # theta'(0)^2 = 2 alpha sin(theta_0) < 2 alpha
    slope0 = brentq(shoot, 1e-12 * slope_max, slope_max * (1.0 - 1e-12), xtol=1e-15, rtol=1e-15)
    s_eval = np.linspace(0.0, 1.0, int(n_eval))
    sol = solve_ivp(
        rhs,
        (0.0, 1.0),
        [0.0, slope0, 0.0, 0.0],
        method="DOP853",
        rtol=tol,
        atol=tol,
        t_eval=s_eval,
    )
    if not sol.success:
        raise RuntimeError(f"elastica_shooting integration failed: {sol.message}")
    return {"s": sol.t, "x": sol.y[2], "z": sol.y[3], "theta": sol.y[0]}


# ---------------------------------------------------------------------------------------
# 3D Kirchhoff rod with channel-routed tendons, point loads and self-weight.
# ---------------------------------------------------------------------------------------


def _hat(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrices of a stack of 3-vectors.

    Args:
        v: Array of shape (..., 3).

    Returns:
        Array of shape (..., 3, 3) with ``hat(v) w = v x w``.
    """
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def _body_curvature(
    moment_body: np.ndarray,
    stiffness: np.ndarray,
    offsets: np.ndarray,
    tensions: np.ndarray,
) -> np.ndarray:
    """Solve the implicit tendon constitutive relation for the body curvature.

    Solves ``K u + sum_j T_j r_j x t_j(u) = mu`` with ``t_j = (e3 + u x r_j) /
    |e3 + u x r_j|`` by Newton's method, starting from the small-curvature guess
    ``u = K^-1 (mu - sum_j T_j r_j x e3)``.

    Args:
        moment_body: Composite moment in the body frame ``R^T m``, shape (B, 3) [N*m].
        stiffness: Diagonal ``(EI, EI, GJ)``, shape (3,) [N*m^2].
        offsets: Active tendon offsets ``r_j`` in the body frame, shape (J, 3) [m].
        tensions: Active tendon tensions, shape (J,) [N].

    Returns:
        Body-frame curvature/twist ``u``, shape (B, 3) [1/m].
    """
    if tensions.size == 0:
        return moment_body / stiffness
    stiff_matrix = np.diag(stiffness)
    tendon_moment0 = np.sum(tensions[:, None] * np.cross(offsets, _E3), axis=0)
    u = (moment_body - tendon_moment0) / stiffness
    hat_r = _hat(offsets)  # (J, 3, 3)
    scale = np.max(np.abs(moment_body / stiffness), initial=0.0) + 1.0
    for _ in range(30):
        v = _E3 + np.cross(u[:, None, :], offsets[None, :, :])  # (B, J, 3)
        norm_v = np.linalg.norm(v, axis=-1)  # (B, J)
        t = v / norm_v[..., None]
        residual = (
            u * stiffness
            + np.sum(tensions[None, :, None] * np.cross(offsets[None], t), axis=1)
            - moment_body
        )
        # d t / d u = -(I - t t^T) hat(r) / |v|;  d (r x t) / d u = hat(r) d t / d u.
        proj = np.eye(3) - t[..., :, None] * t[..., None, :]  # (B, J, 3, 3)
        dt_du = -np.einsum("bjik,jkl->bjil", proj, hat_r) / norm_v[..., None, None]
        jac = stiff_matrix + np.einsum("j,jik,bjkl->bil", tensions, hat_r, dt_du)
        du = np.linalg.solve(jac, residual[..., None])[..., 0]
        u = u - du
        if np.max(np.abs(du)) <= 1e-15 * scale:
            break
    return u


class _RodProblem:
    """Piecewise description of the rod used by :func:`cosserat_rod`."""

    def __init__(
        self,
        length: float,
        sections: Sequence,
        tendons: Sequence,
        loads: Sequence,
        gravity,
        linear_density: float,
    ):
        self.length = float(length)
        if self.length <= 0.0:
            raise ValueError("length must be positive")
        sec = np.array([[float(v) for v in row] for row in sections], dtype=float)
        if sec.ndim != 2 or sec.shape[1] != 3 or sec.shape[0] == 0:
            raise ValueError("sections must be a non-empty sequence of (length, EI, GJ)")
        if np.any(sec <= 0.0):
            raise ValueError("section lengths and stiffnesses must be positive")
        if abs(sec[:, 0].sum() - self.length) > 1e-9 * self.length:
            raise ValueError("section lengths must sum to the rod length")
        self.section_ends = np.cumsum(sec[:, 0])
        self.section_ends[-1] = self.length
        self.section_stiffness = np.column_stack([sec[:, 1], sec[:, 1], sec[:, 2]])

        offsets, anchors, tensions = [], [], []
        for offset, angle, anchor, tension in tendons:
            if tension < 0.0:
                raise ValueError("tendon tensions must be non-negative")
            if not 0.0 < anchor <= self.length * (1.0 + 1e-12):
                raise ValueError("tendon anchors must lie in (0, length]")
            offsets.append(float(offset) * np.array([np.cos(angle), np.sin(angle), 0.0]))
            anchors.append(min(float(anchor), self.length))
            tensions.append(float(tension))
        self.tendon_offsets = np.array(offsets, dtype=float).reshape(-1, 3)
        self.tendon_anchors = np.array(anchors, dtype=float)
        self.tendon_tensions = np.array(tensions, dtype=float)

        self.distributed_force = np.zeros(3)
        if gravity is not None:
            self.distributed_force = float(linear_density) * np.asarray(gravity, dtype=float)

        points = [0.0, self.length, *self.section_ends, *self.tendon_anchors]
        load_list = []
        for s_load, force, moment in loads:
            s_load = float(s_load)
            if not -1e-12 * self.length <= s_load <= self.length * (1.0 + 1e-12):
                raise ValueError("load arc lengths must lie in [0, length]")
            s_load = min(max(s_load, 0.0), self.length)
            load_list.append(
                (s_load, np.asarray(force, dtype=float), np.asarray(moment, dtype=float))
            )
            points.append(s_load)
        self.breaks = self._merge(np.array(points))
        self.loads = [(self._snap(s), f, m) for s, f, m in load_list]
        self.tendon_anchors = np.array([self._snap(a) for a in self.tendon_anchors])

        # Characteristic scales used to nondimensionalize residuals and tolerances.
        load_force = (
            sum(np.linalg.norm(f) for _, f, _ in self.loads)
            + np.linalg.norm(self.distributed_force) * self.length
        )
        self.force_scale = load_force + float(self.tendon_tensions.sum())
        if self.force_scale == 0.0:
            self.force_scale = float(self.section_stiffness.max()) / self.length**2
        self.moment_scale = sum(np.linalg.norm(m) for _, _, m in self.loads)
        self.moment_scale += self.force_scale * self.length

    def _merge(self, points: np.ndarray) -> np.ndarray:
        points = np.sort(points)
        merged = [points[0]]
        for p in points[1:]:
            if p - merged[-1] > 1e-12 * self.length:
                merged.append(p)
        merged[0], merged[-1] = 0.0, self.length
        return np.array(merged)

    def _snap(self, s: float) -> float:
        return float(self.breaks[np.argmin(np.abs(self.breaks - s))])

    def interval_parameters(self, a: float, b: float):
        """Stiffness and active tendons on the interval ``[a, b]`` between breakpoints."""
        mid = 0.5 * (a + b)
        index = min(int(np.searchsorted(self.section_ends, mid)), len(self.section_ends) - 1)
        active = self.tendon_anchors > mid
        return (
            self.section_stiffness[index],
            self.tendon_offsets[active],
            self.tendon_tensions[active],
        )

    def load_jump(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """Total point force and moment applied at breakpoint ``s``."""
        force, moment = np.zeros(3), np.zeros(3)
        for s_load, f, m in self.loads:
            if s_load == s:
                force += f
                moment += m
        return force, moment

    def straight_guess(self) -> np.ndarray:
        """Base composite wrench ``(n(0), m(0))`` for the undeformed straight rod."""
        n0 = self.distributed_force * self.length
        m0 = 0.5 * self.length**2 * np.cross(_E3, self.distributed_force)
        for s_load, f, m in self.loads:
            n0 = n0 + f
            m0 = m0 + np.cross(s_load * _E3, f) + m
        return np.concatenate([n0, m0])

    def nonlinearity(self) -> float:
        """Rough bound of the base-to-tip rotation [rad] caused by the external loads.

        Linear-theory bending angle of the external loads on the straight rod, plus the
        tendon bending angle when external loads are present (it moves their lever arms).
        It sizes the first load-continuation step.
        """
        moment = sum(s * np.linalg.norm(f) + np.linalg.norm(m) for s, f, m in self.loads)
        moment += 0.5 * np.linalg.norm(self.distributed_force) * self.length**2
        angle = moment * self.length / float(self.section_stiffness.min())
        if angle > 0.0:
            tendon_moment = np.sum(
                self.tendon_tensions * np.linalg.norm(self.tendon_offsets, axis=1)
            )
            angle += tendon_moment * self.length / float(self.section_stiffness[:, :2].min())
        return float(angle)

    def atol_vector(self, atol: float) -> np.ndarray:
        """Absolute tolerances per state component, scaled by the problem magnitudes."""
        scales = np.concatenate(
            [
                np.full(3, self.length),
                np.ones(9),
                np.full(3, self.force_scale),
                np.full(3, self.moment_scale),
            ]
        )
        return atol * scales

    def rhs(self, stiffness, offsets, tensions, batch: int):
        """Right-hand side of the batched state ``(p, R, n, m)`` on one interval."""
        dist_force = self.distributed_force

        def f(_s, y):
            y = y.reshape(batch, 18)
            rot = y[:, 3:12].reshape(batch, 3, 3)
            n = y[:, 12:15]
            m = y[:, 15:18]
            moment_body = np.einsum("bji,bj->bi", rot, m)
            u = _body_curvature(moment_body, stiffness, offsets, tensions)
            dp = rot[:, :, 2]
            drot = rot @ _hat(u)
            dn = np.broadcast_to(-dist_force, n.shape)
            dm = -np.cross(dp, n)
            return np.concatenate([dp, drot.reshape(batch, 9), dn, dm], axis=1).reshape(-1)

        return f

    def integrate(
        self,
        base_wrenches: np.ndarray,
        rtol: float,
        atol: float,
        eval_points: np.ndarray | None = None,
    ):
        """Integrate a batch of base wrenches from the base to just after the tip.

        Args:
            base_wrenches: Composite base wrenches ``(n(0-), m(0-))``, shape (B, 6),
                before any load located at ``s = 0``.
            rtol: Relative tolerance of ``solve_ivp``.
            atol: Nondimensional absolute tolerance (scaled by :meth:`atol_vector`).
            eval_points: Optional sorted arc lengths at which to record the state
                (only for ``B = 1``).

        Returns:
            ``(final, records)``: final states just after the tip load, shape (B, 18), and
            a list of ``(s, state, interval_index)`` records for ``eval_points``.
        """
        batch = base_wrenches.shape[0]
        y = np.zeros((batch, 18))
        y[:, 3:12] = np.eye(3).reshape(9)
        y[:, 12:18] = base_wrenches
        atol_vec = np.tile(self.atol_vector(atol), batch)
        records = []
        n_int = len(self.breaks) - 1
        for i in range(n_int):
            a, b = self.breaks[i], self.breaks[i + 1]
            force, moment = self.load_jump(a)
            y[:, 12:15] -= force
            y[:, 15:18] -= moment
            t_eval = None
            if eval_points is not None:
                upper = eval_points <= b if i == n_int - 1 else eval_points < b
                requested = eval_points[(eval_points >= a) & upper]
                # The interval end is always evaluated: it is the next initial state.
                t_eval = np.unique(np.append(requested, b))
            stiffness, offsets, tensions = self.interval_parameters(a, b)
            sol = solve_ivp(
                self.rhs(stiffness, offsets, tensions, batch),
                (a, b),
                y.reshape(-1),
                method="DOP853",
                rtol=rtol,
                atol=atol_vec,
                t_eval=t_eval,
            )
            if not sol.success:
                raise RuntimeError(f"cosserat_rod integration failed: {sol.message}")
            if t_eval is not None:
                for s_k, k in zip(requested, np.searchsorted(t_eval, requested), strict=True):
                    records.append((float(s_k), sol.y[:, k].copy(), i))
            y = sol.y[:, -1].reshape(batch, 18).copy()
        force, moment = self.load_jump(self.length)
        y[:, 12:15] -= force
        y[:, 15:18] -= moment
        return y, records


def _orthonormalize(rot: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (polar decomposition) of a nearly orthonormal matrix."""
    u_mat, _, vt = np.linalg.svd(rot)
    return u_mat @ vt


def cosserat_rod(
    length: float,
    sections: Sequence[tuple[float, float, float]],
    tendons: Sequence[tuple[float, float, float, float]] = (),
    loads: Sequence[tuple[float, Sequence[float], Sequence[float]]] = (),
    eval_arc_lengths: Sequence[float] | None = None,
    gravity: Sequence[float] | None = None,
    linear_density: float = 0.0,
    *,
    rtol: float = 1e-11,
    atol: float = 1e-11,
) -> dict:
    """Static 3D Kirchhoff rod with channel-routed tendons and point loads, by shooting.

    The rod + tendons composite is cut at ``s``.  Its internal force ``n(s)`` and moment
    ``m(s)`` (about ``p(s)``, world frame) balance the external loads distal to ``s``:
    ``n' = -f``, ``m' = -p' x n`` with ``f = linear_density * gravity``, and the jumps
    ``n -= f_i``, ``m -= M_i`` at each point load.  The rod's own moment is the composite
    moment minus the moment of the tendon tensions crossing the cut::

        R K u = m - sum_{j: s < s_a_j} (R r_j) x (T_j R t_j),
        t_j = (e3 + u x r_j) / |e3 + u x r_j|,

    solved for ``u`` by Newton iterations at each right-hand-side evaluation.  This is
    exact for frictionless tendons in channels parallel to the backbone.  The unknown
    base wrench ``(n(0), m(0))`` is found with ``scipy.optimize.root`` (``hybr``) such
    that ``n = m = 0`` just after the tip load; the Jacobian is obtained by forward
    differences from one batched integration of the perturbed trajectories.  Each
    integration runs piecewise (DOP853) between section ends, tendon anchors and load
    points.  Large loads are reached by load continuation (all loads and tensions scaled
    by a factor ramped to 1, first step sized by a linear-theory rotation estimate,
    secant predictor, step halving on failure or on a jump to another equilibrium
    branch), starting from the straight-rod base wrench.

    Args:
        length: Rod length L [m].
        sections: ``(section_length [m], EI [N*m^2], GJ [N*m^2])`` from base to tip; the
            section lengths must sum to ``length``.
        tendons: ``(offset [m], angle [rad], anchor_arc_length [m], tension [N])`` per
            tendon; body-frame offset ``offset * (cos(angle), sin(angle), 0)``, active for
            ``s < anchor_arc_length``.
        loads: ``(arc_length [m], force (3,) [N], moment (3,) [N*m])`` point loads in the
            world frame, applied at ``p(arc_length)``; ``arc_length`` in ``[0, L]``.
        eval_arc_lengths: Output arc lengths [m] in ``[0, L]`` (default: 201 evenly spaced
            points).  Output is sorted.
        gravity: Gravitational acceleration (3,) [m/s^2] (default: no self-weight).
        linear_density: Mass per unit length [kg/m] for the self-weight.
        rtol: Relative tolerance of the integrations.
        atol: Absolute tolerance of the integrations, relative to the problem scales
            (length, unit rotation entries, total load force, total load moment).

    Returns:
        Dict with

        * ``'s'`` (N,) [m]: output arc lengths;
        * ``'positions'`` (N, 3) [m] and ``'rotations'`` (N, 3, 3) (orthonormalized);
        * ``'curvatures'`` (N, 3) [1/m]: body-frame ``u``; at an interior breakpoint the
          distal value is reported, at ``s = L`` the proximal limit;
        * ``'internal_forces'`` (N, 3) [N] and ``'internal_moments'`` (N, 3) [N*m]:
          composite (rod + tendons) internal wrench ``n, m`` (same one-sided convention,
          i.e. after the load jump at interior load points, before the tip load);
        * ``'tip_position'`` (3,) [m] and ``'tip_rotation'`` (3, 3);
        * ``'base_force'`` (3,) [N] and ``'base_moment'`` (3,) [N*m]: total wrench the base
          (clamp plus tendon actuators) applies to the rod, moment about the origin,
          ``-(n(0-), m(0-))``; it balances all external loads;
        * ``'base_force_rod'`` (3,) [N] and ``'base_moment_rod'`` (3,) [N*m]: the clamp
          reaction on the rod alone, excluding the tendon tensions crossing the base;
        * ``'residual'``: relative tip residual of the shooting [-].

    Raises:
        ValueError: On inconsistent inputs.
        RuntimeError: If the shooting does not converge (relative residual > 1e-9).
    """
    problem = _RodProblem(length, sections, tendons, loads, gravity, linear_density)
    scale = np.concatenate([np.full(3, problem.force_scale), np.full(3, problem.moment_scale)])

    def residual_of(final: np.ndarray) -> np.ndarray:
        return final[..., 12:18] / scale

    def scaled_problem(factor: float) -> _RodProblem:
        return _RodProblem(
            length,
            sections,
            [(o, a, s_a, factor * t) for o, a, s_a, t in tendons],
            [(s_l, factor * np.asarray(f), factor * np.asarray(m)) for s_l, f, m in loads],
            None if gravity is None else factor * np.asarray(gravity, dtype=float),
            linear_density,
        )

    def solve(prob: _RodProblem, guess: np.ndarray) -> tuple[np.ndarray, float]:
        """Shooting solve from ``guess``; returns the wrench and its batched residual."""
        step = 1e-7

        def fun(x):
            base = np.repeat((x * scale)[None, :], 7, axis=0)
            for k in range(6):
                base[k + 1, k] += step * scale[k]
            final, _ = prob.integrate(base, rtol, atol)
            res = residual_of(final)
            jac = ((res[1:] - res[0]) / step).T
            return res[0], jac

        x0 = guess / scale
        res0 = fun(x0)[0]
        if np.max(np.abs(res0)) < 1e-13:
            return guess, float(np.max(np.abs(res0)))
        sol = root(fun, x0, jac=True, method=method, options=root_options)
        return sol.x * scale, float(np.max(np.abs(sol.fun)))

    def check(prob: _RodProblem, wrench: np.ndarray) -> float:
        final, _ = prob.integrate(wrench[None, :], rtol, atol)
        return float(np.max(np.abs(residual_of(final[0]))))

    method = "hybr"
    root_options = {"xtol": 1e-13, "maxfev": 60}
    # Load continuation with adaptive step.  The first step (the full load when the
    # problem is mildly nonlinear) starts from the straight-rod guess; later steps use a
    # secant predictor from the last two converged states; failures halve the step.
    history = [(0.0, np.zeros(6))]
    factor, step = 0.0, min(1.0, 1.0 / max(problem.nonlinearity(), 1e-300))
    wrench = problem.straight_guess()
    while factor < 1.0:
        target = min(1.0, factor + step)
        prob = problem if target == 1.0 else scaled_problem(target)
        if len(history) == 1:
            guess = prob.straight_guess()
        else:
            (f_a, w_a), (f_b, w_b) = history[-2], history[-1]
            guess = w_b + (w_b - w_a) * (target - f_b) / (f_b - f_a)
        try:
            candidate, res = solve(prob, guess)
        except (RuntimeError, np.linalg.LinAlgError):
            candidate, res = guess, np.inf
        # Reject a jump to another equilibrium branch: the corrector must not move the
        # solution farther than the predictor moved it from the last converged state.
        jumped = np.linalg.norm((candidate - guess) / scale) > max(
            np.linalg.norm((guess - history[-1][1]) / scale), 1e-6
        )
        if res <= 1e-10 and not jumped:
            factor, wrench = target, candidate
            history.append((factor, wrench))
            step = min(2.0 * step, 1.0)
        else:
            step *= 0.5
            if step < 1e-3:
                break
    res = check(problem, wrench) if factor == 1.0 else np.inf
    if not res <= 1e-9:
        raise RuntimeError(f"cosserat_rod shooting did not converge (residual {res:.3e})")

    if eval_arc_lengths is None:
        s_out = np.linspace(0.0, problem.length, 201)
    else:
        s_out = np.sort(np.asarray(eval_arc_lengths, dtype=float).reshape(-1))
        if s_out.size and (s_out[0] < 0.0 or s_out[-1] > problem.length * (1.0 + 1e-12)):
            raise ValueError("eval_arc_lengths must lie in [0, length]")
        s_out = np.minimum(s_out, problem.length)
    final, records = problem.integrate(wrench[None, :], rtol, atol, eval_points=s_out)

    n_out = len(records)
    positions = np.zeros((n_out, 3))
    rotations = np.zeros((n_out, 3, 3))
    curvatures = np.zeros((n_out, 3))
    forces = np.zeros((n_out, 3))
    moments = np.zeros((n_out, 3))
    for k, (s_k, state, interval) in enumerate(records):
        a, b = problem.breaks[interval], problem.breaks[interval + 1]
        stiffness, offsets, tensions = problem.interval_parameters(a, b)
        rot = state[3:12].reshape(3, 3)
        moment_body = rot.T @ state[15:18]
        curvatures[k] = _body_curvature(moment_body[None], stiffness, offsets, tensions)[0]
        positions[k] = state[0:3]
        rotations[k] = _orthonormalize(rot)
        forces[k] = state[12:15]
        moments[k] = state[15:18]

    # Wrench of the tendon tensions crossing the base plane (all tendons, s = 0 < s_a).
    stiffness0, offsets0, tensions0 = problem.interval_parameters(0.0, problem.breaks[1])
    u0 = _body_curvature(
        (wrench[3:6] - problem.load_jump(0.0)[1])[None], stiffness0, offsets0, tensions0
    )[0]
    tendon_force = np.zeros(3)
    tendon_moment = np.zeros(3)
    for r_j, t_j in zip(offsets0, tensions0, strict=True):
        v = _E3 + np.cross(u0, r_j)
        tangent = v / np.linalg.norm(v)
        tendon_force += t_j * tangent
        tendon_moment += np.cross(r_j, t_j * tangent)
    # Rod + tendon at s = 0+: n = n_rod + tendon_force.  A load at s = 0 acts on the rod,
    # so the clamp reaction is -(n(0-) - tendon_force), likewise for the moment.
    base_force_rod = -(wrench[0:3] - tendon_force)
    base_moment_rod = -(wrench[3:6] - tendon_moment)

    tip_rotation = _orthonormalize(final[0, 3:12].reshape(3, 3))
    return {
        "s": np.array([r[0] for r in records]),
        "positions": positions,
        "rotations": rotations,
        "curvatures": curvatures,
        "internal_forces": forces,
        "internal_moments": moments,
        "tip_position": final[0, 0:3].copy(),
        "tip_rotation": tip_rotation,
        "base_force": -wrench[0:3].copy(),
        "base_moment": -wrench[3:6].copy(),
        "base_force_rod": base_force_rod,
        "base_moment_rod": base_moment_rod,
        "residual": float(np.max(np.abs(residual_of(final[0])))),
    }


# ---------------------------------------------------------------------------------------
# Planar elastica of a clamped-free column: axial dead tip load, optional lateral nudge.
# ---------------------------------------------------------------------------------------


def buckled_column_tip(load_ratio: float) -> dict:
    """Post-buckled clamped-free column (Euler's elastica) in closed form.

    A cantilever clamped along ``+z`` carries a dead tip force ``P`` along ``-z``. Above the
    first critical load ``P_cr = pi^2 EI / (4 L^2)`` the stable equilibrium is the first-mode
    elastica (Timoshenko & Gere, *Theory of Elastic Stability*, 1961, Sec. 2.7): with
    ``k = sin(theta_0 / 2)`` and ``theta_0`` the tip angle from the undeformed axis,

    * ``L sqrt(P / EI) = K(k)``, i.e. ``load_ratio = P / P_cr = (2 K(k) / pi)^2``;
    * ``delta / L = 2 k / K(k)`` (lateral tip deflection);
    * ``z_tip / L = 2 E(k) / K(k) - 1``.

    (``K``, ``E``: complete elliptic integrals of modulus ``k``, scipy's parameter ``k^2``.)

    Args:
        load_ratio: ``P / P_cr`` [-], > 1.

    Returns:
        Dict with ``'lateral'`` (delta / L) [-], ``'z'`` (z_tip / L) [-] and ``'tip_angle'``
        (theta_0) [rad].

    Raises:
        ValueError: If ``load_ratio <= 1`` (the straight column is then the only equilibrium).
    """
    load_ratio = float(load_ratio)
    if not load_ratio > 1.0:
        raise ValueError(f"buckled_column_tip needs load_ratio > 1, got {load_ratio}")
    target = 0.5 * np.pi * np.sqrt(load_ratio)
    # K(m) increases from pi/2 at m = 0 to infinity at m = 1.
    m = brentq(lambda m: ellipk(m) - target, 0.0, 1.0 - 1e-16, xtol=1e-300, rtol=1e-15)
    k = np.sqrt(m)
    return {
        "lateral": float(2.0 * k / ellipk(m)),
        "z": float(2.0 * ellipe(m) / ellipk(m) - 1.0),
        "tip_angle": float(2.0 * np.arcsin(k)),
    }


def column_elastica_shooting(axial_index: float, lateral_index: float = 0.0) -> dict:
    """First-mode elastica of a clamped-free column under a dead tip force, by shooting.

    Planar inextensible cantilever of length ``L`` clamped along ``+z``; the dead tip force is
    ``(F, 0, -P)``. In arc length normalized by ``L``, with ``theta`` the tangent angle from
    ``+z`` toward ``+x``, moment balance of the distal part gives

    ``theta'' = -(a_x cos(theta) + a_z sin(theta))``, ``a_x = F L^2 / EI``,
    ``a_z = P L^2 / EI``, ``x' = sin(theta)``, ``z' = cos(theta)``,

    with ``theta(0) = 0`` and ``theta'(1) = 0``. The first-mode branch (``theta' > 0`` on
    ``[0, 1)``, bending toward ``+x``) is found as in :func:`elastica_shooting`: the shooting
    function is ``theta'(1)`` while ``theta'`` stays positive and ``-(1 - s*)`` when it first
    vanishes at ``s* < 1``. First integral: ``theta'(0)^2 = 2 (a_x sin(theta_0) +
    a_z (1 - cos(theta_0)))``, which bounds the bracket. For ``a_x = 0`` this is the
    post-buckled column of :func:`buckled_column_tip` (it needs ``a_z > pi^2 / 4``); for
    ``a_z = 0`` the lateral elastica of :func:`elastica_tip`. Integration: ``solve_ivp``
    (DOP853, rtol = atol = 1e-12).

    Args:
        axial_index: ``a_z = P L^2 / EI`` [-], >= 0 (compression).
        lateral_index: ``a_x = F L^2 / EI`` [-], >= 0.

    Returns:
        Dict with ``'x'``, ``'z'`` (tip position / L) [-] and ``'tip_angle'`` [rad].

    Raises:
        ValueError: If the inputs are negative, both zero, or admit no bent first mode.
    """
    a_z, a_x = float(axial_index), float(lateral_index)
    if a_z < 0.0 or a_x < 0.0 or a_z == a_x == 0.0:
        raise ValueError("column_elastica_shooting needs a_z, a_x >= 0, not both zero")
    tol = 1e-12

    def rhs(_s, y):
        theta = y[0]
        return [y[1], -(a_x * np.cos(theta) + a_z * np.sin(theta)), np.sin(theta), np.cos(theta)]

    def slope_vanishes(_s, y):
        return y[1]

    slope_vanishes.terminal = True
    slope_vanishes.direction = -1.0

    def integrate(slope0: float, **options):
        return solve_ivp(
            rhs,
            (0.0, 1.0),
            [0.0, slope0, 0.0, 0.0],
            method="DOP853",
            rtol=tol,
            atol=tol,
            **options,
        )

    def shoot(slope0: float) -> float:
        sol = integrate(slope0, events=slope_vanishes)
        if sol.t_events[0].size:
            return -(1.0 - float(sol.t_events[0][0]))
        return float(sol.y[1, -1])

    slope_max = np.sqrt(2.0 * (a_x + 2.0 * a_z))
    lo, hi = 1e-9 * slope_max, slope_max * (1.0 - 1e-12)
    if shoot(lo) >= 0.0 or shoot(hi) <= 0.0:
        raise ValueError(f"no bent first mode bracketed for a_z = {a_z}, a_x = {a_x}")
    slope0 = brentq(shoot, lo, hi, xtol=1e-15, rtol=1e-15)
    sol = integrate(slope0)
    if not sol.success:
        raise RuntimeError(f"column_elastica_shooting integration failed: {sol.message}")
    return {"x": float(sol.y[2, -1]), "z": float(sol.y[3, -1]), "tip_angle": float(sol.y[0, -1])}


__all__ += ["buckled_column_tip", "column_elastica_shooting"]
